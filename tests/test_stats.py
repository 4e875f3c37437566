"""stats: p-values without scipy, the dS = -2 dL check, loading and aggregating run folders."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from lqa.analysis.stats import (
    betainc,
    conservation,
    format_p,
    format_stats,
    load_run,
    moving_rate,
    pearson,
    run_stats,
    t_sf,
)


# ---- synthetic runs ----------------------------------------------------------
def paper_like_series(n: int = 301, dt: float = 0.5, seed: int = 0) -> dict[str, np.ndarray]:
    """Counts obeying K + 2S -> K + L and L -> 2S exactly, plus a bond count."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    L = np.zeros(n)
    for i in range(1, n):
        made = rng.poisson(2.0 if L[i - 1] < 80 else 0.5)
        lost = rng.binomial(int(L[i - 1]), 0.01)
        L[i] = L[i - 1] + made - lost
    S = 700 - 2 * L
    bonds = np.minimum(L, np.floor(L * 0.7 + rng.integers(-2, 3, n))).clip(0)
    enclosed = ((t > 40) & ((t < 80) | (t > 90))).astype(float)
    rings = enclosed + (t > 120)
    return {"t": t, "S": S, "L": L, "K": np.ones(n), "bonds": bonds,
            "ke": rng.random(n), "rings": rings, "enclosed": enclosed}


def write_run(d: Path, cols: dict[str, np.ndarray], meta: dict | None = None) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    lines = [",".join(names)]
    for row in zip(*(cols[c] for c in names)):
        lines.append(",".join(f"{v:g}" for v in row))
    (d / "counts.csv").write_text("\n".join(lines) + "\n")
    if meta is not None:
        (d / "run.json").write_text(json.dumps(meta))
    return d


# ---- special functions and pearson -----------------------------------------
def test_pearson_hand_computed():
    # x = 1..5, y = (2, 4, 5, 4, 5): sxy = 6, sxx = 10, syy = 6 -> r = 6/sqrt(60).
    r, p = pearson([1, 2, 3, 4, 5], [2, 4, 5, 4, 5])
    assert r == pytest.approx(6 / math.sqrt(60), rel=1e-12)
    # t = r sqrt(3 / (1 - r^2)) = 1.5 sqrt(2); with 3 dof, P(|T|>t) has a closed form:
    # 1 - (2/pi) (atan(u) + u/(1+u^2)), u = t / sqrt(3).
    tt = 1.5 * math.sqrt(2)
    u = tt / math.sqrt(3)
    assert p == pytest.approx(1 - 2 / math.pi * (math.atan(u) + u / (1 + u * u)), rel=1e-10)


def test_pearson_perfect_and_constant():
    assert pearson([0, 1, 2, 3], [5, 3, 1, -1]) == (-1.0, 0.0)
    assert pearson(np.arange(10.0), np.arange(10.0) * 3 + 1)[0] == pytest.approx(1.0)
    r, p = pearson(np.full(50, 0.1), np.arange(50.0))
    assert math.isnan(r) and p == 1.0
    r, p = pearson([1.0, 2.0], [3.0, 1.0])  # too short for a t test
    assert math.isnan(r) and p == 1.0
    r, p = pearson([], [])
    assert math.isnan(r) and p == 1.0
    with pytest.raises(ValueError):
        pearson([1, 2, 3], [1, 2])


def test_pearson_drops_nan_pairs():
    r, _ = pearson([1, 2, math.nan, 3, 4], [2, 4, 100, 6, 8.5])
    assert r == pytest.approx(pearson([1, 2, 3, 4], [2, 4, 6, 8.5])[0])


def test_t_sf_closed_forms():
    # One dof is Cauchy: P(|T| > t) = 1 - 2 atan(t) / pi. Two dof: 1 - t / sqrt(2 + t^2).
    for t in (0.0, 0.3, 1.0, 4.0, 50.0):
        assert t_sf(t, 1) == pytest.approx(1 - 2 * math.atan(t) / math.pi, rel=1e-10, abs=1e-15)
        assert t_sf(t, 2) == pytest.approx(1 - t / math.sqrt(2 + t * t), rel=1e-9, abs=1e-15)
    assert t_sf(-2.0, 7) == t_sf(2.0, 7)
    assert t_sf(math.inf, 5) == 0.0


def test_against_scipy():
    scipy_stats = pytest.importorskip("scipy.stats")
    special = pytest.importorskip("scipy.special")
    rng = np.random.default_rng(42)
    for a, b, x in [(0.5, 0.5, 0.3), (2, 3, 0.4), (10, 0.5, 0.99), (150, 0.5, 0.2), (0.5, 40, 0.01),
                    (5000, 0.5, 0.999), (3, 3, 1e-9)]:
        assert betainc(a, b, x) == pytest.approx(special.betainc(a, b, x), rel=1e-9, abs=1e-300)
    for df in (1, 3, 10, 98, 9998):
        for t in (0.01, 0.7, 2.5, 8.0, 30.0):
            assert t_sf(t, df) == pytest.approx(2 * scipy_stats.t.sf(t, df), rel=1e-8, abs=1e-300)
    for n, noise in [(5, 1.0), (30, 0.5), (200, 3.0), (2000, 10.0), (200, 0.01)]:
        x = rng.normal(size=n)
        y = 0.3 * x + noise * rng.normal(size=n)
        r, p = pearson(x, y)
        ref = scipy_stats.pearsonr(x, y)
        assert r == pytest.approx(ref[0], rel=1e-10)
        assert p == pytest.approx(ref[1], rel=1e-7, abs=1e-300)


# ---- rates and conservation ---------------------------------------------------
def test_moving_rate_linear_and_window():
    t = np.arange(0, 100, 0.5)
    x = 3.0 * t + 7
    tm, r = moving_rate(t, x, 20.0)
    assert len(tm) == len(t) - 1 and np.allclose(r, 3.0)
    # A unit step at t = 50: a 10 s window spreads it to 1/10 per s over ~10 s.
    step = (t >= 50).astype(float)
    tm, r = moving_rate(t, step, 10.0)
    assert r.max() == pytest.approx(0.1, rel=0.06)
    assert np.sum(r > 0) == pytest.approx(20, abs=1)  # 10 s at 0.5 s per interval
    raw_t, raw = moving_rate(t, step, 0.0)
    assert raw.max() == pytest.approx(2.0)  # 1 particle in 0.5 s
    assert moving_rate(np.array([1.0]), np.array([2.0]))[0].size == 0


def test_conservation_on_synthetic_series():
    c = paper_like_series()
    out = conservation(c["t"], c["S"], c["L"], 20.0)
    assert out["slope"] == pytest.approx(-2.0, abs=1e-12)
    assert out["max_residual"] == 0.0
    assert out["rate_slope"] == pytest.approx(-2.0, abs=1e-9)
    # Break the law once: the residual shows it.
    s = c["S"].copy()
    s[100:] += 1
    bad = conservation(c["t"], s, c["L"], 20.0)
    assert bad["max_residual"] == 1.0
    flat = conservation(np.arange(3.0), np.full(3, 5.0), np.full(3, 2.0))
    assert math.isnan(flat["slope"]) and flat["max_residual"] == 0.0


# ---- loading --------------------------------------------------------------------
def test_load_run_roles_from_json_and_guessed(tmp_path: Path):
    cols = {"t": np.arange(3.0), "food": np.array([9.0, 7, 5]), "chain": np.array([0.0, 1, 2]),
            "enzyme": np.ones(3), "bonds": np.zeros(3), "ke": np.zeros(3), "extra": np.ones(3)}
    meta = {"types": [{"name": "food", "label": "Food", "role": "substrate"},
                      {"name": "chain", "label": "Chain", "role": "link"},
                      {"name": "enzyme", "label": "Enzyme", "role": "catalyst"}], "seed": 3}
    r = load_run(write_run(tmp_path / "a", cols, meta))
    assert r.types == ["food", "chain", "enzyme"]
    assert r.roles == {"food": "substrate", "chain": "link", "enzyme": "catalyst"}
    assert r.meta["seed"] == 3 and "extra" in r.columns and "rings" not in r.columns
    assert r.get("link").tolist() == [0.0, 1.0, 2.0]
    # Without run.json, names that are not the paper's letters get no roles (never guessed by position) ...
    r2 = load_run(write_run(tmp_path / "b", cols))
    assert r2.roles == {"food": "other", "chain": "other", "enzyme": "other"}
    # ... unless given; a role given to one type is taken from any other.
    r2 = load_run(tmp_path / "b", roles={"food": "substrate", "chain": "link"})
    assert r2.roles == {"food": "substrate", "chain": "link", "enzyme": "other"}
    with pytest.raises(ValueError, match="not a type of this run"):
        load_run(tmp_path / "b", roles={"sugar": "substrate"})
    # Names in the paper's letters, in another order, plus a fourth type.
    cols3 = {"t": np.arange(2.0), "K": np.ones(2), "X": np.ones(2), "L": np.ones(2), "S": np.ones(2),
             "bonds": np.zeros(2)}
    r3 = load_run(write_run(tmp_path / "c", cols3, {"note": "no types"}))
    assert r3.roles == {"K": "catalyst", "X": "other", "L": "link", "S": "substrate"}
    # Labels in run.json without roles are used for guessing.
    meta4 = {"types": [{"name": "A", "label": "the substrate"}, {"name": "B", "label": "a link"},
                       {"name": "C", "label": "catalyst"}]}
    cols4 = {"t": np.arange(2.0), "B": np.ones(2), "C": np.ones(2), "A": np.ones(2), "bonds": np.zeros(2)}
    r4 = load_run(write_run(tmp_path / "d", cols4, meta4))
    assert r4.roles == {"A": "substrate", "B": "link", "C": "catalyst"}


def test_load_run_errors(tmp_path: Path):
    (tmp_path / "counts.csv").write_text("time,S\n0,1\n")
    with pytest.raises(ValueError):
        load_run(tmp_path)


# ---- run_stats ------------------------------------------------------------------
def test_run_stats_single(tmp_path: Path):
    c = paper_like_series()
    meta = {"closure": {"first_closure": 41.0, "method": "engine"}}
    s = run_stats([write_run(tmp_path / "r0", c, meta)])
    assert s["aggregate"] == {}
    (r,) = s["runs"]
    assert r["samples"] == len(c["t"])
    assert r["columns"]["S"]["mean"] == pytest.approx(c["S"].mean())
    assert r["columns"]["L"]["std"] == pytest.approx(c["L"].std())
    assert r["pearson"]["S~L"]["r"] == pytest.approx(-1.0)
    assert r["pearson"]["S~L"]["p"] == 0.0
    ref_r, _ = pearson(c["L"], c["bonds"])
    assert r["pearson"]["L~bonds"]["r"] == pytest.approx(ref_r)
    assert {"S~L", "S~bonds", "L~bonds", "S~K", "L~K"} <= set(r["pearson"])
    assert r["pearson"]["S~K"]["r"] is None  # the catalyst count never changes
    assert r["pearson"]["S~K"]["undefined"] == "K is constant"
    assert r["conservation"]["slope"] == pytest.approx(-2.0)
    assert r["conservation"]["max_residual"] == 0.0
    cl = r["closure"]
    assert cl["start"] == 100.0  # the run lasts 150 s
    assert cl["first_closure"] == pytest.approx(40.5)
    assert cl["breaks"] == 1 and cl["repair_times"] == [pytest.approx(10.5)]
    assert cl["enclosed_fraction"] == 1.0
    assert r["closure_json"] == meta["closure"]
    text = format_stats(s)
    assert "r(S, L) = -1.000 (p < 1e-300)" in text
    assert "first closure 40.50 s" in text


def test_run_stats_short_and_old_runs(tmp_path: Path):
    old = {"t": np.array([0.0, 1.0]), "S": np.array([700.0, 698]), "L": np.array([0.0, 1]),
           "K": np.ones(2), "bonds": np.zeros(2), "ke": np.zeros(2)}
    s = run_stats([write_run(tmp_path / "old", old)])
    r = s["runs"][0]
    assert r["closure"] is None
    assert r["pearson"]["S~L"]["undefined"] == "only 2 samples (3 needed)"  # two samples: no test
    assert math.isnan(r["conservation"]["slope"])  # one step: dL does not vary
    assert r["conservation"]["max_residual"] == 0.0
    format_stats(s)  # must not crash on nan
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "counts.csv").write_text("t,S,L,K,bonds,ke,rings,enclosed\n")
    s2 = run_stats([empty])
    assert s2["runs"][0]["samples"] == 0
    format_stats(s2)


def test_run_stats_aggregates_runs(tmp_path: Path):
    dirs = []
    for seed in range(3):
        c = paper_like_series(seed=seed)
        dirs.append(write_run(tmp_path / f"run{seed}", c, {"closure": {"first_closure": 40.0 + seed}}))
    s = run_stats(dirs, window=10.0)
    assert s["window"] == 10.0 and len(s["runs"]) == 3
    agg = s["aggregate"]
    means = [r["columns"]["L"]["mean"] for r in s["runs"]]
    assert agg["columns.L.mean"]["mean"] == pytest.approx(np.mean(means))
    assert agg["columns.L.mean"]["std"] == pytest.approx(np.std(means, ddof=1))
    assert agg["columns.L.mean"]["n"] == 3
    rs = [r["pearson"]["L~bonds"]["r"] for r in s["runs"]]
    ns = [r["pearson"]["L~bonds"]["n"] for r in s["runs"]]
    # correlations are pooled by Fisher's z weighted by n - 3, never averaged (nor their p-values)
    assert "pearson.L~bonds.r" not in agg and "pearson.L~bonds.p" not in agg
    z = np.dot(np.subtract(ns, 3), np.arctanh(rs)) / np.sum(np.subtract(ns, 3))
    assert s["pooled"]["L~bonds"]["r"] == pytest.approx(np.tanh(z))
    assert agg["conservation.slope"]["mean"] == pytest.approx(-2.0)
    assert agg["conservation.slope"]["std"] == pytest.approx(0.0, abs=1e-12)
    assert agg["closure_json.first_closure"]["mean"] == pytest.approx(41.0)
    assert agg["closure_json.first_closure"]["std"] == pytest.approx(1.0)
    assert agg["closure.mean_repair_time"]["n"] == 3
    # The undefined r of a constant catalyst is left out, not averaged into nan.
    assert "pearson.S~K.r" not in agg and s["pooled"]["S~K"]["runs"] == 0
    text = format_stats(s)
    assert "across 3 runs" in text and "columns.L.mean" in text


def test_run_stats_mixed_runs_aggregate_what_they_share(tmp_path: Path):
    a = paper_like_series(n=50)
    b = {k: v for k, v in paper_like_series(n=50, seed=5).items() if k not in ("rings", "enclosed")}
    s = run_stats([write_run(tmp_path / "a", a), write_run(tmp_path / "b", b)])
    agg = s["aggregate"]
    assert agg["columns.S.mean"]["n"] == 2
    assert agg["columns.enclosed.mean"]["n"] == 1
    assert math.isnan(agg["columns.enclosed.mean"]["std"])


def test_format_p():
    assert format_p(0.0) == "p < 1e-300"
    assert format_p(1e-301) == "p < 1e-300"
    assert format_p(0.0042) == "p = 0.004"
    assert format_p(4.2e-7) == "p = 4.2e-07"
    assert format_p(float("nan")) == "p = nan"
