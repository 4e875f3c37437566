"""A picture of the world at one instant: what drawing and observables read.

The engine fills a :class:`Frame` only at sample or drawing times, so nothing
here costs anything per step.

>>> import numpy as np
>>> f = Frame(t=0.0, positions=np.zeros((1, 2)), angles=np.zeros(1),
...           kinds=np.zeros(1, dtype=np.int64), bonds=np.zeros((0, 2), dtype=np.int64))
>>> f.n, f.dims
(1, 2)
>>> g = Frame(t=0.0, positions=np.array([[1.0, 2.0, 3.0]]), angles=np.zeros(1),
...           kinds=np.zeros(1, dtype=np.int64), bonds=np.zeros((0, 2), dtype=np.int64))
>>> g.dims, g.plane().tolist()
(3, [[1.0, 2.0]])
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    """Positions, orientations and type of every body, and the bonds between them, in d dimensions.

    ``positions`` is (N, d): d = 2 for the plane, 3 for space; writers take d from
    it (:attr:`dims`). ``angles`` are rotations about z (2D); an engine in 3D
    gives ``orientations`` as unit quaternions (w, x, y, z) instead. ``kinds[i]``
    is the index of body i's type in ``Model.types`` (declaration order);
    ``bonds`` is an (M, 2) array of row indices into ``positions``. Rows are
    renumbered from frame to frame; ``ids`` (where given) are not. ``box`` is the
    arena's extent along each axis, where the engine has one to give.
    """

    t: float
    positions: np.ndarray  # (N, d) float
    angles: np.ndarray  # (N,) float, radians about z
    kinds: np.ndarray  # (N,) int
    bonds: np.ndarray  # (M, 2) int
    ids: np.ndarray | None = None  # (N,) int: each body's identity over its life, if the engine has one
    orientations: np.ndarray | None = None  # (N, 4) unit quaternions (w, x, y, z), from a 3D engine
    box: tuple[float, ...] | None = None  # the arena's length along each axis, if not the model's size

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])

    @property
    def dims(self) -> int:
        """2 or 3: the columns of ``positions`` (an empty frame is in the plane)."""
        pos = np.asarray(self.positions)
        return int(pos.shape[1]) if pos.ndim == 2 and pos.shape[1] else 2

    def plane(self) -> np.ndarray:
        """The (N, 2) x–y positions: what a flat picture draws (a view from above, for 3D)."""
        return np.asarray(self.positions, dtype=float).reshape(self.n, -1)[:, :2] if self.n else np.zeros((0, 2))
