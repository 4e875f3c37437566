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
from typing import ClassVar

import numpy as np

from lqa.runtime.frame import Frame
from lqa.lang.model import Model


class RunawayLimit(RuntimeError):
    """The chemistry outgrew what a run can hold (bodies, firings a step): the run stops ``unstable``.

    Every engine raises this (or a subclass) rather than its own kind of
    error, so the runner ends such a run the same way on all of them: status
    ``unstable``, the invariant ``bodies`` and this message in run.json.
    """


@dataclass
class Invariants:
    """Checks made during a run (run.json ``invariants``), the same for every engine."""

    mass_start: float = 0.0
    mass_end: float = 0.0
    # Open systems: mass_end = mass_start + mass_in - mass_out + mass_added - mass_removed.
    mass_in: float = 0.0  # made by the chemistry's open rules: sources (0 -> A), births (X -> 2X open)
    mass_out: float = 0.0  # taken by the chemistry's open rules: sinks (A -> 0), deaths
    mass_added: float = 0.0  # put in from outside the chemistry: perturbations ('at T: place ...')
    mass_removed: float = 0.0  # taken out from outside: perturbations ('at T: remove ...')
    refused: int = 0  # bodies a source could not place: no free spot in its region
    escaped: int = 0
    nonfinite: int = 0
    max_bond_stretch: float = 0.0  # largest |length / rest - 1| over bonds seen at samples
    max_overlap: float | None = 0.0  # deepest penetration of two shapes seen at samples (None: sensors hide it)
    first_failure: str | None = None
    first_failure_t: float | None = None
    first_failure_detail: str | None = None  # what failed and what to try, when the engine can say

    def account(self, dm: float) -> None:
        """The books of the chemistry's open rules: mass that a firing made (dm > 0) or took (dm < 0).

        >>> inv = Invariants(mass_start=5)
        >>> inv.account(2.0); inv.account(-0.5); inv.mass_in, inv.mass_out, inv.expected_mass()
        (2.0, 0.5, 6.5)
        """
        if dm > 0:
            self.mass_in += dm
        elif dm < 0:
            self.mass_out -= dm

    def as_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items()}

    def expected_mass(self) -> float:
        """What the mass must be now: the start, plus all that came in, minus all that went out.

        >>> inv = Invariants(mass_start=10, mass_in=3, mass_out=1, mass_removed=2)
        >>> inv.expected_mass()
        10.0
        """
        return float(self.mass_start + self.mass_in - self.mass_out + self.mass_added - self.mass_removed)

    def check_mass(self, mass_now: float, t: float) -> bool:
        """The invariant ``mass = mass_start + in - out`` (perturbations included); a failure is noted once.

        >>> inv = Invariants(mass_start=10, mass_in=2)
        >>> inv.check_mass(12.0, 1.0), inv.check_mass(11.0, 2.0), inv.first_failure, inv.first_failure_t
        (True, False, 'mass_balance', 2.0)
        """
        expected = self.expected_mass()
        scale = max(abs(self.mass_start), self.mass_in + self.mass_out + self.mass_added + self.mass_removed, 1.0)
        ok = abs(mass_now - expected) <= 1e-9 * scale
        if not ok and self.first_failure is None:
            self.first_failure, self.first_failure_t = "mass_balance", t
        return ok


class Engine(ABC):
    """What every engine offers: step, observe, draw, account mass, and take perturbations."""

    model: Model
    seed: int
    dt: float  # simulated time per step (the lattice's step is 1)
    t: float  # simulated time now
    steps: int
    events: np.ndarray  # firings per rule, indexed like model.rules
    invariants: Invariants
    # ---- what an engine declares: the registry (lqa.engines.ENGINES) and lqa check read these, so
    # nothing outside lqa/engines/ asks which engine runs a model.
    kind: ClassVar[str] = ""  # 'world KIND { ... }' ("liquid" is the plain 'world { ... }')
    summary: ClassVar[str] = ""  # one line for messages and docs: what it simulates
    time_unit: str = "s"  # "s" for simulated seconds, "steps" for whole steps
    default_time: ClassVar[float] = 100.0  # lqa run's --time when none is given, in time_unit
    # Rule kinds it fires (names of lqa.chem.rulekinds.RULE_KINDS); lqa check refuses others at their line.
    rule_kinds: ClassVar[frozenset[str]] = frozenset()
    # Optional forms this engine runs (see lqa.lang.open): "sources", "sinks", "open rules", "regions".
    # 'lqa check' refuses a model that needs one its engine does not list.
    features: frozenset[str] = frozenset()
    # World and type keys a model may set for it (as named in World.spans / ParticleType.spans).
    world_keys: ClassVar[frozenset[str]] = frozenset({"seed"})
    type_keys: ClassVar[frozenset[str]] = frozenset({"mass", "color"})
    # The outlines ('shape KIND R') its bodies may have; lqa check refuses others at their line.
    shapes: ClassVar[frozenset[str]] = frozenset({"circle", "square", "triangle"})
    # Observables its observe() can compute (names of lqa.runtime.observables.OBSERVABLES); a run asks for those
    # its model needs (lqa.runtime.observables.run_columns), and only those are computed.
    observables: ClassVar[frozenset[str]] = frozenset()
    # Its painter ("module:Class", imported only when a picture is asked for): snapshots, movies, the view.
    painter: ClassVar[str] = "lqa.drawing.draw:Painter"
    # Rule options it takes (as named in Rule.option_spans: "near" for 'in moore', "put", "rebond").
    rule_options: ClassVar[frozenset[str]] = frozenset()
    # lqa run / view options it takes besides --time and --seed ("dt", "iterations", "threads", "max_move", "kick").
    run_options: ClassVar[frozenset[str]] = frozenset()
    max_threads: ClassVar[int] = 1  # the most --threads it runs on, when it takes 'threads'

    @classmethod
    def header(cls) -> str:
        """How a model asks for this engine: ``world KIND { ... }``."""
        return f"world {cls.kind} {{ ... }}"

    @classmethod
    def time_step(cls, model: Model, dt: float | None = None) -> float:
        """The simulated time of one step, in ``time_unit``, for a model and an optional --dt."""
        return float(dt if dt is not None else model.world.dt)

    @classmethod
    def placement_problem(cls, model: Model):
        """Why the model's ``place`` statements cannot be laid out on this engine (an LqaError), or None."""
        return None

    @classmethod
    def check_model(cls, model: Model) -> list:
        """The engine's own checks of a parsed model: located :class:`~lqa.lang.source.LqaError` s."""
        return []

    @classmethod
    def failure_hint(cls, invariant: str, model: Model, frame: Frame) -> str:
        """What to try when an invariant fails on this engine (the run's message ends with it)."""
        return ""

    @classmethod
    def explain(cls, model: Model) -> list[str]:
        """Lines of ``lqa check --explain`` about what this engine chose for the model (its numerics)."""
        return []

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
    def observe(self, names=None) -> dict[str, float]:
        """One sample's observables, those of ``names`` (all it offers when None); updates the invariants."""

    @abstractmethod
    def frame(self) -> Frame:
        """Positions, angles, kinds and bonds of every body, for drawing and trajectories."""

    @abstractmethod
    def total_mass(self) -> float:
        """The summed mass of all bodies now."""

    def meta(self) -> dict:
        """Engine-specific settings for run.json (solver iterations, threads, ...)."""
        return {}

    def close(self) -> None:
        """Free what the engine holds, now and in time linear in its size; it cannot be used after.

        Whoever ends an engine calls it (the runner at the end of every run, the
        live view, the benchmarks), or uses the engine as a context manager. An
        engine whose memory CPython frees well enough keeps this default.
        """

    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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
