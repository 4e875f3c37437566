"""The one run loop: an engine, the model's events, and operations fired by triggers.

Every way of running a model goes through :meth:`Simulation.run` or
:meth:`Simulation.step`: ``lqa run`` (the runner adds sampling, movie frames,
trajectories, progress and the invariant checks as operations), the Python
API, the live view and the benchmarks. Events (``at T: ...``) are applied
between steps, before the operations of that step, the same way everywhere.

An :class:`Operation` is a trigger (which steps it runs at) and an action (what
it does then); an action may return a reason to stop (``"unstable"``, say).
The shape is HOOMD-blue's operations and triggers.

>>> from lqa import load_text
>>> sim = Simulation(load_text("world { size 10 x 10 }\\ntype A\\ntype B\\nplace 5 A random\\nat 0.5: place 2 B random\\n"))
>>> seen = []
>>> sim.run(60, [Operation(Periodic(30), lambda s: seen.append((round(s.t, 2), s.counts()["B"])))])
'completed'
>>> seen
[(0.0, 0), (0.5, 2), (1.0, 2)]
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from lqa.engines import make_engine
from lqa.lang.model import Model


@dataclass(frozen=True)
class Periodic:
    """True at every ``period``-th step (from step ``phase`` on): step 0, period, 2 period, ..."""

    period: int
    phase: int = 0

    def __call__(self, step: int) -> bool:
        return step >= self.phase and (step - self.phase) % self.period == 0


@dataclass
class Operation:
    """What to do at the steps its trigger picks; ``action`` may return a reason to stop the run."""

    trigger: Callable[[int], bool]
    action: Callable[["Simulation"], str | None]


class Simulation:
    """A model running on its engine, with its events: stepped, or run with operations.

    ``engine`` is one already made (the runner makes it with its options), else
    one is made from ``seed``, ``dt`` and ``options``. ``horizon`` is the end of
    the run, when it is known (the runner's ``--time``): the events are planned up
    to it once. Without one they are planned further as the simulation goes on.
    """

    def __init__(self, model: Model, engine=None, *, seed: int | None = None, dt: float | None = None,
                 horizon: float | None = None, **options):
        self.model = model
        self.engine = engine if engine is not None else make_engine(model, seed=seed, dt=dt, **options)
        self._events = None
        if model.events:
            from lqa.runtime.events import EventRunner  # perturbations: applied between steps, before that step's sample

            self._events = EventRunner(model, self.engine, horizon or 0.0)
        self._open_ended = horizon is None  # plan the events further as time goes on

    # ---- the clock ---------------------------------------------------------
    @property
    def t(self) -> float:
        return self.engine.t

    @property
    def steps(self) -> int:
        return self.engine.steps

    @property
    def event_rows(self) -> list[dict]:
        """The events applied so far (the rows events.csv would have)."""
        return list(self._events.rows) if self._events is not None else []

    def _apply_events(self) -> None:
        if self._events is not None:
            if self._open_ended:
                self._events.extend(self.engine.t + self.engine.dt)
            self._events.apply_due()

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps, applying the model's events as they fall due."""
        for _ in range(n):
            self._apply_events()
            self.engine.step()
        self._apply_events()

    def run(self, steps: int, operations: Sequence[Operation] = (), stop: Callable[[], bool] | None = None) -> str:
        """Step until the engine has taken ``steps`` steps, firing ``operations`` at their steps.

        At each step: the events due, then each operation whose trigger picks
        this step (in the order given), then the step itself. Returns
        ``"completed"``, the reason an operation gave to stop, or
        ``"interrupted"`` when ``stop()`` says so.
        """
        while True:
            self._apply_events()
            for op in operations:
                if op.trigger(self.engine.steps):
                    reason = op.action(self)
                    if reason:
                        return reason
            if self.engine.steps >= steps:
                return "completed"
            if stop is not None and stop():
                return "interrupted"
            self.engine.step()

    # ---- what it shows -----------------------------------------------------
    def counts(self) -> dict[str, int]:
        return self.engine.counts()

    def observe(self, names=None) -> dict[str, float]:
        return self.engine.observe(names)

    def frame(self):
        return self.engine.frame()

    def close(self) -> None:
        self.engine.close()
