"""Trajectories in GSD, the HOOMD-blue file format that OVITO, freud and MDAnalysis read.

:class:`TrajectoryWriter` appends one GSD frame per sample from an engine's
:class:`~lqa.runtime.frame.Frame` (the engine interface only, so every engine gets it),
with as many particles as are alive at that sample:

- ``particles/position`` (N, 3) float32, z = 0 for a frame in the plane; ``particles/orientation``
  (N, 4), the frame's own quaternions from a 3D engine, else the unit quaternion
  (cos θ/2, 0, 0, sin θ/2) of a rotation by θ about z;
- ``particles/typeid`` and ``particles/types`` (the model's type names, in
  declaration order, the same in every frame); ``particles/diameter``, twice each body's radius;
- ``bonds/N``, ``bonds/group`` (pairs of particle rows) and ``bonds/typeid``,
  with ``bonds/types`` named ``A-B`` for every pair of types that may bond;
- ``configuration/box`` (the arena's lengths; ``dimensions`` 2 or 3, as the frame's positions) and
  ``configuration/step``;
- ``log/particles/lqa_uid``: each body's identity, stable over its life, where
  the engine gives one (rows are renumbered each frame, uids are not);
- ``log/lqa/t``: the simulated time of the frame.

gsd is imported only when a writer is made, so runs without ``--trajectory``
never load it.

>>> import numpy as np, tempfile, os
>>> from lqa import load_text
>>> from lqa.runtime.frame import Frame
>>> m = load_text("type A\\ntype B\\n")
>>> f = Frame(0.5, np.array([[1.0, 2.0]]), np.array([np.pi]), np.array([1]), np.zeros((0, 2), dtype=np.int64))
>>> path = os.path.join(tempfile.mkdtemp(), "t.gsd")
>>> with TrajectoryWriter(path, m) as w:
...     w.write(f, step=30)
>>> import gsd.hoomd
>>> with gsd.hoomd.open(path) as traj:
...     g = traj[0]
...     print(len(traj), g.particles.types, g.particles.typeid.tolist(), g.particles.orientation.round(6).tolist())
1 ['A', 'B'] [1] [[0.0, 0.0, 0.0, 1.0]]
"""
from __future__ import annotations

from pathlib import Path
from types import TracebackType

import numpy as np

from lqa.runtime.frame import Frame
from lqa.lang.model import Model

__all__ = ["TrajectoryWriter", "bond_types", "quaternions"]


def quaternions(angles: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of rotations by ``angles`` (radians) about the z axis.

    >>> quaternions(np.array([0.0])).tolist()
    [[1.0, 0.0, 0.0, 0.0]]
    """
    half = np.asarray(angles, dtype=float) / 2
    q = np.zeros((half.size, 4))
    q[:, 0], q[:, 3] = np.cos(half), np.sin(half)
    return q


def bond_types(model: Model) -> list[str]:
    """Names ``A-B`` (declaration order) for each pair of types that may bond: both have valence.

    >>> from lqa import load_text
    >>> bond_types(load_text("type L { valence 2 }\\ntype S\\ntype M { valence 1 }\\n"))
    ['L-L', 'L-M', 'M-M']
    """
    names = [t.name for t in model.types if t.valence > 0]
    return [f"{a}-{b}" for i, a in enumerate(names) for b in names[i:]]


class TrajectoryWriter:
    """Writes frames to a GSD file; use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, model: Model):
        import gsd.hoomd  # only when a trajectory is asked for

        self._gsd = gsd.hoomd
        self.path = Path(path)
        self.model = model
        self.type_names = [t.name for t in model.types]
        self.bond_names = bond_types(model)
        self.frames = 0
        # each body's diameter: twice its type's enclosing radius (OVITO draws spheres and discs that size)
        self._diameter = np.array([2 * t.shape.radius for t in model.types] or [1.0], dtype=np.float32)
        self._file = gsd.hoomd.open(str(self.path), mode="w")

    def _bond_typeids(self, kinds: np.ndarray, bonds: np.ndarray) -> np.ndarray:
        """Type id of each bond, by its two bodies' types; a pair the model did not foresee is added."""
        ids = np.empty(len(bonds), dtype=np.uint32)
        for i, (a, b) in enumerate(bonds.tolist()):
            ka, kb = sorted((int(kinds[a]), int(kinds[b])))
            name = f"{self.type_names[ka]}-{self.type_names[kb]}"
            if name not in self.bond_names:
                self.bond_names.append(name)
            ids[i] = self.bond_names.index(name)
        return ids

    def write(self, frame: Frame, step: int) -> None:
        """Append one frame: every body alive in ``frame``, its bonds, and the time."""
        g = self._gsd.Frame()
        g.configuration.step = int(step)
        d = frame.dims  # 2 or 3, as the engine gave it
        lengths = list(frame.box or self.model.world.size)[:d]  # Lx, Ly[, Lz], then no tilt
        g.configuration.box = [float(x) for x in lengths] + [0.0] * (6 - len(lengths))
        g.configuration.dimensions = d
        n = frame.n
        pos = np.zeros((n, 3), dtype=np.float32)
        if n:
            pos[:, :d] = np.asarray(frame.positions).reshape(n, d)
        g.particles.N = n
        if self.type_names:  # gsd cannot store an empty list of names: a model without types keeps its default
            g.particles.types = list(self.type_names)
        g.particles.typeid = np.asarray(frame.kinds, dtype=np.uint32)
        g.particles.position = pos
        g.particles.diameter = self._diameter[np.asarray(frame.kinds, dtype=np.int64)] if n else np.zeros(0, np.float32)
        q = frame.orientations if frame.orientations is not None else quaternions(frame.angles)
        g.particles.orientation = np.asarray(q, dtype=np.float32).reshape(n, 4)
        bonds = np.asarray(frame.bonds, dtype=np.int64).reshape(-1, 2)
        typeids = self._bond_typeids(frame.kinds, bonds)
        g.bonds.N = len(bonds)
        if self.bond_names:
            g.bonds.types = list(self.bond_names)
        g.bonds.group = bonds.astype(np.uint32)
        g.bonds.typeid = typeids
        ids = getattr(frame, "ids", None)
        if ids is not None:
            g.log["particles/lqa_uid"] = np.asarray(ids, dtype=np.int64)
        g.log["lqa/t"] = np.array([frame.t], dtype=np.float64)
        self._file.append(g)
        self.frames += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> "TrajectoryWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
