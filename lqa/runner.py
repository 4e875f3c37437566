"""Run a model to a time, sampling counts and observables, drawing only when asked.

>>> import tempfile
>>> from lqa import load_text
>>> m = load_text("world { size 10 x 10 }\\ntype A\\ntype B\\nplace 10 A random\\nA -> B @ 1\\n")
>>> with tempfile.TemporaryDirectory() as d:
...     summary = run(m, RunOptions(time=2, out=d, quiet=True))
>>> summary["status"]
'completed'
"""
from __future__ import annotations

import math
import sys
import time as clock
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lqa.engines import make_engine
from lqa.model import Model
from lqa.record import RunRecorder


@dataclass
class RunOptions:
    time: float = 100.0
    seed: int | None = None
    dt: float | None = None
    every: float = 1.0
    out: str | Path = "runs/out"
    snapshot: str | None = None
    movie: str | None = None
    frame_every: float = 0.5
    quiet: bool = False
    max_move: float | str | None = "auto"  # "auto": sub-step only scenes that need it
    iterations: int | None = None
    threads: int = 1
    strict: bool = True  # an invariant that fails ends the run
    trajectory: str | None = None  # a GSD file: one frame per sample (lqa.trajectory)
    overrides: dict | None = None  # NAME -> value already applied to the model: recorded in run.json


def run_key(model: Model, opts: RunOptions) -> str:
    """What makes a run what it is: the resolved model, the seed and the options that change the result.

    Two runs with the same key write the same counts.csv, so a sweep can skip a
    folder whose run.json holds this key (resume). Output paths, drawing and the
    progress bar are not part of it.
    """
    import hashlib
    import json

    from lqa.overrides import model_hash

    seed = model.world.seed if opts.seed is None else int(opts.seed)
    what = {"model": model_hash(model), "seed": seed, "time": float(opts.time), "every": float(opts.every),
            "dt": opts.dt, "max_move": opts.max_move, "iterations": opts.iterations, "threads": opts.threads,
            "strict": opts.strict}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:32]


class Progress:
    """A one-line progress bar on a terminal: simulated time, speed, time left."""

    def __init__(self, total: float, enabled: bool):
        self.total = total
        self.enabled = enabled
        self.start = clock.perf_counter()
        self.last = 0.0

    def update(self, t: float, counts: dict, force: bool = False) -> None:
        if not self.enabled:
            return
        now = clock.perf_counter()
        if not force and now - self.last < 0.2:
            return
        self.last = now
        wall = max(now - self.start, 1e-9)
        speed = t / wall
        left = (self.total - t) / speed if speed > 0 else math.inf
        frac = min(t / self.total, 1.0) if self.total else 1.0
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        shown = " ".join(f"{k}={v}" for k, v in counts.items())
        sys.stderr.write(f"\r[{bar}] t={t:7.1f}/{self.total:g} s  {speed:6.1f}x real  {left:5.0f} s left  {shown}\033[K")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def run(model: Model, opts: RunOptions) -> dict:
    """Run and record; returns the summary that also lands in run.json.

    KeyboardInterrupt ends the run cleanly: the rows so far stay and run.json
    says ``"status": "interrupted"``.
    """
    wall0 = clock.perf_counter()
    sim = make_engine(model, seed=opts.seed, dt=opts.dt, **_engine_options(model, opts))
    steps_per_sample = max(1, int(round(opts.every / sim.dt)))
    total_steps = int(round(opts.time / sim.dt))
    meta = {"seed": sim.seed, "dt": sim.dt, "time": opts.time, "every": steps_per_sample * sim.dt,
            "engine": getattr(model.world, "kind", "liquid"), "time_unit": sim.time_unit, **sim.meta(),
            "overrides": dict(opts.overrides or {}), "key": run_key(model, opts)}
    rec = RunRecorder(Path(opts.out), model, meta)
    painter = movie = None
    frame_steps = max(1, int(round(opts.frame_every / sim.dt)))
    if opts.snapshot or opts.movie:
        from lqa.draw import MovieWriter, Painter  # drawing costs nothing unless asked for

        painter = Painter(model)
        if opts.movie:
            movie = MovieWriter(opts.movie, painter)
    trajectory = None
    if opts.trajectory:
        from lqa.trajectory import TrajectoryWriter  # gsd is loaded only when a trajectory is asked for

        trajectory = TrajectoryWriter(opts.trajectory, model)
    perturb = None
    if model.events:
        from lqa.events import EventRunner  # perturbations: applied between steps, before that step's sample

        perturb = EventRunner(model, sim, opts.time)
    progress = Progress(opts.time, enabled=not opts.quiet and sys.stderr.isatty())
    ts: list[float] = []
    enclosed: list[float] = []
    status, error = "completed", None
    try:
        while True:
            if perturb is not None:
                perturb.apply_due()
            if sim.steps % steps_per_sample == 0:
                counts = sim.counts()
                obs = sim.observe()
                rec.row(sim.t, counts, obs, sim.events)
                if trajectory is not None:
                    trajectory.write(sim.frame(), sim.steps)
                ts.append(sim.t)
                enclosed.append(obs["enclosed"])
                progress.update(sim.t, counts)
                inv = sim.invariants
                inv.check_mass(sim.total_mass(), sim.t)  # mass = start + in - out, open or closed
                if opts.strict and inv.first_failure is not None:
                    status = "unstable"
                    error = f"invariant '{inv.first_failure}' failed at t = {inv.first_failure_t:g} s"
                    if getattr(inv, "first_failure_detail", None):
                        error += f": {inv.first_failure_detail}"
                    break
            if movie is not None and sim.steps % frame_steps == 0:
                movie.add(sim.frame())
            if sim.steps >= total_steps:
                break
            sim.step()
    except KeyboardInterrupt:
        status = "interrupted"
    except Exception as err:  # keep what was written; say what went wrong
        status, error = "failed", f"{type(err).__name__}: {err}"
    finally:
        progress.done()
        if movie is not None:
            movie.close()
        if trajectory is not None:
            trajectory.close()
    if painter is not None and opts.snapshot:
        from lqa.draw import save_snapshot

        save_snapshot(painter, sim.frame(), opts.snapshot)
    sim.invariants.mass_end = sim.total_mass()
    sim.invariants.check_mass(sim.invariants.mass_end, sim.t)
    extra: dict = {}
    if perturb is not None:
        from lqa.events import recovery, write_events_csv

        write_events_csv(Path(opts.out), perturb.rows)
        extra = {"perturbations": len(perturb.rows), "recovery": recovery(perturb.rows, ts, enclosed)}
    summary = {
        "status": status,
        "error": error,
        "t_end": sim.t,
        "steps": sim.steps,
        "wall_seconds": clock.perf_counter() - wall0,
        "counts": sim.counts(),
        "events": {r.display_name: int(n) for r, n in zip(model.rules, sim.events)},
        **_open_summary(model, sim),
        "substeps_taken": getattr(sim, "substeps_taken", 0),
        "invariants": {**sim.invariants.as_dict(), "mass_expected": sim.invariants.expected_mass()},
        "closure": _closure(ts, enclosed),
        **extra,
    }
    rec.close(**summary)
    return summary


def _engine_options(model: Model, opts: RunOptions) -> dict:
    """The options of the engine the model runs on (the lattice takes none of pymunk's)."""
    if getattr(model.world, "kind", "liquid") == "lattice":
        return {}
    return {"iterations": opts.iterations, "max_move": opts.max_move, "threads": opts.threads}


def _open_summary(model: Model, sim) -> dict:
    """For a model with sources: bodies each source could not place (no free spot), by rule."""
    refused = getattr(sim, "refused_by_rule", None)
    if refused is None or not any(r.is_source for r in model.rules):
        return {}
    return {"refused": {r.display_name: int(n) for r, n in zip(model.rules, refused) if r.is_source}}


def _closure(ts: list[float], enclosed: list[float]) -> dict:
    from lqa.observe import closure_summary

    t = np.array(ts, dtype=float)
    start = 100.0 if t.size and t[-1] > 100.0 else 0.0
    out = closure_summary(t, np.array(enclosed, dtype=float), start=start)
    out["window_start"] = start
    return out
