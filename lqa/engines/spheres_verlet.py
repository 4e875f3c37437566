"""Verlet pair lists for ``world spheres``: the repulsion's pairs found once and reused for sub-steps.

The cell search of :mod:`lqa.engines.spheres_kernels` finds every body's neighbours anew each sub-step:
it bins, sorts and copies the bodies and visits the 3^d cells around each, most of them empty. In
a scene where bodies move little per sub-step that work is the same each time. A pair list keeps it:

- **build**: every pair closer than R = c + skin (c the search's cut-off, the largest repulsion or
  contact distance of any two kinds), found by the same cell search on cells at least R wide, kept
  as rows (i, j) per chunk of bodies, and each body's position then (``vref``);
- **use**: each sub-step the repulsion and the contacts come from the listed pairs alone, as long as
  the rows are as many as at the build and no row's position is more than skin / 2 from its position
  then. That is enough whatever body a row holds now (a birth and a death, a swap, the engine's
  reordering of its rows): a pair of rows closer than c now was closer than c + skin at the build,
  so it is listed;
- **forces to the bit**: a listed pair's term is the cell search's, computed the same way (the
  difference of the two positions, less the image's shift across a periodic side), and the sums
  are in fixed point, so the list gives the cell search's forces bit for bit, on any thread count.
  Contacts come in another order (the build's), the same for any thread count.

The skin is chosen from what the last list lasted (every choice depends only on the run's state, not
on timings, so a seed gives one run): a list that lasted L sub-steps with skin s says bodies spread
about (s/2)/√(L+1) a sub-step (diffusion; a drifting body spreads faster and the next list is shorter),
and the next skin minimises the modelled cost a sub-step, (build + pairs · per-pair) / lifetime +
use, against the cell search's. Where the count of rows changes every step (a chemistry that makes
and removes bodies) no list lasts, and the cell search runs, a list tried again after ``HOLD`` sub-steps
and then after twice as many each time, up to 32 ``HOLD``.

The state is two small arrays: ``vsi`` (int64 slots ``I_*``) and ``vsf`` (float slots ``F_*``).

>>> import numpy as np
>>> vsi, vsf = new_state(enabled=True)
>>> int(vsi[I_ENABLED]), float(vsf[F_SKIN]) > 0
(1, True)
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from lqa.engines import spheres_kernels as _kernels  # (cells, sort, ranges, phases: the cell search's own)

# int64 slots of vsi
I_ENABLED = 0  # 1: the engine may use a list (2D or 3D, the half shell possible)
I_ACTIVE = 1  # 1: the list is valid for the rows and positions it was built at
I_N = 2  # rows at the build
I_LASTN = 3  # rows at the last check
I_STABLE = 4  # sub-steps in a row with as many rows as the one before
I_AGE = 5  # sub-steps the list has served since its build
I_COLOURS = 6  # the half shell's phases on the list's grid (spheres_kernels._half_shell_phases)
I_WRAP = 7
I_NEED = 8  # pairs the next build needs room for (the engine grows vpi, vpj to it)
I_HOLD = 9  # sub-steps left before a list is tried again
I_BUILDS = 10  # lists built (for tests and benchmarks)
I_USED = 11  # sub-steps served by a list
I_DIRECT = 12  # sub-steps the cell search served
I_NCH = 13  # chunks at the build
I_ZEROED = 14  # 1: every row of the fixed-point forces is 0 (a list's sub-step left them so)
I_SHORT = 15  # lists in a row that a change of the rows' count ended within 3 sub-steps
NI = 16
# float slots of vsf
F_SKIN = 0  # the next build's skin, in units of the cut-off c
F_CUT2 = 1  # c² at the build
F_HALF2 = 2  # (skin / 2)² at the build
F_PAIRS = 3  # pairs a body at the build
NF = 8

HOLD = 32  # sub-steps of the cell search after a list that a change of rows ended within 3 sub-steps
# (doubled for each such list in a row, up to 32 HOLD)
SKINS = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.25, 1.5)  # candidate skins, units of c
FIRST_SKIN = 0.3

# The cost model, ns a body, index 0 for 2D and 1 for 3D: the kernels timed one at a time in one process
# at 10^5 bodies of benchmarks/spheres_speed.py's diffusion scene (docs/spheres.md, "The pair list").
# Only the ratios matter, and only for speed: every choice gives the same forces.
COST_DIRECT = np.array([44.0, 100.0])  # the cell search: bin, sort, copy, visit the stencil
COST_BUILD = np.array([40.0, 40.0])  # a build's fixed part (bin, sort, copy, the positions kept)
COST_BUILD_PAIR = np.array([17.0, 50.0])  # a build's part per listed pair a body (3.3, 7 candidates each)
COST_USE = np.array([6.6, 7.0])  # a sub-step of the list: the check, zeroing and converting the sums
COST_USE_PAIR = np.array([5.7, 9.0])  # a sub-step's part per listed pair a body (3D: 6.4 to 10.7 measured)


def new_state(enabled: bool) -> tuple[np.ndarray, np.ndarray]:
    """A fresh list state (no list yet)."""
    vsi = np.zeros(NI, dtype=np.int64)
    vsf = np.zeros(NF)
    vsi[I_ENABLED] = 1 if enabled else 0
    vsi[I_LASTN] = -1
    vsf[F_SKIN] = FIRST_SKIN
    return vsi, vsf


# ---- the check: has any row moved half a skin since the build? ---------------------------------------
@njit(cache=True)
def _scan(pos, lo, hi, vref, box, periodic):
    """The largest squared displacement of rows lo..hi-1 since the build (by the nearer image)."""
    m = 0.0
    d = pos.shape[1]
    for r in range(lo, hi):
        s2 = 0.0
        for a in range(d):
            x = pos[r, a] - vref[r, a]
            if periodic:
                if x > 0.5 * box[a]:
                    x -= box[a]
                elif x < -0.5 * box[a]:
                    x += box[a]
            s2 += x * x
        m = max(m, s2)
    return m


@njit(cache=True, parallel=True)
def _scan_par(pos, n, vref, box, periodic):
    nch = (n + _kernels.CHUNK - 1) // _kernels.CHUNK
    ms = np.zeros(nch)
    for q in prange(nch):
        ms[q] = _scan(pos, q * _kernels.CHUNK, min(n, (q + 1) * _kernels.CHUNK), vref, box, periodic)
    return ms.max() if nch else 0.0  # a maximum: the same for any thread count


@njit(cache=True)
def _ended_by_rows(vsi):
    """A list that the count of rows ended: no skin helps; hold the cell search if that came soon, twice
    as long each time in a row (32 to 1024 sub-steps: a chemistry that makes and removes bodies every
    step then pays for a wasted build once in a thousand sub-steps, not once in 32)."""
    if vsi[I_AGE] < 3:
        vsi[I_HOLD] = HOLD << min(vsi[I_SHORT], 5)
        vsi[I_SHORT] += 1
    else:
        vsi[I_SHORT] = 0


@njit(cache=True)
def _ended_by_motion(vsi, vsf, d):
    """A list that a body's motion ended: the next skin, or a hold of the cell search if no skin pays."""
    age = vsi[I_AGE]
    k = d - 2
    s = vsf[F_SKIN]
    p = vsf[F_PAIRS]
    best, best_cost = s, 1e300
    for s2 in SKINS:
        life = (age + 1.0) * (s2 / s) ** 2  # diffusive spread: the half skin reached after (s/2)²/δ² sub-steps
        if life < 1.0:
            life = 1.0
        pairs = p * ((1.0 + s2) / (1.0 + s)) ** d
        cost = (COST_BUILD[k] + COST_BUILD_PAIR[k] * pairs) / life + COST_USE[k] + COST_USE_PAIR[k] * pairs
        if cost < best_cost:
            best, best_cost = s2, cost
    vsf[F_SKIN] = best
    if best_cost > 0.95 * COST_DIRECT[k]:
        vsi[I_HOLD] = 4 * HOLD


@njit(cache=True)
def check_s(pos, n, box, periodic, vref, vsi, vsf, cut2):
    """Whether the list serves this sub-step; keeps the state's counts (see the module's text)."""
    if _hold(vsi):
        return False
    m = _scan(pos, 0, n, vref, box, periodic) if _alive(vsi, vsf, n, cut2) else 0.0
    return _judge(vsi, vsf, m, pos.shape[1])


@njit(cache=True)
def check_p(pos, n, box, periodic, vref, vsi, vsf, cut2):
    """:func:`check_s` on numba's threads (the same answer)."""
    if _hold(vsi):
        return False
    m = _scan_par(pos, n, vref, box, periodic) if _alive(vsi, vsf, n, cut2) else 0.0
    return _judge(vsi, vsf, m, pos.shape[1])


@njit(cache=True)
def _hold(vsi):
    """Whether this sub-step is one of a hold (the cell search, rows not followed)."""
    if vsi[I_HOLD] > 0:
        vsi[I_HOLD] -= 1
        vsi[I_LASTN] = -1
        vsi[I_STABLE] = 0
        return True
    return False


@njit(cache=True)
def _alive(vsi, vsf, n, cut2):
    """Follow the count of rows; end a list that it (or the cut-off) no longer fits; whether one is left."""
    if n == vsi[I_LASTN]:
        vsi[I_STABLE] += 1
    else:
        vsi[I_STABLE] = 0
    vsi[I_LASTN] = n
    if vsi[I_ACTIVE] == 1 and (n != vsi[I_N] or cut2 != vsf[F_CUT2]):
        vsi[I_ACTIVE] = 0
        _ended_by_rows(vsi)
    return vsi[I_ACTIVE] == 1


@njit(cache=True)
def _judge(vsi, vsf, m, d):
    """The list's fate from the largest squared displacement ``m`` since its build."""
    if vsi[I_ACTIVE] != 1:
        return False
    if m > vsf[F_HALF2]:
        vsi[I_ACTIVE] = 0
        _ended_by_motion(vsi, vsf, d)
        return False
    vsi[I_AGE] += 1
    vsi[I_USED] += 1
    return True


# ---- the build ---------------------------------------------------------------------------------------
@njit(cache=True)
def _grid(box, R, ncells, periodic):
    """Cells of the list's search, each at least R wide, no more than ``ncells`` in all (the workspace's
    starts); (cells a side, whether the half shell can run on them)."""
    d = box.size
    nc = np.empty(d, dtype=np.int64)
    for a in range(d):
        nc[a] = max(1, int(np.floor(box[a] / R)))
    while True:
        tot = 1
        for a in range(d):
            tot *= nc[a]
        if tot <= ncells:
            break
        for a in range(d):
            nc[a] = max(1, int(nc[a] * 0.8))
    return nc, _kernels._stencil_ok(nc, periodic)


@njit(cache=True)
def _build_chunk(q, spos, order, start, n, nc, box, periodic, R2, vpi, vpj, voff, vcnt, cell_of):
    """Chunk q's pairs closer than √R2 (rows, lower sorted index first) at vpi/vpj[voff[q]:voff[q+1]];
    their count into vcnt[q], even past the room."""
    d = spos.shape[1]
    NG = 6 if d == 2 else 18
    g0 = np.empty(NG, dtype=np.int64)
    g1 = np.empty(NG, dtype=np.int64)
    gx = np.empty(NG)
    gy = np.empty(NG)
    gz = np.empty(NG)
    at = voff[q]
    room = voff[q + 1] - at
    m = 0
    pc = -1
    ng = 0
    nx = nc[d - 1]
    for s in range(q * _kernels.CHUNK, min(n, (q + 1) * _kernels.CHUNK)):
        i = order[s]
        c = np.int64(cell_of[i])
        if c != pc:
            if d == 2:
                cy = c // nx
                ng = _kernels._ranges2(cy, c - cy * nx, nc[0], nx, box[0], box[1], periodic, True, start, g0, g1,
                                       gx, gy)
            else:
                nyx = nc[1] * nx
                cz = c // nyx
                r = c - cz * nyx
                cy = r // nx
                ng = _kernels._ranges3(cz, cy, r - cy * nx, nc[0], nc[1], nx, box[0], box[1], box[2], periodic, True,
                                       start, g0, g1, gx, gy, gz)
            pc = c
        for g in range(ng):
            t0 = g0[g]
            if t0 <= s:
                t0 = s + 1
            for t in range(t0, g1[g]):
                if d == 2:
                    dx = spos[s, 0] - spos[t, 0] - gy[g]
                    dy = spos[s, 1] - spos[t, 1] - gx[g]
                    r2 = dx * dx + dy * dy
                else:
                    dx = spos[s, 0] - spos[t, 0] - gz[g]
                    dy = spos[s, 1] - spos[t, 1] - gy[g]
                    dz = spos[s, 2] - spos[t, 2] - gx[g]
                    r2 = dx * dx + dy * dy + dz * dz
                # branch-free: every candidate is written at the next free slot, and kept if close
                # enough (a third are: the branch mispredicted often); past the room, the last slot
                w = at + min(m, room - 1)
                vpi[w] = i
                vpj[w] = order[t]
                m += r2 < R2
    vcnt[q] = m


@njit(cache=True, parallel=True)
def _build_par(spos, order, start, n, nc, box, periodic, R2, vpi, vpj, voff, vcnt, cell_of):
    for q in prange((n + _kernels.CHUNK - 1) // _kernels.CHUNK):
        _build_chunk(q, spos, order, start, n, nc, box, periodic, R2, vpi, vpj, voff, vcnt, cell_of)


@njit(cache=True)
def _layout(n, box, periodic, cut2, start, vsi, vsf, vpi, voff, vcnt):
    """The list's cells and each chunk's room before a build; (cells a side, R, whether to build)."""
    skin = vsf[F_SKIN] * np.sqrt(cut2)
    R = np.sqrt(cut2) + skin
    nc, ok = _grid(box, R, start.size - 1, periodic)
    if vsi[I_HOLD] > 0 or vsi[I_STABLE] < 1 or vsi[I_NEED] > vpi.size:
        return nc, R, False  # a hold (the list just ended), the rows' count changed since the last sub-step,
        # or the engine has not made room yet
    if not ok:
        vsi[I_ENABLED] = 0  # a periodic side too short for three cells of R: the cell search only
        return nc, R, False
    nch = (n + _kernels.CHUNK - 1) // _kernels.CHUNK
    at = 0
    for q in range(nch):  # each chunk's room: what it held at the last build and a quarter more
        voff[q] = at
        at += vcnt[q] + vcnt[q] // 4 + 16
    voff[nch] = at
    if at > vpi.size:
        vsi[I_NEED] = at
        return nc, R, False
    return nc, R, True


@njit(cache=True)
def _adopt(pos, n, periodic, cut2, R, nc, st, cell_of, order, vsi, vsf, vref, voff, vcnt):
    """After a build's search: the list is taken if every chunk had room (else the room it needs is noted)."""
    d = pos.shape[1]
    nch = (n + _kernels.CHUNK - 1) // _kernels.CHUNK
    total = 0
    need = 0
    over = False
    for q in range(nch):
        total += vcnt[q]
        need += vcnt[q] + vcnt[q] // 4 + 16
        if vcnt[q] > voff[q + 1] - voff[q]:
            over = True
    vsi[I_BUILDS] += 1
    if over:  # the next build lays the chunks out by these counts
        vsi[I_NEED] = need
        return False
    vsi[I_COLOURS], vsi[I_WRAP] = _kernels._half_shell_phases(st, n, nc, periodic, cell_of, order)
    for r in range(n):
        for a in range(d):
            vref[r, a] = pos[r, a]
    vsi[I_N] = n
    vsi[I_NCH] = nch
    vsi[I_ACTIVE] = 1
    vsi[I_AGE] = 0
    vsi[I_USED] += 1
    skin = R - np.sqrt(cut2)
    vsf[F_CUT2] = cut2
    vsf[F_HALF2] = 0.25 * skin * skin
    vsf[F_PAIRS] = total / max(n, 1)
    return True


@njit(cache=True)
def build_s(pos, kind, n, box, periodic, cut2, cell_of, start, order, spos, skind, vsi, vsf, vref, vpi, vpj,
            voff, vcnt):
    """A new list at the positions as they are, if it can be made (rows steady, room, cells); returns
    whether it was."""
    nc, R, go = _layout(n, box, periodic, cut2, start, vsi, vsf, vpi, voff, vcnt)
    if not go:
        return False
    st = start[:np.prod(nc) + 1]
    _kernels._cells(pos, 0, n, box, nc, cell_of)
    _kernels._sort(cell_of, n, st, order)
    _kernels._gather(pos, kind, 0, n, order, spos, skind)
    for q in range((n + _kernels.CHUNK - 1) // _kernels.CHUNK):
        _build_chunk(q, spos, order, st, n, nc, box, periodic, R * R, vpi, vpj, voff, vcnt, cell_of)
    return _adopt(pos, n, periodic, cut2, R, nc, st, cell_of, order, vsi, vsf, vref, voff, vcnt)


@njit(cache=True)
def build_p(pos, kind, n, box, periodic, cut2, cell_of, start, order, spos, skind, vsi, vsf, vref, vpi, vpj,
            voff, vcnt):
    """:func:`build_s` on numba's threads (the same list)."""
    nc, R, go = _layout(n, box, periodic, cut2, start, vsi, vsf, vpi, voff, vcnt)
    if not go:
        return False
    st = start[:np.prod(nc) + 1]
    _kernels._cells_par(pos, n, box, nc, cell_of)
    _kernels._sort(cell_of, n, st, order)
    _kernels._gather_par(pos, kind, n, order, spos, skind)
    _build_par(spos, order, st, n, nc, box, periodic, R * R, vpi, vpj, voff, vcnt, cell_of)
    return _adopt(pos, n, periodic, cut2, R, nc, st, cell_of, order, vsi, vsf, vref, voff, vcnt)


# ---- the forces from the list ------------------------------------------------------------------------
@njit(cache=True)
def _forces_chunk(q, pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want, by_row,
                  keys, kcap, kcount, deep, vpi, vpj, voff, vcnt):
    """Chunk q's listed pairs: their repulsion into ``force`` (fixed point, both rows), the deepest
    overlap and, if ``want``, the watched contacts' keys (as :func:`spheres_kernels._forces2` keys them)."""
    d = pos.shape[1]
    found = 0
    deepest = 0.0
    base = q * kcap
    lo = voff[q]
    for p in range(lo, lo + vcnt[q]):
        i = vpi[p]
        j = vpj[p]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2] if d == 3 else 0.0
        if periodic:  # the image nearer than half the box (the cell search's shift, for a pair closer than c)
            if dx > 0.5 * box[0]:
                dx -= box[0]
            elif dx < -0.5 * box[0]:
                dx -= -box[0]
            if dy > 0.5 * box[1]:
                dy -= box[1]
            elif dy < -0.5 * box[1]:
                dy -= -box[1]
            if d == 3:
                if dz > 0.5 * box[2]:
                    dz -= box[2]
                elif dz < -0.5 * box[2]:
                    dz -= -box[2]
        r2 = dx * dx + dy * dy + dz * dz if d == 3 else dx * dx + dy * dy
        ks = kind[i]
        kt = kind[j]
        s2 = sig2[ks, kt]
        if r2 < s2:
            rr = np.sqrt(r2)
            over = np.sqrt(s2) - rr
            if over > deepest:
                deepest = over
            if rr > 0.0:
                f = stiffness[ks, kt] * over / rr * fscale
                qx = np.int64(f * dx)
                qy = np.int64(f * dy)
                force[i, 0] += qx
                force[i, 1] += qy
                force[j, 0] -= qx
                force[j, 1] -= qy
                if d == 3:
                    qz = np.int64(f * dz)
                    force[i, 2] += qz
                    force[j, 2] -= qz
        if want and r2 < touch2[ks, kt] and watched[ks, kt]:
            if by_row:
                u, v = np.int64(i), np.int64(j)
            else:
                u, v = np.int64(uid[i]), np.int64(uid[j])
            if u > v:
                u, v = v, u
            if found < kcap:
                keys[base + found] = (u << 32) + v
            found += 1
    kcount[q] = found
    deep[q] = deepest


@njit(cache=True, parallel=True)
def _forces_phase(qs, pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want, by_row,
                  keys, kcap, kcount, deep, vpi, vpj, voff, vcnt):
    for k in prange(qs.size):
        _forces_chunk(qs[k], pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want,
                      by_row, keys, kcap, kcount, deep, vpi, vpj, voff, vcnt)


@njit(cache=True)
def forces_s(pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want, by_row, keys, kcap,
             kcount, deep, vsi, vpi, vpj, voff, vcnt):
    """The listed pairs' forces and contacts, chunk by chunk (``force`` zeroed before)."""
    for q in range(vsi[I_NCH]):
        _forces_chunk(q, pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want,
                      by_row, keys, kcap, kcount, deep, vpi, vpj, voff, vcnt)


@njit(cache=True)
def forces_p(pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want, by_row, keys, kcap,
             kcount, deep, vsi, vpi, vpj, voff, vcnt):
    """:func:`forces_s` on numba's threads, in the build's phases of chunks that write no row in common
    (as the cell search's half shell runs): the same forces to the bit, the same contacts in order."""
    nch = vsi[I_NCH]
    colours, wrap = vsi[I_COLOURS], vsi[I_WRAP]
    for c in range(colours):
        qs = np.arange(wrap + (c - wrap) % colours, nch, colours)
        _forces_phase(qs, pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want, by_row,
                      keys, kcap, kcount, deep, vpi, vpj, voff, vcnt)
    for q in range(wrap):
        _forces_chunk(q, pos, kind, uid, box, periodic, sig2, touch2, stiffness, fscale, force, watched, want,
                      by_row, keys, kcap, kcount, deep, vpi, vpj, voff, vcnt)
