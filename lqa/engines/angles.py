"""Bond angle stiffness: an angular spring at a body between each two of its bonds.

pymunk's own rotary springs act on body angles, not on the angle between two
bonds, so the spring is applied here as forces on the three bodies of each
bond triple i-j-k (j the vertex), every (sub)step, with numpy over all
triples at once. The energy ``K (phi - phi0)^2 / 2`` of the unsigned angle phi
at j depends only on the three positions, so the forces sum to zero and
exert no torque: momentum and angular momentum are kept.

>>> import numpy as np
>>> xi, xj, xk = np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]]), np.array([[0.0, 1.0]])
>>> phi, fi, fj, fk = angle_forces(xi, xj, xk, np.zeros((1, 2)), np.zeros((1, 2)), np.zeros((1, 2)),
...                                 np.array([np.pi]), np.array([1.0]), np.array([0.0]), np.array([False]))
>>> round(float(np.degrees(phi[0]))), fi.round(3).tolist(), (fi + fj + fk).round(12).tolist()
(90, [[0.0, -1.571]], [[0.0, 0.0]])
"""
from __future__ import annotations

import math

import numpy as np

from lqa.lang.model import AngleSpec

DAMPING_RATIO = 0.5  # of each angular spring, as the default bond spring's


def angle_between(xi, xj, xk) -> float:
    """The unsigned angle (radians, 0..pi) at xj between the bonds to xi and xk.

    >>> round(math.degrees(angle_between((1, 0), (0, 0), (-1, 1))))
    135
    """
    ux, uy = xi[0] - xj[0], xi[1] - xj[1]
    wx, wy = xk[0] - xj[0], xk[1] - xj[1]
    return abs(math.atan2(ux * wy - uy * wx, ux * wx + uy * wy))


def _perp_grad(v: np.ndarray) -> np.ndarray:
    """d(angle of v)/dv = (-vy, vx) / |v|^2, row by row."""
    n2 = np.einsum("ij,ij->i", v, v)
    n2 = np.where(n2 > 0, n2, np.inf)
    return np.stack((-v[:, 1], v[:, 0]), axis=1) / n2[:, None]


def angle_forces(xi, xj, xk, vi, vj, vk, phi0, stiffness, damping, one_sided):
    """Forces of angular springs on the bodies of bond triples i-j-k (arrays of shape (N, 2)).

    ``phi0`` rest angles (radians), ``stiffness`` K, ``damping`` c (the force
    on the angle's rate of change), ``one_sided`` rows push only while the
    angle is below phi0. Returns the angles and the forces on i, j and k.
    """
    u, w = xi - xj, xk - xj
    theta = np.arctan2(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0], np.einsum("ij,ij->i", u, w))
    sign = np.where(theta < 0, -1.0, 1.0)
    phi = np.abs(theta)
    gi = -_perp_grad(u) * sign[:, None]  # d phi / d xi
    gk = _perp_grad(w) * sign[:, None]  # d phi / d xk
    gj = -(gi + gk)
    rate = np.einsum("ij,ij->i", gi, vi) + np.einsum("ij,ij->i", gj, vj) + np.einsum("ij,ij->i", gk, vk)
    active = ~one_sided | (phi < phi0)
    torque = np.where(active, -stiffness * (phi - phi0) - damping * rate, 0.0)
    return phi, gi * torque[:, None], gj * torque[:, None], gk * torque[:, None]


class AngleSprings:
    """The bond triples of the bodies whose type has ``angle stiffness`` and their rest angles.

    Nodes are the engine's particles (anything with ``kind``, ``bonds`` and a
    ``body`` with ``position``, ``velocity``, ``mass`` and ``apply_force_at_world_point``).
    The engine calls :meth:`bonded` and :meth:`unbonded` as bonds come and go,
    :meth:`changed` when a body changes type, and :meth:`apply` before each
    pymunk step.
    """

    def __init__(self, specs: list[AngleSpec | None]):
        self.specs = specs
        self.rest: dict[tuple, float] = {}  # (vertex, end, end) -> rest angle of 'formed' springs
        self._triples: list[tuple] | None = None
        self.last_angles = np.zeros(0)

    def _spec(self, node) -> AngleSpec | None:
        return self.specs[node.kind]

    @staticmethod
    def _key(j, i, k) -> tuple:
        return (j, i, k) if id(i) < id(k) else (j, k, i)

    def bonded(self, a, b) -> None:
        """A bond a-b formed: at each end, new triples with the end's other bonds; 'formed' rests now."""
        for j, new in ((a, b), (b, a)):
            spec = self._spec(j)
            if spec is None:
                continue
            for other in j.bonds:
                if other is not new and spec.mode == "formed":
                    self.rest[self._key(j, other, new)] = angle_between(
                        tuple(other.body.position), tuple(j.body.position), tuple(new.body.position))
        self._triples = None

    def unbonded(self, a, b) -> None:
        for j, gone in ((a, b), (b, a)):
            for other in j.bonds:
                self.rest.pop(self._key(j, other, gone), None)
        self._triples = None

    def changed(self, node) -> None:
        """A body's type changed: its spring (and its rest angles) follow the new type."""
        for key in [k for k in self.rest if k[0] is node]:
            del self.rest[key]
        spec = self._spec(node)
        if spec is not None and spec.mode == "formed":
            ends = list(node.bonds)
            for x in range(len(ends)):
                for y in range(x + 1, len(ends)):
                    self.rest[self._key(node, ends[x], ends[y])] = angle_between(
                        tuple(ends[x].body.position), tuple(node.body.position), tuple(ends[y].body.position))
        self._triples = None

    def forget(self) -> None:
        self._triples = None

    def triples(self, nodes) -> list[tuple]:
        """(i, j, k, rest radians, K, one-sided) for every two bonds of every stiff vertex."""
        if self._triples is None:
            out = []
            for j in nodes:
                spec = self._spec(j)
                if spec is None or len(j.bonds) < 2:
                    continue
                ends = list(j.bonds)
                for x in range(len(ends)):
                    for y in range(x + 1, len(ends)):
                        i, k = ends[x], ends[y]
                        if spec.mode == "formed":
                            rest = self.rest.get(self._key(j, i, k))
                            if rest is None:
                                continue
                        else:
                            rest = math.radians(spec.degrees)
                        out.append((i, j, k, rest, spec.stiffness, spec.mode == "min"))
            self._triples = out
        return self._triples

    def apply(self, nodes) -> None:
        """Add each triple's spring forces to its three bodies (pymunk clears forces after a step)."""
        triples = self.triples(nodes)
        if not triples:
            self.last_angles = np.zeros(0)
            return
        bodies = {}
        for i, j, k, *_ in triples:
            for p in (i, j, k):
                bodies.setdefault(p, len(bodies))
        order = list(bodies)
        pos = np.array([tuple(p.body.position) for p in order], dtype=float)
        vel = np.array([tuple(p.body.velocity) for p in order], dtype=float)
        mass = np.array([p.body.mass for p in order], dtype=float)
        ii = np.array([bodies[t[0]] for t in triples])
        jj = np.array([bodies[t[1]] for t in triples])
        kk = np.array([bodies[t[2]] for t in triples])
        rest = np.array([t[3] for t in triples])
        stiff = np.array([t[4] for t in triples])
        one_sided = np.array([t[5] for t in triples], dtype=bool)
        u2 = np.einsum("ij,ij->i", pos[ii] - pos[jj], pos[ii] - pos[jj])
        w2 = np.einsum("ij,ij->i", pos[kk] - pos[jj], pos[kk] - pos[jj])
        # The moment of the two ends turning about the vertex: 1/I = 1/(m_i r_i^2) + 1/(m_k r_k^2).
        inv = np.where((u2 > 0) & (w2 > 0),
                       1 / (mass[ii] * np.maximum(u2, 1e-300)) + 1 / (mass[kk] * np.maximum(w2, 1e-300)), np.inf)
        damping = 2 * DAMPING_RATIO * np.sqrt(stiff / inv)
        phi, fi, fj, fk = angle_forces(pos[ii], pos[jj], pos[kk], vel[ii], vel[jj], vel[kk], rest, stiff, damping,
                                       one_sided)
        self.last_angles = phi
        force = np.zeros_like(pos)
        np.add.at(force, ii, fi)
        np.add.at(force, jj, fj)
        np.add.at(force, kk, fk)
        for p, (fx, fy), (x, y) in zip(order, force.tolist(), pos.tolist()):
            p.body.apply_force_at_world_point((fx, fy), (x, y))
