"""Observables of where bodies are: mean-square displacement and D, pair correlation g(r), density maps.

Each is a small accumulator fed one :class:`~lqa.runtime.frame.Frame` per
sample, in d dimensions (d from the frame). Nothing here knows an engine.

>>> import numpy as np
>>> m = MSD(type_index=0, dims=2)
>>> for t, x in ((0.0, 0.0), (1.0, 1.0), (2.0, 2.0)):   # two bodies moving apart at unit speed
...     _ = m.add(t, np.array([[x, 0.0], [-x, 0.0]]), np.zeros(2, dtype=int), np.array([7, 8]))
>>> m.msd[-1]
4.0
"""
from __future__ import annotations

import math

import numpy as np


class MSD:
    """Mean-square displacement of the bodies of one type since the first sample, and D from its slope.

    The bodies followed are those of the type at the first sample, known by
    their ids (``Frame.ids``); a body that leaves the type or the arena drops
    out from then on. With ``box`` (periodic axes' lengths) a displacement
    between two samples is taken as its nearest image, so a body that crosses
    a periodic edge is followed across it (unwrapped); walls need nothing (a
    body never jumps). D = slope / (2 d), the slope fitted over the later half
    of the samples so far (the early, ballistic part of an inertial body's
    path is left out).
    """

    def __init__(self, type_index: int, dims: int, box: tuple[float, ...] | None = None):
        self.type_index = type_index
        self.dims = dims
        self.box = None if box is None else np.asarray(box, dtype=float)
        self.ids: np.ndarray | None = None
        self.start: np.ndarray | None = None
        self.last: np.ndarray | None = None  # unwrapped positions at the last sample
        self.t: list[float] = []
        self.msd: list[float] = []
        self.r2: list[np.ndarray] = []  # each followed body's squared displacement per sample (NaN once gone)

    def add(self, t: float, positions: np.ndarray, kinds: np.ndarray, ids: np.ndarray | None) -> float:
        """Take one sample; returns the MSD now (NaN when no body is followed)."""
        pos = np.asarray(positions, dtype=float).reshape(len(kinds), -1)[:, : self.dims]
        # A frame without ids (an engine whose rows never renumber) is followed by row.
        ids = np.arange(len(kinds), dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
        if self.ids is None:
            mine = np.asarray(kinds) == self.type_index
            self.ids = ids[mine].copy()
            self.start = pos[mine].copy()
            self.last = self.start.copy()
        # Where each followed body is now (by id), if it is still of the type.
        order = np.argsort(ids, kind="stable")
        found = np.searchsorted(ids[order], self.ids)
        found = np.minimum(found, max(len(ids) - 1, 0))
        rows = order[found] if len(ids) else np.zeros(0, dtype=np.int64)
        present = np.zeros(len(self.ids), dtype=bool)
        if len(ids):
            present = (ids[rows] == self.ids) & (np.asarray(kinds)[rows] == self.type_index)
        step = np.full_like(self.last, np.nan)
        step[present] = pos[rows[present]] - self.last[present]
        if self.box is not None:  # the nearest image of each step: periodic edges are crossed, not jumped
            step -= self.box * np.round(step / self.box)
        self.last = self.last + step  # NaN for a body gone: it stays gone
        r2 = np.sum((self.last - self.start) ** 2, axis=1)
        self.t.append(float(t))
        self.r2.append(r2)
        value = float(np.nanmean(r2)) if np.isfinite(r2).any() else math.nan
        self.msd.append(value)
        return value

    def diffusion(self) -> float:
        """D from the slope of the MSD over the later half of the samples so far (NaN with fewer than 2)."""
        t, y = self._window()
        if len(t) < 2 or np.ptp(t) == 0:
            return math.nan
        return float(np.polyfit(t, y, 1)[0] / (2 * self.dims))

    def diffusion_with_error(self) -> tuple[float, float, int]:
        """D, its standard error and the number of bodies it rests on, from each body's own slope.

        Each followed body present through the window gives its own least-squares
        slope of r²(t); D is their mean over 2d, the error their standard
        deviation over √n (bodies move independently, so their slopes are
        independent estimates).
        """
        t, _ = self._window()
        if len(t) < 2 or np.ptp(t) == 0:
            return math.nan, math.nan, 0
        lo = len(self.t) - len(t)
        r2 = np.array(self.r2[lo:])  # (samples, bodies)
        whole = np.isfinite(r2).all(axis=0)
        if not whole.any():
            return math.nan, math.nan, 0
        tc = t - t.mean()
        slopes = (tc @ (r2[:, whole] - r2[:, whole].mean(axis=0))) / (tc @ tc) / (2 * self.dims)
        n = int(slopes.size)
        se = float(np.std(slopes, ddof=1) / math.sqrt(n)) if n > 1 else math.nan
        return float(slopes.mean()), se, n

    def _window(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.t)
        y = np.asarray(self.msd)
        keep = (t >= t[-1] / 2) & np.isfinite(y) if len(t) else np.zeros(0, dtype=bool)
        return t[keep], y[keep]


def pair_fraction(r: np.ndarray, shape: str, size: tuple[float, ...], periodic: bool = False) -> np.ndarray:
    """P(distance <= r) of two points drawn independently and uniformly in the arena: g(r)'s ideal-gas reference.

    For a ``box`` w x h this is exact (the integral of the rectangle's set
    covariance, for r up to min(w, h)): F(r) = (π w h r² − 4/3 (w + h) r³ + r⁴/2) / (w h)²;
    periodically it is π r² / (w h). For a ``disc`` of radius R it integrates
    the lens area of two discs; in 3D (``size`` of three lengths) it is
    4/3 π r³ / V, periodic or not (edges then bias g(r) low at large r).

    >>> round(float(pair_fraction(np.array([1.0]), "box", (10.0, 10.0))[0]), 6)  # (100π - 80/3 + 1/2) / 10⁴
    0.028799
    """
    r = np.asarray(r, dtype=float)
    if len(size) == 3:
        return 4 / 3 * math.pi * r**3 / float(np.prod(size))
    if shape == "disc":
        big = float(size[0]) / 2
        return _disc_pair_fraction(r, big)
    w, h = float(size[0]), float(size[1])
    if periodic:
        return math.pi * r**2 / (w * h)
    rr = np.minimum(r, min(w, h))
    return (math.pi * w * h * rr**2 - 4 / 3 * (w + h) * rr**3 + rr**4 / 2) / (w * h) ** 2


def _disc_pair_fraction(r: np.ndarray, radius: float) -> np.ndarray:
    """P(distance <= r) for two uniform points in a disc: ∫ 2πs · lens(s) ds / A², by the trapezoid rule."""
    grid = np.linspace(0.0, 2 * radius, 4001)
    x = np.clip(grid / (2 * radius), 0, 1)
    lens = 2 * radius**2 * np.arccos(x) - grid / 2 * np.sqrt(np.maximum(4 * radius**2 - grid**2, 0))
    density = 2 * math.pi * grid * lens / (math.pi * radius**2) ** 2
    cum = np.concatenate(([0.0], np.cumsum((density[1:] + density[:-1]) / 2 * np.diff(grid))))
    return np.interp(r, grid, cum)


class RDF:
    """g(r) between bodies of types a and b, summed over the samples of a window and normalised at the end.

    g(r) in a shell is the pairs found there over the pairs that bodies placed
    uniformly and independently in the same arena would put there
    (:func:`pair_fraction`), so an ideal gas gives 1 at every r, walls included.
    The arena a centre can reach is the world's less a body's radius at each side.
    """

    def __init__(self, a: int, b: int, r_max: float, bins: int, shape: str, size: tuple[float, ...],
                 periodic: bool = False, dims: int = 2):
        self.a, self.b = a, b
        self.edges = np.linspace(0.0, r_max, bins + 1)
        self.hist = np.zeros(bins)
        self.expected = np.zeros(bins)
        self.shape, self.size, self.periodic, self.dims = shape, tuple(size), periodic, dims
        self.box = np.asarray(size, dtype=float) if periodic else None
        self.samples = 0
        self._fraction = np.diff(pair_fraction(self.edges, shape, self.size, periodic))

    def add(self, positions: np.ndarray, kinds: np.ndarray) -> None:
        pos = np.asarray(positions, dtype=float).reshape(len(kinds), -1)[:, : self.dims]
        kinds = np.asarray(kinds)
        pa, pb = pos[kinds == self.a], pos[kinds == self.b]
        same = self.a == self.b
        pairs = len(pa) * (len(pa) - 1) / 2 if same else len(pa) * len(pb)
        self.samples += 1
        if pairs == 0:
            return
        r_max = self.edges[-1]
        for lo in range(0, len(pa), 512):  # in blocks, so memory stays at 512 x N
            d = pa[lo: lo + 512, None, :] - pb[None, :, :]
            if self.box is not None:
                d -= self.box * np.round(d / self.box)
            r = np.sqrt(np.einsum("ijk,ijk->ij", d, d))
            if same:  # each unordered pair once, never a body with itself
                i = np.arange(lo, lo + r.shape[0])[:, None]
                r = r[i < np.arange(len(pb))[None, :]]
            r = r[r < r_max]
            self.hist += np.histogram(r, self.edges)[0]
        self.expected += pairs * self._fraction

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """Shell centres r and g(r) (NaN where no pair was expected)."""
        r = (self.edges[1:] + self.edges[:-1]) / 2
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.where(self.expected > 0, self.hist / self.expected, np.nan)
        return r, g


class DensityMap:
    """Bodies per unit area of each asked type on a coarse grid over the arena, one map per sample.

    ``cells`` along the longer side (square cells); a body counts in the cell
    its centre is in, so a map's sum times the cell area is the body count.
    """

    def __init__(self, types: list[int], size: tuple[float, float], cells: int = 32):
        w, h = float(size[0]), float(size[1])
        self.cell = max(w, h) / cells
        self.nx, self.ny = max(1, round(w / self.cell)), max(1, round(h / self.cell))
        self.x_edges = np.linspace(-w / 2, w / 2, self.nx + 1)
        self.y_edges = np.linspace(-h / 2, h / 2, self.ny + 1)
        self.types = list(types)
        self.t: list[float] = []
        self.maps: list[np.ndarray] = []  # (types, ny, nx) per sample

    def add(self, t: float, positions: np.ndarray, kinds: np.ndarray) -> None:
        pos = np.asarray(positions, dtype=float).reshape(len(kinds), -1)
        kinds = np.asarray(kinds)
        area = (self.x_edges[1] - self.x_edges[0]) * (self.y_edges[1] - self.y_edges[0])
        out = np.zeros((len(self.types), self.ny, self.nx))
        for j, k in enumerate(self.types):
            p = pos[kinds == k]
            if len(p):
                x = np.clip(p[:, 0], self.x_edges[0], self.x_edges[-1])  # a body pressed into a wall counts inside
                y = np.clip(p[:, 1], self.y_edges[0], self.y_edges[-1])
                out[j] = np.histogram2d(y, x, (self.y_edges, self.x_edges))[0] / area
        self.t.append(float(t))
        self.maps.append(out)
