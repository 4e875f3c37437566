"""``world spheres``: compiled discs and spheres (issue 16). Physics against analytic values, the rule
layer against its rate semantics, reproducibility, the refusals, and the shipped disc-only models.

Statistical tests use fixed seeds and tolerances of about 4 standard errors of the quantity tested
(each test states its standard error), so they give the same answer on every machine.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from lqa import load_text
from lqa.cli import main
from lqa.engines import make_engine
from lqa.engines.spheres import SpheresEngine
from tests.conftest import MODELS


def _paths(sim: SpheresEngine) -> np.ndarray:
    """Unwrapped positions in the order of the bodies' uids (rows are reordered by cell as the run goes)."""
    uids, x = sim.unwrapped()
    return x[np.argsort(uids)]


def _msd(sim: SpheresEngine, window_steps: int, windows: int) -> np.ndarray:
    """Squared displacements (unwrapped through periodic sides) of every body over consecutive windows."""
    out = []
    before = _paths(sim)
    for _ in range(windows):
        for _ in range(window_steps):
            sim.step()
        now = _paths(sim)
        out.append(((now - before) ** 2).sum(axis=1))
        before = now
    return np.concatenate(out)


@pytest.mark.parametrize("dims", [2, 3])
def test_msd_of_free_bodies_is_2dDt(dims):
    """4000 dilute bodies (volume fraction 0.002 in 2D, 0.0005 in 3D: collisions change D by well under
    0.5 %), 10 windows of 5 s: 40 000 squared displacements. Euler-Maruyama is exact for a free body,
    so MSD = 2 d D t with no dt error. The relative sd of |Δr|² is √(2/d), so the standard error is
    0.50 % (2D) and 0.41 % (3D); 2 % is 4 of them or more."""
    size = "size 1200 x 1200" if dims == 2 else "dims 3; size 160 x 160 x 160"
    shape = "circle" if dims == 2 else "sphere"
    m = load_text(f"world spheres {{ {size}; boundary periodic; dt 1/20; seed 5 }}\n"
                  f"type A {{ shape {shape} 0.5; diffusion 0.04 }}\nplace 4000 A random\n")
    with make_engine(m) as sim:
        x = _msd(sim, window_steps=100, windows=10)
    expected = 2 * dims * 0.04 * 5.0
    se = x.std(ddof=1) / math.sqrt(x.size) / expected
    assert se < 0.0055
    assert abs(x.mean() / expected - 1) < 0.02, (x.mean(), expected, se)


def test_langevin_msd_and_boltzmann_velocities():
    """Langevin BAOAB with an exact OU part: each velocity component has variance kT/m = D γ, and at
    t ≫ 1/γ the MSD is 2 d D [t − (1 − e^(−γt))/γ]. 2000 bodies x 2 axes x 20 samples of the velocity
    (samples 1 s apart, 1/γ = 0.22 s: nearly independent): the variance's standard error is
    √(2/80 000) = 0.5 %; the MSD's (20 000 windows) 0.7 %. Both within 3 %."""
    m = load_text("world spheres { size 1000 x 1000; boundary periodic; dynamics langevin; damping 0.01; "
                  "dt 1/30; seed 8 }\ntype A { shape circle 0.5; mass 2; diffusion 0.03 }\nplace 2000 A random\n")
    with make_engine(m) as sim:
        gamma = m.world.gamma
        v2 = []
        x = []
        before = _paths(sim)
        for _ in range(10):
            for _ in range(2):
                for _ in range(30):
                    sim.step()
                v2.append(sim._vel[:sim._n] ** 2)
            now = _paths(sim)
            x.append(((now - before) ** 2).sum(axis=1))
            before = now
    var = np.concatenate(v2).mean()
    assert abs(var / (0.03 * gamma) - 1) < 0.03
    tau = 2.0
    expected = 4 * 0.03 * (tau - (1 - math.exp(-gamma * tau)) / gamma)
    assert abs(np.concatenate(x).mean() / expected - 1) < 0.03


@pytest.mark.parametrize("dynamics", ["brownian", "langevin"])
def test_no_body_leaves_the_walls_and_overlaps_stay_bounded(dynamics):
    """Area fraction 0.3 of discs in walls: every centre stays a radius inside, and no two discs ever
    overlap by more than 0.45 of their contact distance σ. The chosen stiffness is K σ²/kT = 200, so an
    overlap x has a Boltzmann weight near exp(−200 x²/2): 2e−9 at x = 0.45 σ, against some 2·10^6
    contacts seen over the run (sub-steps included); the deepest seen is 0.23 (Langevin) to 0.35 σ."""
    m = load_text(f"world spheres {{ size 30 x 30; boundary walls; dynamics {dynamics}; seed 3 }}\n"
                  "type A { shape circle 0.5; diffusion 0.5 }\nplace 344 A random\n")
    with make_engine(m) as sim:
        worst = 0.0
        for _ in range(20):
            for _ in range(15):
                sim.step()
            sim.observe()
            worst = max(worst, sim.deepest_overlap())
            pos = sim.frame().positions
            assert np.all(np.abs(pos) <= 15 - 0.5 + 1e-12)
        assert sim.invariants.escaped == 0 and sim.invariants.nonfinite == 0
        assert worst < 0.45 and sim.invariants.max_overlap < 0.45


def _live_contacts(sim: SpheresEngine, kinds: set[int]) -> int:
    """Watched contacts at the end of the step whose two bodies are still there, of the given kinds."""
    by_uid, n = sim._by_uid, 0
    for key in sim._contacts.tolist():
        a, b = by_uid.get(key >> 32), by_uid.get(key & 0xFFFFFFFF)
        n += a is not None and b is not None and {a.kind, b.kind} == kinds
    return n


@pytest.mark.parametrize("compiled", [False, None])
def test_a_body_that_grows_at_a_wall_is_inside_it_at_once(compiled):
    """A body turned in place into a larger type keeps its centre a new radius from the walls (the walls
    hold centres a radius in, and a run's observation between steps counts any further out as escaped):
    found by michaelis-menten.lqa on spheres, whose S (0.35) binds into ES (0.6) beside a wall."""
    m = load_text("world spheres { size 10 x 10; boundary walls; seed 2 }\n"
                  "type S { shape circle 0.3; diffusion 0.01 }\ntype G { shape circle 1.2; diffusion 0.01 }\n"
                  "place 1 S at (4.69, -4.69)\nplace 1 S at (-4.69, 0)\ngrow: S -> G @ 1000\n")
    with SpheresEngine(m, compiled=compiled) as sim:
        assert sim._fast is (compiled is None)
        sim.step()
        assert sim.counts()["G"] == 2
        pos = sim._pos[:sim._n]
        assert np.all(np.abs(pos) <= 5.0 - 1.2 + 1e-12), pos
        assert sim.observe() is not None and sim.invariants.first_failure is None


@pytest.mark.parametrize("compiled", [False, None])
def test_a_contact_rule_fires_at_its_rate_per_contact_per_second(compiled):
    """'A + B -> C @ k' fires at k per second for each A-B contact: the firings are k times the
    contact-seconds (A-B contacts at each step's end, times dt), in the rule layer (ContactChemistry)
    and in the compiled chemistry. 4 seeds give about 700 firings: a Poisson standard error of 3.8 %;
    within 15 %, 4 of them."""
    fired = exposure = 0.0
    for seed in range(1, 5):
        m = load_text(f"world spheres {{ size 40 x 40; boundary periodic; seed {seed} }}\n"
                      "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.5; diffusion 0.05 }\n"
                      "type C { shape circle 0.5; mass 2; diffusion 0.05 }\n"
                      "place 300 A random\nplace 300 B random\nbind: A + B -> C @ 1\n")
        with SpheresEngine(m, compiled=compiled) as sim:
            assert sim._fast is (compiled is None)
            for _ in range(1200):
                sim.step()
                # the rule layer: contacts that hold at the step's end; compiled: those it drew firings for
                exposure += (_live_contacts(sim, {0, 1}) if compiled is False else sim.last_contacts) * sim.dt
            counts = sim.counts()
            assert counts["A"] == counts["B"] == 300 - sim.events[0] and counts["C"] == sim.events[0]
            fired += sim.events[0]
    assert fired > 500
    assert abs(fired / (1.0 * exposure) - 1) < 0.15, (fired, exposure)


def test_reversible_binding_conserves_mass_and_settles(tmp_path):
    m = load_text("world spheres { dims 3; size 14 x 14 x 14; boundary periodic; seed 2 }\n"
                  "type A { shape sphere 0.5; diffusion 0.05 }\ntype B { shape sphere 0.5; diffusion 0.05 }\n"
                  "type C { shape sphere 0.6; mass 2; diffusion 0.05 }\n"
                  "place 200 A random\nplace 200 B random\nbind: A + B -> C @ 2\nunbind: C -> A + B @ 0.2\n")
    with make_engine(m) as sim:
        cs = []
        for _ in range(30):
            sim.run_until(sim.t + 1.0)
            c = sim.counts()
            assert c["A"] == c["B"] and c["A"] + c["C"] == 200
            assert sim.total_mass() == sim.invariants.expected_mass() == 400
            cs.append(c["C"])
    assert 0 < np.mean(cs[-10:]) < 200 and sim.events[0] > 100 and sim.events[1] > 50


@pytest.mark.parametrize("dims", [2, 3])
def test_compiled_chemistry_keeps_its_counts_and_bodies_whole(dims):
    """The compiled chemistry's bookkeeping: each kind's count follows the firings (a table of each rule's
    change, not a recount) and equals the rows' kinds after every step; dead rows are filled (no uid twice,
    none lost but the dead), with conversions, deaths, births and splits firing, and with tethers, whose
    anchors must move with their rows."""
    size = "14 x 14" if dims == 2 else "9 x 9 x 9"
    shape = "circle" if dims == 2 else "sphere"
    m = load_text(f"world spheres {{ dims {dims}; size {size}; boundary walls; seed 5 }}\n"
                  f"type A {{ shape {shape} 0.5; diffusion 0.1 }}\ntype B {{ shape {shape} 0.5; diffusion 0.1 }}\n"
                  f"type C {{ shape {shape} 0.6; mass 2; diffusion 0.05; tether 1 }}\n"
                  "place 60 A random\nplace 60 B random\nA + B -> C @ 3\nC -> A + B @ 0.3\nA -> 0 @ 0.02\n"
                  "B -> 0 @ 0.02\nfeed: 0 -> A @ 0.01\nfeed2: 0 -> B @ 0.01\n")
    with make_engine(m) as sim:
        assert sim._fast  # the compiled chemistry, not the rule layer
        for _ in range(400):
            sim.step()
            n = sim._n
            assert sim.count_by_kind.tolist() == np.bincount(sim._kind[:n], minlength=3).tolist()
            assert len(set(sim._uid[:n].tolist())) == n
            tethered = sim._kind[:n] == 2
            assert np.all(np.abs(sim._pos[:n][tethered] - sim._anchor[:n][tethered]) < 3.0)
        assert sim.events.min() > 0  # every rule fired


def test_every_pair_of_kinds_overlaps_as_its_own_temperature_says():
    """The per-pair repulsion (spheres.pair_stiffness): A (mass 1) and a larger, twice as hot C (mass 4 at
    A's D) in a dilute periodic box. A pair's relative coordinate is at kT_ij = (D_i + D_j)/(mu_i + mu_j)
    and K_ij = 200 kT_ij / sigma_ij^2, so the mean overlap of pairs in contact, over sigma_ij, is the
    same for AA, AC and CC: the half-Gaussian's sqrt(2 kT/(pi K)) / sigma = sqrt(2/(200 pi)) = 0.0564,
    widened by Euler's stationary variance 1/(1 - lambda/2), lambda = K_ij (mu_i + mu_j) h (+3 to +7 %
    here). Measured (seed 3): within 3-6 % below that, 1.5-2.3 % standard errors from 1 200-3 200
    contacts; 10 % allowed. One K for every pair (C's) would put AA at 0.70 of it."""
    from scipy.spatial import cKDTree

    m = load_text("world spheres { size 80 x 80; boundary periodic; seed 3 }\n"
                  "type A { shape circle 0.5; diffusion 0.05 }\ntype C { shape circle 0.7; mass 4; diffusion 0.05 }\n"
                  "place 250 A random\nplace 150 C random\n")
    with make_engine(m) as sim:
        r, K, mu, h = sim._radius, sim.stiffness, sim._mobility, sim.dt_sub
        over = {(0, 0): [], (0, 1): [], (1, 1): []}
        for step in range(1500):
            sim.step()
            if step < 50 or step % 2:
                continue
            n = sim._n
            pos, kind = sim._pos[:n], sim._kind[:n]
            for i, j in cKDTree(pos + sim.box / 2, boxsize=sim.box).query_pairs(1.4):
                d = pos[i] - pos[j]
                d -= sim.box * np.rint(d / sim.box)
                sigma = r[kind[i]] + r[kind[j]]
                if np.hypot(*d) < sigma:
                    over[tuple(sorted((int(kind[i]), int(kind[j]))))].append((sigma - np.hypot(*d)) / sigma)
    for (a, b), x in over.items():
        lam = K[a, b] * (mu[a] + mu[b]) * h
        expected = math.sqrt(2 / (200 * math.pi)) / math.sqrt(1 - lam / 2)
        assert len(x) > 1000 and np.mean(x) == pytest.approx(expected, rel=0.10), (a, b, np.mean(x), expected)


def test_check_explain_states_the_substeps_and_each_pairs_repulsion(tmp_path, capsys):
    """lqa check --explain says what world spheres chose, and run.json records the same per pair: C of
    mass 2 at A's D is twice as hot, so C+C is twice A+A's K and A+C 4/3 of it (kT of the pair's
    relative coordinate, (D_A + D_C)/(mu_A + mu_C)); one sub-step holds all three."""
    p = tmp_path / "m.lqa"
    p.write_text("world spheres { size 20 x 20; seed 1 }\ntype A { shape circle 0.5; diffusion 0.05 }\n"
                 "type C { shape circle 0.5; mass 2; diffusion 0.05 }\nplace 20 A random\nplace 20 C random\n")
    assert main(["check", "--explain", str(p)]) == 0
    out = capsys.readouterr().out
    assert "world spheres: 1 sub-step a step" in out
    k = {m.group(1): float(m.group(2)) for m in re.finditer(r"(\w\+\w) ([0-9.e+]+)", out)}
    assert k["C+C"] == pytest.approx(2 * k["A+A"], rel=1e-3) and k["A+C"] == pytest.approx(4 / 3 * k["A+A"], rel=1e-3)
    assert main(["run", str(p), "--time", "1", "--out", str(tmp_path / "r")]) == 0
    import json

    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["substeps"] == 1 and set(meta["repulsion"]) == {"A+A", "A+C", "C+C"}
    assert meta["repulsion"]["C+C"] == pytest.approx(2 * meta["repulsion"]["A+A"])


def test_counts_are_byte_identical_for_a_seed(tmp_path):
    p = tmp_path / "m.lqa"
    p.write_text("world spheres { size 20 x 20; boundary walls; seed 4 }\n"
                 "type A { shape circle 0.5; diffusion 0.1 }\ntype B { shape circle 0.5; diffusion 0.1 }\n"
                 "type C { shape circle 0.7; mass 2; diffusion 0.05 }\n"
                 "place 80 A random\nplace 80 B random\nA + B -> C @ 1\nC -> A + B @ 0.1\nfeed: 0 -> A @ 0.001\n"
                 "A -> 0 @ 0.01\n")
    for out in ("a", "b"):
        assert main(["run", str(p), "--time", "5", "--out", str(tmp_path / out)]) == 0
    a, b = ((tmp_path / o / "counts.csv").read_bytes() for o in ("a", "b"))
    assert a == b and len(a.splitlines()) == 7


def test_counts_do_not_depend_on_where_bodies_sit_in_memory():
    """The same seed gives the same run wherever its bodies are allocated (other bodies kept alive in
    between move them): the rule layer picks a hub's partners in the order the contacts began. (A set of
    bodies, iterated in the order of their addresses, made Varela's runs on spheres differ from process
    to process: this test failed with it, the three runs giving 10, 8 and 9 links.)"""
    from lqa import load
    from lqa.engines.spheres import Body

    model = load(MODELS / "varela-spheres.lqa")
    runs, keep = [], []
    for trial in range(3):
        keep.append([Body(0, 0, 0) for _ in range(1000 * trial + 357)])
        with SpheresEngine(model) as sim:
            for _ in range(240):  # 4 s
                sim.step()
            runs.append(dict(sim.counts()))
    assert runs[0]["bonds"] > 0 and all(r == runs[0] for r in runs), runs


@pytest.mark.parametrize("text,where,says", [
    ("world spheres { }\ntype A { shape square 1 }\n", ":2:10:", "belongs to the liquid engine"),
    ("world spheres { }\ntype A { elasticity 0.5 }\n", ":2:10:", "belongs to the liquid engine"),
    ("world spheres { dims 3; size 9 x 9 x 9 }\ntype A { shape circle 1 }\n", ":2:10:", "write 'shape sphere 1'"),
    ("world spheres { dims 3; size 9 x 9 x 9 }\ntype A { shape sphere 0.5 }\nplace 3 A at (1, 1)\n", ":3:1:", "random"),
    ("world spheres { boundary circle }\ntype A\n", ":1:17:", "walls and periodic"),
    ("world { }\ntype A { shape sphere 1 }\n", ":2:10:", "world spheres"),
    ("world { dims 3 }\ntype A\n", ":1:9:", "spheres engine"),
    ("world spheres { size 3 x 3 }\ntype A { diffusion 1000 }\n", ":2:10:", "sub-steps"),
    ("world spheres { dims 3 }\ntype A { shape sphere 1 }\n", ":1:17:", "three lengths"),
])
def test_what_it_cannot_do_is_refused_at_its_line(tmp_path, capsys, text, where, says):
    p = tmp_path / "m.lqa"
    p.write_text(text)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert where in err and says in err, err


def _circle_only(path) -> bool:
    """A shipped liquid-engine model whose every type is a circle: the disc-only models world spheres is for."""
    m = load_text(path.read_text(), path=str(path))
    return m.world.kind == "liquid" and all(t.shape.kind == "circle" for t in m.types)


SHIPPED = sorted(p for p in MODELS.glob("*.lqa") if _circle_only(p))

# Circle-only models that use what world spheres does not do (yet): lqa check refuses each at the line
# of the key, naming the liquid engine's `world { ... }`. Should the engine learn one, its model runs
# through the same checks as the others (the test below does not insist on the refusal).
# galton: gravity runs, but its balls' and pegs' elasticity and friction need velocities and rotation
# that overdamped discs do not have (docs/spheres.md, "Fields and constraints").
NOT_YET = {"galton.lqa": "elasticity"}


def test_the_shipped_disc_only_models_are_found():
    names = {p.name for p in SHIPPED}
    assert {"chemostat.lqa", "decay.lqa", "lotka-volterra.lqa", "michaelis-menten.lqa", "bimolecular.lqa",
            "sir.lqa", "template.lqa", "hutton.lqa", "autocatalytic-feed.lqa", "self-assembly.lqa"} <= names
    assert set(NOT_YET) <= names
    assert "varela.lqa" not in names and "scl.lqa" not in names  # squares and triangles


def _table(path) -> tuple[list[str], np.ndarray]:
    """A CSV file's header and its cells as floats (every cell must be a number; nan allowed)."""
    import csv
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(c) for c in row] for row in rows[1:]], dtype=float)


def _run(tmp_path, text: str, name: str, out: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    assert main(["check", str(p)]) == 0
    assert main(["run", str(p), "--time", "2", "--out", str(tmp_path / out), "--quiet"]) == 0
    return tmp_path / out


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_disc_only_models_run_on_spheres_by_their_world_line(tmp_path, capsys, path):
    """Each shipped circle-only model, with `world {` changed to `world spheres {` and nothing else, runs
    for 2 s and writes what the liquid engine writes for it: the same counts.csv columns and the same
    observables' files (issue 15's clusters, compositions, g(r), density maps, rates, MSD), and they
    are sane: counts are whole and non-negative, mass balances, clusters and density maps add up to the
    counts of the same sample, g(r) is finite and non-negative. A model using what the engine does not
    do (NOT_YET) is refused at that key's line instead, naming the liquid engine."""
    text = path.read_text()
    spheres, n = re.subn(r"^world\s*\{", "world spheres {", text, count=1, flags=re.M)
    assert n == 1
    if path.name in NOT_YET:
        p = tmp_path / path.name
        p.write_text(spheres)
        if main(["check", str(p)]) == 1:
            err = capsys.readouterr().err
            assert re.search(rf"{re.escape(str(p))}:\d+:\d+: .*{NOT_YET[path.name]}", err), err
            assert "world { ... }" in err
            return
    run = _run(tmp_path, spheres, path.name, "spheres")
    liquid = _run(tmp_path, text, "liquid-" + path.name, "liquid")
    import json
    info = json.loads((run / "run.json").read_text())
    assert info["engine"] == "spheres" and info["status"] == "completed"
    inv = info["invariants"]
    assert inv["escaped"] == 0 and inv["nonfinite"] == 0
    assert inv["mass_end"] == pytest.approx(inv["mass_expected"])

    header, rows = _table(run / "counts.csv")
    # all of the liquid's columns but its kinetic energy 'ke' (overdamped bodies have no velocity)
    assert header == [c for c in _table(liquid / "counts.csv")[0] if c != "ke"]
    assert list(rows[:, 0]) == [0.0, 1.0, 2.0]
    types = [t.name for t in load_text(text).types]
    whole = rows[:, [header.index(c) for c in types + ["bonds"]]]
    assert (whole >= 0).all() and (whole == np.round(whole)).all()
    # every cell a number; only a rate (no firings yet at t = 0) and D (the MSD's slope over the later
    # half of the samples so far) may have no value yet
    some = [i for i, c in enumerate(header) if c.startswith(("rate(", "D("))]
    assert np.isfinite(np.delete(rows, some, axis=1)).all(), header

    made = sorted(f.name for f in run.iterdir() if f.name not in {"run.json", "counts.csv", "reactions.csv"})
    assert made == sorted(f.name for f in liquid.iterdir() if f.name not in {"run.json", "counts.csv", "reactions.csv"})
    bodies = dict(zip(rows[:, 0], whole[:, :len(types)].sum(axis=1)))
    if (run / "clusters.csv").exists():  # every body is in one complex, a lone body a complex of size 1
        h, c = _table(run / "clusters.csv")
        assert h == ["t", "size", "count"]
        for t, n_bodies in bodies.items():
            at = c[c[:, 0] == t]
            assert (at[:, 1] * at[:, 2]).sum() == n_bodies
    if (run / "compositions.csv").exists():
        import csv
        with open(run / "compositions.csv", newline="") as f:
            comp = list(csv.DictReader(f))
        for t, n_bodies in bodies.items():
            size = sum(int(r["count"]) * sum(int(k) for k in re.findall(r"\d+", r["composition"]))
                       for r in comp if float(r["t"]) == t)
            assert size == n_bodies
    if (run / "rdf.csv").exists():
        h, g = _table(run / "rdf.csv")
        assert h == _table(liquid / "rdf.csv")[0] and len(g) > 10
        assert np.isfinite(g).all() and (g >= 0).all() and (g[:, 1:] > 0).any()
    if (run / "density.npz").exists():  # a map times the cell's area is the type's count at that sample
        z = np.load(run / "density.npz")
        area = np.diff(z["x_edges"])[0] * np.diff(z["y_edges"])[0]
        for i, t in enumerate(z["t"]):
            for j, name in enumerate(z["types"]):
                assert z["maps"][i, j].sum() * area == pytest.approx(rows[rows[:, 0] == t, header.index(str(name))][0])


def test_bonds_are_springs_with_valence_and_the_ring_guard():
    """Links bond on contact into chains (valence 2, no ring below 4 bodies); the bonds hold near their
    rest length (the two radii) and the frame and the counts agree on them."""
    m = load_text("world spheres { size 10 x 10; boundary walls; seed 2 }\n"
                  "type L { shape circle 0.5; valence 2; diffusion 0.2; bond spring 4 0.5 }\nplace 30 L random\n"
                  "join: L^n + L -> L^(n+1) where ring >= 4\n")
    with make_engine(m) as sim:
        assert not sim._fast  # bonds run in the rule layer
        for _ in range(10):
            sim.run_until(sim.t + 1.0)
            sim.observe()
        frame = sim.frame()
        assert sim.counts()["bonds"] == len(frame.bonds) > 10
        degree = np.bincount(frame.bonds.ravel(), minlength=frame.n)
        assert degree.max() <= 2
        assert sim.invariants.max_bond_stretch < 0.5
        ring_sizes = [len(c) for c in __import__("lqa.chem.observe", fromlist=["x"]).ring_cycles(frame.bonds)]
        assert all(n >= 4 for n in ring_sizes)


def test_bonded_pairs_break_at_their_rate():
    """'A + B -> A.B' on contact and 'A.B -> A + B @ 1': bonds form and break, bodies and mass conserved."""
    m = load_text("world spheres { size 12 x 12; boundary periodic; seed 3 }\n"
                  "type A { shape circle 0.5; valence 1; diffusion 0.1 }\ntype B { shape circle 0.5; valence 1; diffusion 0.1 }\n"
                  "place 40 A random\nplace 40 B random\nbind: A + B -> A.B\nsplit: A.B -> A + B @ 1\n")
    with make_engine(m) as sim:
        sim.run_until(10.0)
        c = sim.counts()
        assert c["A"] == c["B"] == 40 and 0 < c["bonds"] <= 40
        assert sim.events[0] > 20 and sim.events[1] > 10
        assert sim.events[0] - sim.events[1] == c["bonds"]


@pytest.mark.slow
def test_varela_with_disc_links_makes_links_and_bonds():
    """models/varela-spheres.lqa for 10 s: the catalyst makes links and the links bond (63 sub-steps a step)."""
    m = load_text((MODELS / "varela-spheres.lqa").read_text())
    with make_engine(m) as sim:
        sim.run_until(10.0)
        sim.observe()
        c = sim.counts()
        assert c["L"] > 0 and c["bonds"] > 0 and sim.invariants.escaped == 0
        assert sim.total_mass() == sim.invariants.expected_mass()


def test_events_place_remove_and_set_values_on_spheres(tmp_path):
    """Events run in the rule layer: bodies placed and removed (nearest a type, by the minimum image), a
    world value changed mid-run (D from brownian follows), and the mass books balance."""
    m = load_text("world spheres { size 20 x 20; boundary periodic; seed 2 }\n"
                  "type A { shape circle 0.5 }\ntype B { shape circle 0.5; diffusion 0.1 }\n"
                  "place 50 A random\nplace 5 B random\nA -> B @ 0.05\n"
                  "at 1: place 20 A random\nat 2: remove 10 A nearest B\nat 2.5: world.brownian += 1\n")
    from lqa.runtime.simulation import Simulation

    with make_engine(m) as sim:
        assert not sim._fast
        d_before = sim._D.copy()
        run = Simulation(m, sim)
        run.run(int(round(4 / sim.dt)))
        c = sim.counts()
        assert c["A"] + c["B"] == 65 and sim.total_mass() == sim.invariants.expected_mass()
        assert sim._D[0] > d_before[0] and sim._D[1] == d_before[1] == 0.1  # A's D from brownian; B's own


def test_a_3d_run_writes_a_3d_trajectory(tmp_path):
    import gsd.hoomd

    p = tmp_path / "m.lqa"
    p.write_text("world spheres { dims 3; size 10 x 10 x 10; boundary periodic; seed 1 }\n"
                 "type A { shape sphere 0.5; diffusion 0.05 }\nplace 100 A random\n")
    assert main(["run", str(p), "--time", "2", "--out", str(tmp_path / "r"), "--trajectory",
                 str(tmp_path / "r" / "t.gsd")]) == 0
    with gsd.hoomd.open(str(tmp_path / "r" / "t.gsd")) as f:
        frame = f[-1]
        assert frame.configuration.dimensions == 3 and frame.particles.position.shape == (100, 3)
        assert list(frame.configuration.box[:3]) == [10, 10, 10]
        assert np.all(np.abs(frame.particles.position) <= 5)


def test_counts_are_byte_identical_for_any_thread_count(tmp_path):
    """--threads 2 runs the kernels on two threads (above PARALLEL_FROM bodies) and gives the same
    counts.csv, byte for byte, as one thread: the noise is keyed by (seed, body, sub-step), each body
    sums its own forces, and contacts come out in chunk order."""
    from lqa.engines.spheres import PARALLEL_FROM

    n = PARALLEL_FROM + 1000
    side = math.sqrt(n * math.pi * 0.25 / 0.3)
    p = tmp_path / "m.lqa"
    p.write_text(f"world spheres {{ size {side:.4f} x {side:.4f}; boundary periodic; seed 6 }}\n"
                 "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.5; diffusion 0.05 }\n"
                 "type C { shape circle 0.5; mass 2; diffusion 0.05 }\n"
                 f"place {n // 2} A random\nplace {n - n // 2} B random\nA + B -> C @ 1\nC -> A + B @ 0.5\n")
    for threads in ("1", "2"):
        assert main(["run", str(p), "--time", "1", "--threads", threads, "--out", str(tmp_path / threads)]) == 0
    one, two = ((tmp_path / t / "counts.csv").read_bytes() for t in ("1", "2"))
    assert one == two and len(one.splitlines()) == 3
    m = load_text(p.read_text())
    with SpheresEngine(m, threads=1) as a, SpheresEngine(m, threads=2) as b:
        for _ in range(20):
            a.step()
            b.step()
        assert a.events[0] > 0 and np.array_equal(a.events, b.events)
        ua, xa = a.unwrapped()
        ub, xb = b.unwrapped()
        assert np.array_equal(ua, ub) and np.array_equal(xa, xb)  # every position, to the last bit


def test_the_noise_is_standard_normal_and_a_bodys_own():
    """The counter-based normals (ziggurat over splitmix64, keyed by seed, body and sub-step): 10^6 of
    them have mean 0 (standard error 0.001), variance 1 (0.0014), the normal's tails beyond 2 and 3
    (standard errors 2 % and 6 % of the expected counts; 5 of them here), no correlation between axes
    or with the next sub-step; and a body's numbers do not depend on its row."""
    from lqa.engines import spheres_kernels as K

    key = K.stream_key(11)
    uid = np.arange(1, 250_001)
    a, b = np.zeros((uid.size, 2)), np.zeros((uid.size, 2))
    K.normals(key, uid, 7, a)
    K.normals(key, uid, 8, b)
    x = np.concatenate([a.ravel(), b.ravel()])
    assert abs(x.mean()) < 0.005 and abs(x.var() - 1) < 0.007
    from math import erfc

    for z in (2.0, 3.0):
        expected = erfc(z / math.sqrt(2)) * x.size
        assert abs(np.count_nonzero(np.abs(x) > z) / expected - 1) < 5 / math.sqrt(expected)
    assert abs(np.corrcoef(a[:, 0], a[:, 1])[0, 1]) < 0.01 and abs(np.corrcoef(a[:, 0], b[:, 0])[0, 1]) < 0.01
    c = np.zeros((uid.size, 2))
    K.normals(key, uid[::-1].copy(), 7, c)
    assert np.array_equal(c[::-1], a)
    K.normals(K.stream_key(12), uid, 7, c)
    assert not np.array_equal(c, a)


def test_plain_random_2d_placement_is_compiled_and_clear():
    """2D bodies placed 'random' in the box at up to 0.4 of its area go by compiled random addition: no
    two overlap, all inside the walls, and lqa check does not place them in Python first."""
    m = load_text("world spheres { size 50 x 50; boundary walls; seed 3 }\n"
                  "type A { shape circle 0.5 }\ntype B { shape circle 0.7 }\nplace 500 A random\nplace 300 B random\n")
    assert SpheresEngine._plain_2d(m) and SpheresEngine.placement_problem(m) is None
    with make_engine(m) as sim:
        f = sim.frame()
        r = sim._radius[f.kinds]
        d = np.sqrt(((f.positions[:, None, :] - f.positions[None, :, :]) ** 2).sum(axis=2))
        np.fill_diagonal(d, np.inf)
        assert f.n == 800 and np.all(d >= (r[:, None] + r[None, :]) - 1e-9)
        assert np.all(np.abs(f.positions) <= 25 - r[:, None] + 1e-12)
    dense = load_text("world spheres { size 10 x 10 }\ntype A { shape circle 0.5 }\nplace 60 A random\n")
    assert not SpheresEngine._plain_2d(dense)  # 0.47 of the area: the liquid engine's placement


@pytest.mark.parametrize("boundary", ["walls", "periodic"])
def test_half_shell_and_full_stencil_give_the_same_bits(boundary):
    """One thread visits each 2D pair once (a half shell, the force added to both rows); numba's threads
    sum each body's own neighbours (the full stencil). Both must give the same forces to the last bit,
    and the same watched contacts in the same order: with two radii, bodies overlapping (a step of
    motion at a large dt) and, if periodic, neighbours across every side."""
    from lqa.engines import spheres_kernels as K

    m = load_text(f"world spheres {{ size 90 x 70; boundary {boundary}; seed 5 }}\n"
                  "type A { shape circle 0.5; diffusion 0.5 }\ntype B { shape circle 0.7; diffusion 0.5 }\n"
                  "place 700 A random\nplace 500 B random\nA + B -> A + A @ 1\n")
    with make_engine(m) as sim:
        for _ in range(3):
            sim.step()
        got = []
        for pairs in (K._pairs_s, K._pairs_p):
            force = np.full_like(sim._force, 7.0)  # the half shell zeroes what it adds to
            found, over, deepest = pairs(sim._pos, sim._kind, sim._uid, sim._n, sim.box, sim.periodic, sim._nc,
                                         sim._sig2, sim._touch2, sim.stiffness, force, sim._watched, True, False,
                                         sim._keys, sim._kcap, sim._kcount, sim._deep, *sim._ws,
                                         *K.pair_list_workspace(sim._pos.shape[0], sim.dims, False))  # the cell search
            got.append((force[:sim._n].copy(), sim._keys[:found].copy(), over, deepest))
        (fa, ka, oa, da), (fb, kb, ob, db) = got
        assert np.count_nonzero(fa) > 100 and ka.size > 10 and not oa  # the case is not empty
        assert np.array_equal(fa, fb) and np.array_equal(ka, kb) and oa == ob and da == db > 0.0
