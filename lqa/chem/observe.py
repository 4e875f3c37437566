"""Structural closure: closed rings of bonded links and the catalysts they hold.

Pure functions on numpy arrays, cheap enough to call at every sample time. The
bond graph is small next to the number of bodies, so the graph work loops in
Python over bonded bodies and bonds only; the geometry is vectorised.

>>> import numpy as np
>>> square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float)
>>> edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
>>> catalyst = np.array([False, False, False, False, True])
>>> rings_and_enclosed(square, edges, catalyst)
(1, 1)
"""
from __future__ import annotations

from collections import deque

import numpy as np

__all__ = ["ring_cycles", "points_in_polygon", "rings_and_enclosed", "closure_summary"]


def _clean_edges(edges: np.ndarray) -> np.ndarray:
    """Bonds as unique (i<j) pairs, self-loops dropped.

    A doubled bond between the same two bodies is not a ring one could hold a
    catalyst in, so it must not add to the cycle rank.
    """
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if e.size == 0:
        return e
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    if e.size == 0:
        return e
    return np.unique(e, axis=0)


def ring_cycles(edges: np.ndarray) -> list[list[int]]:
    """A cycle basis of the bond graph: one closed ring per independent cycle.

    Each ring is the list of body indices in bond order (consecutive entries, and
    the last and first, are bonded). The basis is the fundamental cycles of a
    breadth-first spanning forest, so ``len(ring_cycles(e))`` is the cycle rank
    E - V + C. Duplicate bonds and self-bonds are ignored.

    >>> ring_cycles(np.array([[0, 1], [1, 2], [2, 0], [2, 3]]))
    [[0, 2, 1]]
    >>> len(ring_cycles(np.array([[0, 1], [1, 2], [2, 0], [0, 3], [3, 4], [4, 0]])))
    2
    """
    e = _clean_edges(edges)
    if e.size == 0:
        return []
    adj: dict[int, list[int]] = {}
    for a, b in e.tolist():
        adj.setdefault(a, []).append(b)
        adj.setdefault(b, []).append(a)

    parent: dict[int, int] = {}
    depth: dict[int, int] = {}
    tree: set[tuple[int, int]] = set()
    # Sorted roots keep the basis deterministic for a given edge set.
    for root in sorted(adj):
        if root in parent:
            continue
        parent[root] = -1
        depth[root] = 0
        queue = deque([root])
        while queue:
            u = queue.popleft()
            for v in adj[u]:
                if v not in parent:
                    parent[v] = u
                    depth[v] = depth[u] + 1
                    tree.add((min(u, v), max(u, v)))
                    queue.append(v)

    cycles: list[list[int]] = []
    for a, b in e.tolist():
        if (a, b) in tree:
            continue
        # Climb both ends to their lowest common ancestor: a..lca then lca..b
        # is a path in the tree, and the bond b-a closes it in bond order.
        left, right = [a], [b]
        u, v = a, b
        while depth[u] > depth[v]:
            u = parent[u]
            left.append(u)
        while depth[v] > depth[u]:
            v = parent[v]
            right.append(v)
        while u != v:
            u, v = parent[u], parent[v]
            left.append(u)
            right.append(v)
        right.pop()  # the common ancestor is already the end of `left`
        cyc = left + right[::-1]
        k = cyc.index(min(cyc))  # start at the lowest index, for stable output
        cycles.append(cyc[k:] + cyc[:k])
    return cycles


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd ray casting: which of ``points`` (P,2) lie inside ``polygon`` (V,2).

    Vectorised over points and polygon edges at once. Points exactly on the
    boundary may fall either way.

    >>> sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    >>> points_in_polygon(np.array([[1, 1], [3, 1]], float), sq).tolist()
    [True, False]
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    poly = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(pts) == 0 or len(poly) < 3:
        return np.zeros(len(pts), dtype=bool)
    x1, y1 = poly[:, 0], poly[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    px, py = pts[:, 0:1], pts[:, 1:2]  # (P,1) against (V,) edges
    # An edge counts when it straddles the horizontal line through the point
    # (half-open in y, so a vertex on the line is counted once) and crosses it
    # to the right of the point.
    straddles = (y1 > py) != (y2 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x1 + (py - y1) * (x2 - x1) / (y2 - y1)
    crossings = straddles & (px < x_cross)
    return (np.count_nonzero(crossings, axis=1) % 2) == 1


def rings_and_enclosed(
    positions: np.ndarray,
    edges: np.ndarray,
    catalyst: np.ndarray,
    cycles: list[list[int]] | None = None,
) -> tuple[int, int]:
    """Count independent closed rings and the catalyst bodies strictly inside one.

    ``positions`` (N,2), ``edges`` (M,2) row indices, ``catalyst`` (N,) bool.
    ``rings`` is the cycle rank of the bond graph (a figure-eight counts 2);
    ``enclosed`` counts catalysts inside at least one basis ring polygon. A
    catalyst that is itself a corner of a ring is not counted as inside it.
    Pass ``cycles`` from :func:`ring_cycles` to reuse them.

    >>> pos = np.array([[0, 0], [1, 0], [2, 0]], float)
    >>> rings_and_enclosed(pos, np.array([[0, 1], [1, 2]]), np.array([0, 0, 1], bool))
    (0, 0)
    """
    e = np.asarray(edges)
    if e.size == 0:
        return (0, 0)
    if cycles is None:
        cycles = ring_cycles(e)
    if not cycles:
        return (0, 0)
    pos = np.asarray(positions, dtype=float)
    cat_idx = np.flatnonzero(np.asarray(catalyst, dtype=bool))
    if len(cat_idx) == 0:
        return (len(cycles), 0)
    cat_pts = pos[cat_idx]
    inside = np.zeros(len(cat_idx), dtype=bool)
    for cyc in cycles:
        if len(cyc) < 3:
            continue
        todo = ~inside  # only test catalysts not yet known to be enclosed
        if not todo.any():
            break
        hit = points_in_polygon(cat_pts[todo], pos[cyc])
        hit &= ~np.isin(cat_idx[todo], cyc)
        inside[np.flatnonzero(todo)[hit]] = True
    return (len(cycles), int(np.count_nonzero(inside)))


def closure_summary(t: np.ndarray, enclosed: np.ndarray, start: float = 0.0) -> dict:
    """Summarise a sampled ``enclosed`` time series.

    Returns ``first_closure`` (first t with enclosed > 0, or None),
    ``enclosed_fraction`` (share of samples with t >= start that are enclosed;
    None if there are none), ``breaks`` (times the catalyst stopped being
    enclosed after having been, including one still open at the end),
    ``repair_times`` (for each break that was mended, the time until enclosed
    again), ``mean_repair_time`` (None if no repair), ``open_break`` (whether the
    series ends broken after a closure), ``samples`` and ``start``.

    >>> s = closure_summary(np.arange(6.0), np.array([0, 1, 1, 0, 0, 1]))
    >>> s["first_closure"], s["breaks"], s["repair_times"]
    (1.0, 1, [2.0])
    """
    tt = np.asarray(t, dtype=float).ravel()
    on = np.asarray(enclosed, dtype=float).ravel() > 0  # nan counts as not enclosed
    if len(tt) != len(on):
        raise ValueError(f"t has {len(tt)} samples but enclosed has {len(on)}")
    idx = np.flatnonzero(on)
    first = float(tt[idx[0]]) if len(idx) else None
    after = tt >= start
    frac = float(np.count_nonzero(on & after) / np.count_nonzero(after)) if after.any() else None

    # Edges of the boolean series: +1 where it becomes enclosed, -1 where it stops.
    step = np.diff(on.astype(np.int8))
    falls = np.flatnonzero(step == -1) + 1  # first sample that is not enclosed
    rises = np.flatnonzero(step == 1) + 1  # first sample enclosed again
    repairs: list[float] = []
    for f in falls:
        k = np.searchsorted(rises, f)
        if k < len(rises):
            repairs.append(float(tt[rises[k]] - tt[f]))
    return {
        "first_closure": first,
        "enclosed_fraction": frac,
        "breaks": int(len(falls)),
        "repair_times": repairs,
        "mean_repair_time": float(np.mean(repairs)) if repairs else None,
        "open_break": bool(len(falls) > len(repairs)),
        "samples": int(len(tt)),
        "start": float(start),
    }
