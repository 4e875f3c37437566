"""Lattice motion has no preferred direction (issue 18, item 3).

A scene with no rule that fires, started from bodies placed uniformly at
random: by the grid's mirror symmetry every body's expected displacement is
zero and every quadrant expects the same share of the bodies. Over 32 fixed
seeds, each scene's mean displacement must lie within 3 standard errors of
zero (per axis and type; the per-seed means are independent, so the error of
their mean is their sd / sqrt(32)), and the end counts per quadrant, pooled
over the seeds, must pass a chi-square test for equal shares at p > 0.001.
The chi-square treats the bodies as independent; bodies that exclude one
another spread more evenly than that, so the test is conservative. Before the
fix (contested bodies went to the first hole in row order, steppers stepped in
row order) 500 bodies in a 30 x 30 grid drifted to about (-3.9, +2.9) in 400
steps, and these scenes failed by far: mean shifts up of 7 to 23 standard
errors (and left of 1 to 15), chi-square p < 1e-10 in every scene.
"""
from __future__ import annotations

import numpy as np
import pytest

from lqa import load_text
from lqa.engines.lattice import LatticeEngine

SIZE, STEPS, SEEDS = 12, 60, range(1, 33)

SCENES = {
    "moves step": ("type A { mass 1; moves step }\nplace 72 A random", ("A",)),
    "moves holes": ("type A { mass 1; moves holes }\nplace 72 A random", ("A",)),
    "displaces": ("type A { mass 1; moves step; displaces B }\ntype B { mass 1 }\n"
                  "place 36 A random\nplace 36 B random", ("A", "B")),
}


def positions(sim: LatticeEngine, k: int) -> np.ndarray:
    r, c = np.divmod(np.flatnonzero(sim.kind == k), sim.W)
    return np.column_stack((c - sim.W / 2 + 0.5, sim.H / 2 - 0.5 - r))


def quadrants(xy: np.ndarray) -> np.ndarray:
    """Bodies in the quadrants (x < 0, y > 0), (x > 0, y > 0), (x < 0, y < 0), (x > 0, y < 0)."""
    left, up = xy[:, 0] < 0, xy[:, 1] > 0
    return np.array([(left & up).sum(), (~left & up).sum(), (left & ~up).sum(), (~left & ~up).sum()])


@pytest.mark.parametrize("scene", SCENES)
def test_lattice_motion_is_unbiased(scene):
    stats = pytest.importorskip("scipy.stats")
    types, names = SCENES[scene]
    model = load_text(f"world lattice {{ size {SIZE} x {SIZE} }}\n{types}\n")
    kinds = [model.type_index(n) for n in names]
    shift = {n: [] for n in names}
    quads = {n: np.zeros(4, dtype=np.int64) for n in names}
    for seed in SEEDS:
        sim = LatticeEngine(model, seed=seed)
        start = [positions(sim, k).mean(axis=0) for k in kinds]
        for _ in range(STEPS):
            sim.step()
        for n, k, s in zip(names, kinds, start):
            xy = positions(sim, k)
            shift[n].append(xy.mean(axis=0) - s)  # bodies of a type are conserved: mean displacement
            quads[n] += quadrants(xy)
    for n in names:
        d = np.array(shift[n])
        mean, se = d.mean(axis=0), d.std(axis=0, ddof=1) / np.sqrt(len(d))
        assert (np.abs(mean) < 3 * se).all(), f"{scene}: {n} drifts by {mean} (standard errors {se})"
        p = stats.chisquare(quads[n]).pvalue
        assert p > 1e-3, f"{scene}: {n} ends in quadrants {quads[n].tolist()} (chi-square p = {p:.2g})"
