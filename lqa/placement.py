"""Initial bodies: where each ``place`` statement puts its bodies, without overlaps.

Sparse requests are placed uniformly at random (random sequential addition);
dense ones, such as the paper's 700 discs in 30 x 30 (denser than random
addition can reach), fall back to a jittered hexagonal lattice whose free
cells are drawn at random. A request that cannot fit raises an error that
says how many would.

>>> import numpy as np
>>> from lqa import load_text
>>> m = load_text("world { size 10 x 10 }\\ntype A\\nplace 20 A random\\n")
>>> kinds, xy, angles = place_all(m, np.random.default_rng(1))
>>> xy.shape
(20, 2)
"""
from __future__ import annotations

import math

import numpy as np

from lqa.geometry import Obstacle, clearance, inner_area
from lqa.model import Model, Placement, Region
from lqa.source import LqaError

# Above this covered fraction of the free area, random addition is slow to find room: use the lattice.
RANDOM_FILL_LIMIT = 0.25
GAP = 1.02  # lattice spacing as a multiple of the body diameter: a little room to move


class PlacementError(LqaError):
    """A placement that does not fit."""


class _Grid:
    """Bodies placed so far, hashed into square cells for overlap checks."""

    def __init__(self, cell: float, arena: Region | None = None, obstacles: tuple[Obstacle, ...] = ()):
        self.cell = cell
        self.cells: dict[tuple[int, int], list[tuple[float, float, float]]] = {}
        self.arena = arena  # the arena's real shape (a circle for 'boundary circle')
        self.obstacles = obstacles  # static obstacles no body may overlap

    def add(self, x: float, y: float, r: float) -> None:
        self.cells.setdefault((int(math.floor(x / self.cell)), int(math.floor(y / self.cell))), []).append((x, y, r))

    def free(self, x: float, y: float, r: float) -> bool:
        cx, cy = int(math.floor(x / self.cell)), int(math.floor(y / self.cell))
        for i in (cx - 1, cx, cx + 1):
            for j in (cy - 1, cy, cy + 1):
                for (u, v, s) in self.cells.get((i, j), ()):
                    if (x - u) ** 2 + (y - v) ** 2 < (r + s) ** 2:
                        return False
        return True


def place_all(model: Model, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Type index, position and angle of every initial body, in placement order.

    Raises :class:`PlacementError` (located at the ``place`` statement) when a
    request does not fit.
    """
    w, h = model.world.size
    radii = {t.name: t.shape.radius for t in model.types}
    cell = 2 * max([radii[p.type] for p in model.placements] + [0.5])
    grid = _Grid(cell, model.world.arena, tuple(getattr(model, "obstacles", ())))
    kinds: list[int] = []
    xy: list[tuple[float, float]] = []
    angles: list[float] = []
    # Fixed positions first, so that random bodies are placed around them.
    # Then those confined to a region, so that bodies spread over the whole arena do not crowd them out.
    order = sorted(model.placements, key=lambda p: (p.at is None, p.region is None))
    covered = 0.0
    for p in order:
        r = radii[p.type]
        k = model.type_index(p.type)
        if p.at is not None:
            pts = _around(p, r, w, h, grid)
        else:
            free_area = _region_area(p, r, w, h, grid)
            pts = None
            # In a region, only the bodies already inside it crowd it.
            already = _covered_in(grid, p) if p.region is not None else covered
            if free_area > 0 and (already + p.count * math.pi * r * r) / free_area < RANDOM_FILL_LIMIT:
                pts = _random_addition(p, r, w, h, grid, rng)
            if pts is None:
                try:
                    pts = _lattice(p, r, w, h, grid, rng)
                except PlacementError:
                    # Bodies placed at random before leave few whole lattice cells in a region:
                    # random addition may still find room between them.
                    pts = _random_addition(p, r, w, h, grid, rng) if p.region is not None else None
                    if pts is None:
                        raise
            covered += p.count * math.pi * r * r
        for x, y in pts:
            grid.add(x, y, r)
        kinds += [k] * len(pts)
        xy += pts
        shape = model.types[k].shape.kind
        if p.at is None and shape != "circle":
            angles += list(rng.uniform(0, 2 * math.pi, len(pts)))
        else:
            angles += [0.0] * len(pts)
    return (np.array(kinds, dtype=np.int64), np.array(xy, dtype=float).reshape(-1, 2), np.array(angles, dtype=float))


def _covered_in(grid: _Grid, p: Placement) -> float:
    """Area of the bodies placed so far whose centres lie in ``p``'s region."""
    placed = [b for cell in grid.cells.values() for b in cell]
    if not placed:
        return 0.0
    xyr = np.array(placed, dtype=float)
    inside = p.region.contains(xyr[:, 0], xyr[:, 1])
    return float(np.sum(math.pi * xyr[inside, 2] ** 2))


def _region_area(p: Placement, r: float, w: float, h: float, grid: _Grid | None = None) -> float:
    if p.within is not None:
        area = math.pi * max(p.within - r, 0) ** 2
    elif p.region is not None:
        area = inner_area(p.region, r)
    elif grid is not None and grid.arena is not None:
        area = inner_area(grid.arena, r)
    else:
        area = max(w - 2 * r, 0) * max(h - 2 * r, 0)
    if grid is not None and (grid.obstacles or p.region is not None) and area > 0:
        # Obstacles and the arena's edge take part of a region: estimate the free part from a
        # fixed sample (its own generator, so the model's random stream is untouched).
        xs, ys = (p.region or grid.arena).sample(np.random.default_rng(0), 4000, r)
        area *= float(np.mean(_inside(p, r, w, h, xs, ys, grid)))
    return max(area, 0.0)


def _inside(p: Placement, r: float, w: float, h: float, x: np.ndarray, y: np.ndarray,
            grid: _Grid | None = None) -> np.ndarray:
    ok = (np.abs(x) <= w / 2 - r) & (np.abs(y) <= h / 2 - r)
    if p.within is not None:
        ok &= (x - p.center[0]) ** 2 + (y - p.center[1]) ** 2 <= (p.within - r) ** 2
    elif p.region is not None:
        ok &= p.region.contains(x, y, r)
    if grid is not None:
        if grid.arena is not None:
            ok &= grid.arena.contains(x, y, r)
        if grid.obstacles:
            ok &= clearance(grid.obstacles, x, y) >= r
    return ok


def _random_addition(p: Placement, r: float, w: float, h: float, grid: _Grid, rng: np.random.Generator):
    """Uniform random positions without overlap, or None if room runs short."""
    pts: list[tuple[float, float]] = []
    tries = 0
    budget = 200 * p.count + 1000
    while len(pts) < p.count and tries < budget:
        n = max(64, 2 * (p.count - len(pts)))
        if p.within is not None:
            rad = (p.within - r) * np.sqrt(rng.random(n))
            ang = rng.uniform(0, 2 * math.pi, n)
            xs, ys = p.center[0] + rad * np.cos(ang), p.center[1] + rad * np.sin(ang)
        elif p.region is not None or (grid.arena is not None and grid.arena.kind != "box"):
            xs, ys = (p.region or grid.arena).sample(rng, n, r)
        else:
            xs, ys = rng.uniform(-w / 2 + r, w / 2 - r, n), rng.uniform(-h / 2 + r, h / 2 - r, n)
        ok = _inside(p, r, w, h, xs, ys, grid)
        for x, y, good in zip(xs.tolist(), ys.tolist(), ok.tolist()):
            tries += 1
            if good and grid.free(x, y, r):
                pts.append((x, y))
                grid.add(x, y, r)
                if len(pts) == p.count:
                    break
    # Take the provisional bodies out again: place_all adds what is returned.
    for x, y in pts:
        grid.cells[(int(math.floor(x / grid.cell)), int(math.floor(y / grid.cell)))].remove((x, y, r))
    return pts if len(pts) == p.count else None


def _lattice_cells(p: Placement, r: float, w: float, h: float, grid: _Grid) -> tuple[np.ndarray, float]:
    """Free cells of a hexagonal lattice of pitch just over one diameter."""
    s = 2 * r * GAP
    rows = np.arange(-h / 2 + r, h / 2 - r + 1e-9, s * math.sqrt(3) / 2)
    cols = np.arange(-w / 2 + r, w / 2 - r + 1e-9, s)
    if rows.size == 0 or cols.size == 0:
        return np.zeros((0, 2)), s
    # Centre the lattice in the arena so the margins are even.
    rows += (h / 2 - r - rows[-1]) / 2
    cols += (w / 2 - r - cols[-1]) / 2
    xs = cols[None, :] + (np.arange(rows.size)[:, None] % 2) * s / 2
    ys = np.broadcast_to(rows[:, None], xs.shape)
    xs, ys = xs.ravel(), ys.ravel()
    ok = _inside(p, r, w, h, xs, ys, grid)
    cells = [(x, y) for x, y in zip(xs[ok].tolist(), ys[ok].tolist()) if grid.free(x, y, r)]
    return np.array(cells, dtype=float).reshape(-1, 2), s


def _lattice(p: Placement, r: float, w: float, h: float, grid: _Grid, rng: np.random.Generator):
    cells, s = _lattice_cells(p, r, w, h, grid)
    if len(cells) < p.count:
        raise PlacementError(f"cannot place {p.count} {p.type} here: at most {len(cells)} fit "
                             f"without overlapping", p.span)
    chosen = cells[rng.choice(len(cells), size=p.count, replace=False)]
    # Jitter within the slack of the lattice so the bodies do not start in rows.
    slack = (s - 2 * r) / 2
    chosen = chosen + rng.uniform(-slack, slack, chosen.shape) * 0.7
    return [tuple(c) for c in chosen.tolist()]


def _around(p: Placement, r: float, w: float, h: float, grid: _Grid):
    """``place N T at (x, y)``: the first exactly at the point (overlap or not: the user said so),
    the others at the nearest free lattice cells."""
    pts = [p.at] if p.count else []
    if len(pts) < p.count:
        for x, y in pts:
            grid.add(x, y, r)
        cells, _ = _lattice_cells(p, r, w, h, grid)
        for x, y in pts:
            grid.cells[(int(math.floor(x / grid.cell)), int(math.floor(y / grid.cell)))].remove((x, y, r))
        need = p.count - len(pts)
        if len(cells) < need:
            raise PlacementError(f"cannot place {p.count} {p.type} at ({p.at[0]:g}, {p.at[1]:g}): "
                                 f"at most {len(cells) + len(pts)} fit", p.span)
        d = (cells[:, 0] - p.at[0]) ** 2 + (cells[:, 1] - p.at[1]) ** 2
        pts += [tuple(c) for c in cells[np.argsort(d, kind="stable")[:need]].tolist()]
    return pts[: p.count]


def capacity_problem(model: Model) -> LqaError | None:
    """The placement error a run would meet, if any (used by ``lqa check``)."""
    try:
        place_all(model, np.random.default_rng(model.world.seed))
    except PlacementError as err:
        return err
    return None
