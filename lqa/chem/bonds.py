"""The bond graph J and its guards, shared by both engines.

A node is anything with a ``bonds`` mapping (partner -> whatever the engine
keeps per bond: a pymunk constraint, a lattice direction, None). The guards
decide whether a new bond may form; they look at the graph and at positions
only, never at an engine's physics.

>>> class Node:
...     def __init__(self): self.bonds = {}
>>> a, b, c = Node(), Node(), Node()
>>> connect(a, b); connect(b, c)
>>> path_within(a, c, 2), path_within(a, c, 1)
(True, False)
>>> closes_small_ring(a, c, min_ring=4)   # a-b-c-a would be a triangle
True
>>> angle_ok((0, 0), (1, 0), [(0, 1)], 90), angle_ok((0, 0), (1, 0), [(1, 1)], 90)
(True, False)
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence

import numpy as np


def connect(a, b, payload=None) -> None:
    """Record a bond between two nodes at both ends."""
    a.bonds[b] = payload
    b.bonds[a] = payload


def disconnect(a, b):
    """Forget the bond between two nodes; returns what the engine kept for it."""
    payload = a.bonds.pop(b)
    del b.bonds[a]
    return payload


def has_free_valence(node, valence: int) -> bool:
    return len(node.bonds) < valence


def path_within(a, b, max_edges: int) -> bool:
    """Is b reachable from a through at most ``max_edges`` bonds? (breadth-first, stops early)"""
    if max_edges <= 0:
        return False
    seen = {a}
    frontier = deque([(a, 0)])
    while frontier:
        p, d = frontier.popleft()
        for q in p.bonds:
            if q is b:
                return True
            if q not in seen and d + 1 < max_edges:
                seen.add(q)
                frontier.append((q, d + 1))
    return False


def closes_small_ring(a, b, min_ring: int) -> bool:
    """Would a bond a-b close a ring of fewer than ``min_ring`` bodies (``where ring >= N``)?

    A ring of N bodies closes over a path of N - 1 bonds, so paths of at most
    ``min_ring - 2`` bonds are forbidden.
    """
    return bool(min_ring) and path_within(a, b, min_ring - 2)


def angle_ok(at: Sequence[float], new: Sequence[float], others: Iterable[Sequence[float]], min_angle: float) -> bool:
    """Varela's rule: a new bond from ``at`` to ``new`` makes at least ``min_angle`` degrees
    with each existing bond from ``at`` (to the points ``others``); points of 2 or 3 coordinates.

    >>> angle_ok((0, 0, 0), (1, 0, 0), [(0, 0, 1)], 90), angle_ok((0, 0, 0), (1, 0, 0), [(1, 0, 1)], 90)
    (True, False)
    """
    u = [p - q for p, q in zip(new, at)]
    nu = math.hypot(*u)
    limit = math.cos(math.radians(min_angle))
    for o in others:
        w = [p - q for p, q in zip(o, at)]
        n = nu * math.hypot(*w)
        if n > 0 and sum(a * b for a, b in zip(u, w)) / n > limit + 1e-12:
            return False
    return True


def cluster_size(node) -> int:
    """Bodies in the chain (connected bonded cluster) a node belongs to, itself included.

    >>> class Node:
    ...     def __init__(self): self.bonds = {}
    >>> a, b, c = Node(), Node(), Node()
    >>> connect(a, b)
    >>> cluster_size(a), cluster_size(c)
    (2, 1)
    """
    if not node.bonds:
        return 1
    seen = {node}
    stack = [node]
    while stack:
        for q in stack.pop().bonds:
            if q not in seen:
                seen.add(q)
                stack.append(q)
    return len(seen)


def edge_list(nodes: Iterable) -> tuple[list, np.ndarray]:
    """The bonded nodes (in the given order) and the bonds as (i < j) index pairs into that list."""
    index: dict = {}
    for p in nodes:
        if p.bonds:
            index[p] = len(index)
    edges = [(i, index[q]) for p, i in index.items() for q in p.bonds if i < index[q]]
    return list(index), np.array(edges, dtype=np.int64).reshape(-1, 2)
