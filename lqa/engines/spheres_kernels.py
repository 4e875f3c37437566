"""The compiled kernels of ``world spheres`` (numba, cached on disk): motion, repulsion, contacts, noise.

One call of :func:`advance` runs a whole step of ``nsub`` sub-steps for every body and
returns the contacts that rules watch; nothing per body runs in Python. Per sub-step:

- the bodies are binned into square (cubic) cells at least one cut-off wide by a counting
  sort, and copied into cell order (positions, kinds, radii), so that neighbours lie
  close in memory;
- each body's neighbours are the bodies of the 3^d cells around its own, with the image
  shift of each cell across periodic sides; each pair is visited once (a half shell: the
  neighbours after it in cell order) and its force added to both rows, on one thread or on
  numba's threads in phases of chunks that write no row in common (:func:`_half_shell_phases`);
  the sums are in fixed point (:func:`_fixed_scale`), so their order does not matter and any
  thread count gives the same forces to the last bit (:func:`_forces2`, :func:`_forces3`; a
  periodic side of fewer than three cells takes the full stencil of :func:`_forces`);
- a soft harmonic repulsion F = K_ij (σ − r) n̂ acts between bodies closer than σ, the sum
  of their radii;
- the noise is drawn here, a ziggurat over splitmix64 keyed by the run's seed, the body's uid
  and the sub-step's number (so a body's noise does not depend on its row or its thread); the
  chemistry's draws come from a xoshiro256** stream: the same seed gives the same run on every
  machine.

Dynamics (docs/spheres.md): overdamped Euler–Maruyama, x' = x + μF dt + √(2D dt) ξ, with
mobility μ = 1/(mγ), exact for a free body at any dt; or Langevin BAOAB, whose O part
is the exact Ornstein–Uhlenbeck step v' = c₁v + c₂ξ, c₁ = e^(−γdt), c₂ = √((1 − c₁²) kT/m).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# Angle springs and obstacles (2D and 3D), and the pair lists: modules, read when advance compiles.
from lqa.engines import spheres_bonds as _bonds  # (the two import each other)
from lqa.engines import spheres_verlet as _verlet  # (the pair lists: a module, as _bonds is)

# numba's disk cache keys a function on its own file's content and does not see a change in another
# module, so a change to spheres_bonds.py, spheres_obstacles.py or spheres_verlet.py must come with one
# here: SIBLINGS is their digest (sibling_digest()), and a test asks that it be current, so that kernels
# cached before such a change are compiled again.
SIBLINGS = "0fa9b7e37aad7f89"


def sibling_digest() -> str:
    """The digest SIBLINGS must hold: sha256 of the modules these kernels call into, the first 16 hex digits."""
    import hashlib
    from pathlib import Path

    h = hashlib.sha256()
    for name in ("spheres_bonds.py", "spheres_obstacles.py", "spheres_verlet.py"):
        h.update((Path(__file__).parent / name).read_bytes())
    return h.hexdigest()[:16]


_U = np.uint64


# ---- random numbers: xoshiro256** (Blackman and Vigna 2018), seeded by splitmix64 -------------
@njit(cache=True)
def _rotl(x, k):
    return (x << _U(k)) | (x >> _U(64 - k))


@njit(cache=True)
def _next(s):
    """The next 64 random bits of state ``s`` (four uint64)."""
    result = _rotl(s[1] * _U(5), 7) * _U(9)
    t = s[1] << _U(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return result


@njit(cache=True)
def uniform(s):
    """A uniform number in [0, 1) from the top 53 bits."""
    return float(_next(s) >> _U(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def fill_normal(s, out):
    """Standard normal numbers into ``out`` (1-D) by Marsaglia's polar method: two per accepted pair of
    uniforms (4/π of the pairs are accepted), with no trigonometry."""
    n = out.size
    i = 0
    while i < n:
        u = 2.0 * uniform(s) - 1.0
        v = 2.0 * uniform(s) - 1.0
        q = u * u + v * v
        if q >= 1.0 or q == 0.0:
            continue
        f = np.sqrt(-2.0 * np.log(q) / q)
        out[i] = u * f
        if i + 1 < n:
            out[i + 1] = v * f
        i += 2


def seed_state(seed: int) -> np.ndarray:
    """Four uint64 of xoshiro state from a seed, by splitmix64 (never all zero)."""
    mask = (1 << 64) - 1
    x = (int(seed) * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019) & mask
    out = []
    for _ in range(4):
        x = (x + 0x9E3779B97F4A7C15) & mask
        z = x
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out.append(z ^ (z >> 31))
    return np.array(out, dtype=np.uint64)


# ---- counter-based normal numbers: the same noise for a body whatever thread moves it -----------------
_G = np.uint64(0x9E3779B97F4A7C15)  # the golden-ratio increment of splitmix64
_M_UID = np.uint64(0xD1B54A32D192ED03)  # odd: spreads body uids over the 64-bit counter space


@njit(cache=True, inline="always")
def separation(pos, i, j, box, periodic, out) -> float:
    """x_i − x_j of rows i and j (by the minimum image across periodic sides) into ``out``; returns its
    squared length. The bonds' and constraints' kernels share it."""
    s2 = 0.0
    for a in range(out.size):
        x = pos[i, a] - pos[j, a]
        if periodic:
            x -= box[a] * np.rint(x / box[a])
        out[a] = x
        s2 += x * x
    return s2


@njit(cache=True, inline="always")
def _note_contact(keys, base, found, kcap, order, uid, by_row, s, t):
    """Record the watched contact of sorted bodies s and t as one key, (smaller << 32) + larger, of their
    rows (``by_row``) or uids, while the buffer has room; return the count, which goes on past ``kcap``
    (the caller then grows the buffer and runs again)."""
    if by_row:
        u, v = np.int64(order[s]), np.int64(order[t])
    else:
        u, v = np.int64(uid[order[s]]), np.int64(uid[order[t]])
    if u > v:
        u, v = v, u
    if found < kcap:
        keys[base + found] = (u << 32) + v
    return found + 1


@njit(cache=True, inline="always")
def _mix(z):
    """splitmix64's finalizer (Stafford's variant 13): 64 well-mixed bits from a counter."""
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def _ziggurat_tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Marsaglia and Tsang's (2000) 128-layer ziggurat for the normal: thresholds, widths, densities."""
    m1 = 2147483648.0
    dn = tn = 3.442619855899
    vn = 9.91256303526217e-3
    kn, wn, fn = np.zeros(128, dtype=np.int64), np.zeros(128), np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0] = int(dn / q * m1)
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = int(dn / tn * m1)
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


_ZK, _ZW, _ZF = _ziggurat_tables()


@njit(cache=True, inline="always")
def _normal(z):
    """A standard normal number from the counter stream z, z + G, z + 2G, ...; returns (x, next z).

    The ziggurat: one hash gives a 32-bit signed value and, from other bits, one of 128 layers;
    98.8 % of draws are accepted by one comparison, the rest by the exact tail and wedge tests.
    """
    while True:
        h = _mix(z)
        z += _G
        j = np.int64(h >> np.uint64(32)) - 2147483648
        i = np.int64(h & np.uint64(127))
        if abs(j) < _ZK[i]:
            return j * _ZW[i], z
        x = j * _ZW[i]
        if i == 0:  # the tail beyond r = 3.4426 (Marsaglia's method)
            while True:
                h = _mix(z)
                z += _G
                u1 = (np.float64(h >> np.uint64(32)) + 1.0) * (1.0 / 4294967296.0)
                u2 = (np.float64(h & np.uint64(0xFFFFFFFF)) + 1.0) * (1.0 / 4294967296.0)
                x = -np.log(u1) * 0.2904764
                if -2.0 * np.log(u2) >= x * x:
                    break
            return (3.442620 + x) if j > 0 else (-3.442620 - x), z
        h = _mix(z)
        z += _G
        u = np.float64(h >> np.uint64(11)) * (1.0 / 9007199254740992.0)
        if _ZF[i] + u * (_ZF[i - 1] - _ZF[i]) < np.exp(-0.5 * x * x):
            return x, z


def stream_key(seed: int) -> np.uint64:
    """The run's 64-bit noise key from its seed (sub-step t's key is mix(key + t G))."""
    mask = (1 << 64) - 1
    z = (int(seed) * 0x9E3779B97F4A7C15 + 0x2545F4914F6CDD1D) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    return np.uint64(z ^ (z >> 31))


@njit(cache=True)
def normals(key, uid, tick, out):
    """The normal numbers the step draws for bodies ``uid`` at sub-step ``tick`` (``out``: (n, d)); for tests.

    >>> import numpy as np
    >>> a = np.zeros((3, 2)); b = np.zeros((3, 2))
    >>> normals(stream_key(1), np.array([5, 6, 7]), 4, a); normals(stream_key(1), np.array([7, 6, 5]), 4, b)
    >>> bool(np.array_equal(a, b[::-1]))   # a body's noise is its own, not its row's
    True
    """
    t = _mix(key + np.uint64(tick) * _G)
    for i in range(uid.size):
        z = np.uint64(uid[i]) * _M_UID + t
        for a in range(out.shape[1]):
            out[i, a], z = _normal(z)


# ---- cells -----------------------------------------------------------------------------------
CHUNK = 2048  # bodies per unit of parallel work: fixed, so contacts come out in one order for any thread count


def cell_grid(box: np.ndarray, cutoff: float, periodic: bool, bodies: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis, each at least ``cutoff`` wide, and (kept for the callers) an empty table.

    A body's neighbours are the bodies of the 3^d cells around its own; with bodies sorted by cell,
    cells in a row along the last axis hold consecutive bodies, so they are 3^(d-1) ranges (two
    where a periodic side wraps). A dilute box gets coarser cells, about three per body at most
    (at least 64): the cell starts are an array of that size.

    >>> nc, _ = cell_grid(np.array([10.0, 4.0]), 1.0, True, 40)
    >>> nc.tolist()
    [10, 4]
    """
    nc = np.maximum(1, np.floor(box / max(cutoff, 1e-12)).astype(np.int64))
    limit = min(16_000_000, max(64, 3 * int(bodies)))
    while int(np.prod(nc)) > limit and np.any(nc > 1):
        nc = np.maximum(1, (nc * 0.8).astype(np.int64))
    return nc, np.zeros((0, 0, 2), dtype=np.int64)


def pair_list_workspace(cap: int, dims: int, enabled: bool = True, old: tuple | None = None) -> tuple[np.ndarray, ...]:
    """The pair list's arrays for ``cap`` rows (:mod:`lqa.engines.spheres_verlet`): its state (int and
    float slots), each row's position at the build, the pairs' rows (room for 16 a chunk until the first
    build says what it needs: :func:`grow_pair_list`), each chunk's first pair and count. From ``old``
    (the arrays before the body arrays grew): its state, counts and room, without its list.

    >>> vsi, vsf, vref, vpi, vpj, voff, vcnt = pair_list_workspace(10, 2)
    >>> vref.shape, int(vsi[_verlet.I_ENABLED])
    ((10, 2), 1)
    """
    chunks = cap // CHUNK + 2
    if old is None:
        vsi, vsf = _verlet.new_state(enabled)
        return (vsi, vsf, np.zeros((cap, dims)), np.zeros(16 * chunks, dtype=np.int32),
                np.zeros(16 * chunks, dtype=np.int32), np.zeros(chunks + 1, dtype=np.int64),
                np.zeros(chunks, dtype=np.int64))
    vsi, vsf, _, vpi, vpj, _, ocnt = old
    vsi[_verlet.I_ACTIVE] = 0  # its rows may have moved: the next build starts afresh
    vsi[_verlet.I_LASTN] = -1
    vcnt = np.zeros(chunks, dtype=np.int64)
    vcnt[:min(chunks, ocnt.size)] = ocnt[:min(chunks, ocnt.size)]  # the chunks' room as before
    return vsi, vsf, np.zeros((cap, dims)), vpi, vpj, np.zeros(chunks + 1, dtype=np.int64), vcnt


def pair_list_stale(vl: tuple[np.ndarray, ...]) -> None:
    """End ``vl``'s list without reading anything into it: the engine reordered its rows (not a motion,
    which would tell the skin's choice that bodies moved far)."""
    vl[0][_verlet.I_ACTIVE] = 0


def grow_pair_list(vl: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """``vl`` with room for the pairs its last build needed (the same state), or ``vl`` if it has it."""
    vsi, vsf, vref, vpi, vpj, voff, vcnt = vl
    need = int(vsi[_verlet.I_NEED])
    if need <= vpi.size:
        return vl
    size = need + need // 8
    return vsi, vsf, vref, np.zeros(size, dtype=np.int32), np.zeros(size, dtype=np.int32), voff, vcnt


@njit(cache=True, inline="always")
def _cell(pos, i, box, nc):
    """The cell of row i (row-major, the last axis fastest)."""
    c = 0
    for a in range(pos.shape[1]):
        k = int((pos[i, a] / box[a] + 0.5) * nc[a])
        if k < 0:
            k = 0
        elif k >= nc[a]:
            k = nc[a] - 1
        c = c * nc[a] + k
    return c


# Each kernel below is a loop over rows lo..hi-1 (or chunk q of CHUNK bodies), run over all rows on one
# thread, or over chunks by a prange wrapper (``_par``) on numba's threads: the results are the same.
@njit(cache=True)
def _cells(pos, lo, hi, box, nc, cell_of):
    for i in range(lo, hi):
        cell_of[i] = _cell(pos, i, box, nc)


@njit(cache=True, parallel=True)
def _cells_par(pos, n, box, nc, cell_of):
    for q in prange((n + CHUNK - 1) // CHUNK):
        _cells(pos, q * CHUNK, min(n, (q + 1) * CHUNK), box, nc, cell_of)


@njit(cache=True)
def _sort(cell_of, n, start, order):
    """Counting sort of rows 0..n-1 by ``cell_of``: ``order[start[c]:start[c+1]]`` are cell c's rows, in
    row order. One array of starts, filled from the back (a stable sort)."""
    ncells = start.size - 1
    for c in range(ncells + 1):
        start[c] = 0
    for i in range(n):
        start[cell_of[i]] += 1
    for c in range(1, ncells):
        start[c] += start[c - 1]
    start[ncells] = n
    for i in range(n - 1, -1, -1):
        c = cell_of[i]
        start[c] -= 1
        order[start[c]] = i


@njit(cache=True)
def _gather(pos, kind, lo, hi, order, spos, skind):
    """Positions and kinds copied into cell order: a body's neighbours are then near in memory."""
    d = pos.shape[1]
    for s in range(lo, hi):
        i = order[s]
        for a in range(d):
            spos[s, a] = pos[i, a]
        skind[s] = kind[i]


@njit(cache=True, parallel=True)
def _gather_par(pos, kind, n, order, spos, skind):
    for q in prange((n + CHUNK - 1) // CHUNK):
        _gather(pos, kind, q * CHUNK, min(n, (q + 1) * CHUNK), order, spos, skind)


@njit(cache=True, inline="always")
def _stencil_ok(nc, periodic):
    """Whether the 3^d cells around any cell are 3^d distinct cells (at least three a side where the sides
    are periodic): then :func:`_forces2` and :func:`_forces3` visit each neighbour once, in ascending order."""
    if periodic:
        for a in range(nc.size):
            if nc[a] < 3:
                return False
    return True


@njit(cache=True, inline="always")
def _ranges2(cy, cx, ny, nx, by, bx, periodic, half, start, g0, g1, gx, gy):
    """The ranges of sorted bodies in the 3 x 3 cells around cell (cy, cx) with their images' shifts, in
    ascending order; returns how many. ``half``: not the row below where it does not wrap (its bodies
    are all lower)."""
    ng = 0
    for oy in range(-1, 2):
        if half and oy == -1 and cy > 0:
            continue
        yy = cy + oy
        sy = 0.0
        if yy < 0:
            if not periodic:
                continue
            yy += ny
            sy = -by
        elif yy >= ny:
            if not periodic:
                continue
            yy -= ny
            sy = by
        row = yy * nx
        if not periodic or 0 < cx < nx - 1:
            g0[ng], g1[ng] = start[row + (cx - 1 if cx > 0 else 0)], start[row + (cx + 1 if cx < nx - 1 else nx - 1) + 1]
            gx[ng], gy[ng] = 0.0, sy
            ng += 1
        elif cx == 0:
            g0[ng], g1[ng], gx[ng], gy[ng] = start[row + nx - 1], start[row + nx], -bx, sy
            g0[ng + 1], g1[ng + 1], gx[ng + 1], gy[ng + 1] = start[row], start[row + 2], 0.0, sy
            ng += 2
        else:
            g0[ng], g1[ng], gx[ng], gy[ng] = start[row + nx - 2], start[row + nx], 0.0, sy
            g0[ng + 1], g1[ng + 1], gx[ng + 1], gy[ng + 1] = start[row], start[row + 1], bx, sy
            ng += 2
    if periodic:  # a side may wrap: the ranges in ascending order of their bodies (insertion sort)
        for a in range(1, ng):
            b = a
            while b > 0 and g0[b - 1] > g0[b]:
                g0[b - 1], g0[b] = g0[b], g0[b - 1]
                g1[b - 1], g1[b] = g1[b], g1[b - 1]
                gx[b - 1], gx[b] = gx[b], gx[b - 1]
                gy[b - 1], gy[b] = gy[b], gy[b - 1]
                b -= 1
    return ng


@njit(cache=True)
def _forces2(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
             watched, want, by_row, keys, kcap, kcount, deep, half, cell_of):
    """:func:`_forces` in 2D with at least three cells a side where the sides are periodic: the 3 x 3
    cells around a body are three rows of consecutive cells (two ranges where a periodic side wraps),
    each with the shift of its image; one loop visits them (a loop per range, inlined, was 2.5x slower).

    The ranges are visited in the order of their first body, so a body's neighbours come in
    ascending sorted index and the contacts in one order. ``force`` is the fixed-point sum (int64,
    ``fscale`` units a force unit: :func:`_fixed_scale`). ``half``: each pair once, from its lower
    index, its term added to one row and subtracted from the other (``force`` zeroed before; other
    chunks may write this chunk's rows, never at the same time: :func:`_half_shell_phases`). The full
    stencil's term of the pair, seen from the other body, is the same bits negated (a − b = −(b − a),
    and truncation toward zero is odd), and integer sums do not depend on their order: both give the
    same forces to the last bit."""
    CH = CHUNK
    ny, nx = nc[0], nc[1]
    by, bx = box[0], box[1]
    found = 0
    deepest = 0.0
    base = q * kcap
    g0 = np.empty(6, dtype=np.int64)  # the ranges of bodies to visit, and their images' shifts
    g1 = np.empty(6, dtype=np.int64)
    gx = np.empty(6)
    gy = np.empty(6)
    ng = 0
    pc = cy = cx = -1
    for s in range(q * CH, min(n, (q + 1) * CH)):
        x0 = spos[s, 0]
        x1 = spos[s, 1]
        i = order[s]
        c = np.int64(cell_of[i])  # the cell it was sorted into; cells only grow along the sorted rows
        if c != pc:  # a new cell (the previous body's: the same ranges)
            if pc < 0:
                cy = c // nx
                cx = c - cy * nx
            else:
                cx += c - pc
                while cx >= nx:
                    cx -= nx
                    cy += 1
            ng = _ranges2(cy, cx, ny, nx, by, bx, periodic, half, start, g0, g1, gx, gy)
            pc = c
        ks = skind[s]
        if half:
            fx, fy = force[i, 0], force[i, 1]  # the lower neighbours' terms (fixed point)
        else:
            fx = fy = 0
        for g in range(ng):
            sx, sy = gy[g], gx[g]  # spos axis 0 is the rows of cells (gy), axis 1 along them (gx)
            t0 = g0[g]
            if half and t0 <= s:
                t0 = s + 1
            for t in range(t0, g1[g]):
                dx = x0 - spos[t, 0] - sx
                dy = x1 - spos[t, 1] - sy
                r2 = dx * dx + dy * dy
                if r2 >= cut2 or t == s:
                    continue
                kt = skind[t]
                s2 = sig2[ks, kt]
                if r2 < s2:
                    rr = np.sqrt(r2)
                    over = np.sqrt(s2) - rr
                    if over > deepest:
                        deepest = over
                    if rr > 0.0:
                        f = stiffness[ks, kt] * over / rr * fscale
                        qx = np.int64(f * dx)  # truncated: the pair's other term is exactly −q
                        qy = np.int64(f * dy)
                        fx += qx
                        fy += qy
                        if half:
                            j = order[t]
                            force[j, 0] -= qx
                            force[j, 1] -= qy
                if want and s < t and r2 < touch2[ks, kt] and watched[ks, kt]:
                    found = _note_contact(keys, base, found, kcap, order, uid, by_row, s, t)
        force[i, 0] = fx
        force[i, 1] = fy
    kcount[q] = found
    deep[q] = deepest


@njit(cache=True, inline="always")
def _ranges3(cz, cy, cx, nz, ny, nx, bz, by, bx, periodic, half, start, g0, g1, gx, gy, gz):
    """:func:`_ranges2` in 3D: the ranges of sorted bodies in the 3 x 3 x 3 cells around cell (cz, cy, cx),
    nine rows of three consecutive cells along the last axis (two ranges where it wraps), each with its
    image's shift, in ascending order; returns how many. ``half``: not the four rows before the own one
    where they do not wrap (their bodies are all lower): 13 of the 26 neighbour cells and the own one."""
    ng = 0
    wrapped = False
    for oz in range(-1, 2):
        if half and oz == -1 and cz > 0:
            continue
        zz = cz + oz
        sz = 0.0
        if zz < 0:
            if not periodic:
                continue
            zz += nz
            sz = -bz
            wrapped = True
        elif zz >= nz:
            if not periodic:
                continue
            zz -= nz
            sz = bz
            wrapped = True
        for oy in range(-1, 2):
            if half and oz == 0 and oy == -1 and cy > 0:
                continue
            yy = cy + oy
            sy = 0.0
            if yy < 0:
                if not periodic:
                    continue
                yy += ny
                sy = -by
                wrapped = True
            elif yy >= ny:
                if not periodic:
                    continue
                yy -= ny
                sy = by
                wrapped = True
            row = (zz * ny + yy) * nx
            if not periodic or 0 < cx < nx - 1:
                g0[ng], g1[ng] = start[row + (cx - 1 if cx > 0 else 0)], start[row + (cx + 1 if cx < nx - 1 else nx - 1) + 1]
                gx[ng], gy[ng], gz[ng] = 0.0, sy, sz
                ng += 1
            elif cx == 0:
                g0[ng], g1[ng], gx[ng], gy[ng], gz[ng] = start[row + nx - 1], start[row + nx], -bx, sy, sz
                g0[ng + 1], g1[ng + 1], gx[ng + 1], gy[ng + 1], gz[ng + 1] = start[row], start[row + 2], 0.0, sy, sz
                ng += 2
                wrapped = True
            else:
                g0[ng], g1[ng], gx[ng], gy[ng], gz[ng] = start[row + nx - 2], start[row + nx], 0.0, sy, sz
                g0[ng + 1], g1[ng + 1], gx[ng + 1], gy[ng + 1], gz[ng + 1] = start[row], start[row + 1], bx, sy, sz
                ng += 2
                wrapped = True
    if wrapped:  # a side wraps: the ranges in ascending order of their bodies (insertion sort)
        for a in range(1, ng):
            b = a
            while b > 0 and g0[b - 1] > g0[b]:
                g0[b - 1], g0[b] = g0[b], g0[b - 1]
                g1[b - 1], g1[b] = g1[b], g1[b - 1]
                gx[b - 1], gx[b] = gx[b], gx[b - 1]
                gy[b - 1], gy[b] = gy[b], gy[b - 1]
                gz[b - 1], gz[b] = gz[b], gz[b - 1]
                b -= 1
    return ng


@njit(cache=True)
def _forces3(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
             watched, want, by_row, keys, kcap, kcount, deep, half, cell_of):
    """:func:`_forces2` in 3D (at least three cells a side where the sides are periodic): the 27 cells
    around a body are nine rows of consecutive cells (:func:`_ranges3`), visited in ascending order of
    their bodies, so ``half`` and the full stencil give the same forces to the last bit and the same
    contacts in the same order, for the reason :func:`_forces2` gives."""
    CH = CHUNK
    nz, ny, nx = nc[0], nc[1], nc[2]
    bz, by, bx = box[0], box[1], box[2]
    found = 0
    deepest = 0.0
    base = q * kcap
    g0 = np.empty(18, dtype=np.int64)  # the ranges of bodies to visit, and their images' shifts
    g1 = np.empty(18, dtype=np.int64)
    gx = np.empty(18)
    gy = np.empty(18)
    gz = np.empty(18)
    ng = 0
    pc = cz = cy = cx = -1
    nyx = ny * nx
    for s in range(q * CH, min(n, (q + 1) * CH)):
        x0 = spos[s, 0]
        x1 = spos[s, 1]
        x2 = spos[s, 2]
        i = order[s]
        c = np.int64(cell_of[i])  # the cell it was sorted into; cells only grow along the sorted rows
        if c != pc:  # a new cell (the previous body's: the same ranges)
            if pc >= 0 and cx + (c - pc) < nx:  # along the same row of cells: no division
                cx += c - pc
            else:
                cz = c // nyx
                r = c - cz * nyx
                cy = r // nx
                cx = r - cy * nx
            ng = _ranges3(cz, cy, cx, nz, ny, nx, bz, by, bx, periodic, half, start, g0, g1, gx, gy, gz)
            pc = c
        ks = skind[s]
        if half:
            fx, fy, fz = force[i, 0], force[i, 1], force[i, 2]  # the lower neighbours' terms (fixed point)
        else:
            fx = fy = fz = 0
        for g in range(ng):
            sx, sy, sz = gz[g], gy[g], gx[g]  # box order: axis 0, 1, 2 = z, y, x of the cells
            t0 = g0[g]
            if half and t0 <= s:
                t0 = s + 1
            for t in range(t0, g1[g]):
                dx = x0 - spos[t, 0] - sx
                dy = x1 - spos[t, 1] - sy
                dz = x2 - spos[t, 2] - sz
                r2 = dx * dx + dy * dy + dz * dz
                if r2 >= cut2 or t == s:
                    continue
                kt = skind[t]
                s2 = sig2[ks, kt]
                if r2 < s2:
                    rr = np.sqrt(r2)
                    over = np.sqrt(s2) - rr
                    if over > deepest:
                        deepest = over
                    if rr > 0.0:
                        f = stiffness[ks, kt] * over / rr * fscale
                        qx = np.int64(f * dx)  # truncated: the pair's other term is exactly −q
                        qy = np.int64(f * dy)
                        qz = np.int64(f * dz)
                        fx += qx
                        fy += qy
                        fz += qz
                        if half:
                            j = order[t]
                            force[j, 0] -= qx
                            force[j, 1] -= qy
                            force[j, 2] -= qz
                if want and s < t and r2 < touch2[ks, kt] and watched[ks, kt]:
                    found = _note_contact(keys, base, found, kcap, order, uid, by_row, s, t)
        force[i, 0] = fx
        force[i, 1] = fy
        force[i, 2] = fz
    kcount[q] = found
    deep[q] = deepest


@njit(cache=True)
def _forces(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
            watched, want, by_row, keys, kcap, kcount, deep, half, cell_of):
    """Repulsion on every body from its neighbours, in fixed point into ``force`` (int64, ``fscale`` units
    a force unit), the deepest overlap and, if ``want``, the watched contacts' keys: for the bodies of
    chunk q.

    ``half``: each pair once (:func:`_forces2`, :func:`_forces3`), else each body sums its own row; the
    forces are the same to the last bit. Where a periodic side has fewer than three cells
    (``_stencil_ok`` false) the general loop below runs, on the full stencil only, each neighbour's
    image the nearest one there.

    Bodies repel closer than σ (``sig2``, per pair of kinds); a contact is a pair of watched kinds
    closer than ``touch2`` (the reach plus the radius, or a rule's ``within``), keyed
    min * 2^32 + max of the two uids (rows if ``by_row``). Chunk q of ``CHUNK`` bodies writes its keys
    at ``keys[q * kcap:]`` and their count, even past ``kcap``, into ``kcount[q]``.
    """
    d = spos.shape[1]
    if _stencil_ok(nc, periodic):
        if d == 2:
            _forces2(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
                     watched, want, by_row, keys, kcap, kcount, deep, half, cell_of)
        else:
            _forces3(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
                     watched, want, by_row, keys, kcap, kcount, deep, half, cell_of)
        return
    la = d - 1  # the last axis: cells along it hold consecutive bodies
    rows_k = np.empty(3, dtype=np.int64)  # (cell offset, wraps) of the neighbour rows
    rows_s = np.empty((9, 3))
    rows_c = np.empty(9, dtype=np.int64)
    rng_lo = np.empty(3, dtype=np.int64)
    rng_hi = np.empty(3, dtype=np.int64)
    rng_sh = np.empty(3)
    cell = np.empty(3, dtype=np.int64)
    found = 0
    deepest = 0.0
    base = q * kcap
    for s in range(q * CHUNK, min(n, (q + 1) * CHUNK)):
        for a in range(d):
            k = int((spos[s, a] / box[a] + 0.5) * nc[a])
            cell[a] = 0 if k < 0 else (nc[a] - 1 if k >= nc[a] else k)
        # the rows of cells around (every axis but the last): up to 3^(d-1), each with its image shift
        nrow = 1
        rows_c[0] = 0
        for a in range(la):
            rows_s[0, a] = 0.0
        for a in range(la):
            m = 0
            small = periodic and nc[a] < 3
            if small:  # every cell of this axis once; its image by the nearest one
                for k in range(nc[a]):
                    rows_k[m] = k
                    m += 1
            else:
                for o in range(-1, 2):
                    k = cell[a] + o
                    if 0 <= k < nc[a] or periodic:
                        rows_k[m] = k
                        m += 1
            for r in range(nrow - 1, -1, -1):  # expand each row found so far by this axis's m choices
                for j in range(m - 1, -1, -1):
                    k = rows_k[j]
                    sh = np.nan if small else 0.0
                    if k < 0:
                        k += nc[a]
                        sh = -box[a]
                    elif k >= nc[a]:
                        k -= nc[a]
                        sh = box[a]
                    w = r * m + j
                    rows_c[w] = rows_c[r] * nc[a] + k
                    for b in range(a):
                        rows_s[w, b] = rows_s[r, b]
                    rows_s[w, a] = sh
            nrow *= m
        # the ranges along the last axis: [k0, k1] of cells, with the shift of their images
        nr = 0
        if periodic and nc[la] < 3:
            rng_lo[0], rng_hi[0], rng_sh[0] = 0, nc[la] - 1, np.nan  # nan: the nearest image
            nr = 1
        elif not periodic or (0 < cell[la] < nc[la] - 1):
            rng_lo[0], rng_hi[0], rng_sh[0] = max(cell[la] - 1, 0), min(cell[la] + 1, nc[la] - 1), 0.0
            nr = 1
        elif cell[la] == 0:
            rng_lo[0], rng_hi[0], rng_sh[0] = nc[la] - 1, nc[la] - 1, -box[la]
            rng_lo[1], rng_hi[1], rng_sh[1] = 0, 1, 0.0
            nr = 2
        else:
            rng_lo[0], rng_hi[0], rng_sh[0] = nc[la] - 2, nc[la] - 1, 0.0
            rng_lo[1], rng_hi[1], rng_sh[1] = 0, 0, box[la]
            nr = 2
        ks = skind[s]
        x0 = spos[s, 0]
        x1 = spos[s, 1]
        x2 = spos[s, 2] if d == 3 else 0.0
        fx = fy = fz = 0
        for r in range(nrow):
            for g in range(nr):
                c0 = rows_c[r] * nc[la] + rng_lo[g]
                c1 = rows_c[r] * nc[la] + rng_hi[g]
                # the image of the neighbours: where they lie, seen from s (the shift of their cell)
                s0 = rows_s[r, 0] if la > 0 else rng_sh[g]
                s1 = (rows_s[r, 1] if la > 1 else rng_sh[g]) if d > 1 else 0.0
                s2 = rng_sh[g] if d == 3 else 0.0
                nearest = periodic and (np.isnan(s0) or np.isnan(s1) or np.isnan(s2))
                for t in range(start[c0], start[c1 + 1]):
                    if t == s:
                        continue
                    if not nearest:
                        dx = x0 - spos[t, 0] - s0
                        dy = x1 - spos[t, 1] - s1
                        dz = (x2 - spos[t, 2] - s2) if d == 3 else 0.0
                    else:
                        dx = x0 - spos[t, 0]
                        dy = x1 - spos[t, 1]
                        dz = (x2 - spos[t, 2]) if d == 3 else 0.0
                        dx -= box[0] * np.rint(dx / box[0])
                        dy -= box[1] * np.rint(dy / box[1])
                        if d == 3:
                            dz -= box[2] * np.rint(dz / box[2])
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= cut2:
                        continue
                    kt = skind[t]
                    s2q = sig2[ks, kt]
                    if r2 < s2q:
                        rr = np.sqrt(r2)
                        over = np.sqrt(s2q) - rr
                        if over > deepest:
                            deepest = over
                        if rr > 0.0:
                            f = stiffness[ks, kt] * over / rr * fscale
                            fx += np.int64(f * dx)
                            fy += np.int64(f * dy)
                            fz += np.int64(f * dz)
                    if want and s < t and r2 < touch2[ks, kt] and watched[ks, kt]:
                        found = _note_contact(keys, base, found, kcap, order, uid, by_row, s, t)
        i = order[s]
        force[i, 0] = fx
        force[i, 1] = fy
        if d == 3:
            force[i, 2] = fz
    kcount[q] = found
    deep[q] = deepest


@njit(cache=True, parallel=True)
def _forces_par(spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
                watched, want, by_row, keys, kcap, kcount, deep, cell_of):
    """The full stencil on numba's threads (where the half shell cannot run: a periodic side of fewer than
    three cells): each body sums its own row."""
    for q in prange((n + CHUNK - 1) // CHUNK):
        _forces(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, force,
                watched, want, by_row, keys, kcap, kcount, deep, False, cell_of)


@njit(cache=True, parallel=True)
def _forces_phase(qs, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale,
                  force, watched, want, by_row, keys, kcap, kcount, deep, cell_of):
    """The half shell of the chunks ``qs`` on numba's threads: no two of them write one row."""
    for k in prange(qs.size):
        _forces(qs[k], spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale,
                force, watched, want, by_row, keys, kcap, kcount, deep, True, cell_of)


@njit(cache=True)
def _half_shell_phases(start, n, nc, periodic, cell_of, order):
    """How the threads run the half shell: (colours, wrap). A chunk's half shell writes its own rows and
    rows ahead of it, at most two rows of cells (2D) or layers (3D) and a cell further (``reach`` chunks:
    from each chunk's last cell); chunks ``colours`` apart never write one row, so each colour's chunks
    run at once. The first ``wrap`` chunks hold bodies of the first row (layer) of a periodic box, whose
    half shell reaches across the side into the last ones: they run last, on one thread.

    The sums are in fixed point (:func:`_fixed_scale`), so the order in which chunks add to a row does
    not change a bit of it: any thread count gives the one thread's forces."""
    d = nc.size
    ncells = start.size - 1
    stride = nc[d - 1] if d == 2 else nc[1] * nc[2]  # cells in a row (2D) or a layer (3D)
    span = 2 * stride + 2
    nch = (n + CHUNK - 1) // CHUNK
    reach = 0
    for q in range(nch):
        last = min(n, (q + 1) * CHUNK) - 1
        c = np.int64(cell_of[order[last]])
        far = start[min(c + span + 1, ncells)] - 1  # the furthest sorted body its half shell can write
        reach = max(reach, far // CHUNK - q)
    wrap = (start[min(stride, ncells)] + CHUNK - 1) // CHUNK if periodic else 0
    return reach + 1, min(wrap, nch)


FORCE_HEADROOM = 1024.0  # full-overlap pair forces a body's repulsion may sum to before the fixed point overflows


@njit(cache=True)
def _fixed_scale(stiffness, sig2):
    """Units per force unit of the repulsion's fixed-point sums: 2^62 over FORCE_HEADROOM times the largest
    pair force, K_ij σ_ij (|K (σ − r) d/r| ≤ K σ), so no sum can overflow an int64.

    Integer addition is associative: a body's force is the same bits whatever the order its terms arrive
    in, so one thread's half shell, threads writing other rows' terms, and the full stencil agree exactly,
    and a pair's two terms are exactly opposite (q and −q: momentum is conserved to the bit). The
    resolution is K σ · FORCE_HEADROOM / 2^62, about 2·10^-16 of K σ, below a double's rounding of a
    typical force (K σ / 14).
    """
    fmax = 0.0
    for a in range(sig2.shape[0]):
        for b in range(sig2.shape[1]):
            fmax = max(fmax, stiffness[a, b] * np.sqrt(sig2[a, b]))
    if fmax <= 0.0:
        return 1.0
    return 4.611686018427388e18 / (FORCE_HEADROOM * fmax)


@njit(cache=True)
def _to_float(force, ifrc, lo, hi, inv, zero=False):
    """The fixed-point sums of rows lo..hi-1 as forces; ``zero``: each sum then set to 0."""
    for i in range(lo, hi):
        for a in range(force.shape[1]):
            force[i, a] = ifrc[i, a] * inv
            if zero:
                ifrc[i, a] = 0


@njit(cache=True, parallel=True)
def _to_float_par(force, ifrc, n, inv, zero=False):
    for q in prange((n + CHUNK - 1) // CHUNK):
        _to_float(force, ifrc, q * CHUNK, min(n, (q + 1) * CHUNK), inv, zero)


@njit(cache=True)
def _zero(ifrc, lo, hi):
    for i in range(lo, hi):
        for a in range(ifrc.shape[1]):
            ifrc[i, a] = 0


@njit(cache=True, parallel=True)
def _zero_par(ifrc, n):
    for q in prange((n + CHUNK - 1) // CHUNK):
        _zero(ifrc, q * CHUNK, min(n, (q + 1) * CHUNK))


@njit(cache=True)
def _collect(n, keys, kcap, kcount, deep):
    """The chunks' keys packed in chunk order; returns (contacts, whether a chunk overflowed, deepest)."""
    nch = (n + CHUNK - 1) // CHUNK
    found = 0
    over = False
    deepest = 0.0
    for q in range(nch):
        m = kcount[q]
        if m > kcap:
            over = True
            m = kcap
        if not over:
            for j in range(m):
                keys[found + j] = keys[q * kcap + j]
        found += kcount[q]
        deepest = max(deepest, deep[q])
    return found, over, deepest


@njit(cache=True)
def _pairs_s(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched, want, by_row,
             keys, kcap, kcount, deep, cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt):
    """The forces and contacts at the positions as they are, on this thread: from the pair list while it
    holds (:mod:`lqa.engines.spheres_verlet`, the same forces to the bit), else by the cell search: sort by
    cell, gather, and :func:`_forces`. :func:`_pairs_p` is the same on numba's threads; they are two
    functions, not a flag, so that a run on one thread never compiles the parallel kernels (they cost most
    of the compile)."""
    cut2 = _cutoff2(sig2, touch2)
    if vsi[_verlet.I_ENABLED] == 1 and (
            _verlet.check_s(pos, n, box, periodic, vref, vsi, vsf, cut2)
            or _verlet.build_s(pos, kind, n, box, periodic, cut2, cell_of, start, order, spos, skind, vsi, vsf,
                               vref, vpi, vpj, voff, vcnt)):
        fscale = _fixed_scale(stiffness, sig2)
        if vsi[_verlet.I_ZEROED] == 0:  # after the cell search: once, every row (those past n too)
            _zero(ifrc, 0, ifrc.shape[0])
        _verlet.forces_s(pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, ifrc, watched,
                         want and watched.shape[0] > 0, by_row, keys, kcap, kcount, deep, vsi, vpi, vpj, voff, vcnt)
        _to_float(force, ifrc, 0, n, 1.0 / fscale, True)  # and zeroed for the next sub-step: a pass saved
        vsi[_verlet.I_ZEROED] = 1
        return _collect(n, keys, kcap, kcount, deep)
    vsi[_verlet.I_DIRECT] += 1
    vsi[_verlet.I_ZEROED] = 0
    _cells(pos, 0, n, box, nc, cell_of)
    _sort(cell_of, n, start, order)
    _gather(pos, kind, 0, n, order, spos, skind)
    want = want and watched.shape[0] > 0
    fscale = _fixed_scale(stiffness, sig2)
    # the half shell (each pair once; the same forces to the bit as the threads': fixed-point sums)
    half = _stencil_ok(nc, periodic)
    if half:
        _zero(ifrc, 0, n)
    for q in range((n + CHUNK - 1) // CHUNK):
        _forces(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, ifrc,
                watched, want, by_row, keys, kcap, kcount, deep, half, cell_of)
    _to_float(force, ifrc, 0, n, 1.0 / fscale)
    return _collect(n, keys, kcap, kcount, deep)


@njit(cache=True)
def _pairs_p(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched, want, by_row,
             keys, kcap, kcount, deep, cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt):
    """:func:`_pairs_s` on numba's threads (the same results)."""
    cut2 = _cutoff2(sig2, touch2)
    if vsi[_verlet.I_ENABLED] == 1 and (
            _verlet.check_p(pos, n, box, periodic, vref, vsi, vsf, cut2)
            or _verlet.build_p(pos, kind, n, box, periodic, cut2, cell_of, start, order, spos, skind, vsi, vsf,
                               vref, vpi, vpj, voff, vcnt)):
        fscale = _fixed_scale(stiffness, sig2)
        if vsi[_verlet.I_ZEROED] == 0:
            _zero_par(ifrc, ifrc.shape[0])
        _verlet.forces_p(pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, ifrc, watched,
                         want and watched.shape[0] > 0, by_row, keys, kcap, kcount, deep, vsi, vpi, vpj, voff, vcnt)
        _to_float_par(force, ifrc, n, 1.0 / fscale, True)
        vsi[_verlet.I_ZEROED] = 1
        return _collect(n, keys, kcap, kcount, deep)
    vsi[_verlet.I_DIRECT] += 1
    vsi[_verlet.I_ZEROED] = 0
    _cells_par(pos, n, box, nc, cell_of)
    _sort(cell_of, n, start, order)
    _gather_par(pos, kind, n, order, spos, skind)
    want = want and watched.shape[0] > 0
    fscale = _fixed_scale(stiffness, sig2)
    if _stencil_ok(nc, periodic):  # the half shell, in phases of chunks that write no row in common
        _zero_par(ifrc, n)
        colours, wrap = _half_shell_phases(start, n, nc, periodic, cell_of, order)
        nch = (n + CHUNK - 1) // CHUNK
        for c in range(colours):
            qs = np.arange(wrap + (c - wrap) % colours, nch, colours)
            _forces_phase(qs, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness,
                          fscale, ifrc, watched, want, by_row, keys, kcap, kcount, deep, cell_of)
        for q in range(wrap):
            _forces(q, spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale,
                    ifrc, watched, want, by_row, keys, kcap, kcount, deep, True, cell_of)
    else:
        _forces_par(spos, skind, order, uid, start, n, nc, box, periodic, sig2, touch2, cut2, stiffness, fscale, ifrc,
                    watched, want, by_row, keys, kcap, kcount, deep, cell_of)
    _to_float_par(force, ifrc, n, 1.0 / fscale)
    return _collect(n, keys, kcap, kcount, deep)


@njit(cache=True)
def _cutoff2(sig2, touch2):
    """The squared cut-off of the pair search: the largest contact or repulsion distance of any pair."""
    cut2 = 0.0
    for a in range(touch2.shape[0]):
        for b in range(touch2.shape[1]):
            cut2 = max(cut2, touch2[a, b], sig2[a, b])
    return cut2


@njit(cache=True)
def sort_by_cell(pos, vel, force, image, kind, uid, n, box, nc, cell_of, start, order):
    """Reorder rows 0..n-1 of every body array by cell, in place; returns the old row of each new row.

    Done every few dozen steps, it keeps the bodies that are near in space near in memory, so the
    per-sub-step copy into cell order reads almost sequentially.
    """
    _cells(pos, 0, n, box, nc, cell_of)
    _sort(cell_of, n, start, order)
    perm = order[:n].copy()
    for arr in (pos, vel, force):
        tmp = arr[:n].copy()
        for r in range(n):
            arr[r] = tmp[perm[r]]
    tmp_i = image[:n].copy()
    for r in range(n):
        image[r] = tmp_i[perm[r]]
    for arr in (kind, uid):
        tmp1 = arr[:n].copy()
        for r in range(n):
            arr[r] = tmp1[perm[r]]
    return perm


@njit(cache=True, inline="always")
def _bound(x, v, L, periodic, r):
    """A coordinate x (and its velocity v) after a move along an axis of length L: wrapped across a
    periodic side (and the images crossed, w), or reflected off the wall a radius r in, v with it.
    Returns (x, v, w). Scalars only: an inlined helper that takes arrays pays numba's reference counts
    at each call."""
    half = 0.5 * L
    w = 0.0
    if periodic:
        if x >= half or x < -half:
            w = np.floor((x + half) / L)
            x -= w * L
            if x >= half:  # rounding
                x -= L
                w += 1.0
    else:
        lim = half - r
        if lim < 0.0:
            lim = 0.0
        if x > lim:
            x = 2.0 * lim - x
            v = -v
        elif x < -lim:
            x = -2.0 * lim - x
            v = -v
        if x > lim:
            x = lim
        elif x < -lim:
            x = -lim
    return x, v, w


@njit(cache=True)
def _move(pos, vel, force, image, kind, uid, lo, hi, radius, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
          langevin, h, key):
    """One sub-step's motion of every row, with the walls or periodic sides; the noise is the body's own.

    Brownian: x += μ F h + √(2 D h) ξ. Langevin (BAOAB, the closing half-kick is :func:`_kick`):
    v += F/m h/2; x += v h/2; v = c₁ v + c₂ ξ; x += v h/2. Walls reflect the centre off the plane a
    radius inside (and the velocity with it); periodic sides wrap and count images (:func:`_bound`).
    The per-kind values are read once a body and the axes run to a fixed count (1.4x cheaper in 2D
    than a loop over a run-time count reading them at each axis).
    """
    axes = 3 if pos.shape[1] == 3 else 2
    for i in range(lo, hi):
        k = kind[i]
        z = np.uint64(uid[i]) * _M_UID + key
        r = radius[k]
        if langevin:
            kick = 0.5 * h * inv_mass[k]
            for a in range(axes):
                xi, z = _normal(z)
                v = vel[i, a] + kick * force[i, a]
                x = pos[i, a] + 0.5 * h * v
                v = c1[k] * v + c2[k] * xi
                x += 0.5 * h * v
                pos[i, a], vel[i, a], w = _bound(x, v, box[a], periodic, r)
                if periodic:
                    image[i, a] += int(w)
        else:
            mu = mobility[k]
            amp = noise_amp[k]
            for a in range(axes):
                xi, z = _normal(z)
                pos[i, a], _, w = _bound(pos[i, a] + mu * force[i, a] * h + amp * xi, 0.0, box[a], periodic, r)
                if periodic:
                    image[i, a] += int(w)


@njit(cache=True, parallel=True)
def _move_par(pos, vel, force, image, kind, uid, n, radius, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
              langevin, h, key):
    for q in prange((n + CHUNK - 1) // CHUNK):
        _move(pos, vel, force, image, kind, uid, q * CHUNK, min(n, (q + 1) * CHUNK), radius, mobility, noise_amp,
              inv_mass, c1, c2, box, periodic, langevin, h, key)


@njit(cache=True)
def _kick(vel, force, kind, n, inv_mass, h):
    """Langevin's closing half-kick, v += F/m h/2, with the forces at the new positions."""
    d = vel.shape[1]
    for i in range(n):
        k = kind[i]
        for a in range(d):
            vel[i, a] += 0.5 * h * inv_mass[k] * force[i, a]


@njit(cache=True)
def _bond_forces(pos, force, bi, bj, rest, kb, box, periodic):
    """Harmonic springs along bonds (rows bi[m], bj[m]): F = −k (r − rest) r̂, by the minimum image."""
    d = pos.shape[1]
    for m in range(bi.size):
        i, j = bi[m], bj[m]
        dx = np.empty(d)
        r = np.sqrt(separation(pos, i, j, box, periodic, dx))
        if r <= 0.0:
            continue
        f = -kb[m] * (r - rest[m]) / r
        for a in range(d):
            force[i, a] += f * dx[a]
            force[j, a] -= f * dx[a]


@njit(cache=True)
def _advance_s(pos, vel, force, image, kind, uid, n, radius, sig2, touch2, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
            langevin, nsub, dt_sub, stiffness, nc, watched, keys, kcap, kcount, deep, fresh, key, tick,
            cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt, bi, bj, rest, kb, triples, tpar, obs, poly, anchor, tether, gforce,
            ci, cj, clo, chi, cold, cstat, by_row):
    """:func:`advance` on this thread."""
    found, over, deepest = 0, False, 0.0
    if fresh:
        _pairs_s(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched, False, by_row,
               keys, kcap, kcount, deep, cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
        _bonds.more_forces(pos, force, kind, radius, n, box, periodic, stiffness, triples, tpar, obs, poly, anchor,
                           tether, gforce)
    for step in range(nsub):
        k = _mix(key + np.uint64(tick + step) * _G)
        if ci.size:  # pin and slide bonds: SHAKE's directions before the move (spheres_bonds.constrain_positions)
            _bonds.bond_directions(pos, ci, cj, box, periodic, cold)
        _move(pos, vel, force, image, kind, uid, 0, n, radius, mobility, noise_amp, inv_mass, c1, c2, box,
              periodic, langevin, dt_sub, k)
        if ci.size:
            _bonds.constrain_positions(pos, vel, image, kind, radius, ci, cj, clo, chi, cold,
                                       inv_mass if langevin else mobility, box, periodic, langevin, dt_sub, cstat)
        found, over, deepest = _pairs_s(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched,
                                      step == nsub - 1, by_row, keys, kcap, kcount, deep, cell_of, start, order,
                                      spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
        _bonds.more_forces(pos, force, kind, radius, n, box, periodic, stiffness, triples, tpar, obs, poly, anchor,
                           tether, gforce)
        if langevin:
            _kick(vel, force, kind, n, inv_mass, dt_sub)
            if ci.size:
                _bonds.constrain_velocities(vel, pos, kind, ci, cj, clo, chi, inv_mass, box, periodic)
    return found, over, deepest


@njit(cache=True)
def _advance_p(pos, vel, force, image, kind, uid, n, radius, sig2, touch2, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
            langevin, nsub, dt_sub, stiffness, nc, watched, keys, kcap, kcount, deep, fresh, key, tick,
            cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt, bi, bj, rest, kb, triples, tpar, obs, poly, anchor, tether, gforce,
            ci, cj, clo, chi, cold, cstat, by_row):
    """:func:`advance` on numba's threads."""
    found, over, deepest = 0, False, 0.0
    if fresh:
        _pairs_p(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched, False, by_row,
               keys, kcap, kcount, deep, cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
        _bonds.more_forces(pos, force, kind, radius, n, box, periodic, stiffness, triples, tpar, obs, poly, anchor,
                           tether, gforce)
    for step in range(nsub):
        k = _mix(key + np.uint64(tick + step) * _G)
        if ci.size:  # pin and slide bonds: SHAKE's directions before the move (spheres_bonds.constrain_positions)
            _bonds.bond_directions(pos, ci, cj, box, periodic, cold)
        _move_par(pos, vel, force, image, kind, uid, n, radius, mobility, noise_amp, inv_mass, c1, c2, box,
                  periodic, langevin, dt_sub, k)
        if ci.size:
            _bonds.constrain_positions(pos, vel, image, kind, radius, ci, cj, clo, chi, cold,
                                       inv_mass if langevin else mobility, box, periodic, langevin, dt_sub, cstat)
        found, over, deepest = _pairs_p(pos, kind, uid, n, box, periodic, nc, sig2, touch2, stiffness, force, watched,
                                      step == nsub - 1, by_row, keys, kcap, kcount, deep, cell_of, start, order,
                                      spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
        _bonds.more_forces(pos, force, kind, radius, n, box, periodic, stiffness, triples, tpar, obs, poly, anchor,
                           tether, gforce)
        if langevin:
            _kick(vel, force, kind, n, inv_mass, dt_sub)
            if ci.size:
                _bonds.constrain_velocities(vel, pos, kind, ci, cj, clo, chi, inv_mass, box, periodic)
    return found, over, deepest


def advance(pos, vel, force, image, kind, uid, n, radius, sig2, touch2, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
            langevin, nsub, dt_sub, stiffness, nc, watched, keys, kcap, kcount, deep, fresh, key, tick,
            cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt, bi, bj, rest, kb, triples, tpar, obs, poly, anchor, tether, gforce,
            ci, cj, clo, chi, cold, cstat, by_row=False, par=False):
    """One step of ``nsub`` sub-steps for rows 0..n-1, from sub-step number ``tick`` (the noise's counter);
    returns (watched contacts at its end, whether the key buffer overflowed, deepest overlap).

    ``fresh``: the forces in ``force`` are stale (bodies changed between steps): compute them first.
    After the pairs and bonds, :func:`lqa.engines.spheres_bonds.more_forces` adds the angle springs
    (``triples``, ``tpar``), the obstacles (``obs``, ``poly``) and the fields (weights ``gforce`` per kind,
    tethers of stiffness ``tether`` per kind to each row's ``anchor``), each sub-step; pin and slide
    bonds (rows ``ci``, ``cj``, lengths within [``clo``, ``chi``]) are constraints, projected after
    each move (``cold``: workspace; ``cstat``: the largest violation left and sweeps used). The parallel parts
    run on numba's threads if ``par`` (``numba.set_num_threads``); every result is the same for any number.
    """
    step = _advance_p if par else _advance_s  # two compiled functions: one thread never compiles the other
    return step(pos, vel, force, image, kind, uid, n, radius, sig2, touch2, mobility, noise_amp, inv_mass, c1, c2, box,
                periodic, langevin, nsub, dt_sub, stiffness, nc, watched, keys, kcap, kcount, deep, fresh, key, tick,
                cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt, bi, bj, rest, kb, triples, tpar, obs, poly, anchor, tether, gforce,
                ci, cj, clo, chi, cold, cstat, by_row)


def contacts_now(pos, kind, uid, n, sig2, touch2, box, periodic, nc, watched, keys, kcap, kcount, deep, force,
                 cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt, by_row=False, par=False):
    """The watched contacts (found, overflowed) and the deepest overlap at the positions as they are
    (no motion; ``force`` is left holding the repulsion alone)."""
    pairs = _pairs_p if par else _pairs_s
    return pairs(pos, kind, uid, n, box, periodic, nc, sig2, touch2, np.zeros_like(sig2), force, watched, True, by_row,
                 keys, kcap, kcount, deep, cell_of, start, order, spos, skind, ifrc, vsi, vsf, vref, vpi, vpj, voff, vcnt)


@njit(cache=True)
def diff_sorted(old, new):
    """Keys in ``new`` and not ``old`` (begun) and in ``old`` and not ``new`` (ended); both sorted."""
    begun = np.empty(new.size, dtype=np.int64)
    ended = np.empty(old.size, dtype=np.int64)
    i = j = nb = ne = 0
    while i < old.size and j < new.size:
        if old[i] == new[j]:
            i += 1
            j += 1
        elif old[i] < new[j]:
            ended[ne] = old[i]
            ne += 1
            i += 1
        else:
            begun[nb] = new[j]
            nb += 1
            j += 1
    while i < old.size:
        ended[ne] = old[i]
        ne += 1
        i += 1
    while j < new.size:
        begun[nb] = new[j]
        nb += 1
        j += 1
    return begun[:nb], ended[:ne]


@njit(cache=True)
def random_addition(box, radius_of, kinds, tries, state, out, nc):
    """Random sequential addition (3D placement): each body at a uniform spot of the box where it
    overlaps none placed before, ``tries`` draws each, checked against a grid of cells ``nc`` (each
    at least a largest diameter wide); returns how many were placed."""
    d = box.size
    n = kinds.size
    ncells = 1
    for a in range(d):
        ncells *= nc[a]
    head = np.full(ncells, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    cc = np.empty(d, dtype=np.int64)
    for i in range(n):
        r = radius_of[kinds[i]]
        ok = False
        for _ in range(tries):
            for a in range(d):
                lim = max(0.5 * box[a] - r, 0.0)
                out[i, a] = (2.0 * uniform(state) - 1.0) * lim
                k = int((out[i, a] / box[a] + 0.5) * nc[a])
                cc[a] = min(max(k, 0), nc[a] - 1)
            ok = spot_is_clear(out, i, r, cc, nc, head, nxt, kinds, radius_of)
            if ok:
                break
        if not ok:
            return i
        file_placed(i, cc, nc, head, nxt)
    return n


@njit(cache=True, inline="always")
def spot_is_clear(out, i, r, cc, nc, head, nxt, kinds, radius_of) -> bool:
    """Whether body ``i`` at ``out[i]`` (radius r, in cell ``cc``) overlaps none placed so far: those filed
    in the 3^d cells around it (the grid's ``head`` and ``nxt`` lists, :func:`file_placed`)."""
    d = cc.size
    for off in range(3 ** d):
        o = off
        c = 0
        inside = True
        for a in range(d):
            k = cc[a] + (o % 3) - 1
            o //= 3
            if k < 0 or k >= nc[a]:
                inside = False
                break
            c = c * nc[a] + k
        if not inside:
            continue
        j = head[c]
        while j >= 0:
            sigma = r + radius_of[kinds[j]]
            r2 = 0.0
            for a in range(d):
                x = out[i, a] - out[j, a]
                r2 += x * x
            if r2 < sigma * sigma:
                return False
            j = nxt[j]
    return True


@njit(cache=True, inline="always")
def file_placed(i, cc, nc, head, nxt) -> None:
    """File body ``i`` in its cell ``cc`` of the placement grid (a linked list per cell)."""
    c = 0
    for a in range(cc.size):
        c = c * nc[a] + cc[a]
    nxt[i] = head[c]
    head[c] = i


# ---- the compiled chemistry: rated rules of one or two bodies, without a Python call per firing ----
@njit(cache=True)
def _place_near(pos, row, site, dist, r, box, periodic, state):
    """Body ``row`` at ``dist`` from ``site`` in a uniform random direction, inside the box; a ``dist``
    below 0 places it uniformly in the ball of radius −dist (the unit-ball draw, not normalized)."""
    d = pos.shape[1]
    u = np.empty(d)
    norm = 0.0
    while norm < 1e-12:
        norm = 0.0
        for a in range(d):
            u[a] = 2.0 * uniform(state) - 1.0
            norm += u[a] * u[a]
        if norm > 1.0:
            norm = 0.0
    scale = -dist if dist < 0.0 else dist / np.sqrt(norm)
    for a in range(d):
        x = site[a] + scale * u[a]
        half = 0.5 * box[a]
        if periodic:
            x -= box[a] * np.floor((x + half) / box[a])
        else:
            lim = max(half - r, 0.0)
            x = min(max(x, -lim), lim)
        pos[row, a] = x


@njit(cache=True)
def react(pos, vel, force, image, kind, uid, n, next_uid, keys, found, dt, radius, mass, vth, box, periodic,
          langevin, pair_rules, spont_rules, spont_total, r_slots, r_after, r_create, r_rate, fired, state, r_spread,
          anchors):
    """Fire the rated rules due in one step of ``dt``; returns (bodies now, next uid).

    Each watched contact (rows in ``keys[:found]``) fires its pair's rules with probability
    1 − e^(−k dt), k the sum of their rates, and one of them in proportion to its rate; each body
    then fires its kind's spontaneous rules the same way. A body reacts at most once a step.
    ``r_after[r, s]``: the kind slot s becomes (−1 kept, −2 destroyed); ``r_create[r]``: kinds made
    (−1 none), placed touching the site in a random direction, or uniformly within ``r_spread[r]`` of
    it where that is above 0 (a mass-action split, lqa/engines/doi.py). Destroyed rows are filled at the
    end by the last living rows (:func:`_fill_dead_rows`). The arrays must have room for the bodies made:
    two a pair firing and two a spontaneous one that makes some (the engine's ``room``).
    ``anchors`` (rows, or 0 rows without tethers): a converted or made body's tether point is where it is.
    """
    d = pos.shape[1]
    done = np.zeros(pos.shape[0], dtype=np.bool_)  # (a firing writes its new bodies' rows below the room)
    dead = np.zeros(pos.shape[0], dtype=np.bool_)
    m = n
    rows = np.empty(2, dtype=np.int64)
    site = np.empty(d)
    mom = np.empty(d)
    width = pair_rules.shape[2]
    for c in range(found):
        i = keys[c] >> 32
        j = keys[c] & 0xFFFFFFFF
        if done[i] or done[j]:
            continue
        ki, kj = kind[i], kind[j]
        total = 0.0
        for w in range(width):
            r = pair_rules[ki, kj, w]
            if r < 0:
                break
            total += r_rate[r]
        if total <= 0.0 or uniform(state) >= -np.expm1(-total * dt):
            continue
        u = uniform(state) * total
        r = pair_rules[ki, kj, 0]
        for w in range(width):
            r = pair_rules[ki, kj, w]
            if r < 0:
                break
            u -= r_rate[r]
            if u < 0.0:
                break
        if r_slots[r, 0] == ki:
            rows[0], rows[1] = i, j
        else:
            rows[0], rows[1] = j, i
        m = _apply(pos, vel, force, image, kind, uid, r, rows, 2, m, next_uid, radius, mass, vth, box, periodic,
                   langevin, r_after, r_create, done, dead, site, mom, state, r_spread, anchors)
        next_uid += (r_create[r, 0] >= 0) + (r_create[r, 1] >= 0)
        fired[r] += 1
    if spont_rules.shape[1] > 0:
        for i in range(n):
            if done[i]:
                continue
            k = kind[i]
            total = spont_total[k]
            if total <= 0.0 or uniform(state) >= -np.expm1(-total * dt):
                continue
            u = uniform(state) * total
            r = spont_rules[k, 0]
            for w in range(spont_rules.shape[1]):
                r = spont_rules[k, w]
                if r < 0:
                    break
                u -= r_rate[r]
                if u < 0.0:
                    break
            rows[0] = i
            m = _apply(pos, vel, force, image, kind, uid, r, rows, 1, m, next_uid, radius, mass, vth, box, periodic,
                       langevin, r_after, r_create, done, dead, site, mom, state, r_spread, anchors)
            next_uid += (r_create[r, 0] >= 0) + (r_create[r, 1] >= 0)
            fired[r] += 1
    return _fill_dead_rows(pos, vel, force, image, kind, uid, anchors, dead, m), next_uid


@njit(cache=True)
def _fill_dead_rows(pos, vel, force, image, kind, uid, anchors, dead, m):
    """Compact rows 0..m-1: each dead row, lowest first, takes the last living row; returns the rows left.

    O(deaths) rows moved, not every row after the first death: shifting them all to keep their order
    moved some 76 bytes a body through memory each step a body died (12 ns a body at 10^5, more than a
    sub-step's forces). The order changes only by these moves (deterministic: the same firings give the
    same rows), and the reorder by cell every RESORT_EVERY steps restores the memory locality.
    """
    d = pos.shape[1]
    w = m  # rows w.. are gone (dead, or moved into a hole)
    i = 0
    while i < w:
        if not dead[i]:
            i += 1
            continue
        while w > i + 1 and dead[w - 1]:
            w -= 1
        if w == i + 1:  # no living row after hole i
            return i
        j = w - 1  # the last living row: into hole i
        for a in range(d):
            pos[i, a] = pos[j, a]
            vel[i, a] = vel[j, a]
            force[i, a] = force[j, a]
            image[i, a] = image[j, a]
            if anchors.shape[0]:
                anchors[i, a] = anchors[j, a]
        kind[i] = kind[j]
        uid[i] = uid[j]
        w = j
        i += 1
    return w


@njit(cache=True)
def _apply(pos, vel, force, image, kind, uid, r, rows, nslots, m, next_uid, radius, mass, vth, box, periodic,
           langevin, r_after, r_create, done, dead, site, mom, state, r_spread, anchors):
    """One firing of rule r on the bodies in ``rows``; returns the rows in use after it."""
    d = pos.shape[1]
    anchor = rows[0]
    total = 0.0
    for a in range(d):
        site[a] = 0.0
        mom[a] = 0.0
    for s in range(nslots):  # the changed bodies' centre of mass (minimum image) and momentum
        b = rows[s]
        done[b] = True
        if r_after[r, s] == -1:
            continue
        mb = mass[kind[b]]
        for a in range(d):
            x = pos[b, a] - pos[anchor, a]
            if periodic:
                x -= box[a] * np.rint(x / box[a])
            site[a] += mb * x
            mom[a] += mb * vel[b, a]
        total += mb
    for a in range(d):
        site[a] = pos[anchor, a] + (site[a] / total if total > 0.0 else 0.0)
    new_mass = 0.0
    for s in range(nslots):
        if r_after[r, s] >= 0:
            new_mass += mass[r_after[r, s]]
    for q in range(2):
        if r_create[r, q] >= 0:
            new_mass += mass[r_create[r, q]]
    near = 0.0
    for s in range(nslots):
        b = rows[s]
        after = r_after[r, s]
        if after == -2:
            dead[b] = True
        elif after >= 0:
            kind[b] = after
            if not periodic:  # a larger type inside the walls from the start, as a made body is (_place_near)
                for a in range(d):
                    lim = max(0.5 * box[a] - radius[after], 0.0)
                    pos[b, a] = min(max(pos[b, a], -lim), lim)
            if new_mass > 0.0:
                for a in range(d):
                    vel[b, a] = mom[a] / new_mass
            force[b, 0] = force[b, 0]  # (forces are recomputed: the caller marks them stale)
            if anchors.shape[0]:  # a new type: a new tether, to where it is (docs/language.md)
                for a in range(d):
                    anchors[b, a] = pos[b, a]
            near = max(near, radius[after])
    for q in range(2):
        k = r_create[r, q]
        if k < 0:
            continue
        rad = radius[k]
        dist = -r_spread[r] if r_spread[r] > 0.0 else ((near + rad) if near > 0.0 else 0.0)
        _place_near(pos, m, site, dist, rad, box, periodic, state)
        for a in range(d):
            if total > 0.0 and new_mass > 0.0:
                vel[m, a] = mom[a] / new_mass
            elif langevin:
                u1 = 1.0 - uniform(state)
                u2 = uniform(state)
                vel[m, a] = vth[k] * np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
            else:
                vel[m, a] = 0.0
            force[m, a] = 0.0
            image[m, a] = 0
            if anchors.shape[0]:
                anchors[m, a] = pos[m, a]
        kind[m] = k
        uid[m] = next_uid + q + 1 if r_create[r, 0] >= 0 else next_uid + 1
        done[m] = True
        near = max(near, rad)
        m += 1
    return m
