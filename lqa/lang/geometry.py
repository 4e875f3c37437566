"""Shapes of space, engine-neutral: static obstacles, and the checks of the arena, obstacles and regions.

Regions (a disc, a box, the whole arena) are :class:`lqa.lang.model.Region`, shared
by placements and sources; :func:`inner_area` adds where a body of some radius
fits in one. An :class:`Obstacle` is
a static wall piece (a thick segment, a disc or a convex polygon) with a
signed distance, so placement and the ``escaped`` invariant can tell whether
a body overlaps it. Nothing here knows pymunk: each engine builds its own
shapes from these.

>>> import numpy as np
>>> Obstacle("circle", ((0.0, 0.0),), radius=1.0).distance(np.array([3.0]), np.array([0.0])).tolist()
[2.0]
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lqa.lang.source import Span

__all__ = ["Obstacle", "clearance", "convex", "inner_area", "signed_area", "check_geometry"]

_NO_SPAN = Span(0, 0)
SOLID_KINDS = ("sphere", "plane")  # obstacles of 3D space; the others are of the plane


# ---- regions (lqa.lang.model.Region: a disc or a box) ------------------------------
def inner_area(region, margin: float) -> float:
    """Area of the points of a :class:`lqa.lang.model.Region` where a disc of radius ``margin`` fits inside.

    >>> from lqa.lang.model import Region
    >>> inner_area(Region("disc", radius=3.0), 1.0) == math.pi * 4, inner_area(Region("box", size=(4.0, 2.0)), 0.5)
    (True, 3.0)
    """
    if region.kind == "disc":
        return math.pi * max(region.radius - margin, 0.0) ** 2
    return max(region.size[0] - 2 * margin, 0.0) * max(region.size[1] - 2 * margin, 0.0)


# ---- obstacles -------------------------------------------------------------
def signed_area(points) -> float:
    """Shoelace area: positive for counter-clockwise corners.

    >>> signed_area([(0, 0), (1, 0), (0, 1)])
    0.5
    """
    p = np.asarray(points, dtype=float)
    x, y = p[:, 0], p[:, 1]
    return float(0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def convex(points) -> bool:
    """Whether the corners, in order, make a convex polygon that winds once (collinear corners allowed).

    >>> convex([(0, 0), (2, 0), (2, 2), (0, 2)]), convex([(0, 0), (2, 0), (1, 0.5), (2, 2), (0, 2)])
    (True, False)
    """
    p = np.asarray(points, dtype=float)
    if len(p) < 3 or abs(signed_area(p)) < 1e-12:
        return False
    e = np.roll(p, -1, axis=0) - p
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    scale = 1e-12 * float(np.max(np.abs(e))) ** 2
    if (turn > scale).any() and (turn < -scale).any():
        return False
    # Same-signed turns can still wind twice (a pentagram): the edge directions must turn through 2 pi once.
    heading = np.arctan2(e[:, 1], e[:, 0])
    total = np.angle(np.exp(1j * (np.roll(heading, -1) - heading))).sum()
    return bool(abs(abs(total) - 2 * math.pi) < 1e-6)


def _segment_distance(x: np.ndarray, y: np.ndarray, a, b) -> np.ndarray:
    """Distance from points to the segment a-b."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    length2 = dx * dx + dy * dy
    u = np.clip(((x - ax) * dx + (y - ay) * dy) / length2, 0.0, 1.0) if length2 > 0 else np.zeros_like(x)
    return np.hypot(x - ax - u * dx, y - ay - u * dy)


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: ``segment`` (two points, ``radius`` = half its thickness),
    ``circle`` (one centre and a ``radius``) or ``polygon`` (convex corners); in 3D ``sphere``
    (one centre (x, y, z) and a ``radius``) or ``plane`` (a point and a normal, solid behind it)."""

    kind: str
    points: tuple[tuple[float, float], ...]
    radius: float = 0.0
    friction: float = 0.5
    elasticity: float = 0.0
    span: Span = _NO_SPAN
    spans: dict = field(default_factory=dict, compare=False, hash=False, repr=False)  # option -> where written

    @property
    def vertices(self) -> tuple[tuple[float, float], ...]:
        """A polygon's corners, counter-clockwise."""
        if self.kind == "polygon" and signed_area(self.points) < 0:
            return tuple(reversed(self.points))
        return self.points

    @property
    def area(self) -> float:
        if self.kind == "circle":
            return math.pi * self.radius ** 2
        if self.kind == "segment":
            (ax, ay), (bx, by) = self.points
            return 2 * self.radius * math.hypot(bx - ax, by - ay) + math.pi * self.radius ** 2
        return abs(signed_area(self.points))

    def bounds(self) -> tuple[float, float, float, float]:
        p = np.asarray(self.points, dtype=float)
        r = self.radius if self.kind != "polygon" else 0.0
        return (float(p[:, 0].min() - r), float(p[:, 1].min() - r), float(p[:, 0].max() + r), float(p[:, 1].max() + r))

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distance from each point to the obstacle's surface: negative inside.

        >>> wall = Obstacle("segment", ((0.0, 0.0), (4.0, 0.0)), radius=0.5)
        >>> wall.distance(np.array([2.0, 2.0, 6.0]), np.array([0.0, 2.0, 0.0])).tolist()
        [-0.5, 1.5, 1.5]
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if self.kind == "circle":
            (cx, cy), = self.points
            return np.hypot(x - cx, y - cy) - self.radius
        if self.kind == "segment":
            return _segment_distance(x, y, *self.points) - self.radius
        v = self.vertices
        edges = list(zip(v, v[1:] + v[:1]))
        d = np.min([_segment_distance(x, y, a, b) for a, b in edges], axis=0)
        inside = np.all([(b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) >= 0 for a, b in edges], axis=0)
        return np.where(inside, -d, d)

    @property
    def solid(self) -> bool:
        """A 3D obstacle (``sphere``, ``plane``: world spheres in 3D, lqa/engines/spheres_obstacles.py)."""
        return self.kind in SOLID_KINDS

    def describe(self) -> str:
        """How messages name it: ``the obstacle circle 1 at (0, 2)``."""
        if self.kind == "sphere":
            return f"the obstacle sphere {self.radius:g} at ({', '.join(f'{v:g}' for v in self.points[0])})"
        if self.kind == "plane":
            (p, n) = self.points
            return (f"the obstacle plane ({', '.join(f'{v:g}' for v in p)}) normal "
                    f"({', '.join(f'{v:g}' for v in n)})")
        if self.kind == "circle":
            (cx, cy), = self.points
            return f"the obstacle circle {self.radius:g} at ({cx:g}, {cy:g})"
        if self.kind == "segment":
            (ax, ay), (bx, by) = self.points
            return f"the wall ({ax:g}, {ay:g}) ({bx:g}, {by:g})"
        return "the obstacle polygon " + " ".join(f"({x:g}, {y:g})" for x, y in self.points)


def clearance(obstacles: tuple[Obstacle, ...], x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest obstacle's surface (inf without obstacles; negative inside one).

    >>> clearance((), np.zeros(2), np.zeros(2)).tolist()
    [inf, inf]
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    out = np.full(np.broadcast(x, y).shape, np.inf)
    for ob in obstacles:
        out = np.minimum(out, ob.distance(x, y))
    return out


# ---- checks ------------------------------------------------------------------
UNSUPPORTED_BOUNDARIES = ("periodic", "wrap", "torus")
PERIODIC_WHY = ("a periodic boundary is not available for the liquid engine: pymunk has no periodic space, so "
                "contacts, reactions and bonds across the seam would be missed or pulled the long way round")


def check_geometry(model) -> list:
    """Located errors for the arena's shape, obstacles and placement regions (called by :func:`lqa.lang.check.check`)."""
    from lqa.lang.source import LqaError

    errs: list[LqaError] = []
    w = model.world
    if w.boundary in UNSUPPORTED_BOUNDARIES:
        errs.append(LqaError(PERIODIC_WHY, w.spans.get("boundary"),
                             "use 'boundary walls' or 'boundary circle'; docs/chemistries.md "
                             "(Periodic boundaries) says what periodicity would take"))
    if w.boundary == "circle" and w.size[0] != w.size[1]:
        errs.append(LqaError(f"a circular arena needs a square size, its diameter twice: not {w.size[0]:g} x "
                             f"{w.size[1]:g}", w.spans.get("size") or w.spans.get("boundary"),
                             f"for a circle of radius {w.size[0] / 2:g}, write 'size {w.size[0]:g} x {w.size[0]:g}'"))
    arena = w.arena
    ax0, ay0, ax1, ay1 = arena.bounds
    for ob in getattr(model, "obstacles", ()):
        if ob.solid:  # a 3D obstacle: refused by lqa.lang.check on engines without them
            continue
        if ob.kind == "circle" and not ob.radius > 0:
            errs.append(LqaError(f"an obstacle circle needs a positive radius, not {ob.radius:g}", ob.span))
            continue
        if ob.kind == "segment" and ob.points[0] == ob.points[1]:
            errs.append(LqaError(f"a wall piece from ({ob.points[0][0]:g}, {ob.points[0][1]:g}) to itself has no "
                                 "length", ob.span, "give two different points"))
            continue
        if ob.kind == "polygon":
            if abs(signed_area(ob.points)) < 1e-12:
                errs.append(LqaError("this polygon has no area: its corners lie on one line", ob.span))
                continue
            if not convex(ob.points):
                errs.append(LqaError("an obstacle polygon must be convex, with its corners in order round it",
                                     ob.span, "split a concave shape into convex pieces, one 'obstacle polygon' "
                                     "each, or use a 'wall' polyline"))
                continue
        if ob.friction < 0:
            errs.append(LqaError("an obstacle's friction cannot be negative", ob.span))
        if not 0 <= ob.elasticity <= 1:
            errs.append(LqaError("an obstacle's elasticity must lie between 0 and 1", ob.span))
        x0, y0, x1, y1 = ob.bounds()
        outside = x1 <= ax0 or x0 >= ax1 or y1 <= ay0 or y0 >= ay1
        if not outside and arena.kind == "disc":
            # Nearest point of the obstacle to the centre: outside if even that is beyond the rim.
            outside = float(ob.distance(np.array([arena.center[0]]), np.array([arena.center[1]]))[0]) >= arena.radius
        if outside:
            errs.append(LqaError(f"{ob.describe()} lies wholly outside the arena", ob.span))
    for p in model.placements:
        reg = p.region
        if reg is not None and p.within is None:
            if reg.kind == "box" and not (reg.size[0] > 0 and reg.size[1] > 0):
                errs.append(LqaError(f"a box needs a positive width and height; by corners it is written "
                                     f"lower-left first, box (x0, y0) (x1, y1) with x0 < x1 and y0 < y1", reg.span))
                continue
            if reg.kind == "disc" and not reg.radius > 0:
                errs.append(LqaError("'random in disc R' needs a positive radius", reg.span))
                continue
            x0, y0, x1, y1 = reg.bounds
            if x1 <= ax0 or x0 >= ax1 or y1 <= ay0 or y0 >= ay1:
                errs.append(LqaError(f"no part of the region {reg} lies inside the arena", reg.span))
        if p.at is not None:
            x, y = np.array([p.at[0]]), np.array([p.at[1]])
            if arena.kind == "disc" and not arena.contains(x, y)[0]:
                errs.append(LqaError(f"({p.at[0]:g}, {p.at[1]:g}) is outside the circular arena of radius "
                                     f"{arena.radius:g}", p.span))
            for ob in getattr(model, "obstacles", ()):
                if ob.distance(x, y)[0] < 0:
                    errs.append(LqaError(f"({p.at[0]:g}, {p.at[1]:g}) is inside {ob.describe()} "
                                         f"(line {ob.span.line})", p.span))
                    break
    return errs
