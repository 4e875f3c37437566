"""Asked observables (observe { ... }, --observe) against cases with known answers.

Cluster sizes of a hand-built bond graph; MSD of free bodies against 2 d D t;
g(r) of an ideal gas against 1; the effective rate constant of A + B -> C @ k on
the well-mixed engine against k; and the located refusals of what a model or an
engine cannot make.
"""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lqa import load_text
from lqa.chem.clusters import bonds_between, complex_labels, compositions, size_histogram
from lqa.engines import ENGINES
from lqa.lang.source import ModelErrors
from lqa.runtime.frame import Frame
from lqa.runtime.observables import NON_TYPE_COLUMNS, parse_observe, run_columns
from lqa.runtime.observers import Observers
from lqa.runtime.runner import RunOptions, run
from lqa.runtime.spatial import MSD, RDF, pair_fraction


def rows(path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def errors_of(text: str) -> str:
    with pytest.raises(ModelErrors) as err:
        load_text(text, "m.lqa")
    return err.value.render()


# ---- clusters of a hand-built bond graph -------------------------------------------------------
HT = "world { size 20 x 20 }\ntype H { valence 2 }\ntype T { valence 2 }\nbind: H + T -> H.T\n"


def test_cluster_sizes_and_compositions_of_a_hand_built_bond_graph():
    # H0-T1-T2-H3 (a chain of 4), a ring T4-T5-T6, H7-T8, and H9 alone: 10 bodies, 4 complexes.
    kinds = np.array([0, 1, 1, 0, 1, 1, 1, 0, 1, 0])
    bonds = np.array([[2, 3], [0, 1], [1, 2], [4, 5], [5, 6], [6, 4], [8, 7]])
    labels = complex_labels(10, bonds)
    assert labels.tolist() == [0, 0, 0, 0, 1, 1, 1, 2, 2, 3]
    assert size_histogram(labels) == {1: 1, 2: 1, 3: 1, 4: 1}
    assert compositions(kinds, labels, ["H", "T"]) == {"H2T2": 1, "T3": 1, "H1T1": 1, "H1": 1}
    assert (bonds_between(kinds, bonds, 0, 1), bonds_between(kinds, bonds, 1, 1),
            bonds_between(kinds, bonds, 0, 0)) == (3, 4, 0)


def test_the_run_writes_the_clusters_of_each_sample_as_columns_and_tables(tmp_path):
    model = load_text(HT + "observe { clusters; bonds(H-T); bonds(T-T); bound(H); free(H); free(T) }\n")
    obs = Observers(model, out=tmp_path)
    kinds = np.array([0, 1, 1, 0, 1, 1, 1, 0, 1, 0])
    bonds = np.array([[2, 3], [0, 1], [1, 2], [4, 5], [5, 6], [6, 4], [8, 7]])
    frame = Frame(2.5, np.zeros((10, 2)), np.zeros(10), kinds, bonds, ids=np.arange(10))
    row = obs.sample(2.5, {"H": 4, "T": 6, "bonds": 7}, np.zeros(1), frame)
    assert row == {"clusters": 3, "cluster_mean": 3.0, "cluster_max": 4, "bonds(H-T)": 3, "bonds(T-T)": 4,
                   "bound(H)": 3, "free(H)": 1, "free(T)": 0}
    summary = obs.close()
    assert summary["clusters"]["files"] == ["clusters.csv", "compositions.csv"]
    assert rows(tmp_path / "clusters.csv") == [{"t": "2.5", "size": str(s), "count": "1"} for s in (1, 2, 3, 4)]
    got = {(r["composition"], r["count"]) for r in rows(tmp_path / "compositions.csv")}
    assert got == {("H2T2", "1"), ("T3", "1"), ("H1T1", "1"), ("H1", "1")}


def test_clusters_on_the_lattice_agree_with_its_bond_count(tmp_path):
    """On Varela's lattice every complex is a tree or holds rings; bonds = sum(size - 1) + independent cycles."""
    text = open(_shipped("varela-ca.lqa"), encoding="utf-8").read()
    model = load_text(text + "\nobserve { clusters; bound(L); free(L) }\n")
    run(model, RunOptions(time=60, out=tmp_path, quiet=True))
    counts = rows(tmp_path / "counts.csv")
    assert {"clusters", "cluster_mean", "cluster_max", "bound(L)", "free(L)"} <= set(counts[0])
    for r in counts:
        assert int(r["bound(L)"]) + int(r["free(L)"]) == int(r["L"])
    last = counts[-1]
    hist = [h for h in rows(tmp_path / "clusters.csv") if h["t"] == last["t"]]
    n_bodies = sum(int(h["size"]) * int(h["count"]) for h in hist)
    assert n_bodies == sum(int(last[t.name]) for t in model.types)
    sized = [(int(h["size"]), int(h["count"])) for h in hist if int(h["size"]) >= 2]
    assert int(last["clusters"]) == sum(c for _, c in sized)
    assert int(last["cluster_max"]) == max(s for s, _ in sized)
    assert int(last["bonds"]) >= sum((s - 1) * c for s, c in sized)  # a tree has size - 1 bonds, a ring more


def _shipped(name: str) -> str:
    from pathlib import Path

    return str(Path(__file__).resolve().parents[1] / "models" / name)


# ---- mean-square displacement and D --------------------------------------------------------------
def test_msd_of_free_bodies_grows_as_2_d_D_t_with_D_from_brownian_damping_and_mass(tmp_path):
    """Tiny bodies in a large arena are free: MSD = 2 d D t, D = δ² / (2 m² γ²) (docs/language.md).

    D is the mean of each body's own slope over the later half (10 to 20 s, where the ballistic start,
    with time constant 1/γ = 1.4 s, has died out to 2e^-14); its standard error is the spread of those
    slopes over √n, n = 1500 independent bodies (about 4 % of D: one body's slope over 10 s is noisy).
    Fixed seed; the bound is 3 standard errors. The MSD itself, a mean over 1500 bodies, is held closer.
    """
    delta, mass, damping = 2.0, 1.0, 0.5
    gamma = -math.log(damping)
    expected = delta**2 / (2 * mass**2 * gamma**2)
    model = load_text(f"world {{ size 600 x 600; brownian {delta}; damping {damping}; seed 4 }}\n"
                      f"type A {{ shape circle 0.05; mass {mass} }}\nplace 1500 A random\nobserve {{ msd(A); D(A) }}\n")
    run(model, RunOptions(time=20, out=tmp_path, quiet=True))
    info = json.loads((tmp_path / "run.json").read_text())["observables"]["D(A)"]
    assert info["bodies"] == 1500
    assert info["D_se"] < 0.05 * expected  # the test can tell a wrong D (a factor of 2 in γ, say) from a right one
    assert abs(info["D"] - expected) < 3 * info["D_se"]
    counts = rows(tmp_path / "counts.csv")
    msd20 = float(counts[-1]["msd(A)"])
    # MSD(20) = 2 d D (t - 2/γ (1 - e^-γt) + 1/(2γ) (1 - e^-2γt)) for a body that starts at rest
    exact = 4 * expected * (20 - 2 / gamma * (1 - math.exp(-gamma * 20)) + 1 / (2 * gamma) * (1 - math.exp(-2 * gamma * 20)))
    assert abs(msd20 - exact) < 0.08 * exact  # the mean of 1500 chi-square(2) terms: 2.6 % sd
    assert abs(float(counts[-1]["D(A)"]) - expected) < 0.1 * expected


def test_msd_follows_a_body_through_a_periodic_edge_and_drops_one_that_changes_type():
    m = MSD(type_index=0, dims=2, box=(10.0, 10.0))
    kinds = np.array([0, 0])
    ids = np.array([5, 9])
    m.add(0.0, np.array([[4.0, 0.0], [0.0, 0.0]]), kinds, ids)
    m.add(1.0, np.array([[-4.0, 0.0], [0.0, 1.0]]), kinds, ids)  # body 5 crossed x = 5: moved +2, not -8
    assert m.msd[-1] == pytest.approx((4 + 1) / 2)
    m.add(2.0, np.array([[0.0, 1.0], [-3.0, 0.0]]), np.array([1, 0]), np.array([9, 5]))  # rows swapped; 9 is now B
    assert m.msd[-1] == pytest.approx(9.0)  # only body 5 counts: it is at x = 7 unwrapped, 3 from its start


# ---- g(r) of an ideal gas ---------------------------------------------------------------------------
def test_the_ideal_gas_reference_integrates_to_one_and_matches_uniform_points():
    """200 000 pairs: the fraction below r has standard error at most 0.0011; the bound is 3 of it."""
    rng = np.random.default_rng(1)
    p = rng.uniform([-4, -2.5], [4, 2.5], size=(200000, 2))
    q = rng.uniform([-4, -2.5], [4, 2.5], size=(200000, 2))
    r = np.hypot(*(p - q).T)
    for x in (0.5, 1.5, 3.0, 5.0):
        assert np.mean(r <= x) == pytest.approx(float(pair_fraction(np.array([x]), "box", (8.0, 5.0))[0]), abs=0.003)
    disc = rng.uniform(-1, 1, size=(400000, 2))
    disc = disc[np.hypot(*disc.T) <= 1][:200000]
    d = np.hypot(*(disc[::2] - disc[1::2]).T)
    for x in (0.3, 1.0, 1.6):
        assert np.mean(d <= x) == pytest.approx(float(pair_fraction(np.array([x]), "disc", (2.0, 2.0))[0]), abs=0.004)


def test_g_of_r_of_uniform_points_in_a_walled_box_is_one_within_its_counting_error():
    """Independent uniform points: each shell's pair count is nearly Poisson, so g = 1 ± 1/√(expected)."""
    rng = np.random.default_rng(7)
    acc = RDF(0, 0, r_max=5.0, bins=25, shape="box", size=(20.0, 20.0))
    for _ in range(40):
        acc.add(rng.uniform(-10, 10, size=(300, 2)), np.zeros(300, dtype=int))
    r, g = acc.table()
    sigma = 1 / np.sqrt(acc.expected)
    assert np.all(np.abs(g - 1) < 4.5 * sigma)  # 25 shells at 4.5 sd: false alarm below 1e-4
    assert abs(np.average(g, weights=acc.expected) - 1) < 3 / np.sqrt(acc.expected.sum())


def test_g_of_r_of_a_dilute_liquid_run_is_zero_inside_contact_and_one_beyond(tmp_path):
    """300 discs of radius 0.3 in 40 x 40 (area fraction 0.05): at low density g(r) is exp(-u(r)/kT),
    0 where two discs would overlap (r < 0.6) and 1 beyond a few diameters.

    The walls hold bodies that hit them (pymunk's walls are inelastic), so over long runs the density
    grows at the walls and g(r) dips below 1 at large r (docs/analysis.md); here D = 0.26 and 20 s move
    a body about 5, so the density stays as uniform as the random placement made it. The bound on the
    mean of g over r in [2, 10] is 4 standard errors of one sample's pair count (later samples repeat
    much of it, so counting them all would claim too much).
    """
    model = load_text("world { size 40 x 40; brownian 0.5; damping 0.5; seed 2 }\n"
                      "type A { shape circle 0.3 }\nplace 300 A random\nobserve rdf(A)\n")
    run(model, RunOptions(time=20, out=tmp_path, quiet=True))
    table = rows(tmp_path / "rdf.csv")
    r = np.array([float(x["r"]) for x in table])
    g = np.array([float(x["g(A,A)"]) for x in table])
    assert len(r) == 100 and r[-1] == pytest.approx(9.95)
    info = json.loads((tmp_path / "run.json").read_text())["observables"]["rdf(A)"]
    assert info["samples"] == 11 and info["window_start"] == 10
    assert np.all(g[r < 0.5] == 0)  # no two discs overlap
    far = r >= 2.0
    inner = (39.4, 39.4)  # where a centre can be: the arena less a radius at each side
    one_sample = 300 * 299 / 2 * float(np.diff(pair_fraction(np.array([1.95, 10.0]), "box", inner))[0])
    assert abs(g[far].mean() - 1) < 4 / math.sqrt(one_sample)


# ---- the effective rate constant -----------------------------------------------------------------------
def test_rate_of_a_bimolecular_rule_on_the_well_mixed_engine_is_its_k(tmp_path):
    """A + B -> C @ k well mixed: propensity k n_A n_B, so firings over the time-integral of n_A n_B is k.

    The integral is the trapezoid rule over samples 0.1 s apart; the counts' decay time 1/(k n) = 5 s,
    so its error is (0.1/5)²/12 of the value, far inside the Poisson standard error k/√firings.
    The macroscopic constant (counts per area) is k times the reactor's area, 900.
    """
    k = 1e-4
    model = load_text(f"world well-mixed {{ seed 5 }}\ntype A\ntype B\ntype C {{ mass 2 }}\nplace 2000 A random\n"
                      f"place 2000 B random\nbind: A + B -> C @ {k}\nobserve rate(bind)\n")
    run(model, RunOptions(time=20, every=0.1, out=tmp_path, quiet=True))
    info = json.loads((tmp_path / "run.json").read_text())["observables"]["rate(bind)"]
    assert info["firings"] > 1500 and info["area"] == 900.0
    assert info["units"] == "length^2 / s" and info["order"] == 2
    assert info["k_se"] == pytest.approx(info["k"] / math.sqrt(info["firings"]))
    assert abs(info["per_set"] - k) < 2 * info["k_se"] / 900
    assert info["k"] == pytest.approx(info["per_set"] * 900)
    per_sample = [float(r["rate(bind)"]) for r in rows(tmp_path / "counts.csv")[1:]]
    assert np.nanmean(per_sample) == pytest.approx(k * 900, rel=0.1)
    from lqa.analysis.stats import format_stats, run_stats  # lqa stats says the fitted constant

    text = format_stats(run_stats([tmp_path]))
    import re

    said = re.search(r"rate\(bind\): k = ([0-9.]+) ± ([0-9.]+) length\^2 / s", text)
    assert said and float(said.group(1)) == pytest.approx(info["k"], rel=0.01), text


def test_rate_units_and_constants_of_first_order_rules_and_sources(tmp_path):
    model = load_text("world well-mixed { size 10 x 20; seed 2 }\ntype A\nin: 0 -> A @ 0.5\nout: A -> 0 @ 0.2\n"
                      "observe rate(in), rate(out)\n")
    run(model, RunOptions(time=200, out=tmp_path, quiet=True))
    info = json.loads((tmp_path / "run.json").read_text())["observables"]
    assert info["rate(in)"]["units"] == "1 / (length^2 s)" and info["rate(out)"]["units"] == "1 / s"
    for name, k in (("rate(in)", 0.5), ("rate(out)", 0.2)):
        assert abs(info[name]["k"] - k) < 3 * info[name]["k_se"], name


# ---- what is written, where, and only when asked --------------------------------------------------------
def test_a_model_without_an_observe_block_writes_none_of_it(tmp_path):
    model = load_text(HT + "place 10 H random\nplace 10 T random\n")
    assert run_columns(model, ENGINES["liquid"]) == ("ke", "rings")
    run(model, RunOptions(time=2, out=tmp_path, quiet=True))
    info = json.loads((tmp_path / "run.json").read_text())
    assert "observables" not in info and "observe" not in info
    assert not any((tmp_path / f).exists() for f in ("clusters.csv", "compositions.csv", "rdf.csv", "density.npz"))


def test_density_maps_count_every_body_on_liquid_and_lattice(tmp_path):
    liquid = load_text("world { size 30 x 20; seed 1 }\ntype A\ntype B\nplace 80 A random\nplace 40 B random\n"
                       "A -> B @ 0.1\nobserve density(A)\n")
    lattice = load_text("world lattice { size 24 x 24; seed 1 }\ntype A\ntype B\nplace 100 A random\n"
                        "A -> B @ 0.05\nobserve density\n")
    for model, folder, types in ((liquid, tmp_path / "l", ["A"]), (lattice, tmp_path / "c", ["A", "B"])):
        run(model, RunOptions(time=10, out=folder, quiet=True))
        data = np.load(folder / "density.npz")
        assert data["types"].tolist() == types
        counts = rows(folder / "counts.csv")
        cell = (data["x_edges"][1] - data["x_edges"][0]) * (data["y_edges"][1] - data["y_edges"][0])
        assert data["maps"].shape[:2] == (len(counts), len(types))
        for j, name in enumerate(types):
            assert np.allclose(data["maps"][:, j].sum(axis=(1, 2)) * cell, [int(r[name]) for r in counts])


def test_observe_names_are_listed_in_run_json_and_the_columns_follow_bonds(tmp_path):
    model = load_text(HT + "place 20 H random\nplace 20 T random\nobserve { free(H); msd(T) }\n")
    extra = parse_observe(["bonds(H-T)"], model)
    run(model, RunOptions(time=3, out=tmp_path, quiet=True, observe=extra))
    info = json.loads((tmp_path / "run.json").read_text())
    assert info["observe"] == ["free(H)", "msd(T)", "bonds(H-T)"]
    assert info["columns"] == ["t", "H", "T", "bonds", "ke", "rings", "free(H)", "msd(T)", "bonds(H-T)"]
    from lqa.analysis.stats import load_run

    assert load_run(tmp_path).types == ["H", "T"]  # readers still tell types from observables
    assert "free(H)" not in NON_TYPE_COLUMNS  # a column with parentheses is never a type's name


# ---- located refusals -------------------------------------------------------------------------------
@pytest.mark.parametrize("item, message", [
    ("clusterz", "unknown observable 'clusterz'"),
    ("bonds(H)", "'bonds(H)': bonds takes a pair of types written A-B"),
    ("msd(H,T)", "'msd(H,T)': msd takes one type"),
    ("clusters(H)", "'clusters(H)': clusters takes no arguments"),
    ("free(X)", "unknown particle type 'X'"),
    ("rate(bnd)", "unknown rule 'bnd'"),
    ("rate(unbind)", "rule 'unbind' takes bonded bodies"),
    ("bonds(H+T)", "a type pair is written with '-', not '+'"),
])
def test_an_observable_the_model_cannot_make_is_refused_at_its_line(item, message):
    text = HT + "unbind: H.T -> H + T @ 0.1\n" + f"observe {{ clusters; {item} }}\n"
    out = errors_of(text)
    assert out.startswith("m.lqa:6:"), out
    assert message in out and "^" in out


def test_an_observable_an_engine_cannot_make_is_refused_naming_the_engines_that_do():
    out = errors_of("world well-mixed { }\ntype A\ntype B\nplace 5 A random\nab: A + B -> B + B @ 0.1\n"
                    "observe { rate(ab); msd(A); density(A) }\n")
    assert "m.lqa:6:21: the well-mixed engine cannot make the observable 'msd(A)'" in out
    assert "the engines that make it: liquid" in out
    assert "m.lqa:6:29: the well-mixed engine cannot make the observable 'density(A)'" in out
    assert "the engines that make it: liquid, lattice" in out
    lattice = errors_of("world lattice { size 10 x 10 }\ntype A\nplace 5 A random\nobserve msd(A), rdf(A)\n")
    assert "m.lqa:4:9: the lattice engine cannot make the observable 'msd(A)'" in lattice
    assert "m.lqa:4:17: the lattice engine cannot make the observable 'rdf(A)'" in lattice


def test_lqa_run_observe_adds_columns_and_refuses_bad_names_at_their_column(tmp_path):
    model = tmp_path / "m.lqa"
    model.write_text(HT + "place 10 H random\nplace 10 T random\n")
    cmd = [sys.executable, "-m", "lqa", "run", str(model), "--time", "2", "--quiet", "--out"]
    bad = subprocess.run(cmd + [str(tmp_path / "a"), "--observe", "free(H),msd(Q)"], capture_output=True, text=True)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert bad.stderr.startswith("--observe:1:21: unknown particle type 'Q'"), bad.stderr
    ok = subprocess.run(cmd + [str(tmp_path / "b"), "--observe", "free(H)", "--observe", "clusters"],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    header = (tmp_path / "b" / "counts.csv").read_text().splitlines()[0]
    assert header.endswith(",free(H),clusters,cluster_mean,cluster_max")


# ---- closure's outputs only where closure means something --------------------------------------------
def test_a_model_without_a_catalyst_writes_no_closure_output(tmp_path, capsys):
    """Chains that close rings but hold no catalyst: rings are counted, nothing is said of enclosure."""
    from lqa.analysis.plot import plot_run
    from lqa.cli import main
    from lqa.experiments.summary import summary_columns
    from lqa.runtime.observables import encloses, forms_rings
    from lqa.runtime.record import infer_roles

    text = ("world { size 15 x 15; seed 3 }\ntype L { valence 2 }\nplace 60 L random\n"
            "join: L^n + L -> L^(n+1) where ring >= 4\nat 5: remove 5 L\nobserve clusters\n")
    model = load_text(text)
    assert forms_rings(model) and not encloses(model) and infer_roles(model) == {}
    run(model, RunOptions(time=10, out=tmp_path, quiet=True))
    info = json.loads((tmp_path / "run.json").read_text())
    assert "enclosed" not in info["columns"] and "rings" in info["columns"]
    assert info["closure"] is None and "recovery" not in info
    assert [t["role"] for t in info["types"]] == ["other"]
    figures = [p.name for p in plot_run(tmp_path)]
    assert "closure.png" not in figures and figures[-1] == "clusters.png"  # the observed tables are drawn
    assert main(["stats", str(tmp_path)]) == 0
    assert "enclos" not in capsys.readouterr().out
    assert "enclosed_fraction" not in summary_columns(["x"], ["L"], closure=encloses(model))
    dimers = load_text("type A { valence 1 }\nA + A -> A.A\n")
    assert run_columns(dimers, ENGINES["liquid"]) == ("ke",)  # valence 1 closes no ring
    varela = load_text(open(_shipped("varela.lqa"), encoding="utf-8").read())
    assert encloses(varela) and run_columns(varela, ENGINES["liquid"]) == ("ke", "rings", "enclosed")


# ---- figures of the observables ------------------------------------------------------------------------
def test_lqa_plot_draws_each_observed_table_and_a_movie_of_the_density(tmp_path):
    from PIL import Image

    from lqa.analysis.observed import plot_observed

    model = load_text(HT + "place 30 H random\nplace 30 T random\n"
                      "observe { clusters; msd(H); rdf(H,T); density(H); density(T) }\n")
    run(model, RunOptions(time=6, out=tmp_path, quiet=True))
    names = [p.name for p in plot_observed(tmp_path)]  # what lqa plot adds (the closure test runs lqa plot)
    assert names == ["clusters.png", "density.png", "density.gif", "rdf.png", "msd.png"]
    with Image.open(tmp_path / "density.gif") as gif:
        assert gif.n_frames == 7  # a frame per sample, t = 0 to 6
        assert gif.size[0] >= 2 * gif.size[1]  # H and T side by side
    for name in ("clusters.png", "density.png", "rdf.png", "msd.png"):
        with Image.open(tmp_path / name) as im:
            assert np.asarray(im.convert("L")).std() > 5  # drawn, not blank


def test_the_api_takes_observables_by_name():
    import lqa

    r = lqa.run("world well-mixed { seed 1 }\ntype A\ntype B\nplace 50 A random\nab: A -> B @ 0.5\n",
                time=4, observe="rate(ab)")
    assert "rate(ab)" in r.counts.columns
    assert abs(r.info["observables"]["rate(ab)"]["k"] - 0.5) < 3 * r.info["observables"]["rate(ab)"]["k_se"]
    with pytest.raises(ModelErrors, match="unknown rule 'ba'"):
        lqa.run("type A\nab: A -> A @ 1\n", time=1, observe=["rate(ba)"])


def test_rate_of_a_dimerisation_counts_unordered_pairs():
    """2A -> B @ k well mixed: propensity k C(n_A, 2), so the constant per set of reactants is k."""
    import lqa

    k = 2e-4
    r = lqa.run(f"world well-mixed {{ seed 3 }}\ntype A\ntype B {{ mass 2 }}\nplace 3000 A random\n"
                f"dimer: 2A -> B @ {k}\n", time=10, every=0.1, observe="rate(dimer)")
    info = r.info["observables"]["rate(dimer)"]
    assert info["order"] == 2 and info["firings"] > 1000
    assert abs(info["per_set"] - k) < 3 * info["k_se"] / info["area"]


def test_world_spheres_takes_the_frame_observables():
    """Its frames have ids, positions in d dimensions and the box, so the run computes them as for the liquid
    (a 500-sphere periodic 3D run measured D = 4.12 ± 0.30 against 4.16, and g(r) = 1.000 beyond r = 1;
    not run here: the compiled engine's runs are too slow for the suite on a loaded machine)."""
    model = load_text("world spheres { size 20 x 20 x 20; dims 3; boundary periodic; seed 2 }\n"
                      "type A { shape sphere 0.1 }\nplace 50 A random\nobserve { D(A); rdf(A); density(A) }\n")
    assert run_columns(model, ENGINES["spheres"]) == ("D(A)",)
    obs = Observers(model, dims=3)
    rng = np.random.default_rng(0)
    for t in (0.0, 1.0, 2.0):
        frame = Frame(t, rng.uniform(-10, 10, (50, 3)), np.zeros(50), np.zeros(50, dtype=int),
                      np.zeros((0, 2), dtype=int), ids=np.arange(50), box=(20.0, 20.0, 20.0))
        row = obs.sample(t, {"A": 50, "bonds": 0}, np.zeros(0), frame)
    assert math.isfinite(row["D(A)"]) and obs._density.maps[-1].sum() * obs._density.cell**2 == pytest.approx(50)
