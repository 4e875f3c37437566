"""Static obstacles of ``world spheres``: soft repulsive surfaces, in compiled code (2D and 3D).

In 2D the liquid's obstacles (``obstacle circle R at P``, ``obstacle box``, ``obstacle polygon``,
``wall``: lqa/lang/geometry.py); in 3D balls and planes::

    obstacle sphere 2 at (0, 0, 0) (4, 4, 4)     # a ball of radius 2 at each point
    obstacle plane (0, 0, -3) normal (0, 0, 1)   # solid below z = -3: bodies stay above it

Each is a surface with a signed distance s (negative inside) and an outward normal n̂; a body of
radius r closer than r to it is pushed out by F = K (r − s) n̂, K the repulsion's stiffness of two bodies of its kind:
an obstacle acts as a body of infinite mass would. Soft, not reflecting, because the forces stay
continuous (the Langevin splitting and the overdamped step both take them as they take the pair
repulsion, under the same sub-step rule), a body pressed between an obstacle and others is
resolved by the same forces as a crowd, and one kernel serves every shape (reflection off a
polygon's corner or a ball needs its own geometry per shape). A body's centre inside an obstacle
costs K r²/2 ≈ 25 kT at the chosen K, so it does not happen in practice; the ``escaped`` invariant
counts it if it does.

>>> import numpy as np
>>> from lqa.lang.geometry import Obstacle
>>> obs, poly = obstacle_table((Obstacle("sphere", ((0.0, 0.0, 0.0),), radius=2.0),), 3)
>>> signed_distance(np.array([[3.0, 0.0, 0.0], [0.5, 0.0, 0.0]]), obs, poly, np.ones(3) * 10, False).round(3).tolist()
[1.0, -1.5]
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from lqa.engines import spheres_kernels as _kernels  # its xoshiro stream (the module imports this one first)
from lqa.lang.geometry import Obstacle, convex, signed_area
from lqa.lang.source import LqaError

__all__ = ["obstacle_table", "obstacle_forces", "signed_distance", "check_obstacles", "clear_of"]

BALL, CAPSULE, POLYGON, PLANE = 0, 1, 2, 3


def obstacle_table(obstacles: tuple[Obstacle, ...], dims: int) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's rows, (M, 8) floats: a kind code then its numbers; and polygon corners (V, 2), CCW.

    ball: centre (3), R; capsule (a wall piece): a (2), b (2), R; polygon: first corner, corners;
    plane: a point (3), the unit normal (3), pointing to the free side.
    """
    rows, corners = [], []
    for ob in obstacles:
        row = np.zeros(8)
        if ob.kind in ("circle", "sphere"):
            c = tuple(ob.points[0]) + (0.0,) * (3 - len(ob.points[0]))
            row[0], row[1:4], row[4] = BALL, c, ob.radius
        elif ob.kind == "segment":
            (ax, ay), (bx, by) = ob.points
            row[0], row[1:6] = CAPSULE, (ax, ay, bx, by, ob.radius)
        elif ob.kind == "polygon":
            v = ob.vertices  # counter-clockwise
            row[0], row[1], row[2] = POLYGON, len(corners), len(v)
            corners += list(v)
        elif ob.kind == "plane":
            p, n = (np.asarray(q, dtype=float) for q in ob.points)
            row[0], row[1:4], row[4:7] = PLANE, p, n / max(float(np.linalg.norm(n)), 1e-300)
        else:
            raise ValueError(f"world spheres has no obstacle '{ob.kind}'")
        rows.append(row)
    return np.array(rows).reshape(-1, 8), np.array(corners, dtype=float).reshape(-1, 2)


@njit(cache=True)
def _surface(x, ob, poly, box, periodic, d, nv):
    """Signed distance from point x to obstacle row ``ob`` (negative inside); its outward normal into nv."""
    kind = int(ob[0])
    for a in range(3):
        nv[a] = 0.0
    if kind == BALL or kind == CAPSULE:
        # the nearest point q of the centre (ball) or of the segment a-b (capsule)
        q = np.zeros(3)
        rad = ob[4] if kind == BALL else ob[5]
        for a in range(d):
            q[a] = ob[1 + a]
        if kind == CAPSULE:
            ex, ey = ob[3] - ob[1], ob[4] - ob[2]
            dx, dy = x[0] - ob[1], x[1] - ob[2]
            if periodic:
                dx -= box[0] * np.rint(dx / box[0])
                dy -= box[1] * np.rint(dy / box[1])
            len2 = ex * ex + ey * ey
            u = min(max((dx * ex + dy * ey) / len2, 0.0), 1.0) if len2 > 0.0 else 0.0
            q[0] = ob[1] + u * ex
            q[1] = ob[2] + u * ey
        r2 = 0.0
        for a in range(d):
            y = x[a] - q[a]
            if periodic:
                y -= box[a] * np.rint(y / box[a])
            nv[a] = y
            r2 += y * y
        r = np.sqrt(r2)
        if r > 0.0:
            for a in range(d):
                nv[a] /= r
        else:
            nv[0] = 1.0
        return r - rad
    if kind == PLANE:
        s = 0.0
        for a in range(3):
            nv[a] = ob[4 + a]
            s += (x[a] - ob[1 + a]) * ob[4 + a]
        return s
    # a convex polygon, corners counter-clockwise: the nearest edge, inside if left of every edge
    first, count = int(ob[1]), int(ob[2])
    ox, oy = poly[first, 0], poly[first, 1]
    px, py = x[0] - ox, x[1] - oy
    if periodic:
        px -= box[0] * np.rint(px / box[0])
        py -= box[1] * np.rint(py / box[1])
    px += ox
    py += oy
    best = np.inf
    inside = True
    bx = by = 0.0
    ex_out = ey_out = 0.0
    for e in range(count):
        ax, ay = poly[first + e, 0], poly[first + e, 1]
        cx, cy = poly[first + (e + 1) % count, 0], poly[first + (e + 1) % count, 1]
        ex, ey = cx - ax, cy - ay
        if ex * (py - ay) - ey * (px - ax) < 0.0:
            inside = False
        len2 = ex * ex + ey * ey
        u = min(max(((px - ax) * ex + (py - ay) * ey) / len2, 0.0), 1.0) if len2 > 0.0 else 0.0
        qx, qy = ax + u * ex - px, ay + u * ey - py
        dist = np.sqrt(qx * qx + qy * qy)
        if dist < best:
            best, bx, by = dist, qx, qy
            ln = np.sqrt(len2) if len2 > 0.0 else 1.0
            ex_out, ey_out = ey / ln, -ex / ln  # the edge's outward normal (CCW corners)
    if inside:
        nv[0], nv[1] = ex_out, ey_out
        return -best
    if best > 0.0:
        nv[0], nv[1] = -bx / best, -by / best
    else:
        nv[0], nv[1] = ex_out, ey_out
    return best


@njit(cache=True)
def obstacle_forces(pos, force, kind, radius, n, box, periodic, stiffness, obs, poly):
    """Add F = K (r − s) n̂ to every body closer than its radius r to an obstacle's surface."""
    d = pos.shape[1]
    if obs.shape[0] == 0:
        return
    x = np.zeros(3)
    nv = np.zeros(3)
    for i in range(n):
        r = radius[kind[i]]
        for a in range(d):
            x[a] = pos[i, a]
        for m in range(obs.shape[0]):
            s = _surface(x, obs[m], poly, box, periodic, d, nv)
            if s < r:
                f = stiffness[kind[i], kind[i]] * (r - s)
                for a in range(d):
                    force[i, a] += f * nv[a]


@njit(cache=True)
def _distances(pts, obs, poly, box, periodic, out):
    d = pts.shape[1]
    x = np.zeros(3)
    nv = np.zeros(3)
    for i in range(pts.shape[0]):
        for a in range(d):
            x[a] = pts[i, a]
        best = np.inf
        for m in range(obs.shape[0]):
            best = min(best, _surface(x, obs[m], poly, box, periodic, d, nv))
        out[i] = best


def signed_distance(points: np.ndarray, obs: np.ndarray, poly: np.ndarray, box: np.ndarray,
                    periodic: bool) -> np.ndarray:
    """The signed distance of each point to the nearest obstacle (inf without any; negative inside)."""
    pts = np.ascontiguousarray(points, dtype=float).reshape(len(points), -1)
    out = np.full(len(pts), np.inf)
    if len(obs) and len(pts):
        _distances(pts, obs, poly, np.asarray(box, dtype=float), bool(periodic), out)
    return out


def clear_of(points: np.ndarray, radius: np.ndarray, obs: np.ndarray, poly: np.ndarray, box, periodic: bool) -> np.ndarray:
    """Which points keep at least their radius from every obstacle (a body there overlaps none)."""
    return signed_distance(points, obs, poly, box, periodic) >= np.asarray(radius, dtype=float)


def check_obstacles(model) -> list[LqaError]:
    """world spheres' obstacles: the plane's in 2D and the space's in 3D, positive sizes, inside the box."""
    w, errs = model.world, []
    dims = int(w.dims)
    box = np.array([*w.size, w.depth][:dims], dtype=float)
    unbouncy: list = []
    for ob in model.obstacles:
        if ob.solid and dims != 3:
            errs.append(LqaError(f"{ob.describe()} is an obstacle of 3D space; this world is 2D", ob.span,
                                 "add 'dims 3' and 'size X x Y x Z', or use 'obstacle circle R at (x, y)'"))
            continue
        if not ob.solid and dims == 3:
            errs.append(LqaError(f"{ob.describe()} is a 2D form; world spheres in 3D has spheres and planes", ob.span,
                                 "write 'obstacle sphere R at (x, y, z)' or 'obstacle plane (x, y, z) normal (a, b, c)'"))
            continue
        if (ob.friction != Obstacle.friction or ob.elasticity != Obstacle.elasticity) and ob.span not in unbouncy:
            unbouncy.append(ob.span)  # once a line: 'obstacle circle R at P Q ...' is an obstacle per point
            where = ob.spans.get("elasticity") or ob.spans.get("friction") or ob.span  # (at the option itself)
            errs.append(LqaError("world spheres' obstacles are soft surfaces without friction or elasticity", where,
                                 "remove 'friction' and 'elasticity', or use the liquid engine ('world { ... }')"))
        if ob.kind in ("circle", "sphere", "segment") and not ob.radius > 0:
            errs.append(LqaError(f"{ob.describe()} needs a positive size", ob.span))
            continue
        if ob.kind == "segment" and ob.points[0] == ob.points[1]:
            errs.append(LqaError("a wall piece from a point to itself has no length", ob.span, "give two different points"))
            continue
        if ob.kind == "polygon" and (abs(signed_area(ob.points)) < 1e-12 or not convex(ob.points)):
            errs.append(LqaError("an obstacle polygon must be convex, with area, its corners in order round it",
                                 ob.span, "split a concave shape into convex pieces, one 'obstacle polygon' each"))
            continue
        if ob.kind == "plane":
            if not any(ob.points[1]):
                errs.append(LqaError("a plane's normal cannot be (0, 0, 0)", ob.span))
                continue
            if w.boundary == "periodic":
                errs.append(LqaError("a plane in a periodic box would meet itself across the sides", ob.span,
                                     "use 'boundary walls', or spheres as obstacles"))
                continue
        if ob.kind == "plane":
            corners = np.array(np.meshgrid(*[[-b / 2, b / 2] for b in box])).reshape(3, -1).T
            n = np.asarray(ob.points[1], dtype=float)
            side = (corners - np.asarray(ob.points[0])) @ n
            if side.max() <= 0:
                errs.append(LqaError(f"{ob.describe()} leaves no room: the whole box is behind it", ob.span,
                                     "turn the normal round"))
            continue
        pts = np.asarray(ob.points, dtype=float)
        reach = ob.radius if ob.kind != "polygon" else 0.0
        if np.any(pts.max(axis=0) + reach <= -box / 2) or np.any(pts.min(axis=0) - reach >= box / 2):
            errs.append(LqaError(f"{ob.describe()} lies wholly outside the box", ob.span))
    return errs


def free_volume(model) -> float:
    """The box's volume (area) less what 3D obstacles take of it (balls and the half-spaces behind
    planes, overlaps counted twice: a rough figure for the placement check)."""
    w = model.world
    box = np.array([*w.size, w.depth][:int(w.dims)], dtype=float)
    total = float(np.prod(box))
    for ob in model.obstacles:
        if ob.kind == "sphere":
            total -= 4 / 3 * math.pi * ob.radius ** 3
        elif ob.kind == "plane":
            n = np.asarray(ob.points[1], dtype=float)
            n = n / np.linalg.norm(n)
            # the box's extent along n, and where the plane cuts it: the share behind it, as if a slab
            half = float(np.abs(n) @ box) / 2
            s = float(np.asarray(ob.points[0]) @ n)
            total -= total * min(max((s + half) / (2 * half), 0.0), 1.0)
    return max(total, 0.0)


@njit(cache=True)
def _place(box, radius_of, kinds, tries, state, out, nc, obs, poly, periodic):
    """Random sequential addition clear of the obstacles (the 3D placement of spheres_kernels'
    ``random_addition``, with each spot also kept its radius from every obstacle's surface)."""
    d = box.size
    n = kinds.size
    ncells = 1
    for a in range(d):
        ncells *= nc[a]
    head = np.full(ncells, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    cc = np.empty(d, dtype=np.int64)
    x = np.zeros(3)
    nv = np.zeros(3)
    for i in range(n):
        r = radius_of[kinds[i]]
        ok = False
        for _ in range(tries):
            for a in range(d):
                lim = max(0.5 * box[a] - r, 0.0)
                out[i, a] = (2.0 * _kernels.uniform(state) - 1.0) * lim
                x[a] = out[i, a]
                k = int((out[i, a] / box[a] + 0.5) * nc[a])
                cc[a] = min(max(k, 0), nc[a] - 1)
            ok = True
            for m in range(obs.shape[0]):
                if _surface(x, obs[m], poly, box, periodic, d, nv) < r:
                    ok = False
                    break
            if not ok:
                continue
            ok = _kernels.spot_is_clear(out, i, r, cc, nc, head, nxt, kinds, radius_of)
            if ok:
                break
        if not ok:
            return i
        _kernels.file_placed(i, cc, nc, head, nxt)
    return n


def place_clear(box: np.ndarray, radius_of: np.ndarray, kinds: np.ndarray, tries: int, state: np.ndarray,
                cells: np.ndarray, obs: np.ndarray, poly: np.ndarray, periodic: bool = False) -> np.ndarray:
    """3D placement that keeps clear of the obstacles: (N, 3) positions, or a ValueError if they do not fit."""
    out = np.zeros((kinds.size, box.size))
    placed = _place(box, radius_of, kinds, tries, state, out, cells, obs, poly, bool(periodic))
    if placed < kinds.size:
        raise ValueError(f"only {placed} of {kinds.size} spheres found room in the box beside its obstacles")
    return out
