"""The pair search of `world spheres` (lqa/engines/spheres_kernels.py) against a brute-force sum.

The cell kernels (`_forces2` in 2D, `_forces3` in 3D, the general loop where a periodic side has fewer
than three cells) must give each body the repulsion of every body within σ by the minimum image, and
the watched contacts of every pair within reach, whatever the box's shape; the one-thread half shell
and the threads' full stencil must agree to the last bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import make_engine
from lqa.engines import spheres_kernels as K


def _brute(pos, kind, uid, sig2, touch2, watched, box, periodic, stiffness):
    """Forces and sorted contact keys by every pair, the minimum image by rounding (O(n²))."""
    n = len(pos)
    force = np.zeros_like(pos)
    keys = []
    for i in range(n):
        d = pos[i] - pos
        if periodic:
            d -= box * np.rint(d / box)
        r2 = (d * d).sum(1)
        s2 = sig2[kind[i], kind]
        hit = (r2 < s2) & (np.arange(n) != i)
        rr = np.sqrt(r2[hit])
        k = stiffness[kind[i], kind[hit]]
        force[i] = ((k * (np.sqrt(s2[hit]) - rr) / rr)[:, None] * d[hit]).sum(0)
        near = (r2 < touch2[kind[i], kind]) & watched[kind[i], kind] & (uid > uid[i])
        keys += [(int(uid[i]) << 32) + int(u) for u in uid[near]]
    return force, np.array(sorted(keys), dtype=np.int64)


def _engine(dims, boundary, size, n_a, n_b):
    shape = "circle" if dims == 2 else "sphere"
    m = load_text(f"world spheres {{ dims {dims}; size {size}; boundary {boundary}; seed 5 }}\n"
                  f"type A {{ shape {shape} 0.5; diffusion 0.5 }}\ntype B {{ shape {shape} 0.7; diffusion 0.5 }}\n"
                  f"place {n_a} A random\nplace {n_b} B random\nA + B -> A + A @ 1\nA + A -> A + B @ 1\n")
    sim = make_engine(m)
    for _ in range(3):  # D = 0.5: a step moves a body 0.13 per axis, so some overlap (the repulsion is soft)
        sim.step()
    return sim


def test_the_kernels_name_the_code_they_call_into():
    """numba caches a kernel by its own file's content: SIBLINGS, the digest of spheres_bonds.py,
    spheres_obstacles.py and spheres_verlet.py, must be current, so that a change there changes this file
    and no kernel cached before it runs the old code (update it to K.sibling_digest())."""
    assert K.SIBLINGS == K.sibling_digest()


@pytest.mark.parametrize("dims,boundary,size,n_a,n_b", [
    (2, "walls", "60 x 50", 600, 300),
    (2, "periodic", "60 x 50", 600, 300),  # not square: the image shifts of the two axes differ
    (2, "periodic", "100 x 2.9", 110, 20),  # two cells across: the general loop
    (3, "walls", "16 x 13 x 11", 300, 100),
    (3, "periodic", "16 x 13 x 11", 300, 100),
    (3, "periodic", "30 x 25 x 2.5", 300, 100),  # two cells across: the general loop
])
def test_cell_forces_and_contacts_are_the_brute_force_sums(dims, boundary, size, n_a, n_b):
    """Forces equal to the brute force's within 1e-12 (the sums' order differs), the contacts the same set,
    and the half shell (one thread) equal to the full stencil (threads) to the bit, contacts in one order."""
    with _engine(dims, boundary, size, n_a, n_b) as sim:
        n = sim._n
        want_f, want_k = _brute(sim._pos[:n], sim._kind[:n], sim._uid[:n], sim._sig2, sim._touch2, sim._watched,
                                sim.box, sim.periodic, sim.stiffness)
        assert np.count_nonzero(want_f) > 20 and want_k.size > 3  # the case is not empty
        got = []
        for pairs in (K._pairs_s, K._pairs_p):
            force = np.full_like(sim._force, 7.0)  # the half shell zeroes what it adds to
            found, over, deepest = pairs(sim._pos, sim._kind, sim._uid, n, sim.box, sim.periodic, sim._nc,
                                         sim._sig2, sim._touch2, sim.stiffness, force, sim._watched, True, False,
                                         sim._keys, sim._kcap, sim._kcount, sim._deep, *sim._ws,
                                         *K.pair_list_workspace(sim._pos.shape[0], sim.dims, False))  # the cell search
            assert not over
            keys = sim._keys[:found].copy()
            np.testing.assert_allclose(force[:n], want_f, rtol=0, atol=1e-12)
            assert np.array_equal(np.sort(keys), want_k)
            got.append((force[:n].copy(), keys, deepest))
        (fa, ka, da), (fb, kb, db) = got
        assert np.array_equal(fa, fb) and np.array_equal(ka, kb) and da == db > 0.0


def test_the_3d_half_shell_visits_each_pair_once_from_its_lower_index():
    """Where a cell's 26 neighbours are distinct, one thread uses the half shell in 3D too (13 cells and
    the own cell's later bodies): the ranges it visits, over every cell, count each neighbouring pair of
    cells once."""
    nc = np.array([4, 5, 3])
    assert K._stencil_ok(nc, True) and K._stencil_ok(np.array([2, 5, 3]), False)
    assert not K._stencil_ok(np.array([2, 5, 3]), True)
    ncell = int(np.prod(nc))
    start = np.arange(ncell + 1, dtype=np.int32)  # one body per cell: body c is cell c
    g0, g1 = np.empty(18, dtype=np.int64), np.empty(18, dtype=np.int64)
    gx, gy, gz = np.empty(18), np.empty(18), np.empty(18)
    for periodic in (True, False):
        seen = np.zeros((ncell, ncell), dtype=np.int64)
        for c in range(ncell):
            cz, cy, cx = np.unravel_index(c, nc)
            for half in (True, False):
                ng = K._ranges3(cz, cy, cx, *nc, 1.0, 1.0, 1.0, periodic, half, start, g0, g1, gx, gy, gz)
                assert np.all(np.diff(g0[:ng]) > 0) and np.all(g1[:ng - 1] <= g0[1:ng])  # ascending, disjoint
                if half:
                    for g in range(ng):
                        for t in range(max(g0[g], c + 1), g1[g]):
                            seen[min(c, t), max(c, t)] += 1
        full = np.zeros_like(seen)  # the neighbouring pairs of cells, from their coordinates
        for a in range(ncell):
            for b in range(a + 1, ncell):
                d = np.abs(np.array(np.unravel_index(a, nc)) - np.array(np.unravel_index(b, nc)))
                if periodic:
                    d = np.minimum(d, nc - d)
                full[a, b] = int(np.all(d <= 1))
        assert np.array_equal(seen, full)


@pytest.mark.parametrize("seed", range(6))
def test_dead_rows_are_filled_by_the_last_living_ones(seed):
    """react()'s compaction (K._fill_dead_rows): the living rows are kept whole (every array of a row moves
    together), none is lost or doubled, only rows from the tail move (at most one per death), and a body
    that did not move keeps its row. Masks from none to all dead, runs of dead rows at either end."""
    rng = np.random.default_rng(seed)
    for m in (0, 1, 2, 7, 50):
        for p in (0.0, 0.1, 0.5, 0.9, 1.0):
            dead = rng.random(m + 3) < p
            dead[m:] = False  # rows past m are not in use
            if seed % 2 and m:
                dead[:min(3, m)] = True  # a run of holes at the start
            pos = rng.random((m + 3, 2)); vel = rng.random((m + 3, 2)); force = rng.random((m + 3, 2))
            image = rng.integers(-5, 5, (m + 3, 2)); kind = rng.integers(0, 3, m + 3).astype(np.int32)
            uid = np.arange(m + 3, dtype=np.int64) + 100
            anchors = rng.random((m + 3, 2))
            before = {int(uid[i]): (tuple(pos[i]), tuple(vel[i]), tuple(force[i]), tuple(image[i]), int(kind[i]),
                                    tuple(anchors[i])) for i in range(m) if not dead[i]}
            rows = {int(uid[i]): i for i in range(m)}
            left = K._fill_dead_rows(pos, vel, force, image, kind, uid, anchors, dead.copy(), m)
            assert left == len(before)
            after = {int(uid[i]): (tuple(pos[i]), tuple(vel[i]), tuple(force[i]), tuple(image[i]), int(kind[i]),
                                   tuple(anchors[i])) for i in range(left)}
            assert after == before
            moved = [u for u in after if rows[u] != list(uid[:left]).index(u)]
            assert len(moved) <= int(dead[:m].sum())
            assert all(rows[u] >= left for u in moved)  # only tail rows move, into holes below


@pytest.mark.parametrize("dims,boundary", [(2, "walls"), (2, "periodic"), (3, "walls"), (3, "periodic")])
def test_threads_run_the_half_shell_to_the_same_bits_and_conserve_momentum(dims, boundary):
    """Threads run the half shell in phases of chunks that write no row in common (a periodic box's first
    rows last, alone), summing in fixed point: forces, contacts and the deepest overlap equal to the bit
    to one thread's, over several chunks of 2048; each pair's two terms are exactly opposite, so the
    repulsion's integer sum over all bodies is zero to the unit."""
    n_a = 9000 if dims == 2 else 7000
    size = "200 x 180" if dims == 2 else "40 x 36 x 34"
    with _engine(dims, boundary, size, n_a, 2000) as sim:
        n = sim._n
        assert n > 4 * K.CHUNK
        got = []
        for pairs in (K._pairs_s, K._pairs_p):
            force = np.full_like(sim._force, 7.0)
            found, over, deepest = pairs(sim._pos, sim._kind, sim._uid, n, sim.box, sim.periodic, sim._nc,
                                         sim._sig2, sim._touch2, sim.stiffness, force, sim._watched, True, False,
                                         sim._keys, sim._kcap, sim._kcount, sim._deep, *sim._ws,
                                         *K.pair_list_workspace(sim._pos.shape[0], sim.dims, False))  # the cell search
            assert not over
            ifrc = sim._ws[-1]
            assert np.count_nonzero(ifrc[:n]) > n // 10 and not ifrc[:n].sum(axis=0).any()
            got.append((force[:n].copy(), sim._keys[:found].copy(), deepest))
        (fa, ka, da), (fb, kb, db) = got
        assert np.array_equal(fa, fb) and np.array_equal(ka, kb) and da == db > 0.0
        cell_of, start, order = sim._ws[0], sim._ws[1], sim._ws[2]
        colours, wrap = K._half_shell_phases(start, n, sim._nc, sim.periodic, cell_of, order)
        assert colours >= 2 and (wrap >= 1) == sim.periodic
        # no chunk outside the wrap writes a row `colours` chunks ahead: each body's half-shell ranges
        nc, box = sim._nc, sim.box
        g0, g1 = np.empty(18, dtype=np.int64), np.empty(18, dtype=np.int64)
        gx, gy, gz = np.empty(18), np.empty(18), np.empty(18)
        far = 0
        for c in np.unique(cell_of[order[wrap * K.CHUNK:n]]):
            if dims == 2:
                ng = K._ranges2(c // nc[1], c % nc[1], nc[0], nc[1], box[0], box[1], sim.periodic, True, start,
                                g0, g1, gx, gy)
            else:
                cz, cy, cx = np.unravel_index(c, nc)
                ng = K._ranges3(cz, cy, cx, *nc, *box, sim.periodic, True, start, g0, g1, gx, gy, gz)
            first = start[c]
            ends = [g1[g] - 1 for g in range(ng) if g1[g] > max(g0[g], first + 1)]
            if ends and first >= wrap * K.CHUNK:
                far = max(far, max(ends) // K.CHUNK - first // K.CHUNK)
        assert far < colours
