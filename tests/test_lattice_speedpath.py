"""The lattice engine's two ways of working a batch give the same run (issue 18, item 5).

Batches of up to ``LatticeEngine.small_batch`` actors (holes, steppers' arrivals, contact hubs,
bonded cells) are worked one by one in Python, larger ones with numpy. Both must make the same
moves from the same random numbers, so an engine forced onto the numpy paths (``small_batch = 0``)
and one forced onto the Python paths (``small_batch`` larger than the grid) must hold the same cells,
bonds and event counts after every step, for every seed. The models exercise every branch that has
two paths: pulls through permeable bonded bodies, displacement, bonding with and without a rate
(a rate draws a number per arrival, so the arrivals' pre-filter must pick the same cells), one- and
two-partner contact rules with and without a rate, three-partner rules, sources, sinks, regions.

The cached rings and enclosure (recomputed only when a bond or a catalyst changes) are checked
against :func:`lqa.chem.observe.rings_and_enclosed` of a fresh frame, the uncached computation.
"""
from __future__ import annotations

import numpy as np
import pytest

from lqa import load_text
from lqa.chem.observe import rings_and_enclosed
from lqa.engines.lattice import LatticeEngine
from lqa.shipped import shipped

MODELS = {
    "varela-ca": shipped("models", "varela-ca.lqa").read_text(),
    "lattice-ab": shipped("models", "lattice-ab.lqa").read_text(),
    # many holes and many arrivals a step: bonds with a rate, stepping and pulled bonding bodies
    "sparse chains": """
        world lattice { size 14 x 14 }
        type S { mass 1 }
        type L { mass 1; valence 2; moves step; displaces S; passes S }
        type K { mass 1 }
        place 2 K random
        place 60 S random
        place 40 L random
        K + S -> K + L @ 0.3 in moore
        L^n + L -> L^(n+1) @ 0.7 where ring >= 4, angle >= 90 in moore
        L -> S @ 0.02 rebond moore
    """,
    # two partners at a rate, three partners (a path of its own), one partner at a rate, sources, sinks
    "open triples": """
        world lattice { size 16 x 16 }
        type A { mass 1; moves step }
        type B { mass 1 }
        type C { mass 3; moves fixed }
        place 50 A random
        place 50 B random
        A + 2B -> C @ 0.8 in moore
        C -> A + 2B @ 0.1 put in vonneumann, moore, anywhere
        C + 2A + B -> C + 3B @ 0.5 in moore
        B + A -> 2B @ 0.2 in vonneumann
        0 -> A @ 0.01 in disc 5 at (0, 0)
        B -> 0 @ 0.01 in box 8 x 8 at (-4, -4)
    """,
}


def _run_pair(text: str, seed: int, steps: int) -> None:
    model = load_text(text)
    numpy_path, python_path = LatticeEngine(model, seed=seed), LatticeEngine(model, seed=seed)
    numpy_path.small_batch, python_path.small_batch = 0, 10 ** 9
    for step in range(steps):
        numpy_path.step()
        python_path.step()
        assert (numpy_path.kind == python_path.kind).all(), f"cells differ after step {step + 1}"
        assert (numpy_path.bmask == python_path.bmask).all(), f"bonds differ after step {step + 1}"
        assert (numpy_path.events == python_path.events).all(), f"events differ after step {step + 1}"
        if step % 10 == 0:
            assert numpy_path.observe() == python_path.observe()
    assert numpy_path.rng.random() == python_path.rng.random()  # the same numbers were drawn


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_python_and_numpy_paths_make_the_same_run(name, seed):
    _run_pair(MODELS[name], seed, 80)


def test_the_models_reach_every_branch_with_two_paths():
    """Guards the test above: the runs it compares do pull through, displace, bond and fire."""
    sim = LatticeEngine(load_text(MODELS["sparse chains"]), seed=1)
    sim.run_until(80)
    assert sim.counts()["bonds"] > 0 and (sim.events > 0).all()
    sim = LatticeEngine(load_text(MODELS["open triples"]), seed=1)
    sim.run_until(80)
    assert (sim.events > 0).all()


def _uncached(sim: LatticeEngine) -> tuple[int, int]:
    f = sim.frame()
    return rings_and_enclosed(f.positions, f.bonds, sim._catalyst[f.kinds])


def test_cached_rings_and_enclosure_match_the_frame():
    seen = set()
    for seed in (1, 2, 3, 4):
        sim = LatticeEngine(load_text(MODELS["varela-ca"]), seed=seed)
        for _ in range(150):
            sim.step()
            got = sim.observe()
            assert (got["rings"], got["enclosed"]) == _uncached(sim)
            seen.add((got["rings"] > 0, got["enclosed"] > 0))
    assert (True, True) in seen and (False, False) in seen  # seeds 1 and 4 enclose their catalyst


def test_rings_kept_per_bond_cluster_match_the_frame_on_a_larger_grid():
    """50 x 50 with 25 catalysts: many bond clusters, each step changing some of them, and rings and
    enclosures that come and go: the kept basis must give the frame's answer at every step."""
    text = MODELS["varela-ca"].replace("size 10 x 10", "size 50 x 50").replace("place 99 S random", "place 2475 S random")
    places = "\n".join(f"place 1 K at ({bx * 10 - 20.5:g}, {20.5 - by * 10:g})" for bx in range(5) for by in range(5))
    text = text.replace("place 1 K at (-0.5, 0.5)", places + "\n#")
    sim = LatticeEngine(load_text(text), seed=5)
    assert sim.counts()["K"] == 25
    most = 0
    for _ in range(120):
        sim.step()
        got = sim.observe()
        assert (got["rings"], got["enclosed"]) == _uncached(sim)
        most = max(most, got["enclosed"])
    assert most >= 2 and len(sim._basis[2]) > 10  # several catalysts enclosed at once, many clusters


def test_cache_follows_hand_made_changes():
    """A state set by hand (cells, then bonds, then a kind changed under a bond) is seen at once."""
    sim = LatticeEngine(load_text(MODELS["varela-ca"]), seed=1)
    sim.set_cells("\n".join(["S" * 10] * 3 + ["SSSLLLSSSS", "SSSLKLSSSS", "SSSLLLSSSS"] + ["S" * 10] * 4))
    assert sim.observe()["rings"] == 0
    ring = [sim.cell(3, 3), sim.cell(3, 4), sim.cell(3, 5), sim.cell(4, 5), sim.cell(5, 5), sim.cell(5, 4),
            sim.cell(5, 3), sim.cell(4, 3)]
    for a, b in zip(ring, ring[1:] + ring[:1]):
        sim.bond(a, b)
    assert sim.observe() == {"rings": 1, "enclosed": 1} and _uncached(sim) == (1, 1)
    sim.kind[sim.cell(4, 4)] = 0  # the catalyst replaced by substrate, bonds untouched
    assert sim.observe() == {"rings": 1, "enclosed": 0} == dict(zip(("rings", "enclosed"), _uncached(sim)))
    assert sim.counts()["K"] == 0 and sim.holes() == 0


@pytest.mark.parametrize("small_batch", [0, 10 ** 9])
def test_both_bond_checks_catch_a_bond_held_at_one_end(small_batch):
    sim = LatticeEngine(load_text(MODELS["varela-ca"]), seed=2)
    sim.small_batch = small_batch
    sim.run_until(30)
    assert sim._bonds_consistent()
    c = int(np.flatnonzero(sim.bmask)[0])
    sim.bmask[c] = 0
    assert not sim._bonds_consistent()


def test_directions_from_raw_words_are_numpys_integers():
    """The faster draw of directions gives ``rng.integers(0, 4, n)``'s numbers and leaves the generator
    as ``rng.integers`` would, whatever other draws come between (they share a half-word buffer)."""
    from lqa.engines.lattice import _directions_ok, _directions_raw, _half_word

    assert _directions_ok()  # on this numpy the fast draw is in use, so the tests above exercise it
    picks = np.random.default_rng(99)
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        buf = _half_word(b)
        for _ in range(40):
            n = int(picks.integers(0, 40))
            assert a.integers(0, 4, n).tolist() == _directions_raw(b, buf, n)
            other = int(picks.integers(4))  # a bounded draw, a float, a permutation, or nothing
            if other == 0:
                k = int(picks.integers(1, 10 ** 6))
                assert a.integers(k) == b.integers(k)
            elif other == 1:
                assert a.random() == b.random()
            elif other == 2:
                assert (a.permutation(7) == b.permutation(7)).all()
        assert a.bit_generator.state == b.bit_generator.state
