"""A picture of the world at one instant: what drawing and observables read.

The engine fills a :class:`Frame` only at sample or drawing times, so nothing
here costs anything per step.

>>> import numpy as np
>>> f = Frame(t=0.0, positions=np.zeros((1, 2)), angles=np.zeros(1),
...           kinds=np.zeros(1, dtype=np.int64), bonds=np.zeros((0, 2), dtype=np.int64))
>>> f.n
1
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    """Positions, angles and type of every body, and the bonds between them.

    ``kinds[i]`` is the index of body i's type in ``Model.types`` (declaration
    order); ``bonds`` is an (M, 2) array of row indices into ``positions``.
    Rows are renumbered from frame to frame; ``ids`` (where given) are not.
    """

    t: float
    positions: np.ndarray  # (N, 2) float
    angles: np.ndarray  # (N,) float, radians
    kinds: np.ndarray  # (N,) int
    bonds: np.ndarray  # (M, 2) int
    ids: np.ndarray | None = None  # (N,) int: each body's identity over its life, if the engine has one

    @property
    def n(self) -> int:
        return int(self.positions.shape[0])
