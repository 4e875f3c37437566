"""The well-mixed engine (``world well-mixed``): Gillespie's direct method over the same rules, without space.

Statistical tests compare means over seeds with exact values; each tolerance is
4 standard errors of that mean (a false alarm once in about 16 000 seed sets),
and the seeds are fixed, so every test gives the same answer on every machine.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import lqa
from lqa.cli import main
from lqa.engines import ENGINES, make_engine
from lqa.lang.source import ModelErrors
from tests.conftest import MODELS

# Issue 14's text, as written.
ISSUE = """\
model "A + B <-> C, well mixed"
world well-mixed { seed 1 }
type A { mass 1 }
type B { mass 1 }
type C { mass 2 }
place 200 A random
place 200 B random
bind:   A + B -> C @ 0.001
unbind: C -> A + B @ 0.1
"""


def _csv(path) -> list[list[str]]:
    return [line.split(",") for line in path.read_text().splitlines()]


def _errors(text: str) -> list:
    with pytest.raises(ModelErrors) as info:
        lqa.load(textwrap.dedent(text))
    return info.value.errors


def _engine(text: str, seed: int):
    return make_engine(lqa.load(textwrap.dedent(text)), seed=seed)


# ---- end to end -------------------------------------------------------------------------------
def test_the_issue_text_runs_as_written_and_stats_and_plot_read_the_folder(tmp_path, capsys):
    (tmp_path / "ab.lqa").write_text(ISSUE)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-m", "lqa", "run", "ab.lqa", "--time", "30", "--out", "run"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "completed t=30 s" in out.stdout
    rows = _csv(tmp_path / "run" / "counts.csv")
    assert rows[0] == ["t", "A", "B", "C", "bonds"]  # nothing moves or bonds: no ke, rings, enclosed
    assert len(rows) == 32 and rows[1][:4] == ["0", "200", "200", "0"]
    for r in rows[1:]:  # each firing takes or gives one A and one B: A = B, A + C = 200, no bonds
        a, b, c = int(r[1]), int(r[2]), int(r[3])
        assert a == b and a + c == 200 and r[4] == "0"
    assert int(rows[-1][3]) > 50  # on the way to C* = 100 (relaxation time 3.3 s)
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    assert info["status"] == "completed" and info["engine"] == "well-mixed" and info["time_unit"] == "s"
    assert info["columns"] == rows[0] and info["dt"] == 0.1
    assert info["invariants"]["mass_end"] == info["invariants"]["mass_start"] == 400
    assert info["events"]["bind"] - info["events"]["unbind"] == int(rows[-1][3])
    assert main(["stats", str(tmp_path / "run")]) == 0
    text = capsys.readouterr().out
    assert "bind" in text and "unbind" in text
    assert main(["plot", str(tmp_path / "run")]) == 0
    assert (tmp_path / "run" / "counts.png").is_file()


def test_the_api_runs_text_and_models_and_the_same_seed_gives_the_same_counts(tmp_path):
    r = lqa.run(ISSUE, time=20, seed=3)
    assert r.status == "completed" and list(r.counts.columns[:4]) == ["t", "A", "B", "C"]
    assert len(r.counts) == 21 and (r.counts["A"] + r.counts["C"] == 200).all()
    m = lqa.load(ISSUE)
    one = lqa.run(m, time=20, seed=3, out=tmp_path / "one")
    two = lqa.run(m, time=20, seed=3, out=tmp_path / "two")
    other = lqa.run(m, time=20, seed=4, out=tmp_path / "other")
    same = (tmp_path / "one" / "counts.csv").read_bytes()
    assert same == (tmp_path / "two" / "counts.csv").read_bytes()
    assert (tmp_path / "one" / "reactions.csv").read_bytes() == (tmp_path / "two" / "reactions.csv").read_bytes()
    assert same != (tmp_path / "other" / "counts.csv").read_bytes()
    assert one.counts.equals(r.counts) and not other.counts.equals(r.counts)
    sim = lqa.Simulation(ISSUE, seed=3)  # stepped from Python: the same counts as the run
    sim.run_until(20)
    assert sim.t == pytest.approx(20) and sim.counts()["C"] == r.counts["C"].iloc[-1]
    # --set reaches the engine: no unbinding, so C only grows
    frozen = lqa.run(m, time=10, seed=3, set={"unbind.rate": 1e-9})
    assert frozen.counts["C"].is_monotonic_increasing


def test_a_sweep_and_its_stats_and_plots(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ab.lqa").write_text(ISSUE)
    (tmp_path / "exp.yaml").write_text(textwrap.dedent("""\
        model: ab.lqa
        time: 10
        seeds: [1, 2]
        window: [5, 10]
        grid:
          bind.rate: [0.001, 0.004]
        out: out
        """))
    assert main(["sweep", "exp.yaml", "--workers", "2", "--quiet"]) == 0
    rows = _csv(tmp_path / "out" / "summary.csv")
    head = rows[0]
    assert head[:4] == ["run", "bind.rate", "seed", "status"]
    assert [r[head.index("status")] for r in rows[1:]] == ["completed"] * 4
    c = [float(r[head.index("C_mean")]) for r in rows[1:]]
    assert min(c[2:]) > max(c[:2])  # binding four times faster: more C
    capsys.readouterr()
    assert main(["stats", "out"]) == 0
    assert "2 points, 4 of 4 runs completed" in capsys.readouterr().out
    assert main(["plot", "out"]) == 0


def test_the_shipped_well_mixed_models_check_and_run():
    paths = sorted((MODELS / "well-mixed").glob("*.lqa"))
    assert {p.stem for p in paths} >= {"bimolecular", "michaelis-menten", "lotka-volterra", "chemostat"}
    assert (MODELS / "well-mixed" / "bimolecular.lqa").read_text().endswith(ISSUE)
    for p in paths:
        sim = make_engine(lqa.load(p))
        sim.run_until(5)
        assert sim.t == pytest.approx(5) and sim.invariants.check_mass(sim.total_mass(), sim.t)


# ---- the kinetics against exact values --------------------------------------------------------
def test_first_order_sink_survivors_are_binomial():
    # A -> 0 @ k: each of N bodies survives to t with p = exp(-k t), so the survivors are Binomial(N, p).
    n0, k, t, seeds = 1000, 0.1, 10.0, 40
    text = f"world well-mixed {{ }}\ntype A\nplace {n0} A random\nout: A -> 0 @ {k}\n"
    left, books = [], []
    for seed in range(1, seeds + 1):
        sim = _engine(text, seed)
        sim.run_until(t)
        left.append(sim.counts()["A"])
        books.append((sim.invariants.mass_out, sim.events[0]))
        assert sim.invariants.check_mass(sim.total_mass(), sim.t)
    p = math.exp(-k * t)
    se = math.sqrt(n0 * p * (1 - p) / seeds)  # binomial standard error of the mean over the seeds
    assert abs(np.mean(left) - n0 * p) < 4 * se
    assert all(out == fired == n0 - n for (out, fired), n in zip(books, left))
    # and the spread is binomial too: the sample variance within 4 of its standard errors
    var, s2 = n0 * p * (1 - p), np.var(left, ddof=1)
    assert abs(s2 - var) < 4 * var * math.sqrt(2 / (seeds - 1))


def test_a_two_body_rule_of_one_type_counts_unordered_pairs():
    # 2A -> B @ 1 with two A: one pair, so the one firing comes after an Exp(1) time and
    # P(fired by t = 1) = 1 - exp(-1) = 0.632. Counting ordered pairs (n^2 or n(n-1)) would give 0.865.
    text = "world well-mixed { }\ntype A\ntype B { mass 2 }\nplace 2 A random\n2A -> B @ 1\n"
    seeds = 400
    fired = 0
    for seed in range(seeds):
        sim = _engine(text, seed)
        sim.run_until(1.0)
        fired += sim.counts()["B"]
    p = 1 - math.exp(-1)
    assert abs(fired / seeds - p) < 4 * math.sqrt(p * (1 - p) / seeds)


def test_propensities_follow_the_rate_semantics():
    sim = _engine("""\
        world well-mixed { size 10 x 5 }
        type K { mass 3 }
        type S
        type L { mass 2 }
        place 3 K random
        place 5 S random
        place 4 L random
        make:  K + 2S -> K + L @ 2
        pair:  K + S -> K + S @ 0.5
        feed:  0 -> S @ 0.1
        decay: L -> 2S @ 0.25
        """, 1)
    # k C(n_K, 1) C(n_S, 2); k n_K n_S; k x the area (10 x 5); k n_L
    assert sim.propensities() == {"make": 2 * 3 * 10, "pair": 0.5 * 3 * 5, "feed": 0.1 * 50, "decay": 0.25 * 4}


def test_bimolecular_equilibrium_is_the_master_equations():
    # The closed A + B <-> C chain with A = B = 200 - C: its stationary law is exact,
    # pi(c + 1) / pi(c) = k (200 - c)^2 / (k_b (c + 1)); mean 100.11 (mass action: 100).
    k, kb, n = 0.001, 0.1, 200
    logp = np.concatenate(([0.0], np.cumsum([math.log(k * (n - c) ** 2 / (kb * (c + 1))) for c in range(n)])))
    pi = np.exp(logp - logp.max())
    pi /= pi.sum()
    exact = float((pi * np.arange(n + 1)).sum())
    assert exact == pytest.approx(100.11, abs=0.01)
    m = lqa.load(ISSUE)
    means = []
    for seed in range(1, 21):  # each seed's time average over [20, 60] s (after 6 relaxation times)
        sim = make_engine(m, seed=seed)
        sim.run_until(20)
        c = []
        while sim.t < 60 - 1e-9:
            sim.step()
            c.append(sim.counts()["C"])
        means.append(np.mean(c))
    se = np.std(means, ddof=1) / math.sqrt(len(means))
    assert 0 < se < 1.5
    assert abs(np.mean(means) - exact) < 4 * se


def test_a_source_is_per_unit_area_per_second_over_the_worlds_size():
    # 0 -> A @ k: Poisson(k x area x t) firings; area = w x h (the default 30 x 30 = 900, as in the liquid)
    seeds, k, t = 20, 0.02, 5.0
    for size, area in (("", 900.0), ("size 10 x 20", 200.0)):
        text = f"world well-mixed {{ {size} }}\ntype A {{ mass 2 }}\nfeed: 0 -> A @ {k}\n"
        got = []
        for seed in range(seeds):
            sim = _engine(text, seed)
            sim.run_until(t)
            got.append(sim.counts()["A"])
            assert sim.invariants.mass_in == 2 * got[-1] and sim.total_mass() == sim.invariants.expected_mass()
        mean = k * area * t
        assert abs(np.mean(got) - mean) < 4 * math.sqrt(mean / seeds)


# ---- time, seeds, frames, events --------------------------------------------------------------
def test_steps_end_on_the_reporting_grid_and_frames_have_no_positions():
    m = lqa.load(ISSUE)
    sim = make_engine(m, seed=2)
    assert sim.dt == 0.1 and make_engine(m, dt=0.5).dt == 0.5
    sim.run_until(3)
    assert sim.steps == 30 and sim.t == pytest.approx(3)
    f = sim.frame()
    c = sim.counts()
    assert f.positions.shape == (c["A"] + c["B"] + c["C"], 2) and not f.positions.any()
    assert np.bincount(f.kinds, minlength=3).tolist() == [c["A"], c["B"], c["C"]] and f.bonds.shape == (0, 2)
    assert sim.observe() == {} and sim.observe(["ke", "rings"]) == {"ke": 0, "rings": 0}
    assert type(sim).time_step(m) == 0.1 and type(sim).time_step(m, 0.5) == 0.5
    assert ENGINES["well-mixed"] is type(sim) and type(sim).kind == "well-mixed"


def test_events_place_remove_and_change_rates_and_masses():
    text = """\
        param m = 1
        world well-mixed { seed 5 }
        type A { mass m }
        type B { mass m }
        place 100 A random
        decay: A -> B @ 0.5
        at 1: m = 3
        at 2: decay.rate = 1e-12
        at 3: place 50 A random
        at 4: remove 20 A
        """
    r = lqa.run(textwrap.dedent(text), time=6)
    assert r.status == "completed", r.info["error"]
    c = r.counts.set_index("t")
    assert (c.loc[2, "A"], c.loc[2, "B"]) == (c.loc[3, "A"] - 50, c.loc[3, "B"])  # no decay after t = 2
    assert c.loc[4, "A"] == c.loc[3, "A"] - 20 and c.loc[6, "A"] == c.loc[4, "A"] and c.loc[6, "B"] == c.loc[2, "B"]
    inv = r.info["invariants"]
    assert inv["mass_added"] == 2 * 100 + 3 * 50 and inv["mass_removed"] == 3 * 20  # m = 3: every body weighs 3
    assert inv["mass_end"] == 3 * (c.loc[6, "A"] + c.loc[6, "B"]) == inv["mass_expected"]
    assert list(r.events["added"]) == [0, 0, 50, 0] and list(r.events["removed"]) == [0, 0, 0, 20]


def test_an_open_model_keeps_its_books():
    sim = make_engine(lqa.load(MODELS / "well-mixed" / "lotka-volterra.lqa"), seed=1)
    sim.run_until(20)
    inv = sim.invariants
    assert inv.mass_in == sim.events[0] and inv.mass_out == sim.events[2]  # births in, deaths out
    assert sim.total_mass() == inv.expected_mass() == 400 + sim.events[0] - sim.events[2]


# ---- what is refused, at its line -------------------------------------------------------------
def test_a_contact_rule_without_a_rate_is_refused_at_its_line():
    errs = _errors("""\
        world well-mixed { }
        type A
        type B
        type C { mass 2 }
        bind: A + B -> C
        """)
    [e] = errs
    assert e.span.line == 5 and "no rate" in e.message and "no contacts" in e.message
    assert "liquid" in e.hint and "lattice" in e.hint and "@ 0.001" in e.hint


def test_bonds_chains_and_guards_are_refused_at_their_lines_naming_the_engines_that_fire_them():
    errs = _errors("""\
        world well-mixed { }
        type A
        type B
        type L { mass 2 }
        grow: L^n + L -> L^(n+1)
        pair: A + B -> A.B
        gate: A + B -> B + B @ 1 where bonds(A) < 1
        """)
    for line in (5, 6, 7):
        mine = [e for e in errs if e.span.line == line and "well-mixed" in e.message]
        assert mine and "liquid" in (mine[0].hint or ""), (line, [e.message for e in errs])


def test_geometry_is_refused_at_its_line():
    errs = _errors("""\
        world well-mixed { brownian 3 }
        type A { shape circle 0.4 }
        type B
        place 5 A at (0, 0)
        place 5 A random within 3 of (0, 0)
        A -> B @ 1 in disc 3 at (0, 0)
        obstacle circle 1 at (2, 2)
        at 1: remove 2 A nearest B
        B + A -> B + B @ 1 in moore put in moore
        """)
    lines = sorted(e.span.line for e in errs)
    assert lines == [1, 2, 4, 5, 6, 7, 8, 9, 9], [(e.span.line, e.message) for e in errs]
    text = " ".join(e.message for e in errs)
    assert "counts, not positions" in text and "region" in text


def test_the_engine_refuses_options_it_has_no_use_for():
    m = lqa.load(ISSUE)
    with pytest.raises(TypeError, match="no options"):
        make_engine(m, iterations=20)
    sim = make_engine(m, iterations=None, max_move="auto", threads=1)  # what a runner offers every engine
    with pytest.raises(ValueError, match="cannot change"):
        sim.set_value("world.brownian", 3)
    with pytest.raises(ValueError, match="no positions"):
        sim.add_bodies("A", 3, within=2.0)


def test_pictures_draw_a_bar_a_type(tmp_path):
    from lqa.drawing.draw import make_painter

    m = lqa.load(MODELS / "well-mixed" / "michaelis-menten.lqa")
    sim = make_engine(m, seed=1)
    sim.run_until(2)
    p = make_painter(m, pixels=300)
    assert type(p).__name__ == "WellMixedPainter"
    im = p.render(sim.frame(), sim.counts())
    assert im.size == p.size
    r = lqa.run(m, time=2, snapshot=str(tmp_path / "end.png"), movie=str(tmp_path / "run.gif"), pixels=200)
    assert r.status == "completed" and (tmp_path / "end.png").stat().st_size > 0
    assert (tmp_path / "run.gif").stat().st_size > 0
