"""Bonded complexes of a bond graph: their sizes and compositions, bonds by type pair, bound and free bodies.

A *complex* is a connected component of the bond graph J: a body with no bond
is a complex of size 1. Everything here reads only ``kinds`` (each body's
type index) and ``bonds`` (an (M, 2) array of row indices), so it serves every
engine whose frame has bonds (the liquid's bodies, the lattice's cells).

>>> import numpy as np
>>> kinds = np.array([0, 1, 1, 0, 1, 0])        # H T T H T H
>>> bonds = np.array([[0, 1], [1, 2], [3, 4]])  # H-T-T and H-T; body 5 is free
>>> complex_labels(6, bonds).tolist()
[0, 0, 0, 1, 1, 2]
>>> size_histogram(complex_labels(6, bonds))
{1: 1, 2: 1, 3: 1}
>>> compositions(kinds, complex_labels(6, bonds), ["H", "T"])
{'H1T2': 1, 'H1T1': 1, 'H1': 1}
>>> bonds_between(kinds, bonds, 0, 1), bonds_between(kinds, bonds, 1, 1)
(2, 1)
>>> bound_mask(6, bonds).tolist()
[True, True, True, True, True, False]
"""
from __future__ import annotations

import numpy as np


def complex_labels(n: int, bonds: np.ndarray) -> np.ndarray:
    """Each body's complex, numbered 0, 1, ... in the order of each complex's first body.

    Union-find over the bond list, vectorised: labels are relaxed to the
    smallest label across every bond until nothing changes (pointer jumping
    makes it a few passes for chains and rings of any length).
    """
    label = np.arange(n, dtype=np.int64)
    b = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    if n == 0 or b.size == 0:
        return label
    a, c = b[:, 0], b[:, 1]
    while True:
        low = np.minimum(label[a], label[c])
        before = label.copy()
        np.minimum.at(label, a, low)
        np.minimum.at(label, c, low)
        label = label[label]  # pointer jumping: follow each body's label to its label's label
        if np.array_equal(label, before):
            break
    # A complex's label is its smallest body index, so numbering labels in sorted order
    # numbers complexes by their first body.
    return np.unique(label, return_inverse=True)[1].reshape(-1).astype(np.int64)


def sizes(labels: np.ndarray) -> np.ndarray:
    """The size of every complex, indexed by its label."""
    return np.bincount(np.asarray(labels, dtype=np.int64)) if len(labels) else np.zeros(0, dtype=np.int64)


def size_histogram(labels: np.ndarray) -> dict[int, int]:
    """``{size: number of complexes of that size}``, sizes ascending."""
    s = sizes(labels)
    values, counts = np.unique(s, return_counts=True)
    return {int(v): int(c) for v, c in zip(values, counts)}


def compositions(kinds: np.ndarray, labels: np.ndarray, names: list[str]) -> dict[str, int]:
    """``{composition: number of complexes}``, a composition written as ``H2T3`` (types in declaration order).

    Every count is written, 1 too (``H1T1``), so a composition reads back unambiguously;
    compositions are listed in the order of each one's first complex.
    """
    kinds = np.asarray(kinds, dtype=np.int64)
    if not len(kinds):
        return {}
    ntypes = len(names)
    table = np.zeros((int(labels.max()) + 1, ntypes), dtype=np.int64)
    np.add.at(table, (labels, kinds), 1)
    out: dict[str, int] = {}
    rows, inverse = np.unique(table, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    first = np.unique(inverse, return_index=True)[1]
    counts = np.bincount(inverse, minlength=len(rows))
    for j in np.argsort(first):  # the order of each composition's first complex
        key = "".join(f"{names[k]}{int(c)}" for k, c in enumerate(rows[j]) if c)
        out[key] = int(counts[j])
    return out


def bonds_between(kinds: np.ndarray, bonds: np.ndarray, a: int, b: int) -> int:
    """Bonds whose two ends are of types ``a`` and ``b`` (either way round)."""
    bd = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    if not bd.size:
        return 0
    ka, kb = np.asarray(kinds)[bd[:, 0]], np.asarray(kinds)[bd[:, 1]]
    return int(np.count_nonzero(((ka == a) & (kb == b)) | ((ka == b) & (kb == a))))


def bound_mask(n: int, bonds: np.ndarray) -> np.ndarray:
    """True for each body that holds at least one bond."""
    out = np.zeros(n, dtype=bool)
    bd = np.asarray(bonds, dtype=np.int64).reshape(-1)
    out[bd] = True
    return out
