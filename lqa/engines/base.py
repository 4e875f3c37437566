"""The seam between a Model and the engines that run it: one small interface.

The paper's liquid automaton L = (W, P, B, J, R) can run on two substrates:
bodies in continuous space (:mod:`lqa.engines.liquid`, on pymunk) and cells on
a lattice (:mod:`lqa.engines.lattice`, on numpy). The runner, the recorder,
drawing, the live view, experiments and the Python API talk to this interface
only, never to pymunk or to the lattice arrays.

>>> from lqa import load_text
>>> from lqa.engines import make_engine
>>> sim = make_engine(load_text("type A\\ntype B\\nplace 5 A random\\nA -> B @ 1\\n"), seed=2)
>>> isinstance(sim, Engine), sim.time_unit
(True, 's')
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from lqa.frame import Frame
from lqa.model import Model


@dataclass
class Invariants:
    """Checks made during a run (run.json ``invariants``), the same for every engine."""

    mass_start: float = 0.0
    mass_end: float = 0.0
    escaped: int = 0
    nonfinite: int = 0
    max_bond_stretch: float = 0.0  # largest |length / rest - 1| over bonds seen at samples
    max_overlap: float | None = 0.0  # deepest penetration of two shapes seen at samples (None: sensors hide it)
    first_failure: str | None = None
    first_failure_t: float | None = None

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items()}


class Engine(ABC):
    """What every engine offers: step, observe, draw, account mass, and take perturbations."""

    model: Model
    seed: int
    dt: float  # simulated time per step (the lattice's step is 1)
    t: float  # simulated time now
    steps: int
    events: np.ndarray  # firings per rule, indexed like model.rules
    invariants: Invariants
    time_unit: str = "s"

    @abstractmethod
    def step(self) -> None:
        """Advance one step."""

    def run_until(self, t_end: float) -> None:
        """Step until the simulated time reaches ``t_end`` (to the nearest step)."""
        n = int(round(t_end / self.dt))
        while self.steps < n:
            self.step()

    @abstractmethod
    def counts(self) -> dict[str, int]:
        """Bodies of each type (every type, declaration order) and ``bonds``."""

    @abstractmethod
    def observe(self) -> dict[str, float]:
        """One sample's observables (at least ``ke``, ``rings``, ``enclosed``); updates the invariants."""

    @abstractmethod
    def frame(self) -> Frame:
        """Positions, angles, kinds and bonds of every body, for drawing and trajectories."""

    @abstractmethod
    def total_mass(self) -> float:
        """The summed mass of all bodies now."""

    def meta(self) -> dict:
        """Engine-specific settings for run.json (solver iterations, threads, ...)."""
        return {}

    # ---- perturbations: bodies and values changed from outside during a run ----
    def add_bodies(self, type_name: str, count: int, within: float | None = None,
                   center: tuple[float, float] = (0.0, 0.0)) -> float:
        """Place ``count`` new bodies of a type at random free spots; returns the mass added."""
        raise NotImplementedError(f"{type(self).__name__} cannot add bodies during a run")

    def remove_bodies(self, type_name: str, count: int, nearest: str | None = None) -> float:
        """Remove ``count`` bodies of a type (at random, or those nearest a type's bodies); returns the mass removed."""
        raise NotImplementedError(f"{type(self).__name__} cannot remove bodies during a run")

    def set_value(self, name: str, value: float) -> None:
        """Change a named value (``world.brownian``, ``RULE.rate``, ...) from now on."""
        raise NotImplementedError(f"{type(self).__name__} cannot change '{name}' during a run")
