"""The compiled kernels of ``world spheres`` (numba, cached on disk): motion, repulsion, contacts, noise.

One call of :func:`advance` runs a whole step of ``nsub`` sub-steps for every body and
returns the contacts that rules watch; nothing per body runs in Python. Per sub-step:

- the bodies are binned into square (cubic) cells at least one cut-off wide by a counting
  sort, and copied into cell order (positions, kinds, radii), so that neighbours lie
  close in memory;
- pairs are visited once, over a half-shell of neighbour cells (each cell and the
  neighbours with a larger index: 4 of 8 in 2D, 13 of 26 in 3D, fewer at walls), with
  the minimum image across periodic sides;
- a soft harmonic repulsion F = K (σ − r) n̂ acts between bodies closer than σ, the sum
  of their radii;
- the noise is drawn here, from a xoshiro256** stream per engine (seeded from the
  run's seed), by Box–Muller: the same seed gives the same run on every machine.

Dynamics (docs/spheres.md): overdamped Euler–Maruyama, x' = x + μF dt + √(2D dt) ξ, with
mobility μ = 1/(mγ), exact for a free body at any dt; or Langevin BAOAB, whose O part
is the exact Ornstein–Uhlenbeck step v' = c₁v + c₂ξ, c₁ = e^(−γdt), c₂ = √((1 − c₁²) kT/m).
"""
from __future__ import annotations

import numpy as np
from numba import njit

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


# ---- cells -----------------------------------------------------------------------------------
def cell_grid(box: np.ndarray, cutoff: float, periodic: bool, bodies: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Cells per axis (each at least ``cutoff`` wide) and the half-shell table of neighbour runs.

    ``runs[c, k] = (first, end)``: cells first..end-1, a run of consecutive indices; together the
    runs of cell c are c itself and its neighbours with a larger index, so that with the pairs
    inside c every pair of bodies within the cut-off is visited exactly once. Bodies are sorted by
    cell, so a run is one contiguous range of bodies (in 2D a cell's half shell is two runs: its
    right neighbour and the three cells of the row above). Neighbours wrap on periodic sides and
    are deduplicated, so a side of one or two cells is still right. A dilute box gets coarser
    cells, at most about two per body (at least 64): every cell is visited each sub-step.
    """
    d = box.size
    nc = np.maximum(1, np.floor(box / max(cutoff, 1e-12)).astype(np.int64))
    limit = min(8_000_000, max(64, 2 * int(bodies)))
    while int(np.prod(nc)) > limit and np.any(nc > 1):
        nc = np.maximum(1, (nc * 0.8).astype(np.int64))
    total = int(np.prod(nc))
    coords = np.stack(np.unravel_index(np.arange(total), tuple(nc)), axis=1)  # (total, d)
    offsets = np.stack(np.meshgrid(*([np.array([-1, 0, 1])] * d), indexing="ij"), axis=-1).reshape(-1, d)
    offsets = offsets[np.any(offsets != 0, axis=1)]
    nb = coords[:, None, :] + offsets[None, :, :]  # (total, 3^d - 1, d)
    if periodic:
        nb %= nc
        ok = np.ones(nb.shape[:2], dtype=bool)
    else:
        ok = np.all((nb >= 0) & (nb < nc), axis=2)
        nb = np.clip(nb, 0, nc - 1)
    ids = np.ravel_multi_index(tuple(nb[..., a] for a in range(d)), tuple(nc))
    big = np.iinfo(np.int64).max
    ids = np.where(ok & (ids > np.arange(total)[:, None]), ids, big)
    ids = np.concatenate([np.arange(total)[:, None], ids], axis=1)  # the cell itself first
    ids.sort(axis=1)
    dup = ids[:, 1:] == ids[:, :-1]  # a periodic side of one or two cells repeats a neighbour
    ids[:, 1:][dup] = big
    ids.sort(axis=1)
    valid = ids < big
    prev_next = np.zeros_like(valid)
    prev_next[:, 1:] = valid[:, 1:] & (ids[:, 1:] == ids[:, :-1] + 1)
    starts = valid & ~prev_next
    ends = valid.copy()
    ends[:, :-1] &= ~prev_next[:, 1:]
    which = np.cumsum(starts, axis=1) - 1
    width = int(starts.sum(axis=1).max()) if total else 1
    runs = np.full((total, max(width, 1), 2), -1, dtype=np.int64)
    r, c = np.nonzero(starts)
    runs[r, which[r, c], 0] = ids[r, c]
    r, c = np.nonzero(ends)
    runs[r, which[r, c], 1] = ids[r, c] + 1
    return nc, runs


@njit(cache=True)
def _bin(pos, n, box, nc, cell_of, start, order):
    """Counting sort of rows 0..n-1 into cells: ``order[start[c]:start[c+1]]`` are cell c's rows."""
    d = pos.shape[1]
    ncells = start.size - 1
    for c in range(ncells + 1):
        start[c] = 0
    for i in range(n):
        c = 0
        for a in range(d):
            k = int((pos[i, a] / box[a] + 0.5) * nc[a])
            if k < 0:
                k = 0
            elif k >= nc[a]:
                k = nc[a] - 1
            c = c * nc[a] + k
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    fill = start[:ncells].copy()
    for i in range(n):
        c = cell_of[i]
        order[fill[c]] = i
        fill[c] += 1


@njit(cache=True)
def _pairs(pos, kind, sig2, touch2, n, box, periodic, nc, runs, stiffness, force, watched, uid, keys, want_keys,
           ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f, by_row=False):
    """Repulsion forces into ``force`` (rows 0..n-1) and, if ``want_keys``, the watched contacts' keys.

    Returns (contacts found, deepest overlap). Bodies repel closer than σ (``sig2`` = σ² per pair
    of kinds, the sum of radii squared). A contact is a pair whose kinds some rule watches, closer
    than one's reach plus the other's radius (``touch2``; the reach is the radius, or a type's
    ``sensor``); its key is min(uid) * 2^32 + max(uid). The sorted copies hold three coordinates
    (z = 0 in 2D), so one loop serves both.
    """
    d = pos.shape[1]
    _bin(pos, n, box, nc, ws_cell, ws_start, ws_order)
    for s in range(n):  # copy into cell order: neighbours are near in memory
        i = ws_order[s]
        ws_pos[s, 0] = pos[i, 0]
        ws_pos[s, 1] = pos[i, 1]
        ws_pos[s, 2] = pos[i, 2] if d == 3 else 0.0
        ws_f[s, 0] = 0.0
        ws_f[s, 1] = 0.0
        ws_f[s, 2] = 0.0
        ws_kind[s] = kind[i]
    bx, by = box[0], box[1]
    bz = box[2] if d == 3 else 1.0
    ncells = ws_start.size - 1
    width = runs.shape[1]
    found = 0
    deepest = 0.0
    cap = keys.size
    for c in range(ncells):
        a0, a1 = ws_start[c], ws_start[c + 1]
        if a0 == a1:
            continue
        for w in range(width):
            lo = runs[c, w, 0]
            if lo < 0:
                break
            b1 = ws_start[runs[c, w, 1]]
            b0 = ws_start[lo]
            for s in range(a0, a1):
                ks = ws_kind[s]
                xs, ys, zs = ws_pos[s, 0], ws_pos[s, 1], ws_pos[s, 2]
                fx = fy = fz = 0.0
                t0 = s + 1 if lo == c else b0
                for t in range(t0, b1):
                    kt = ws_kind[t]
                    dx = xs - ws_pos[t, 0]
                    dy = ys - ws_pos[t, 1]
                    dz = zs - ws_pos[t, 2]
                    if periodic:
                        dx -= bx * np.rint(dx / bx)
                        dy -= by * np.rint(dy / by)
                        dz -= bz * np.rint(dz / bz)
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= touch2[ks, kt]:
                        continue
                    s2 = sig2[ks, kt]
                    if r2 < s2:
                        r = np.sqrt(r2)
                        over = np.sqrt(s2) - r
                        if over > deepest:
                            deepest = over
                        if r > 0.0:
                            f = stiffness * over / r
                            fx += f * dx
                            fy += f * dy
                            fz += f * dz
                            ws_f[t, 0] -= f * dx
                            ws_f[t, 1] -= f * dy
                            ws_f[t, 2] -= f * dz
                    if want_keys and watched[ks, kt]:
                        if found < cap:
                            if by_row:  # the compiled chemistry wants rows (they hold until it runs)
                                u, v = ws_order[s], ws_order[t]
                            else:
                                u, v = uid[ws_order[s]], uid[ws_order[t]]
                            if u > v:
                                u, v = v, u
                            keys[found] = (u << 32) + v
                        found += 1
                ws_f[s, 0] += fx
                ws_f[s, 1] += fy
                ws_f[s, 2] += fz
    for s in range(n):
        i = ws_order[s]
        for a in range(d):
            force[i, a] = ws_f[s, a]
    return found, deepest


@njit(cache=True)
def sort_by_cell(pos, vel, force, image, kind, uid, n, box, nc, ws_cell, ws_start, ws_order):
    """Reorder rows 0..n-1 of every body array by cell, in place; returns the old row of each new row.

    Done every few dozen steps, it keeps the bodies that are near in space near in memory, so the
    per-sub-step copy into cell order reads almost sequentially.
    """
    _bin(pos, n, box, nc, ws_cell, ws_start, ws_order)
    order = ws_order[:n].copy()
    for arr in (pos, vel, force):
        tmp = arr[:n].copy()
        for r in range(n):
            arr[r] = tmp[order[r]]
    tmp_i = image[:n].copy()
    for r in range(n):
        image[r] = tmp_i[order[r]]
    for arr in (kind, uid):
        tmp1 = arr[:n].copy()
        for r in range(n):
            arr[r] = tmp1[order[r]]
    return order


@njit(cache=True)
def _confine(pos, vel, image, kind, radius, n, box, periodic, langevin):
    """Periodic sides: wrap into the box (counting images, for unwrapped paths). Walls: reflect the
    centre off the plane a radius inside each wall (and the velocity with it), then clamp."""
    d = pos.shape[1]
    for i in range(n):
        r = radius[kind[i]]
        for a in range(d):
            half = 0.5 * box[a]
            x = pos[i, a]
            if periodic:
                if x >= half or x < -half:
                    k = np.floor((x + half) / box[a])
                    pos[i, a] = x - k * box[a]
                    image[i, a] += int(k)
            else:
                lim = half - r
                if lim < 0.0:
                    lim = 0.0
                if x > lim:
                    x = 2.0 * lim - x
                    if langevin:
                        vel[i, a] = -vel[i, a]
                elif x < -lim:
                    x = -2.0 * lim - x
                    if langevin:
                        vel[i, a] = -vel[i, a]
                if x > lim:
                    x = lim
                elif x < -lim:
                    x = -lim
                pos[i, a] = x


@njit(cache=True)
def _bond_forces(pos, force, bi, bj, rest, kb, box, periodic):
    """Harmonic springs along bonds (rows bi[m], bj[m]): F = −k (r − rest) r̂, by the minimum image."""
    d = pos.shape[1]
    for m in range(bi.size):
        i, j = bi[m], bj[m]
        r2 = 0.0
        dx = np.empty(d)
        for a in range(d):
            x = pos[i, a] - pos[j, a]
            if periodic:
                x -= box[a] * np.rint(x / box[a])
            dx[a] = x
            r2 += x * x
        r = np.sqrt(r2)
        if r <= 0.0:
            continue
        f = -kb[m] * (r - rest[m]) / r
        for a in range(d):
            force[i, a] += f * dx[a]
            force[j, a] -= f * dx[a]


@njit(cache=True)
def advance(pos, vel, force, image, kind, uid, n, radius, sig2, touch2, mobility, noise_amp, inv_mass, c1, c2, box, periodic,
            langevin, nsub, dt_sub, stiffness, nc, runs, watched, keys, fresh, state,
            ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f, noise, bi, bj, rest, kb, by_row=False):
    """One step of ``nsub`` sub-steps for rows 0..n-1; returns (watched contacts at its end, deepest overlap).

    ``fresh``: the forces in ``force`` are stale (bodies changed between steps): compute them first.
    Brownian: x += μ F dt + A ξ (A = √(2 D dt)). Langevin BAOAB: v += F/m dt/2; x += v dt/2;
    v = c₁ v + c₂ ξ; x += v dt/2; F(x); v += F/m dt/2.
    """
    d = pos.shape[1]
    want = watched.shape[0] > 0
    found, deepest = 0, 0.0
    if fresh:
        _pairs(pos, kind, sig2, touch2, n, box, periodic, nc, runs, stiffness, force, watched, uid, keys, False,
               ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
    buf = noise[:n * d]
    for step in range(nsub):
        fill_normal(state, buf)
        if langevin:
            for i in range(n):
                k = kind[i]
                for a in range(d):
                    v = vel[i, a] + 0.5 * dt_sub * inv_mass[k] * force[i, a]
                    pos[i, a] += 0.5 * dt_sub * v
                    v = c1[k] * v + c2[k] * buf[i * d + a]
                    pos[i, a] += 0.5 * dt_sub * v
                    vel[i, a] = v
        else:
            for i in range(n):
                k = kind[i]
                for a in range(d):
                    pos[i, a] += mobility[k] * force[i, a] * dt_sub + noise_amp[k] * buf[i * d + a]
        _confine(pos, vel, image, kind, radius, n, box, periodic, langevin)
        last = step == nsub - 1
        found, deepest = _pairs(pos, kind, sig2, touch2, n, box, periodic, nc, runs, stiffness, force, watched, uid, keys,
                                want and last, ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f, by_row)
        _bond_forces(pos, force, bi, bj, rest, kb, box, periodic)
        if langevin:
            for i in range(n):
                k = kind[i]
                for a in range(d):
                    vel[i, a] += 0.5 * dt_sub * inv_mass[k] * force[i, a]
    return found, deepest


@njit(cache=True)
def contacts_now(pos, kind, uid, n, sig2, touch2, box, periodic, nc, runs, watched, keys, force,
                 ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f, by_row=False):
    """The watched contacts and the deepest overlap at the positions as they are (no motion)."""
    return _pairs(pos, kind, sig2, touch2, n, box, periodic, nc, runs, 0.0, force, watched, uid, keys,
                  watched.shape[0] > 0, ws_cell, ws_start, ws_order, ws_pos, ws_kind, ws_f, by_row)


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
            ok = True
            for off in range(3 ** d):  # the 3^d cells around the spot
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
                        ok = False
                        break
                    j = nxt[j]
                if not ok:
                    break
            if ok:
                break
        if not ok:
            return i
        c = 0
        for a in range(d):
            c = c * nc[a] + cc[a]
        nxt[i] = head[c]
        head[c] = i
    return n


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
          langevin, pair_rules, spont_rules, spont_total, r_slots, r_after, r_create, r_rate, fired, state, r_spread):
    """Fire the rated rules due in one step of ``dt``; returns (bodies now, next uid).

    Each watched contact (rows in ``keys[:found]``) fires its pair's rules with probability
    1 − e^(−k dt), k the sum of their rates, and one of them in proportion to its rate; each body
    then fires its kind's spontaneous rules the same way. A body reacts at most once a step.
    ``r_after[r, s]``: the kind slot s becomes (−1 kept, −2 destroyed); ``r_create[r]``: kinds made
    (−1 none), placed touching the site in a random direction, or uniformly within ``r_spread[r]`` of
    it where that is above 0 (a mass-action split, lqa/engines/doi.py). Destroyed rows are compacted away
    at the end, keeping the others' order. The arrays must have room for 2 n more bodies.
    """
    d = pos.shape[1]
    done = np.zeros(n + 2 * n + 2, dtype=np.bool_)
    dead = np.zeros(n + 2 * n + 2, dtype=np.bool_)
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
                   langevin, r_after, r_create, done, dead, site, mom, state, r_spread)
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
                       langevin, r_after, r_create, done, dead, site, mom, state, r_spread)
            next_uid += (r_create[r, 0] >= 0) + (r_create[r, 1] >= 0)
            fired[r] += 1
    # compact: the living rows in their order
    w = 0
    for i in range(m):
        if dead[i]:
            continue
        if w != i:
            for a in range(d):
                pos[w, a] = pos[i, a]
                vel[w, a] = vel[i, a]
                force[w, a] = force[i, a]
                image[w, a] = image[i, a]
            kind[w] = kind[i]
            uid[w] = uid[i]
        w += 1
    return w, next_uid


@njit(cache=True)
def _apply(pos, vel, force, image, kind, uid, r, rows, nslots, m, next_uid, radius, mass, vth, box, periodic,
           langevin, r_after, r_create, done, dead, site, mom, state, r_spread):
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
            if new_mass > 0.0:
                for a in range(d):
                    vel[b, a] = mom[a] / new_mass
            force[b, 0] = force[b, 0]  # (forces are recomputed: the caller marks them stale)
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
        kind[m] = k
        uid[m] = next_uid + q + 1 if r_create[r, 0] >= 0 else next_uid + 1
        done[m] = True
        near = max(near, rad)
        m += 1
    return m
