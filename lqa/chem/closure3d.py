"""Closure as reachability: is a catalyst shut in by the bonded links around it? (2D and 3D)

The question of Varela's closure, asked of space rather than of the bond graph: a catalyst is
*enclosed* when a substrate starting at it cannot reach the box's edge. A substrate of radius
``r_s`` is a point (its centre) that must keep

- ``r_link + r_s`` from the centre of every bonded link (a ball round each link), and
- ``r_s`` from every bond, the segment between two bonded centres (a capsule round each bond).

The free space is a grid of cubic voxels (squares in 2D) of side at most ``r_s / 2``; a voxel is
blocked when its centre is in a ball or a capsule, and the free voxels reachable from the
catalyst's voxel are flood-filled (6 face neighbours in 3D, 4 in 2D). *Escape* is

- with walls: reaching a voxel of the grid's outer layer along any axis (the box's edge);
- with periodic sides: reaching a voxel whose unwrapped displacement from the catalyst is at
  least half the box along some axis (the fill follows the minimum image across the sides, so a
  region that winds round the box escapes; an enclosure larger than half the box counts as open).

In 2D a closed ring of bonds is a closed curve of capsules, so a catalyst inside a ring polygon
cannot escape and this agrees with the point-in-ring measure of :mod:`lqa.chem.observe`
(tested); it differs only where links that are not bonded to each other sit closer than a
substrate can pass between (a tangle of chains that shuts a catalyst in without a ring), which
this measure counts as enclosed, as a substrate would find it. The grid resolves gaps to one
voxel: a gap narrower than a substrate by less than a voxel may be seen open or shut.

>>> import numpy as np
>>> ring = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 9)[:-1]]) * 3.0
>>> bonds = np.array([[i, (i + 1) % 8] for i in range(8)])
>>> enclosed(ring, np.full(8, 0.4), bonds, np.array([[0.0, 0.0], [6.0, 0.0]]), 0.5, (16.0, 16.0)).tolist()
[True, False]
>>> enclosed(ring, np.full(8, 0.4), bonds[:-1], np.array([[0.0, 0.0]]), 0.5, (16.0, 16.0)).tolist()  # one bond gone
[False]
>>> enclosed(ring, np.full(8, 0.7), bonds[:-1], np.array([[0.0, 0.0]]), 0.5, (16.0, 16.0)).tolist()  # too narrow
[True]
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["enclosed", "voxel_spacing", "probe_radius"]

MAX_VOXELS = 16_000_000  # the grid is coarsened (never past r_s / 2... then refused) to stay under this


def probe_radius(model) -> float:
    """The substrate's radius: the smallest of the types that neither bond nor catalyse (S in Varela's
    chemistry), else the smallest of all.

    >>> from lqa import load_text
    >>> probe_radius(load_text("type S { shape circle 0.5 }\\ntype L { shape circle 0.9; valence 2 }\\n"))
    0.5
    """
    catalysts = set(model.catalysts)
    free = [t.shape.size for t in model.types if t.valence == 0 and t.name not in catalysts]
    return float(min(free or [t.shape.size for t in model.types] or [0.5]))


def voxel_spacing(r_s: float, box, limit: int = MAX_VOXELS) -> float:
    """The voxel side: r_s / 2, or as fine as ``limit`` voxels allow (a ValueError past r_s).

    >>> voxel_spacing(0.5, (10.0, 10.0, 10.0))
    0.25
    """
    h = r_s / 2
    cells = math.prod(max(1, math.ceil(L / h)) for L in box)
    if cells > limit:
        h *= (cells / limit) ** (1 / len(box))
        if h > r_s:
            raise ValueError(f"a box of {' x '.join(f'{L:g}' for L in box)} needs more than {limit} voxels "
                             f"to resolve a substrate of radius {r_s:g}")
    return h


@njit(cache=True)
def _block(grid, nvox, h, lo, pts, rad, bi, bj, r_s, box, periodic):
    """Mark the voxels whose centres lie within rad[m] of point m, or within r_s of a bond (``h``: the
    voxel side per axis, ``lo``: the box's lower corner)."""
    d = pts.shape[1]
    for m in range(pts.shape[0]):
        _mark_capsule(grid, nvox, h, lo, pts[m], pts[m], rad[m], box, periodic, d)
    seg = np.empty(d)
    for e in range(bi.size):
        a = pts[bi[e]]
        for x in range(d):
            dx = pts[bj[e], x] - a[x]
            if periodic:
                dx -= box[x] * np.rint(dx / box[x])
            seg[x] = a[x] + dx
        _mark_capsule(grid, nvox, h, lo, a, seg, r_s, box, periodic, d)


@njit(cache=True)
def _mark_capsule(grid, nvox, h, lo, a, b, r, box, periodic, d):
    """Voxels within r of the segment a-b (a ball when a == b), wrapped on periodic sides."""
    kmin = np.zeros(3, dtype=np.int64)
    kmax = np.zeros(3, dtype=np.int64)
    for x in range(d):
        low = min(a[x], b[x]) - r
        high = max(a[x], b[x]) + r
        kmin[x] = int(np.floor((low - lo[x]) / h[x] - 0.5))
        kmax[x] = int(np.ceil((high - lo[x]) / h[x] - 0.5))
        if not periodic:
            kmin[x] = max(kmin[x], 0)
            kmax[x] = min(kmax[x], nvox[x] - 1)
    ab = np.zeros(3)
    len2 = 0.0
    for x in range(d):
        ab[x] = b[x] - a[x]
        len2 += ab[x] * ab[x]
    r2 = r * r
    c = np.zeros(3)
    for i in range(kmin[0], kmax[0] + 1):
        for j in range(kmin[1], kmax[1] + 1):
            for k in range(kmin[2], kmax[2] + 1 if d == 3 else kmin[2] + 1):
                c[0] = lo[0] + (i + 0.5) * h[0]
                c[1] = lo[1] + (j + 0.5) * h[1]
                if d == 3:
                    c[2] = lo[2] + (k + 0.5) * h[2]
                u = 0.0
                if len2 > 0.0:
                    for x in range(d):
                        u += (c[x] - a[x]) * ab[x]
                    u = min(max(u / len2, 0.0), 1.0)
                q = 0.0
                for x in range(d):
                    y = c[x] - a[x] - u * ab[x]
                    q += y * y
                if q > r2:
                    continue
                ii, jj, kk = i, j, k if d == 3 else 0
                if periodic:
                    ii %= nvox[0]
                    jj %= nvox[1]
                    kk %= nvox[2]
                grid[ii, jj, kk] = 1


@njit(cache=True)
def _escapes(grid, nvox, seed, periodic, d, half):
    """Flood-fill free voxels from ``seed``; True when the fill reaches the edge (walls) or half a
    box from the seed (periodic: unwrapped voxel offsets, ``half`` voxels per axis)."""
    if grid[seed[0], seed[1], seed[2]] != 0:
        return False
    total = nvox[0] * nvox[1] * nvox[2]
    queue = np.empty((total, 3), dtype=np.int64)  # unwrapped voxel offsets from the seed
    queue[0, 0] = 0
    queue[0, 1] = 0
    queue[0, 2] = 0
    grid[seed[0], seed[1], seed[2]] = 2
    head, tail = 0, 1
    step = np.zeros(3, dtype=np.int64)
    while head < tail:
        o0, o1, o2 = queue[head, 0], queue[head, 1], queue[head, 2]
        head += 1
        for nb in range(2 * d):
            step[0] = step[1] = step[2] = 0
            step[nb // 2] = 1 if nb % 2 == 0 else -1
            u0, u1, u2 = o0 + step[0], o1 + step[1], o2 + step[2]
            i, j, k = seed[0] + u0, seed[1] + u1, seed[2] + u2
            if periodic:
                if abs(u0) >= half[0] or abs(u1) >= half[1] or (d == 3 and abs(u2) >= half[2]):
                    if grid[i % nvox[0], j % nvox[1], k % nvox[2]] != 1:
                        return True
                    continue
                i %= nvox[0]
                j %= nvox[1]
                k %= nvox[2]
            elif i < 0 or j < 0 or k < 0 or i >= nvox[0] or j >= nvox[1] or k >= nvox[2]:
                return True  # stepped past the outer layer: a free voxel of the edge was reached
            if grid[i, j, k] != 0:
                continue
            grid[i, j, k] = 2
            queue[tail, 0] = u0
            queue[tail, 1] = u1
            queue[tail, 2] = u2
            tail += 1
    return False


def enclosed(links: np.ndarray, link_radius: np.ndarray, bonds: np.ndarray, catalysts: np.ndarray, r_s: float,
             box, periodic: bool = False, spacing: float | None = None) -> np.ndarray:
    """For each catalyst centre: can a substrate of radius ``r_s`` not get from it to the box's edge?

    ``links`` (M, d) the centres of the bonded links, ``link_radius`` (M,) their radii, ``bonds``
    (E, 2) rows of ``links``; ``catalysts`` (C, d); ``box`` the lengths of the box centred on the
    origin (d = 2 or 3). ``periodic``: sides wrap (minimum image), escape is half a box away.
    """
    links = np.asarray(links, dtype=float)
    cats = np.asarray(catalysts, dtype=float)
    d = cats.shape[1] if cats.ndim == 2 else links.shape[1]
    out = np.zeros(len(cats), dtype=bool)
    if len(cats) == 0 or len(links) == 0:
        return out
    box = np.asarray(box, dtype=float)[:d]
    h = voxel_spacing(r_s, box) if spacing is None else float(spacing)
    nvox = np.ones(3, dtype=np.int64)
    nvox[:d] = np.maximum(1, np.ceil(box / h).astype(np.int64))
    hv = np.ones(3)
    hv[:d] = box / nvox[:d]  # at most h, and a whole number of voxels per side (the grid wraps exactly)
    lo = -box / 2
    base = np.zeros((int(nvox[0]), int(nvox[1]), int(nvox[2])), dtype=np.uint8)
    rad = np.asarray(link_radius, dtype=float) + r_s
    e = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    _block(base, nvox, hv, lo, links, rad, e[:, 0].copy(), e[:, 1].copy(), float(r_s), box, bool(periodic))
    half = np.ones(3, dtype=np.int64)
    half[:d] = np.maximum(1, np.ceil(nvox[:d] / 2).astype(np.int64))
    for c, x in enumerate(cats):
        seed = np.zeros(3, dtype=np.int64)
        seed[:d] = np.clip(np.floor((x - lo) / hv[:d]).astype(np.int64), 0, nvox[:d] - 1)
        grid = base.copy()
        if grid[tuple(seed)] != 0:  # the centre's voxel is blocked: start from a free voxel next to it
            free = _nearest_free(grid, seed, d)
            if free is None:
                out[c] = True
                continue
            seed = free
        out[c] = not _escapes(grid, nvox, seed, bool(periodic), d, half)
    return out


def _nearest_free(grid: np.ndarray, seed: np.ndarray, d: int, reach: int = 3):
    """A free voxel within ``reach`` voxels of ``seed`` (the nearest), or None."""
    best, best_d = None, math.inf
    rng = range(-reach, reach + 1)
    for di in rng:
        for dj in rng:
            for dk in (rng if d == 3 else (0,)):
                v = seed + np.array([di, dj, dk])
                if np.any(v < 0) or np.any(v >= np.array(grid.shape)):
                    continue
                if grid[tuple(v)] == 0 and di * di + dj * dj + dk * dk < best_d:
                    best, best_d = v, di * di + dj * dj + dk * dk
    return best
