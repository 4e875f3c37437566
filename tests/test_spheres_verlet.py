"""The pair list of world spheres (lqa/engines/spheres_verlet.py): the cell search's forces to the bit.

Each test runs a model twice, with the list and with the cell search alone, and asks for the same
positions to the last bit after many sub-steps: a pair missing from a list (a body that moved more
than half the skin, rows that changed under it) would change a force and so every bit after it.
"""
from __future__ import annotations

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import spheres_kernels as K
from lqa.engines import spheres_verlet as V
from lqa.engines.spheres import SpheresEngine


def _run(text: str, steps: int, pair_list: bool, threads: int = 1, compiled=None):
    with SpheresEngine(load_text(text), threads=threads, compiled=compiled) as sim:
        if not pair_list:
            sim._vl[0][V.I_ENABLED] = 0
        for _ in range(steps):
            sim.step()
        n = sim._n
        return sim._pos[:n].copy(), sim._uid[:n].copy(), sim.counts(), sim._vl[0].copy(), sim._vl[1].copy()


SCENES = {
    # two sizes of disc, walls; D and dt such that lists last a few sub-steps
    "2d walls": "world spheres { size 60 x 60; boundary walls; seed 3 }\n"
                "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.8; diffusion 0.2 }\n"
                "place 900 A random\nplace 300 B random\n",
    # fast bodies across periodic sides: lists end by displacement every few sub-steps, images change
    "2d periodic": "world spheres { size 40 x 40; boundary periodic; seed 4 }\n"
                   "type A { shape circle 0.5; diffusion 1.0 }\nplace 600 A random\n",
    "3d periodic": "world spheres { dims 3; size 14 x 14 x 14; boundary periodic; seed 3 }\n"
                   "type A { shape sphere 0.5; diffusion 0.1 }\nplace 900 A random\n",
    "3d walls, langevin": "world spheres { dims 3; size 14 x 14 x 14; boundary walls; dynamics langevin; seed 3 }\n"
                          "type A { shape sphere 0.5; diffusion 0.1 }\nplace 900 A random\n",
}


@pytest.mark.parametrize("name", list(SCENES))
def test_the_list_gives_the_cell_searchs_run_to_the_bit(name):
    a = _run(SCENES[name], 80, True)
    b = _run(SCENES[name], 80, False)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    vsi = a[3]
    assert vsi[V.I_BUILDS] >= 3 and vsi[V.I_USED] > 3 * vsi[V.I_BUILDS]  # lists were made, and served
    assert b[3][V.I_USED] == 0 and b[3][V.I_BUILDS] == 0


def test_lists_end_when_bodies_move_and_the_skin_follows():
    """In the fast periodic scene no list outlives half its skin: many builds, each serving a few
    sub-steps, and the skin the cost model chose is one of its candidates."""
    _, _, _, vsi, vsf = _run(SCENES["2d periodic"], 80, True)
    assert vsi[V.I_BUILDS] >= 10
    assert float(vsf[V.F_SKIN]) in V.SKINS


def test_births_and_deaths_under_a_list_keep_the_forces_right():
    """Births and deaths change the rows under a list (the rule layer here, whose contacts are sorted,
    so the runs must agree to the bit)."""
    text = ("world spheres { size 30 x 30; boundary walls; seed 8 }\n"
            "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.6; diffusion 0.05 }\n"
            "place 300 A random\nplace 100 B random\n"
            "A + B -> B + B @ 0.2\nB -> 0 @ 0.05\n0 -> A @ 2\n")
    a = _run(text, 150, True, compiled=False)
    b = _run(text, 150, False, compiled=False)
    assert a[2] == b[2] and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[2]["A"] != 300  # the chemistry ran


def test_rows_reordered_under_a_list_keep_the_forces_right():
    """The engine reorders its rows by cell every RESORT_EVERY steps (same count, same bodies, other
    rows): every row whose body moved away ends the list, and the run stays the cell search's."""
    from lqa.engines import spheres as S
    text = ("world spheres { size 80 x 80; boundary walls; seed 2 }\n"
            f"type A {{ shape circle 0.5; diffusion 0.05 }}\nplace {2 * S.RESORT_FROM} A random\n")
    a = _run(text, S.RESORT_EVERY + 10, True)
    b = _run(text, S.RESORT_EVERY + 10, False)
    assert not np.array_equal(a[1], np.sort(a[1]))  # rows were reordered
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert a[3][V.I_USED] > 0.8 * (S.RESORT_EVERY + 10)


def test_two_rows_swapped_under_a_list_keep_the_forces_right():
    """Rows swapped (the count and the bodies the same: what a reorder or a death and a birth in one step
    do): the list is a list of rows, valid while each row is within half a skin of where it was, so the
    forces are still the cell search's."""
    with SpheresEngine(load_text(SCENES["2d walls"])) as sim:
        for _ in range(5):
            sim.step()
        n = sim._n
        assert sim._vl[0][V.I_ACTIVE] == 1
        pushed = np.nonzero(np.abs(sim._force[:n]).sum(axis=1) > 0)[0]
        i, j = int(pushed[0]), int(pushed[-1])
        for arr in (sim._pos, sim._kind, sim._uid):
            arr[[i, j]] = arr[[j, i]]
        got = []
        for vl in (sim._vl, K.pair_list_workspace(sim._pos.shape[0], sim.dims, False)):
            force = np.zeros_like(sim._force)
            K._pairs_s(sim._pos, sim._kind, sim._uid, n, sim.box, sim.periodic, sim._nc, sim._sig2, sim._touch2,
                       sim.stiffness, force, sim._watched, False, False, sim._keys, sim._kcap, sim._kcount, sim._deep,
                       *sim._ws, *vl)
            got.append(force[:n].copy())
        assert np.array_equal(got[0], got[1]) and np.abs(got[1][[i, j]]).sum() > 0


def test_a_chemistry_that_changes_rows_every_step_keeps_the_cell_search():
    text = ("world spheres { size 60 x 60; boundary walls; seed 5 }\n"
            "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.5; diffusion 0.05 }\n"
            "type C { shape circle 0.5; mass 2; diffusion 0.05 }\n"
            "place 600 A random\nplace 600 B random\nbind: A + B -> C @ 1\nunbind: C -> A + B @ 0.1\n")
    _, _, _, vsi, _ = _run(text, 100, True)
    assert vsi[V.I_DIRECT] > 0.8 * (vsi[V.I_DIRECT] + vsi[V.I_USED])
    assert vsi[V.I_BUILDS] <= 10


@pytest.mark.parametrize("dims", [2, 3])
def test_threads_give_one_threads_list_run_to_the_bit(dims):
    """Above PARALLEL_FROM bodies the list is built, checked and summed on numba's threads, in the cell
    search's phases: the same run as one thread, and as the cell search."""
    if dims == 2:
        text = ("world spheres { size 170 x 170; boundary periodic; seed 6 }\n"
                "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.7; diffusion 0.1 }\n"
                "place 8000 A random\nplace 2000 B random\n")
    else:
        text = ("world spheres { dims 3; size 30 x 30 x 30; boundary walls; seed 6 }\n"
                "type A { shape sphere 0.5; diffusion 0.05 }\nplace 10000 A random\n")
    one = _run(text, 12, True, threads=1)
    two = _run(text, 12, True, threads=2)
    cells = _run(text, 12, False, threads=2)
    assert one[0].shape[0] > 4 * K.CHUNK
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[0], cells[0])
    assert two[3][V.I_USED] > 0


def test_contacts_from_the_list_are_the_cell_searchs():
    """The watched contacts a list gives are the cell search's set (in the build's order)."""
    text = ("world spheres { size 40 x 40; boundary periodic; seed 9 }\n"
            "type A { shape circle 0.5; diffusion 0.05 }\ntype B { shape circle 0.5; diffusion 0.05 }\n"
            "place 500 A random\nplace 500 B random\nA + B -> A + A @ 0.001\n")
    with SpheresEngine(load_text(text)) as sim:
        for _ in range(5):
            sim.step()
        vl_on = sim._vl
        off = K.pair_list_workspace(sim._pos.shape[0], sim.dims, False)
        got = []
        for vl in (vl_on, off):
            force = np.zeros_like(sim._force)
            found, over, _ = K._pairs_s(sim._pos, sim._kind, sim._uid, sim._n, sim.box, sim.periodic, sim._nc,
                                        sim._sig2, sim._touch2, sim.stiffness, force, sim._watched, True, False,
                                        sim._keys, sim._kcap, sim._kcount, sim._deep, *sim._ws, *vl)
            assert not over
            got.append((np.sort(sim._keys[:found]), force[:sim._n].copy()))
        assert vl_on[0][V.I_ACTIVE] == 1  # the first call was served by the list
        assert got[0][0].size > 20 and np.array_equal(got[0][0], got[1][0])
        assert np.array_equal(got[0][1], got[1][1])


def test_a_list_that_does_not_pay_holds_the_cell_search():
    """When the cost model finds no skin that beats the cell search, no list is built for HOLD-scale
    sub-steps (the build after a list's end honours the hold)."""
    with SpheresEngine(load_text(SCENES["2d walls"])) as sim:
        for _ in range(5):
            sim.step()
        vsi, vsf = sim._vl[0], sim._vl[1]
        assert vsi[V.I_ACTIVE] == 1
        vsi[V.I_AGE] = 0
        vsf[V.F_HALF2] = -1.0  # every body has moved too far: the list ends by motion at the next check
        vsf[V.F_PAIRS] = 1e4  # and no skin pays
        builds, direct = int(vsi[V.I_BUILDS]), int(vsi[V.I_DIRECT])
        sim.step()
        assert vsi[V.I_HOLD] > 0 and vsi[V.I_BUILDS] == builds
        for _ in range(3):
            sim.step()
        assert vsi[V.I_BUILDS] == builds and vsi[V.I_DIRECT] >= direct + 3 * sim.nsub


def test_the_engines_reordering_of_rows_is_not_read_as_motion():
    """The reorder by cell every RESORT_EVERY steps ends the list without a hold: a new list at once."""
    from lqa.engines import spheres as S
    text = ("world spheres { size 80 x 80; boundary walls; seed 2 }\n"
            f"type A {{ shape circle 0.5; diffusion 0.05 }}\nplace {2 * S.RESORT_FROM} A random\n")
    with SpheresEngine(load_text(text)) as sim:
        vsi = sim._vl[0]
        for _ in range(S.RESORT_EVERY - 5):
            sim.step()
        direct, builds = int(vsi[V.I_DIRECT]), int(vsi[V.I_BUILDS])
        for _ in range(8):  # across the reorder after step RESORT_EVERY
            sim.step()
            assert vsi[V.I_HOLD] == 0
        assert vsi[V.I_ACTIVE] == 1 and vsi[V.I_DIRECT] == direct and vsi[V.I_BUILDS] > builds
