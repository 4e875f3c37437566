"""The Python API for notebooks and scripts: load, run, sweep, step.

``lqa run`` and ``lqa sweep`` are built on these same functions.

>>> import lqa
>>> m = lqa.load("world { size 10 x 10 }\\ntype A\\ntype B\\nplace 20 A random\\ndecay: A -> B @ 0.5\\n")
>>> r = lqa.run(m, time=4, seed=2, set={"decay.rate": 1.0})
>>> list(r.counts.columns[:3]), len(r.counts), r.info["overrides"]
(['t', 'A', 'B'], 5, {'decay.rate': 1.0})
>>> int(r.counts["A"].iloc[-1] + r.counts["B"].iloc[-1])
20
"""
from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import pandas as pd

from lqa.lang.model import Model
from lqa.runtime.simulation import Simulation as _Loop

__all__ = ["load", "run", "sweep", "Result", "Simulation"]


def load(path_or_text: str | Path) -> Model:
    """A checked Model from a ``.lqa`` file or from model text.

    A :class:`~pathlib.Path`, or a one-line string naming a file (or ending in
    ``.lqa``), is read as a file; anything else is model text. Errors raise
    :class:`lqa.lang.source.ModelErrors`, whose ``str`` is the located report.
    """
    from lqa.lang.loader import load as load_file, load_text

    if isinstance(path_or_text, Path):
        return load_file(path_or_text)
    s = str(path_or_text)
    if "\n" not in s and (s.endswith(".lqa") or Path(s).is_file()):
        return load_file(s)
    return load_text(s)


def make_engine(model: Model, seed: int | None = None, dt: float | None = None, **options: Any):
    """The engine for a model (by its world's kind), behind the interface of lqa.engines."""
    from lqa.engines import make_engine as make

    return make(model, seed=seed, dt=dt, **options)


def _model(model: Model | str | Path, overrides: dict | None) -> Model:
    from lqa.lang.overrides import apply_overrides

    m = model if isinstance(model, Model) else load(model)
    return apply_overrides(m, dict(overrides or {}))


@dataclass
class Result:
    """One finished run: ``counts`` (a row per sample, a column per counts.csv column),
    ``info`` (the run.json dict), ``events`` (events.csv, empty without events) and
    the folder it was written to (``None`` when the run went to a temporary folder)."""

    counts: pd.DataFrame
    info: dict
    events: pd.DataFrame
    path: Path | None = None

    @property
    def status(self) -> str:
        return self.info.get("status", "")

    def __repr__(self) -> str:
        return (f"Result(status={self.status!r}, t_end={self.info.get('t_end')}, rows={len(self.counts)}, "
                f"path={str(self.path) if self.path else None!r})")


def _counts_table(path: Path) -> pd.DataFrame:
    """counts.csv through the one reader (lqa.runtime.counts); a column whose every cell is whole is int64, as
    pandas' own reader makes it."""
    from lqa.runtime.counts import read_counts

    table = pd.DataFrame(read_counts(path))
    for name in table.columns[1:]:
        col = table[name]
        if col.notna().all() and (col == col.round()).all():
            table[name] = col.astype("int64")
    return table


def read_result(folder: str | Path) -> Result:
    """A run folder written by ``lqa run`` (or by a sweep) as a :class:`Result`."""
    d = Path(folder)
    counts = _counts_table(d / "counts.csv")
    info = json.loads((d / "run.json").read_text(encoding="utf-8"))
    ev = d / "events.csv"
    events = pd.read_csv(ev) if ev.is_file() else pd.DataFrame(columns=["t", "event", "added", "removed", "mass"])
    return Result(counts, info, events, d)


def run(model: Model | str | Path, time: float = 100.0, seed: int | None = None, set: dict | None = None,
        out: str | Path | None = None, every: float = 1.0, quiet: bool = True, **options: Any) -> Result:
    """Run a model in this process and return its :class:`Result`.

    ``set`` holds overrides by name (``{"decay": 0.01, "world.brownian": 10}``,
    see :mod:`lqa.lang.overrides`). ``out`` keeps the run folder (counts.csv,
    run.json); without it the run is written to a temporary folder that is
    removed. Other keywords are :class:`lqa.runtime.runner.RunOptions` fields: ``dt``,
    ``snapshot``, ``movie``, ``frame_every``, ``max_move``, ``iterations``,
    ``threads``, ``strict``.
    """
    from lqa.runtime.runner import RunOptions, run as run_folder

    known = {f.name for f in fields(RunOptions)} - {"time", "seed", "every", "out", "quiet", "overrides"}
    unknown = sorted(k for k in options if k not in known)
    if unknown:
        raise TypeError(f"lqa.run() got unknown options {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    m = _model(model, set)
    overrides = {k: float(v) for k, v in (set or {}).items()}

    def go(folder: Path) -> Result:
        run_folder(m, RunOptions(time=time, seed=seed, every=every, out=folder, quiet=quiet, overrides=overrides,
                                 **options))
        return read_result(folder)

    if out is not None:
        return go(Path(out))
    with tempfile.TemporaryDirectory(prefix="lqa-run-") as tmp:
        r = go(Path(tmp))
        r.path = None
        return r


def sweep(path_or_dict: str | Path | dict, **options: Any) -> pd.DataFrame:
    """Run an experiment (a YAML file, or the same schema as a dict) and return summary.csv as a DataFrame.

    Keywords as for ``lqa sweep``: ``workers``, ``scheduler``, ``out``, ``quiet``.
    """
    from lqa.experiments import run_sweep

    outcome = run_sweep(path_or_dict, **options)
    return pd.read_csv(outcome.summary_path)


class Simulation(_Loop):
    """A model running in this process, stepped and observed from Python (the one run loop of
    :mod:`lqa.runtime.simulation`, with a model given as a path or a text and ``set`` overrides).

    >>> import lqa
    >>> sim = lqa.Simulation("world { size 10 x 10 }\\ntype A\\nplace 5 A random\\n", seed=1)
    >>> sim.run_until(0.5); round(sim.t, 3), sim.counts()["A"]
    (0.5, 5)
    >>> row = sim.sample(); sorted(row)[:2]
    ['A', 'bonds']
    >>> len(sim.table())
    1
    """

    def __init__(self, model: Model | str | Path, seed: int | None = None, set: dict | None = None,
                 dt: float | None = None, **options: Any):
        super().__init__(_model(model, set), seed=seed, dt=dt, **options)
        self._rows: list[dict] = []

    def run_until(self, t: float) -> None:
        """Step until the simulated time reaches ``t`` (to the nearest step)."""
        n = int(round(t / self.engine.dt))
        self.step(max(0, n - self.engine.steps))

    def perturb(self, action: str) -> dict:
        """Apply one event action now, in the words of the language: ``"remove 3 L nearest K"``,
        ``"place 20 S random"``, ``"world.brownian += 1"``. Returns its events.csv row."""
        from lqa.lang.loader import load_text

        from lqa.runtime.events import EventRunner

        if self._events is None:  # a model without events of its own: its runner starts now
            self._events = EventRunner(self.model, self.engine, self.engine.t)
        text = self._events.model.text
        probe = load_text(text + ("" if text.endswith("\n") else "\n") + f"at 0: {action}\n", self.model.path)
        return self._events.apply(probe.events[-1])

    def sample(self) -> dict:
        """Counts and observables now, as one row; kept for :meth:`table`."""
        row = {"t": self.engine.t, **self.engine.counts(), **self.engine.observe()}
        self._rows.append(row)
        return row

    def table(self) -> pd.DataFrame:
        """The rows :meth:`sample` took, as a DataFrame (the columns of counts.csv)."""
        return pd.DataFrame(self._rows)

    def close(self) -> None:
        """Free the engine now, in time linear in its bodies; the simulation cannot step after.

        Dropped unclosed, a liquid engine of N bodies is freed by pymunk in time
        quadratic in N (a minute and more at 100 000). ``with lqa.Simulation(...)
        as sim:`` closes it at the end of the block.
        """
        self.engine.close()

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
