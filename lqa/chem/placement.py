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

from lqa.lang.geometry import Obstacle, clearance, inner_area
from lqa.lang.limits import MAX_LATTICE_CELLS
from lqa.lang.model import Model, Placement, Region, Shape
from lqa.lang.source import LqaError

# Above this covered fraction of the free area, random addition is slow to find room: use the lattice.
RANDOM_FILL_LIMIT = 0.25
VAST_LATTICE = 1_000_000  # lattice cells above which a sparse placement tries random addition first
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


Box = tuple[float, float, float, float]  # x0, x1, y0, y1: where a body's centre may go


def centre_box(shape: Shape, w: float, h: float) -> tuple[Box, bool]:
    """Where the centre of a body of this shape may lie so that the body stays in the arena,
    and whether it must keep angle 0 to fit.

    Bodies are kept one enclosing radius from the walls. A square or triangle
    whose enclosing circle is wider than the arena may still fit upright: then
    the box comes from its corners at angle 0.

    >>> centre_box(Shape("circle", 1), 4, 4)
    ((-1.0, 1.0, -1.0, 1.0), False)
    >>> box, upright = centre_box(Shape("triangle", 1.5), 2.8, 2.8)
    >>> upright, [round(v, 3) for v in box]
    (True, [-0.101, 0.101, -0.65, -0.1])
    """
    r = shape.radius
    if shape.kind == "circle" or (2 * r <= w and 2 * r <= h):
        return (-w / 2 + r, w / 2 - r, -h / 2 + r, h / 2 - r), False
    xs = [x for x, _ in shape.vertices()]
    ys = [y for _, y in shape.vertices()]
    return (-w / 2 - min(xs), w / 2 - max(xs), -h / 2 - min(ys), h / 2 - max(ys)), True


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
        box, upright = centre_box(model.types[k].shape, w, h)
        if p.at is not None:
            pts = _around(p, r, w, h, grid, box)
        else:
            free_area = _region_area(p, r, w, h, grid, box)
            pts = None
            # In a region, only the bodies already inside it crowd it.
            already = _covered_in(grid, p) if p.region is not None else covered
            new_area = p.count * math.pi * r * r
            if free_area > 0 and ((already + new_area) / free_area < RANDOM_FILL_LIMIT
                                  or _few_in_a_vast_lattice(p, r, w, h, box, new_area, free_area - already)):
                pts = _random_addition(p, r, w, h, grid, rng, box)
            if pts is None:
                try:
                    pts = _lattice(p, r, w, h, grid, rng, box)
                except PlacementError:
                    # Bodies placed at random before leave few whole lattice cells in a region:
                    # random addition may still find room between them.
                    # Not when the bodies could not fit at any packing (discs cover at most 0.907 of a plane):
                    # 200 tries a body would take minutes to say so.
                    hopeless = already + p.count * math.pi * r * r > 0.907 * free_area
                    pts = (_random_addition(p, r, w, h, grid, rng, box, tries_per_body=20)
                           if p.region is not None and not hopeless else None)
                    if pts is None:
                        raise
            covered += p.count * math.pi * r * r
        for x, y in pts:
            grid.add(x, y, r)
        kinds += [k] * len(pts)
        xy += pts
        shape = model.types[k].shape.kind
        if p.at is None and shape != "circle" and not upright:
            angles += list(rng.uniform(0, 2 * math.pi, len(pts)))
        else:
            angles += [0.0] * len(pts)
    return (np.array(kinds, dtype=np.int64), np.array(xy, dtype=float).reshape(-1, 2), np.array(angles, dtype=float))


def _few_in_a_vast_lattice(p: Placement, r: float, w: float, h: float, box: Box | None,
                           new_area: float, room: float) -> bool:
    """Bodies so small that a lattice of their pitch over the allowed region would have
    far more cells than there are bodies, and room left for them: random addition first.

    A region mostly covered already (by big bodies placed before) sends a placement to
    the lattice, which is right for a dense fill but, for 11 bodies of radius 0.0007
    in a disc of radius 2.4, lays out 14 million cells: 20 s (found by fuzzing).
    """
    if room <= 0 or new_area >= RANDOM_FILL_LIMIT * room:
        return False
    s = 2 * r * GAP
    if p.within is not None:
        extent = (2 * p.within) ** 2
    elif p.region is not None:
        bx0, by0, bx1, by1 = p.region.bounds
        extent = (bx1 - bx0) * (by1 - by0)
    elif box is not None:
        extent = max(box[1] - box[0], 0) * max(box[3] - box[2], 0)
    else:
        extent = w * h
    return extent / (s * s * math.sqrt(3) / 2) > VAST_LATTICE


def _covered_in(grid: _Grid, p: Placement) -> float:
    """Area of the bodies placed so far whose centres lie in ``p``'s region."""
    placed = [b for cell in grid.cells.values() for b in cell]
    if not placed:
        return 0.0
    xyr = np.array(placed, dtype=float)
    inside = p.region.contains(xyr[:, 0], xyr[:, 1])
    return float(np.sum(math.pi * xyr[inside, 2] ** 2))


def _region_area(p: Placement, r: float, w: float, h: float, grid: _Grid | None = None,
                 box: Box | None = None) -> float:
    if p.within is not None:
        area = math.pi * max(p.within - r, 0) ** 2
    elif p.region is not None:
        area = inner_area(p.region, r)
    elif grid is not None and grid.arena is not None:
        area = inner_area(grid.arena, r)
    elif box is not None:
        area = max(box[1] - box[0], 0) * max(box[3] - box[2], 0)
    else:
        area = max(w - 2 * r, 0) * max(h - 2 * r, 0)
    if grid is not None and (grid.obstacles or p.region is not None) and area > 0:
        # Obstacles and the arena's edge take part of a region: estimate the free part from a
        # fixed sample (its own generator, so the model's random stream is untouched).
        xs, ys = (p.region or grid.arena).sample(np.random.default_rng(0), 4000, r)
        area *= float(np.mean(_inside(p, r, w, h, xs, ys, grid, box)))
    return max(area, 0.0)


def _inside(p: Placement, r: float, w: float, h: float, x: np.ndarray, y: np.ndarray,
            grid: _Grid | None = None, box: Box | None = None) -> np.ndarray:
    if box is None:
        ok = (np.abs(x) <= w / 2 - r) & (np.abs(y) <= h / 2 - r)
    else:
        ok = (x >= box[0]) & (x <= box[1]) & (y >= box[2]) & (y <= box[3])
    if p.within is not None:
        ok &= (x - p.center[0]) ** 2 + (y - p.center[1]) ** 2 <= (p.within - r) ** 2
    elif p.region is not None:
        ok &= p.region.contains(x, y, r)
    if grid is not None:
        if grid.arena is not None and not (box is not None and grid.arena.kind == "box"):
            ok &= grid.arena.contains(x, y, r)  # (a box arena is the box already, upright shapes included)
        if grid.obstacles:
            ok &= clearance(grid.obstacles, x, y) >= r
    return ok


def _random_addition(p: Placement, r: float, w: float, h: float, grid: _Grid, rng: np.random.Generator,
                     box: Box | None = None, tries_per_body: int = 200):
    """Uniform random positions without overlap, or None if room runs short."""
    pts: list[tuple[float, float]] = []
    tries = 0
    budget = tries_per_body * p.count + 1000
    while len(pts) < p.count and tries < budget:
        n = max(64, 2 * (p.count - len(pts)))
        if p.within is not None:
            rad = (p.within - r) * np.sqrt(rng.random(n))
            ang = rng.uniform(0, 2 * math.pi, n)
            xs, ys = p.center[0] + rad * np.cos(ang), p.center[1] + rad * np.sin(ang)
        elif p.region is not None or (grid.arena is not None and grid.arena.kind != "box"):
            xs, ys = (p.region or grid.arena).sample(rng, n, r)
        else:
            x0, x1, y0, y1 = box if box is not None else (-w / 2 + r, w / 2 - r, -h / 2 + r, h / 2 - r)
            xs, ys = rng.uniform(x0, x1, n), rng.uniform(y0, y1, n)
        ok = _inside(p, r, w, h, xs, ys, grid, box)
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


def _lattice_cells(p: Placement, r: float, w: float, h: float, grid: _Grid, window: Box | None = None,
                   box: Box | None = None) -> tuple[np.ndarray, float]:
    """Free cells of a hexagonal lattice of pitch just over one diameter, centred in the allowed box.

    Only the cells inside ``window`` (and inside the placement's disc or region)
    are laid out, so tiny bodies in a big arena cost what they need, not the
    whole arena's cells.
    """
    s = 2 * r * GAP
    dy = s * math.sqrt(3) / 2
    x0, x1, y0, y1 = box if box is not None else (-w / 2 + r, w / 2 - r, -h / 2 + r, h / 2 - r)
    if x1 < x0 or y1 < y0:
        return np.zeros((0, 2)), s
    # The same cells, to the last bit, as np.arange(y0, y1 + 1e-9, dy) shifted to centre (np.arange fills
    # start + i * ((start + step) - start)): placements, and so runs, stay as they were.
    n_rows, n_cols = math.ceil((y1 + 1e-9 - y0) / dy), math.ceil((x1 + 1e-9 - x0) / s)
    ddy, ds = (y0 + dy) - y0, (x0 + s) - x0
    row_shift = (y1 - (y0 + (n_rows - 1) * ddy)) / 2
    col_shift = (x1 - (x0 + (n_cols - 1) * ds)) / 2
    row0, col0 = y0 + row_shift, x0 + col_shift
    wx0, wx1, wy0, wy1 = window if window is not None else (x0, x1, y0, y1)
    limit = None
    if p.within is not None:
        cx, cy = p.center
        reach = p.within - r
        limit = (cx - reach, cx + reach, cy - reach, cy + reach)
    elif p.region is not None:
        bx0, by0, bx1, by1 = p.region.bounds
        limit = (bx0, bx1, by0, by1)
    if limit is not None:
        wx0, wx1, wy0, wy1 = max(wx0, limit[0]), min(wx1, limit[1]), max(wy0, limit[2]), min(wy1, limit[3])
    i0, i1 = max(0, math.ceil((wy0 - row0) / dy - 1e-9)), min(n_rows - 1, math.floor((wy1 - row0) / dy + 1e-9))
    j0, j1 = max(0, math.floor((wx0 - col0) / s) - 1), min(n_cols - 1, math.ceil((wx1 - col0) / s) + 1)
    if i1 < i0 or j1 < j0:
        return np.zeros((0, 2)), s
    if (i1 - i0 + 1) * (j1 - j0 + 1) > MAX_LATTICE_CELLS:
        raise PlacementError(f"cannot place {p.count} {p.type}: the bodies are too small for the region they "
                             f"are placed in (more than {MAX_LATTICE_CELLS} lattice cells)", p.span)
    rows = (y0 + np.arange(i0, i1 + 1) * ddy) + row_shift
    cols = (x0 + np.arange(j0, j1 + 1) * ds) + col_shift
    xs = cols[None, :] + (np.arange(i0, i1 + 1)[:, None] % 2) * s / 2
    ys = np.broadcast_to(rows[:, None], xs.shape)
    xs, ys = xs.ravel(), ys.ravel()
    ok = _inside(p, r, w, h, xs, ys, grid, box) & (xs >= wx0 - 1e-9) & (xs <= wx1 + 1e-9)
    ok &= (ys >= wy0 - 1e-9) & (ys <= wy1 + 1e-9)
    cells = [(x, y) for x, y in zip(xs[ok].tolist(), ys[ok].tolist()) if grid.free(x, y, r)]
    return np.array(cells, dtype=float).reshape(-1, 2), s


def _lattice(p: Placement, r: float, w: float, h: float, grid: _Grid, rng: np.random.Generator,
             box: Box | None = None):
    cells, s = _lattice_cells(p, r, w, h, grid, box=box)
    if len(cells) < p.count:
        raise PlacementError(f"cannot place {p.count} {p.type} here: at most {len(cells)} fit "
                             f"without overlapping", p.span)
    chosen = cells[rng.choice(len(cells), size=p.count, replace=False)]
    # Jitter within the slack of the lattice so the bodies do not start in rows.
    slack = (s - 2 * r) / 2
    chosen = chosen + rng.uniform(-slack, slack, chosen.shape) * 0.7
    return [tuple(c) for c in chosen.tolist()]


def _around(p: Placement, r: float, w: float, h: float, grid: _Grid, box: Box | None = None):
    """``place N T at (x, y)``: the first exactly at the point (overlap or not: the user said so),
    the others at the nearest free lattice cells."""
    pts = [p.at] if p.count else []
    if len(pts) < p.count:
        for x, y in pts:
            grid.add(x, y, r)
        need = p.count - len(pts)
        # Lay out the lattice in a window around the point, widened until the nearest cells lie inside it.
        half = 2 * r * GAP * (math.sqrt(need) + 3)
        whole = max(w, h)
        while True:
            window = (p.at[0] - half, p.at[0] + half, p.at[1] - half, p.at[1] + half)
            cells, _ = _lattice_cells(p, r, w, h, grid, window, box)
            d = (cells[:, 0] - p.at[0]) ** 2 + (cells[:, 1] - p.at[1]) ** 2
            if half > 2 * whole or (len(cells) >= need and np.sort(d)[need - 1] <= half * half):
                break
            half *= 2
        for x, y in pts:
            grid.cells[(int(math.floor(x / grid.cell)), int(math.floor(y / grid.cell)))].remove((x, y, r))
        if len(cells) < need:
            raise PlacementError(f"cannot place {p.count} {p.type} at ({p.at[0]:g}, {p.at[1]:g}): "
                                 f"at most {len(cells) + len(pts)} fit", p.span)
        pts += [tuple(c) for c in cells[np.argsort(d, kind="stable")[:need]].tolist()]
    return pts[: p.count]


# The placement ``lqa check`` made of the last model it checked, and the random state after it: a run
# of that model with its own seed starts from exactly these bodies, so it need not place them again.
_checked: tuple[Model, int, tuple[np.ndarray, np.ndarray, np.ndarray], dict] | None = None


def capacity_problem(model: Model) -> LqaError | None:
    """The placement error a run would meet, if any (used by ``lqa check``)."""
    global _checked
    rng = np.random.default_rng(model.world.seed)
    try:
        placed = place_all(model, rng)
    except PlacementError as err:
        return err
    _checked = (model, model.world.seed, placed, rng.bit_generator.state)
    return None


def place_seeded(model: Model, seed: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``place_all(model, rng)`` for a fresh ``rng = default_rng(seed)``, reusing the check's placement
    when it was made for this very model and seed (``rng`` is then left where placing would leave it).

    >>> from lqa import load_text
    >>> m = load_text("world { size 10 x 10; seed 4 }\\ntype A\\nplace 30 A random\\n")
    >>> rng = np.random.default_rng(4)
    >>> a = place_seeded(m, 4, rng)
    >>> b = place_all(m, np.random.default_rng(4))
    >>> all(np.array_equal(x, y) for x, y in zip(a, b))
    True
    """
    global _checked
    if _checked is not None and _checked[0] is model and _checked[1] == seed:
        _, _, placed, state = _checked
        _checked = None  # hand it out once: the arrays are the caller's now
        rng.bit_generator.state = state
        return placed
    return place_all(model, rng)
