"""The open chemistry of models/spheres-million.lqa, scaled down 100 times in area, on world spheres:
sources that add their bodies as whole arrays (no Python per body) keep the immigration-death
process's steady state and its books. docs/spheres.md, "A million bodies, open".
"""
from __future__ import annotations

import math

import numpy as np

from lqa import load_text
from lqa.engines import make_engine
from tests.conftest import MODELS


def _small(size: str, count: int) -> str:
    text = (MODELS / "spheres-million.lqa").read_text()
    text = text.replace("size 2000 x 2000", f"size {size}").replace("place 1000000 A", f"place {count} A")
    assert f"size {size}" in text and f"place {count} A" in text
    return text


def test_a_chemostat_on_spheres_settles_at_its_step_sampled_steady_state():
    """The model's rules in a 200 x 200 box from 10 000 discs: N* = 0.24 · 40 000 / 1 = 9600, and a
    step-end sample sees S/p = 240 / (1 − e^(−1/40)) = 9720.5 (the model file says why). 40 samples
    0.25 s apart over [5, 15] s: the count is Poisson(9720) (sd 98.6) with correlation time 1 s, so the
    mean's standard error is about 98.6 · √(2 · 1 s / 10 s) = 44; within 200 (4.5 of them) of S/p, and
    the continuous N* is 2.7 standard errors below (not tested: the test must not hang on that)."""
    m = load_text(_small("200 x 200", 10_000))
    counts = []
    with make_engine(m) as sim:
        assert sim._fast  # the compiled chemistry, whose sources add arrays
        for step in range(1, 601):
            sim.step()
            if step >= 200 and step % 10 == 0:
                counts.append(int(sim.count_by_kind[0]))
        n = sim._n
        inv = sim.invariants
        uids = sim._uid[:n]
        x = sim._pos[:n]
        assert np.unique(uids).size == n                      # every body its own uid
        assert (np.abs(x) <= 100).all()                       # inside the periodic box
        assert inv.mass_start + inv.mass_in - inv.mass_out == n  # the books: mass 1 a body
        assert sim.events.sum() > 0
    expected = 0.24 * 40_000 * (1 / 40) / (1 - math.exp(-1 / 40))
    assert abs(np.mean(counts) - expected) < 200, (np.mean(counts), expected)


def test_a_source_in_walls_places_its_bodies_a_radius_inside():
    """With walls, a source's discs start at least their radius inside every wall, and a source of two
    bodies makes both types (each at its own spot)."""
    m = load_text("world spheres { size 20 x 10; boundary walls; dt 1/20; seed 4 }\n"
                  "type A { shape circle 0.5; diffusion 0.01 }\ntype B { shape circle 0.25; diffusion 0.01 }\n"
                  "feed: 0 -> A + B @ 0.5\n")
    with make_engine(m) as sim:
        sim.step()
        n = sim._n
        kinds, x = sim._kind[:n], sim._pos[:n]
        assert n > 0 and (kinds == 0).sum() == (kinds == 1).sum()
        r = np.where(kinds == 0, 0.5, 0.25)
        assert (np.abs(x[:, 0]) <= 10 - r + 1e-9).all() and (np.abs(x[:, 1]) <= 5 - r + 1e-9).all()
