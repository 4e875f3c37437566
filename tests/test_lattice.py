"""The lattice engine (world lattice): every rule kind's lattice semantics, on small grids and fixed seeds."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import make_engine
from lqa.engines.lattice import LatticeEngine, max_matching, probability
from lqa.lang.loader import load
from lqa.lang.source import ModelErrors
from tests.conftest import MODELS

VARELA = MODELS / "varela-ca.lqa"

# Nothing moves: composition, bonding and decay can be tested on a state that stays put.
STILL = """
world lattice {{ size {w} x {h}; seed 1 }}
type S {{ mass 1; moves fixed }}
type L {{ mass 2; valence 2; moves fixed; passes S }}
type K {{ mass 1; moves fixed }}
composition: K + 2S -> K + L {near}
concatenation: L^n + L -> L^(n+1) where {guards}
disintegration: L -> 2S @ {rate} put in moore, anywhere {rebond}
"""


def still(w=5, h=5, near="in moore", guards="ring >= 4, angle >= 90", rate=1e-9, rebond="rebond moore pairs vonneumann"):
    return LatticeEngine(load_text(STILL.format(w=w, h=h, near=near, guards=guards, rate=rate, rebond=rebond)))


# ---- motion ------------------------------------------------------------------------------------
def test_motion_conserves_every_count_and_moves_bodies():
    m = load_text("""
        world lattice { size 12 x 12; seed 4 }
        type S { mass 1 }
        type A { mass 1; moves step; displaces S }
        type F { mass 1; moves fixed }
        place 90 S random
        place 20 A random
        place 10 F random
    """)
    sim = make_engine(m)
    start = sim.counts()
    fixed = np.flatnonzero(sim.kind == 2)
    before = sim.kind.copy()
    for _ in range(40):
        sim.step()
        assert sim.counts() == start and sim.holes() == 144 - 120
    assert (sim.kind != before).sum() > 20  # bodies did move
    assert (sim.kind[fixed] == 2).all()  # 'moves fixed' never moves


def test_holes_pull_and_bonded_links_stay():
    sim = LatticeEngine(load(VARELA), seed=3)
    for _ in range(30):
        sim.step()
    bonded = {c: int(sim.kind[c]) for c in np.flatnonzero(sim.bmask)}
    sim.set_value("disintegration.rate", 1e-12)  # nothing decays: bonds can only grow
    sim.step()
    assert all(int(sim.kind[c]) == k and sim.bmask[c] for c, k in bonded.items())


# ---- composition ----------------------------------------------------------------------------------
def test_composition_needs_two_orthogonally_adjacent_substrate_in_reach():
    sim = still()
    # two S in K's Moore neighbourhood, diagonal to each other: no pair
    sim.set_cells(".....\n..S..\n.SK..\n.....\n.....")
    sim.step()
    assert sim.counts()["L"] == 0
    # orthogonal neighbours of each other: one fires; one S becomes L in place, the other a hole
    sim.set_cells(".....\n.SS..\n..K..\n.....\n.....")
    sim.step()
    c = sim.counts()
    assert (c["S"], c["L"], sim.holes()) == (0, 1, 23)
    assert int(sim.kind[sim.cell(1, 1)]) in (-1, 1) and int(sim.kind[sim.cell(1, 2)]) in (-1, 1)


def test_composition_reach_is_the_rule_neighbourhood():
    picture = "..S..\n..S..\n..K..\n.....\n....."  # one S two cells above K
    sim = still(near="in moore")
    sim.set_cells(picture)
    sim.step()
    assert sim.counts()["L"] == 0  # distance 2 is out of the Moore neighbourhood
    sim = still(near="in vonneumann 2")
    sim.set_cells(picture)
    sim.step()
    assert sim.counts()["L"] == 1 and sim.holes() == 23


def test_composition_fires_once_per_hub_and_step():
    sim = still()
    sim.set_cells("SSSSS\nSSSSS\nSSKSS\nSSSSS\nSSSSS")
    sim.step()
    assert sim.counts()["L"] == 1 and sim.events[0] == 1


# ---- bonds ---------------------------------------------------------------------------------------
def test_bond_refuses_a_45_degree_angle_at_the_chain_end():
    sim = still()
    sim.set_cells(".....\n.....\n..LL.\n..L..\n.....")
    p, q, new = sim.cell(2, 2), sim.cell(2, 3), sim.cell(3, 2)
    sim.bond(p, q)
    sim.arrive(new)
    # at q the new bond would be 45 degrees from q-p: refused; at p it is 90: allowed
    assert sorted(sim.partners(new)) == [p]


def test_bond_obeys_valence():
    sim = still()
    sim.set_cells(".....\n.LLL.\n..L..\n.....\n.....")
    a, b, c, new = sim.cell(1, 1), sim.cell(1, 2), sim.cell(1, 3), sim.cell(2, 2)
    sim.bond(a, b)
    sim.bond(b, c)
    sim.arrive(new)
    assert sim.nbonds(b) == 2 and sim.partners(new) == []  # b is full; a and c would be 45 degrees


def test_bond_closes_a_ring_only_as_large_as_the_guard_allows():
    picture = ".....\n.LL..\n..L..\n.....\n....."
    for guard, closes in (("ring >= 4", False), ("ring >= 3", True)):
        sim = still(guards=guard)  # no angle guard here: only the ring guard decides
        sim.set_cells(picture)
        a, b, new = sim.cell(1, 1), sim.cell(1, 2), sim.cell(2, 2)
        sim.bond(a, b)
        sim.arrive(new)
        assert (sim.nbonds(new) == 2) is closes
        assert sim.observe()["rings"] == (1 if closes else 0)


def test_a_free_link_bonds_two_free_neighbours_at_an_allowed_angle():
    sim = still()
    sim.set_cells(".....\n.L.L.\n..L..\n.....\n.....")
    new = sim.cell(2, 2)
    sim.arrive(new)
    assert sorted(sim.partners(new)) == [sim.cell(1, 1), sim.cell(1, 3)]  # 90 degrees at new


# ---- permeability -------------------------------------------------------------------------------
PERMEABLE = """
world lattice {{ size 3 x 3; seed 2 }}
type S {{ mass 1 }}
type L {{ mass 2; valence 2; moves fixed {passes} }}
type F {{ mass 1; moves fixed }}
L^n + L -> L^(n+1)
"""


@pytest.mark.parametrize("passes", [True, False])
def test_a_hole_pulls_substrate_through_a_bonded_permeable_link(passes):
    sim = LatticeEngine(load_text(PERMEABLE.format(passes="; passes S" if passes else "")))
    sim.set_cells("FLF\n.LS\nFLF")  # the hole's only neighbour that could give is the bonded link
    sim.bond(sim.cell(0, 1), sim.cell(1, 1))
    sim.bond(sim.cell(1, 1), sim.cell(2, 1))
    for _ in range(60):  # the hole looks east with chance 1/4 a step
        sim.step()
        if int(sim.kind[sim.cell(1, 0)]) == 0:
            break
    # through the link, from the cell directly behind it (the reference's table took it from elsewhere)
    assert (int(sim.kind[sim.cell(1, 0)]) == 0) is passes
    assert (int(sim.kind[sim.cell(1, 2)]) == -1) is passes
    assert sim.nbonds(sim.cell(1, 1)) == 2


STEPPER = """
world lattice { size 4 x 3; seed 5 }
type S { mass 1 }
type L { mass 2; moves step; displaces S }
type F { mass 1; moves fixed }
"""


def test_a_stepping_link_pushes_substrate_into_a_hole_beside_it():
    sim = LatticeEngine(load_text(STEPPER))
    sim.set_cells("FF.F\nLSFF\nFFFF")  # L can only step east, into S; the S has one hole beside it
    for _ in range(60):
        sim.step()
        if int(sim.kind[sim.cell(0, 2)]) == 0:
            break
    assert (int(sim.kind[sim.cell(0, 2)]), int(sim.kind[sim.cell(1, 1)]), int(sim.kind[sim.cell(1, 0)])) == (0, 1, -1)


def test_a_stepping_link_swaps_with_substrate_when_there_is_no_room():
    sim = LatticeEngine(load_text(STEPPER))
    sim.set_cells("FFFF\nLSFF\nFFFF")
    seen = set()
    for _ in range(40):
        sim.step()
        seen.add((int(sim.kind[sim.cell(1, 0)]), int(sim.kind[sim.cell(1, 1)])))
    assert seen == {(1, 0), (0, 1)} and sim.holes() == 0


# ---- spontaneous rules -------------------------------------------------------------------------
def test_rate_to_probability_per_step():
    assert probability(-math.log(0.99)) == pytest.approx(0.01, abs=1e-15)
    assert probability(1.0) == pytest.approx(1 - math.exp(-1))


def test_decay_per_step_matches_its_binomial_expectation():
    p = 0.1
    m = load_text(f"""
        world lattice {{ size 50 x 40; seed 11 }}
        type A {{ mass 1; moves fixed }}
        type B {{ mass 1; moves fixed }}
        place 2000 A random
        A -> B @ {-math.log(1 - p)!r}
    """)
    sim = make_engine(m)
    n = 2000
    for steps in (1, 2, 5):
        sim.run_until(steps)
        q = (1 - p) ** steps
        mean, sd = n * q, math.sqrt(n * q * (1 - q))
        # 4 standard deviations: a correct engine fails this with probability 6e-5 (the seed is fixed)
        assert abs(sim.counts()["A"] - mean) < 4 * sd, (steps, sim.counts())


# ---- rebonding -----------------------------------------------------------------------------------
def test_rebonding_joins_the_two_ends_a_decayed_link_leaves():
    sim = still(w=6, h=4)
    sim.set_cells("......\n..L...\n.LLLL.\n......")
    a0, a, x, b, b0 = sim.cell(2, 1), sim.cell(2, 2), sim.cell(1, 2), sim.cell(2, 3), sim.cell(2, 4)
    # chain a0 - a - x - b - b0, x above a, diagonal to b
    for u, v in ((a0, a), (a, x), (x, b), (b, b0)):
        sim.bond(u, v)
    assert sim.fire("disintegration", [x])
    assert int(sim.kind[x]) == 0 and sim.nbonds(x) == 0
    assert b in sim.partners(a)  # a and b are orthogonal neighbours: rebonded
    assert sim.counts() == {"S": 2, "L": 4, "K": 0, "bonds": 3}


def test_rebonding_never_gives_a_link_a_bond_too_many():
    # Three chain ends above the decayed link x; the middle one neighbours both others, so the two
    # possible pairs overlap (the reference bonded both and crashed on the middle one's third bond).
    sim = still(w=6, h=6)
    sim.set_cells("......\nL.L.L.\n.LLL..\n..L...\n......\n......")
    x, e1, e2, e3 = sim.cell(3, 2), sim.cell(2, 1), sim.cell(2, 2), sim.cell(2, 3)
    for u, v in ((e1, sim.cell(1, 0)), (e1, x), (e3, x), (e3, sim.cell(1, 4)), (e2, sim.cell(1, 2))):
        sim.bond(u, v)
    assert sim.fire("disintegration", [x])
    assert (sim.nbonds(e1), sim.nbonds(e2), sim.nbonds(e3)) == (2, 2, 1) and e2 in sim.partners(e1)
    sim.observe()
    assert sim.invariants.first_failure is None


TRIANGLE = "..L..\n.LL..\n..L..\n.....\n....."  # x on top; b, a below it; c under a


def _triangle_after_decay(rebond: str):
    """Chain x - a - c - b with a and b orthogonal neighbours under x; x decays, rebond may join a-b."""
    sim = still(rebond=rebond)
    sim.set_cells(TRIANGLE)
    x, b, a, c = sim.cell(0, 2), sim.cell(1, 1), sim.cell(1, 2), sim.cell(2, 2)
    for u, v in ((x, a), (a, c), (c, b)):
        sim.bond(u, v)
    assert sim.fire("disintegration", [x])
    sim.observe()
    assert sim.invariants.first_failure is None
    return sim, b in sim.partners(a)


def test_rebonding_may_close_a_three_link_ring_as_the_reference_does():
    # The bonding rule's 'ring >= 4' does not bind rebond (issue 18): the reference's rebond only
    # refuses a pair already bonded, so a-b closes the ring a-c-b.
    sim, joined = _triangle_after_decay("rebond moore pairs vonneumann")
    assert joined and sim.observe()["rings"] == 1


@pytest.mark.parametrize("guard", ["ring >= 4", "ring > 3", "angle >= 90", "ring >= 4, angle >= 90"])
def test_rebond_takes_its_own_ring_and_angle_guards(guard):
    sim, joined = _triangle_after_decay(f"rebond moore pairs vonneumann where {guard}")
    assert not joined and sim.observe()["rings"] == 0  # a triangle on the grid has two 45-degree bends
    sim, joined = _triangle_after_decay("rebond moore pairs vonneumann where ring >= 3")
    assert joined  # 'ring >= 3' allows a triangle


def test_rebond_guards_parse_print_and_are_checked_with_locations():
    m = load_text(STILL.format(w=5, h=5, near="", guards="ring >= 4", rate=0.01,
                               rebond="rebond moore pairs vonneumann where ring >= 4, angle >= 90"))
    r = m.rules[2]
    assert [(g.name, g.op, g.value) for g in r.rebond_guards] == [("ring", ">=", 4), ("angle", ">=", 90)]
    assert r.guards == () and r.text().endswith("rebond moore pairs vonneumann where ring >= 4, angle >= 90")
    assert load_text(STILL.format(w=5, h=5, near="", guards="ring >= 4", rate=0.01,
                                  rebond="rebond moore")).rules[2].rebond_guards == ()
    head = "world lattice { size 5 x 5 }\ntype S\ntype L { mass 2; valence 2 }\nL^n + L -> L^(n+1)\n"
    assert _errors(head + "L -> 2S @ 1 rebond moore where bonds(L) < 2\n") == [
        "5:32: 'rebond' takes the guards of a bond, 'ring' and 'angle', not 'bonds(L)'"]
    assert _errors(head + "L -> 2S @ 1 rebond moore where rnig >= 4\n") == [
        "5:32: 'rebond' takes the guards of a bond, 'ring' and 'angle', not 'rnig'"]
    assert _errors(head + "L -> 2S @ 1 rebond moore where ring >= 2.5\n") == [
        "5:32: the ring guard's value must be a whole number, not 2.5"]
    assert _errors(head + "L -> 2S @ 1 rebond moore where angle <= 90\n") == [
        "5:32: an angle guard reads 'angle >= DEGREES' with 0 <= DEGREES <= 180"]
    # written before 'rebond', a 'where' is the rule's own guard, as it always was
    assert _errors(head + "L -> 2S @ 1 where ring >= 4 rebond moore\n") == [
        "5:19: the guard 'ring' applies only to a bonding rule (X^n + X -> X^(n+1))"]


def test_max_matching_takes_disjoint_pairs():
    assert max_matching([(1, 2), (2, 3), (3, 4)]) == [(1, 2), (3, 4)]
    assert max_matching([(1, 2), (1, 3), (1, 4)]) == [(1, 2)]


# ---- enclosure ----------------------------------------------------------------------------------
def _ring(sim, cells):
    for u, v in zip(cells, cells[1:] + cells[:1]):
        sim.bond(u, v)


def test_enclosure_on_hand_built_rings():
    sim = still()
    sim.set_cells(".....\n.LLL.\n.LKL.\n.LLL.\n.....")
    ring = [sim.cell(1, 1), sim.cell(1, 2), sim.cell(1, 3), sim.cell(2, 3), sim.cell(3, 3), sim.cell(3, 2),
            sim.cell(3, 1), sim.cell(2, 1)]
    for u, v in zip(ring, ring[1:]):
        sim.bond(u, v)
    assert sim.observe() == {"rings": 0, "enclosed": 0}  # no motion on a lattice, so no ke column
    sim.bond(ring[-1], ring[0])
    assert sim.observe() == {"rings": 1, "enclosed": 1}  # no motion on a lattice, so no ke column
    # a diamond of four links with diagonal bonds holds the catalyst too
    sim.set_cells(".....\n..L..\n.LKL.\n..L..\n.....")
    _ring(sim, [sim.cell(1, 2), sim.cell(2, 3), sim.cell(3, 2), sim.cell(2, 1)])
    assert sim.observe()["enclosed"] == 1
    # the same diamond beside the catalyst holds nothing
    sim.set_cells("..L..\n.L.L.\n..L..\n....K\n.....")
    _ring(sim, [sim.cell(0, 2), sim.cell(1, 3), sim.cell(2, 2), sim.cell(1, 1)])
    assert sim.observe() == {"rings": 1, "enclosed": 0}  # no motion on a lattice, so no ke column


# ---- invariants and the Varela model -----------------------------------------------------------------
def test_varela_invariants_hold_every_step():
    sim = LatticeEngine(load(VARELA), seed=7)
    assert sim.counts() == {"S": 99, "L": 0, "K": 1, "bonds": 0}
    assert divmod(int(np.flatnonzero(sim.kind == 2)[0]), 10) == (4, 4)  # the reference's (x=4, y=4)
    for _ in range(150):
        sim.step()
        c = sim.counts()
        assert c["S"] + 2 * c["L"] == 99 and sim.holes() == c["L"] and c["bonds"] <= c["L"]
        sim.observe()
    inv = sim.invariants
    assert inv.first_failure is None and inv.holes_equal == ["L"] and inv.mass_drift_max == 0
    assert inv.check_mass(sim.total_mass(), sim.t)  # the books lqa run checks, not only the engine's own
    assert sim.events[0] > 5 and sim.events[2] > 0


def test_a_broken_bond_table_is_caught():
    sim = LatticeEngine(load(VARELA), seed=2)
    for _ in range(20):
        sim.step()
    c = int(np.flatnonzero(sim.bmask)[0])
    sim.bmask[c] = 0  # one end forgets the bond
    sim.observe()
    assert sim.invariants.first_failure == "bonds"


def test_perturbations_keep_the_books():
    sim = LatticeEngine(load(VARELA), seed=2)
    sim.run_until(20)
    holes = sim.holes()
    assert sim.add_bodies("S", holes) == holes and sim.holes() == 0
    assert sim.remove_bodies("S", 3, nearest="K") == 3
    sim.observe()
    assert sim.invariants.first_failure is None
    with pytest.raises(ValueError):
        sim.set_value("world.brownian", 1)


def test_the_second_lattice_model_binds_neighbours_only():
    m = load(MODELS / "lattice-ab.lqa")
    sim = make_engine(m, seed=3)
    for _ in range(60):
        sim.step()
        c = sim.counts()
        assert c["A"] + c["C"] == 120 and c["B"] + c["C"] == 120
    assert 0 < c["C"] < 120 and sim.events[0] > c["C"] and sim.events[1] > 0
    sim.set_cells("\n".join(["." * 20] * 20))
    sim.kind[sim.cell(5, 5)], sim.kind[sim.cell(6, 6)] = 0, 1  # diagonal: not a 'vonneumann' pair
    sim.set_value("bind.rate", 50.0)
    sim._contact(sim.plan.contact[0])
    assert sim.counts()["C"] == 0
    sim.kind[sim.cell(5, 6)] = 1  # now an orthogonal neighbour
    sim._contact(sim.plan.contact[0])
    assert sim.counts()["C"] == 1


# ---- checks --------------------------------------------------------------------------------------
def _errors(text: str) -> list[str]:
    with pytest.raises(ModelErrors) as err:
        load_text(text)
    return [f"{e.span.line}:{e.span.column}: {e.message}" for e in err.value.errors]


def test_check_rejects_liquid_settings_on_a_lattice_and_lattice_forms_in_liquid():
    errs = _errors("world lattice { size 5 x 5; dt 1/60 }\ntype S { shape circle 1; moves drift }\n")
    assert any(e.startswith("1:29: the world key 'dt' belongs to the liquid engine")
               and e.endswith("the lattice engine has no use for it") for e in errs)
    assert any(e.startswith("2:10: the type key 'shape'") for e in errs)
    assert any(e.startswith("2:26: unknown motion 'drift'") for e in errs)
    errs = _errors("world { size 5 x 5 }\ntype S { moves step }\ntype L { mass 2 }\nL -> 2S @ 1 put in moore\n")
    assert any(e.startswith("2:10: the type key 'moves' belongs to the lattice engine; the liquid engine") for e in errs)
    assert any(e.startswith("4:13: the rule option 'put in' belongs to the lattice engine") for e in errs)
    assert _errors("world lattis { }\n") == [
        "1:7: unknown world kind 'lattis'; the kinds are liquid, lattice, well-mixed, spheres"]
    errs = _errors("world lattice { size 2 x 2 }\ntype S\nplace 5 S random\n")
    assert errs == ["3:1: cannot place 5 S here: 4 free cells (4 in the whole 2 x 2 grid)"]
    errs = _errors("world lattice { size 4 x 4 }\ntype A { valence 1 }\ntype B { valence 1 }\nA + B -> A.B\n")
    assert errs == ["4:1: the rule 'A + B -> A.B' is one of the rules that name bonds (A.B), chain members (L^n) "
                    "or body guards (where bonds < 1), which the lattice engine does not fire"]
    errs = _errors("world lattice { size 4 x 4 }\ntype L { valence 2 }\nL^n + L -> L^(n+1) in moore 2\n")
    assert errs == ["3:23: bonds join neighbouring cells: the neighbourhood must have radius 1, not 2"]


# ---- command line ---------------------------------------------------------------------------------
@pytest.mark.slow  # 29 s; a lattice run through the runner, its books and run.json: test_sources_sinks_and_regions_on_a_lattice
def test_cli_run_plot_stats_and_snapshot_on_a_lattice(tmp_path):
    def lqa(*args):
        return subprocess.run([sys.executable, "-m", "lqa", *args], cwd=tmp_path, capture_output=True, text=True,
                              timeout=120)

    out = lqa("run", str(VARELA), "--time", "30", "--out", "r", "--snapshot", "s.png", "--quiet")
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "r" / "counts.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["t", "S", "L", "K", "bonds", "rings", "enclosed"]  # no ke: a lattice has no motion
    assert [r["t"] for r in rows] == [str(i) for i in range(31)]
    assert all(int(r["S"]) + 2 * int(r["L"]) == 99 for r in rows)
    run = json.loads((tmp_path / "r" / "run.json").read_text())
    assert run["engine"] == "lattice" and run["time_unit"] == "steps" and run["invariants"]["holes_equal"] == ["L"]
    assert (tmp_path / "r" / "s.png").stat().st_size > 1000  # a bare file name goes into the run folder
    assert lqa("plot", "r").returncode == 0 and (tmp_path / "r" / "counts.png").is_file()
    stats = lqa("stats", "r", "--json")
    assert stats.returncode == 0, stats.stderr
    assert json.loads(stats.stdout)


# ---- pictures --------------------------------------------------------------------------------------
def test_snapshot_draws_the_lattice_as_figure_2(tmp_path):
    from lqa.drawing.draw import make_painter, save_snapshot
    from lqa.drawing.lattice_draw import LatticePainter, glyphs

    sim = still()
    sim.set_cells(".....\n.LL..\n..K..\n.S...\n.....")
    sim.bond(sim.cell(1, 1), sim.cell(1, 2))
    painter = make_painter(sim.model, pixels=300)
    assert isinstance(painter, LatticePainter) and glyphs(sim.model) == ["circle", "boxed", "asterisk"]
    frame = sim.frame()
    im = save_snapshot(painter, frame, tmp_path / "s.png")
    pic = np.asarray(__import__("PIL.Image", fromlist=["Image"]).open(im).convert("RGB")).astype(int)
    px = painter.world_to_pixel(frame.positions).round().astype(int)
    k = int(np.flatnonzero(frame.kinds == 2)[0])
    x, y = px[k]
    assert pic[y, x, 0] > 150 and pic[y, x, 1] < 100  # the asterisk's red centre
    a, b = px[frame.bonds[0]]
    mid = (a + b) // 2
    assert pic[mid[1], mid[0]].max() < 80  # the bond: a dark line between the two cell centres
    s = int(np.flatnonzero(frame.kinds == 0)[0])
    assert pic[px[s][1], px[s][0]].min() > 200  # a substrate is an open circle: its centre is paper


def test_sources_sinks_and_regions_on_a_lattice(tmp_path):
    m = load_text("""
        world lattice { size 20 x 20; seed 3 }
        type A { mass 1; moves fixed }
        type B { mass 1; moves fixed }
        place 100 A random in box 10 x 10 at (-5, 0)
        0 -> B @ 0.01 in disc 4 at (5, 0)
        A -> 0 @ 0.05
    """)
    sim = make_engine(m)
    assert (sim.frame().positions[:, 0] < 0).all()  # placed in the left half only
    sim.run_until(40)
    f = sim.frame()
    b = f.positions[f.kinds == 1]
    assert len(b) > 10 and (((b[:, 0] - 5) ** 2 + b[:, 1] ** 2) <= 16).all()  # made inside the disc only
    assert sim.counts()["A"] < 40 and sim.events[0] == len(b)
    sim.observe()
    assert sim.invariants.first_failure is None  # the engine's own checks
    # and the books lqa run keeps for every engine: mass = start + in - out (+ added - removed)
    inv = sim.invariants
    assert inv.mass_in > 0 and inv.mass_out > 0 and inv.check_mass(sim.total_mass(), sim.t)
    from lqa.runtime.runner import RunOptions, run

    summary = run(m, RunOptions(time=40, out=tmp_path / "run", quiet=True))
    recorded = json.loads((tmp_path / "run" / "run.json").read_text())
    assert summary["status"] == recorded["status"] == "completed", recorded["error"]
    books = recorded["invariants"]
    assert books["first_failure"] is None and books["mass_out"] > 0
    assert books["mass_end"] == pytest.approx(books["mass_expected"], abs=1e-9)
    with pytest.raises(ModelErrors):
        load_text("world lattice { size 5 x 5 }\nobstacle circle 1 at (0, 0)\n")
