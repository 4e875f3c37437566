"""Bond angle stiffness and the forces added to ``world spheres``' step (2D and 3D), in compiled code.

:func:`more_forces` is what the step (lqa/engines/spheres_kernels.py ``advance``) calls after the
pair repulsion and the bond springs, each sub-step: the angular springs of bond triples, then the
obstacles' surfaces (lqa/engines/spheres_obstacles.py).

**Angle stiffness** (``angle stiffness K [rest D | min D]``, the liquid's meaning, docs/language.md):
at each body j of a stiff type, between each two of its bonds j–i and j–k, the energy
U = K (φ − φ₀)²/2 of the unsigned angle φ = arccos(û·ŵ) (u = xᵢ − xⱼ, w = xₖ − xⱼ, by the minimum
image) gives the forces

    Fᵢ = K (φ − φ₀) ê_u / |u|,   Fₖ = K (φ − φ₀) ê_w / |w|,   Fⱼ = −(Fᵢ + Fₖ),

with ê_u the unit vector of ŵ − cos φ û (the direction in which φ shrinks as i moves) and ê_w that of
û − cos φ ŵ. They sum to zero and have no torque. ``rest D`` fixes φ₀; ``min D`` pushes only while
φ < φ₀; plain ``angle stiffness K`` takes as φ₀ the angle the two bonds made when the second formed.
In 2D φ is the liquid's angle (0 to π), so the spring is the liquid's, less its angular damping: in
overdamped motion the friction does that, and in Langevin the thermostat's γ.

>>> import numpy as np
>>> pos = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
>>> f = np.zeros_like(pos)
>>> angle_forces(pos, f, np.array([[0, 1, 2]]), np.array([[np.pi, 1.0, 0.0]]), np.ones(3) * 10, False)
>>> f.round(3).tolist()   # a right angle opened towards straight: i and k pushed apart, j back
[[0.0, -1.571, 0.0], [1.571, 1.571, 0.0], [-1.571, 0.0, 0.0]]
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from lqa.engines import spheres_kernels as _kernels  # (separation: the minimum-image vector of a pair)
from lqa.engines import spheres_obstacles as _obstacles  # a module, not a name: the three spheres modules import each other, in any order

__all__ = ["angle_forces", "more_forces", "field_forces", "constrain_positions", "constrain_velocities", "AngleTriples",
           "angle_substeps", "closure_in_space"]

ANGLE_RELAX = 0.5  # Brownian: μ K Σ|∇φ|² h at most this (a quarter of a deviation per body, as the springs)


@njit(cache=True)
def angle_forces(pos, force, triples, par, box, periodic):
    """Angular springs of bond triples (rows i, j, k; j the vertex): ``par`` = (φ₀, K, one-sided)."""
    d = pos.shape[1]
    u = np.zeros(3)
    w = np.zeros(3)
    for t in range(triples.shape[0]):
        i, j, k = triples[t, 0], triples[t, 1], triples[t, 2]
        lu2 = lw2 = uw = 0.0
        for a in range(d):
            x = pos[i, a] - pos[j, a]
            y = pos[k, a] - pos[j, a]
            if periodic:
                x -= box[a] * np.rint(x / box[a])
                y -= box[a] * np.rint(y / box[a])
            u[a], w[a] = x, y
            lu2 += x * x
            lw2 += y * y
            uw += x * y
        if lu2 <= 0.0 or lw2 <= 0.0:
            continue
        lu, lw = np.sqrt(lu2), np.sqrt(lw2)
        c = min(max(uw / (lu * lw), -1.0), 1.0)
        phi = np.arccos(c)
        rest, stiff = par[t, 0], par[t, 1]
        if par[t, 2] != 0.0 and phi >= rest:
            continue
        s = np.sqrt(max(1.0 - c * c, 0.0))  # sin φ = |ŵ − cos φ û|
        if s < 1e-9:
            continue  # straight or folded flat: no direction to turn in (and zero force at a rest of 0 or π)
        tau = stiff * (phi - rest)
        for a in range(d):
            eu = (w[a] / lw - c * u[a] / lu) / s
            ew = (u[a] / lu - c * w[a] / lw) / s
            fi = tau * eu / lu
            fk = tau * ew / lw
            force[i, a] += fi
            force[k, a] += fk
            force[j, a] -= fi + fk


@njit(cache=True)
def more_forces(pos, force, kind, radius, n, box, periodic, stiffness, triples, par, obs, poly, anchor, tether, gforce):
    """The step's forces after the pairs and the bonds: angle springs, obstacles' surfaces, then the
    fields (gravity and tethers, :func:`field_forces`)."""
    if triples.shape[0]:
        angle_forces(pos, force, triples, par, box, periodic)
    if obs.shape[0]:
        _obstacles.obstacle_forces(pos, force, kind, radius, n, box, periodic, stiffness, obs, poly)
    if tether.size or gforce.shape[0]:
        field_forces(pos, force, kind, n, anchor, tether, gforce, box, periodic)


@njit(cache=True)
def field_forces(pos, force, kind, n, anchor, tether, gforce, box, periodic):
    """Gravity and tethers on rows 0..n-1: F = m g − F_t (x − a).

    ``gforce[k]``: kind k's weight m g ((0, d) without gravity); ``tether[k]``: its tether's stiffness F_t
    (size 0 without tethers), a zero-length spring to the row's anchor ``anchor[i]`` (where the body was
    placed or made, or last changed type), by the minimum image across periodic sides. Each row's sum is
    its own, in row order: the same bits on any thread count.

    >>> import numpy as np
    >>> pos = np.array([[1.0, 0.0], [0.0, 2.0]]); f = np.zeros((2, 2))
    >>> field_forces(pos, f, np.array([0, 1]), 2, np.zeros((2, 2)), np.array([3.0, 0.0]),
    ...              np.array([[0.0, -1.0], [0.0, -2.0]]), np.ones(2) * 10, False)
    >>> f.tolist()   # kind 0: tethered at the origin, weight 1; kind 1: weight 2, no tether
    [[-3.0, -1.0], [0.0, -2.0]]
    """
    d = pos.shape[1]
    grav = gforce.shape[0] > 0
    teth = tether.size > 0
    for i in range(n):
        k = kind[i]
        ft = tether[k] if teth else 0.0
        for a in range(d):
            f = gforce[k, a] if grav else 0.0
            if ft != 0.0:
                x = pos[i, a] - anchor[i, a]
                if periodic:
                    x -= box[a] * np.rint(x / box[a])
                f -= ft * x
            force[i, a] += f


CONSTRAINT_TOL = 1e-10  # a pin's or slide's length is within this fraction of its target after each sub-step
CONSTRAINT_SWEEPS = 1000  # at most this many Gauss–Seidel sweeps over the constraints per sub-step


@njit(cache=True)
def bond_directions(pos, ci, cj, box, periodic, old):
    """The constrained bonds' vectors x_i − x_j (minimum image) before a sub-step's move: SHAKE's directions."""
    for c in range(ci.size):
        _kernels.separation(pos, ci[c], cj[c], box, periodic, old[c])


@njit(cache=True)
def constrain_positions(pos, vel, image, kind, radius, ci, cj, clo, chi, old, w, box, periodic, langevin, h, stat):
    """SHAKE for pin and slide bonds after a sub-step's move (docs/spheres.md, "Fields and constraints").

    Bond c (rows i, j) must have a length in [clo[c], chi[c]] (a pin: clo = chi). Each violated
    constraint in turn (Gauss–Seidel) moves its two ends along the bond's direction before the move,
    d = ``old[c]``, weighted by ``w`` (mobility μ in Brownian, 1/m in Langevin), by the multiplier λ
    that puts the length at its nearest bound to first order:

        x_i −= w_i λ d,  x_j += w_j λ d,   λ = (|r|² − L²) / (2 (w_i + w_j) r·d),

    sweeping until every length is within ``CONSTRAINT_TOL`` of its bound (or ``CONSTRAINT_SWEEPS``).
    Such moves keep the weighted centre Σ x/w of the pair (the momentum in Langevin, where each move
    also adds Δx/h to the velocity, as RATTLE's position stage does). Walls: each end is kept a radius
    inside; periodic sides: the ends are wrapped once done. ``stat[0]`` takes the largest relative
    violation left, ``stat[1]`` the most sweeps used.
    """
    d = pos.shape[1]
    nc = ci.size
    sweeps = 0
    worst = 0.0
    r = np.empty(d)
    for sweep in range(CONSTRAINT_SWEEPS):
        worst = 0.0
        for c in range(nc):
            i, j = ci[c], cj[c]
            s2 = _kernels.separation(pos, i, j, box, periodic, r)
            rd = 0.0
            dd = 0.0
            for a in range(d):
                rd += r[a] * old[c, a]
                dd += old[c, a] * old[c, a]
            lo, hi = clo[c], chi[c]
            if s2 < lo * lo:
                target = lo
            elif s2 > hi * hi:
                target = hi
            else:
                continue
            length = np.sqrt(s2)
            err = abs(length - target) / max(target, 1e-300)
            if err > worst:
                worst = err
            if err <= CONSTRAINT_TOL:
                continue
            wi, wj = w[kind[i]], w[kind[j]]
            if rd * rd < 0.01 * s2 * dd or dd == 0.0:  # the bond turned far within the sub-step: its own direction
                for a in range(d):
                    old[c, a] = r[a]
                rd = s2
            lam = (s2 - target * target) / (2.0 * (wi + wj) * rd)
            for a in range(d):
                di = -wi * lam * old[c, a]
                dj = wj * lam * old[c, a]
                pos[i, a] += di
                pos[j, a] += dj
                if langevin:
                    vel[i, a] += di / h
                    vel[j, a] += dj / h
            if not periodic:
                for b in (i, j):
                    for a in range(d):
                        lim = max(0.5 * box[a] - radius[kind[b]], 0.0)
                        pos[b, a] = min(max(pos[b, a], -lim), lim)
        sweeps = sweep + 1
        if worst <= CONSTRAINT_TOL:
            break
    if periodic:
        for c in range(nc):
            for b in (ci[c], cj[c]):
                for a in range(d):
                    half = 0.5 * box[a]
                    x = pos[b, a]
                    if x >= half or x < -half:
                        q = np.floor((x + half) / box[a])
                        x -= q * box[a]
                        if x >= half:
                            x -= box[a]
                            q += 1.0
                        pos[b, a] = x
                        image[b, a] += int(q)
    stat[0] = max(stat[0], worst)
    stat[1] = max(stat[1], float(sweeps))


@njit(cache=True)
def constrain_velocities(vel, pos, kind, ci, cj, clo, chi, inv_mass, box, periodic):
    """RATTLE's velocity stage (Langevin): a pin's ends have no relative velocity along the bond, a slide's
    none outwards at its bound (MAX) or inwards at MIN; removed mass-weighted (momentum kept), a few
    Gauss–Seidel sweeps until the largest left is below 1e-12 of the relative speed."""
    d = pos.shape[1]
    r = np.empty(d)
    for sweep in range(100):
        worst = 0.0
        for c in range(ci.size):
            i, j = ci[c], cj[c]
            s2 = _kernels.separation(pos, i, j, box, periodic, r)
            u = 0.0
            if s2 <= 0.0:
                continue
            length = np.sqrt(s2)
            for a in range(d):
                r[a] /= length
                u += (vel[i, a] - vel[j, a]) * r[a]
            lo, hi = clo[c], chi[c]
            pin = lo == hi
            at_hi = length >= hi * (1.0 - 1e-8)
            at_lo = length <= lo * (1.0 + 1e-8)
            if not (pin or (at_hi and u > 0.0) or (at_lo and u < 0.0)):
                continue
            worst = max(worst, abs(u))
            wi, wj = inv_mass[kind[i]], inv_mass[kind[j]]
            g = u / (wi + wj)
            for a in range(d):
                vel[i, a] -= wi * g * r[a]
                vel[j, a] += wj * g * r[a]
        if worst <= 1e-12:
            break


def no_triples() -> tuple[np.ndarray, np.ndarray]:
    """The kernel's arguments for a model without angle springs."""
    return np.zeros((0, 3), dtype=np.int64), np.zeros((0, 3))


class AngleTriples:
    """The bond triples of the stiff types' bodies, as the kernel's rows, rebuilt when bonds or rows change.

    A plain ``angle stiffness K`` rests at the angle the triple had when it first appeared (the
    second bond formed, or the vertex took a stiff type): the rebuild after a bond runs before the
    next step, so that is the angle at the bond's forming. Rests are kept by (vertex uid, its kind,
    the two end uids), so they survive rows moving and are new when the vertex changes type.
    """

    def __init__(self, types):
        self.specs = [t.angle for t in types]
        self.any = any(s is not None for s in self.specs)
        self._rest: dict[tuple, float] = {}

    def rows(self, bodies, pos: np.ndarray, box: np.ndarray, periodic: bool) -> tuple[np.ndarray, np.ndarray]:
        """(T, 3) rows i, j, k and (T, 3) parameters (φ₀, K, one-sided) for every stiff vertex's bond pairs."""
        if not self.any:
            return no_triples()
        out, par, rest = [], [], {}
        for j in bodies:
            spec = self.specs[j.kind]
            if spec is None or len(j.bonds) < 2:
                continue
            ends = sorted(j.bonds, key=lambda q: q.uid)
            for x in range(len(ends)):
                for y in range(x + 1, len(ends)):
                    i, k = ends[x], ends[y]
                    if spec.mode == "formed":
                        key = (j.uid, j.kind, i.uid, k.uid)
                        phi0 = self._rest.get(key)
                        if phi0 is None:
                            phi0 = _angle(pos[i.row], pos[j.row], pos[k.row], box, periodic)
                        rest[key] = phi0
                    else:
                        phi0 = math.radians(spec.degrees)
                    out.append((i.row, j.row, k.row))
                    par.append((phi0, spec.stiffness, 1.0 if spec.mode == "min" else 0.0))
        self._rest = rest  # triples that are gone forget their rests
        return np.array(out, dtype=np.int64).reshape(-1, 3), np.array(par, dtype=float).reshape(-1, 3)


def _angle(xi, xj, xk, box, periodic) -> float:
    u, w = xi - xj, xk - xj
    if periodic:
        u = u - box * np.rint(u / box)
        w = w - box * np.rint(w / box)
    n = float(np.linalg.norm(u) * np.linalg.norm(w))
    return math.acos(min(max(float(u @ w) / n, -1.0), 1.0)) if n > 0 else math.pi


def angle_substeps(model, dt: float, mobility: np.ndarray, langevin: bool, relax_omega: float) -> int:
    """Sub-steps the angle springs need (docs/spheres.md, "Sub-steps").

    For a vertex j with bonds of length ℓ (the two radii: a type's bond to its own kind), the
    spring's stiffness along the move that bends it is at most K Σ|∇φ|² ≤ 6K/ℓ² (ends 1/ℓ² each,
    the vertex 4/ℓ²), times the (valence − 1) triples it shares a body with. Brownian: μ·that·h ≤ 0.5;
    Langevin: √(that/m)·h ≤ ``relax_omega``.

    >>> from lqa import load_text
    >>> m = load_text("world spheres { }\\ntype L { shape circle 0.5; valence 2; diffusion 0.1; angle stiffness 50 rest 180 }\\n")
    >>> angle_substeps(m, 1 / 60, np.array([1.0]), False, 0.3)
    10
    """
    n = 1
    for k, t in enumerate(model.types):
        if t.angle is None or t.valence < 2:
            continue
        ell = 2 * t.shape.size
        lam = 6 * t.angle.stiffness / ell ** 2 * max(1, t.valence - 1)
        if langevin:
            n = max(n, math.ceil(math.sqrt(lam / t.mass) * dt / relax_omega))
        else:
            n = max(n, math.ceil(float(mobility[k]) * lam * dt / ANGLE_RELAX))
    return n


def closure_in_space(model, bodies, pos: np.ndarray, edges: np.ndarray, catalyst: np.ndarray, radius: np.ndarray,
                     box: np.ndarray, periodic: bool) -> int:
    """The catalysts that a substrate cannot leave from (lqa/chem/closure3d.py): ``enclosed`` in 3D.

    ``bodies`` the bonded bodies then the free catalysts (rows of ``pos``, as the engine's closure
    cache lists them), ``catalyst`` which of them are catalysts; the substrate's radius is
    :func:`lqa.chem.closure3d.probe_radius`.
    """
    from lqa.chem.closure3d import enclosed, probe_radius

    cats = np.flatnonzero(catalyst)
    links = np.flatnonzero(~catalyst)
    if not cats.size or not links.size:
        return 0
    r_link = radius[[bodies[i].kind for i in links.tolist()]]
    inside = enclosed(pos[links], r_link, edges, pos[cats], probe_radius(model), box, periodic)
    return int(np.count_nonzero(inside))
