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
import signal
import sys
import threading
import time as clock
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lqa.engines import make_engine
from lqa.engines.base import RunawayLimit
from lqa.lang.model import Model
from lqa.runtime.record import RunRecorder
from lqa.runtime.simulation import Operation, Periodic, Simulation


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
    pixels: int = 600  # width of the snapshot and the movie
    quiet: bool = False
    max_move: float | str | None = "auto"  # "auto": sub-step only scenes that need it
    iterations: int | None = None
    threads: int = 1
    strict: bool = True  # an invariant that fails ends the run
    trajectory: str | None = None  # a GSD file: one frame per sample (lqa.runtime.trajectory)
    overrides: dict | None = None  # NAME -> value already applied to the model: recorded in run.json
    observe: tuple = ()  # ObserveItems from --observe, besides the model's observe block (lqa.runtime.observers)


def run_key(model: Model, opts: RunOptions) -> str:
    """What makes a run what it is: the resolved model, the seed and the options that change the result.

    Two runs with the same key write the same counts.csv, so a sweep can skip a
    folder whose run.json holds this key (resume). Output paths, drawing and the
    progress bar are not part of it.
    """
    import hashlib
    import json

    from lqa.lang.overrides import model_hash

    seed = model.world.seed if opts.seed is None else int(opts.seed)
    what = {"model": model_hash(model), "seed": seed, "time": float(opts.time), "every": float(opts.every),
            "dt": opts.dt, "max_move": opts.max_move, "iterations": opts.iterations, "threads": opts.threads,
            "strict": opts.strict}
    if opts.observe:  # more columns in counts.csv: another record (a key without it stays as it was)
        what["observe"] = [getattr(i, "column", i) for i in opts.observe]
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


class StopOnSignal:
    """While a run goes on, Ctrl-C (SIGINT), SIGTERM and SIGHUP ask it to stop after the current step.

    The handler only notes the signal: raising inside pymunk's callbacks would be
    lost in C. A second Ctrl-C stops at once (KeyboardInterrupt). Outside the
    main thread signals cannot be caught, and nothing is installed.
    """

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __init__(self):
        self.signal: str | None = None
        self._old: dict = {}

    def _note(self, signum, frame) -> None:
        if self.signal is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signal = signal.Signals(signum).name

    def __enter__(self) -> "StopOnSignal":
        from lqa.runtime.pending import taken

        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                if signal.getsignal(s) != signal.SIG_IGN:  # ignored from the start (nohup): stays ignored
                    self._old[s] = signal.signal(s, self._note)
            lost = taken()  # a SIGTERM or SIGHUP whose exception Python dropped before this handler came
            if lost and self.signal is None:
                self.signal = signal.Signals(lost[0]).name
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._old.items():
            signal.signal(s, handler)


def run(model: Model, opts: RunOptions, keep: list | None = None) -> dict:
    """Run and record; returns the summary that also lands in run.json.

    Ctrl-C, SIGTERM and SIGHUP end the run cleanly: the rows so far stay and
    run.json says ``"status": "interrupted"`` (and which ``signal``).

    The engine is closed when the run ends (:meth:`~lqa.engines.base.Engine.close`:
    its memory freed in linear time), unless the caller passes a list ``keep``:
    then the engine is appended to it, alive, for a process that ends next
    (``lqa run`` leaves with ``os._exit``, which frees nothing).
    """
    made: list = []  # the run's engine, once made
    with StopOnSignal() as stop:
        try:
            return _run(model, opts, stop, made)
        except KeyboardInterrupt:  # a second Ctrl-C before the run had its record
            return _interrupted_at_start(model, opts, stop.signal or "SIGINT")
        finally:  # the one place where a run's engine ends
            for sim in made:
                if keep is not None:
                    keep.append(sim)
                else:
                    sim.close()


def _interrupted_at_start(model: Model, opts: RunOptions, signame: str) -> dict:
    """The summary, and run.json if the output folder exists, of a run stopped while it was set up."""
    summary = {"status": "interrupted", "signal": signame, "error": "interrupted while setting up the run",
               "t_end": 0.0, "steps": 0, "wall_seconds": 0.0, "counts": {}}
    if Path(opts.out).is_dir():
        RunRecorder(Path(opts.out), model, {"time": opts.time, "seed": opts.seed}).close(**summary)
    return summary


def _run(model: Model, opts: RunOptions, stop: StopOnSignal, made: list) -> dict:
    wall0 = clock.perf_counter()
    sim = make_engine(model, seed=opts.seed, dt=opts.dt, **_engine_options(model, opts))
    made.append(sim)
    steps_per_sample = max(1, int(round(opts.every / sim.dt)))
    total_steps = int(round(opts.time / sim.dt))
    meta = {"seed": sim.seed, "dt": sim.dt, "time": opts.time, "every": steps_per_sample * sim.dt,
            "engine": type(sim).kind, "time_unit": sim.time_unit, **sim.meta(),
            "overrides": dict(opts.overrides or {}), "key": run_key(model, opts)}
    from lqa.runtime.observables import OBSERVABLES, run_columns
    from lqa.runtime.observers import Observers

    asked = observe_items(model, opts.observe)
    observers = Observers(model, asked, Path(opts.out), opts.time, sim.time_unit,
                          getattr(model.world, "dims", 2))
    columns = run_columns(model, type(sim), asked)
    own = tuple(c for c in columns if c in OBSERVABLES and not OBSERVABLES[c].asked)  # what the engine computes
    if observers.items:
        meta["observe"] = [i.column for i in observers.items]
    rec = RunRecorder(Path(opts.out), model, meta, observables=columns)
    painter = movie = None
    frame_steps = max(1, int(round(opts.frame_every / sim.dt)))
    if opts.snapshot or opts.movie:
        from lqa.drawing.draw import MovieWriter, make_painter  # drawing costs nothing unless asked for

        painter = make_painter(model, pixels=opts.pixels)
        if opts.movie:
            # Flat frames (1x, no antialiasing, drawn in the GIF's own palette): a fifth of the
            # drawing, no quantising, and a third of the bytes (docs/performance.md, "Pictures").
            movie = MovieWriter(opts.movie, make_painter(model, pixels=opts.pixels, resample="none"))
    trajectory = None
    if opts.trajectory:
        from lqa.runtime.trajectory import TrajectoryWriter  # gsd is loaded only when a trajectory is asked for

        trajectory = TrajectoryWriter(opts.trajectory, model)
    loop = Simulation(model, sim, horizon=opts.time)  # the one run loop, with the model's events
    progress = Progress(opts.time, enabled=not opts.quiet and sys.stderr.isatty())
    ts: list[float] = []
    enclosed: list[float] = []
    status, error = "completed", None

    def sample(loop: Simulation) -> str | None:
        nonlocal error
        counts = sim.counts()
        obs = sim.observe(own)  # only the columns this model needs are computed
        if observers.items:  # and those asked for, from the frame and the firings
            obs.update(observers.sample(sim.t, counts, sim.events, sim.frame() if observers.needs_frame else None))
        rec.row(sim.t, counts, obs, sim.events)
        if trajectory is not None:
            trajectory.write(sim.frame(), sim.steps)
        ts.append(sim.t)
        enclosed.append(obs.get("enclosed", 0))
        progress.update(sim.t, counts)
        inv = sim.invariants
        inv.check_mass(sim.total_mass(), sim.t)  # mass = start + in - out, open or closed
        if opts.strict and inv.first_failure is not None:
            error = explain_unstable(model, sim.frame(), inv.first_failure, inv.first_failure_t,
                                     getattr(inv, "first_failure_detail", None))
            return "unstable"
        return None

    operations = [Operation(Periodic(steps_per_sample), sample)]
    crowding = runaway_guard(model, type(sim))
    if crowding is not None:  # every step, not only at samples: a crowded arena may never reach the next one

        def guard(loop: Simulation) -> str | None:
            nonlocal error
            why = crowding(sim.counts())
            if why is None:
                return None
            inv = sim.invariants
            if inv.first_failure is None:
                inv.first_failure, inv.first_failure_t, inv.first_failure_detail = "crowding", sim.t, why
            unit = " s" if sim.time_unit == "s" else f" {sim.time_unit}"
            error = f"invariant 'crowding' failed at t = {sim.t:g}{unit}: {why}"
            return "unstable"

        operations.append(Operation(Periodic(1), guard))
    if movie is not None:
        operations.append(Operation(Periodic(frame_steps), lambda loop: movie.add(sim.frame())))
    try:
        status = loop.run(total_steps, operations, stop=lambda: stop.signal is not None)
    except KeyboardInterrupt:
        status = "interrupted"
    except RunawayLimit as err:  # the chemistry outgrew a run: stopped, as a crowded arena is, not failed
        inv = sim.invariants
        if inv.first_failure is None:
            inv.first_failure, inv.first_failure_t, inv.first_failure_detail = "bodies", sim.t, str(err)
        unit = " s" if sim.time_unit == "s" else f" {sim.time_unit}"
        status, error = "unstable", f"invariant 'bodies' failed at t = {sim.t:g}{unit}: {err}"
    except Exception as err:  # keep what was written; say what went wrong
        status, error = "failed", f"{type(err).__name__}: {err}"
    finally:
        progress.done()
        if movie is not None:
            movie.close()
        if trajectory is not None:
            trajectory.close()
    if painter is not None and opts.snapshot:
        from lqa.drawing.draw import save_snapshot

        try:
            save_snapshot(painter, sim.frame(), opts.snapshot)
        except (OSError, ValueError) as err:  # the record must still be closed
            error = (error + "; " if error else "") + f"the snapshot was not written: {err}"
    sim.invariants.mass_end = sim.total_mass()
    sim.invariants.check_mass(sim.invariants.mass_end, sim.t)
    extra: dict = {}
    if model.events:
        from lqa.runtime.events import recovery, write_events_csv

        rows = loop.event_rows
        write_events_csv(Path(opts.out), rows)
        extra = {"perturbations": len(rows)}
        if "enclosed" in rec.observables:  # recovery is the catalyst's enclosure mended: closure's models only
            extra["recovery"] = recovery(rows, ts, enclosed)
    if status == "interrupted":
        stop.signal = stop.signal or "SIGINT"
    summary = {
        "status": status,
        "signal": stop.signal if status == "interrupted" else None,
        "error": error,
        "t_end": sim.t,
        "steps": sim.steps,
        "wall_seconds": clock.perf_counter() - wall0,
        "counts": sim.counts(),
        "events": {r.display_name: int(n) for r, n in zip(model.rules, sim.events)},
        **_open_summary(model, sim),
        "substeps_taken": getattr(sim, "substeps_taken", 0),
        "invariants": {**sim.invariants.as_dict(), "mass_expected": sim.invariants.expected_mass()},
        "closure": _closure(ts, enclosed) if "enclosed" in rec.observables else None,
        **({"observables": observers.close()} if observers.items else {}),
        **extra,
    }
    rec.close(**summary)
    return summary


def runaway_guard(model: Model, engine) -> Callable[[dict], str | None] | None:
    """A check of the counts, cheap enough for every step, that the bodies still fit: None if it passes.

    Only for a model whose rules or events can make bodies. Bodies alive are at most
    :data:`~lqa.lang.limits.MAX_BODIES`; in an engine whose bodies have shapes (it takes the type key
    ``shape``) their total area (volume in 3D) is at most :data:`~lqa.lang.limits.MAX_CROWDING` times
    the arena's. Returns None when nothing can grow.

    >>> from lqa import load_text
    >>> from lqa.engines import engine_class
    >>> m = load_text("world { size 10 x 10 }\\ntype A\\nplace 10 A random\\nA + A -> A + A + A open\\n")
    >>> check = runaway_guard(m, engine_class(m))
    >>> check({"A": 150, "bonds": 0}) is None, check({"A": 200, "bonds": 0})[:40]
    (True, '200 bodies (200 A) cover 157% of the are')
    """
    from lqa.lang.limits import MAX_BODIES, MAX_CROWDING

    grows = any(sum(t.count for t in r.products) > r.n_reactant_bodies for r in model.rules)
    grows = grows or any(ev.action != "remove" for ev in model.events)
    if not grows:
        return None
    w = model.world
    dims, depth = getattr(w, "dims", 2), getattr(w, "depth", 0) or 0
    sized = "shape" in engine.type_keys
    room = w.size[0] * w.size[1] * (depth if dims == 3 else 1)
    # A sphere's area is its cross-section; in 3D the volume is what fills the box.
    each = {t.name: (4 / 3 * t.shape.radius * t.shape.area if dims == 3 else t.shape.area) for t in model.types}

    items = tuple(each.items())
    room_filled = MAX_CROWDING * room if sized and room > 0 else math.inf  # the area the bodies may cover

    def check(counts: dict) -> str | None:
        n, covered = 0, 0.0
        for name, size in items:  # a few types: microseconds, a small part of any step
            v = counts.get(name, 0)
            n += v
            covered += size * v
        if n <= MAX_BODIES and covered <= room_filled:
            return None
        shown = ", ".join(f"{v} {k}" for k, v in counts.items() if k in each and v)
        if n > MAX_BODIES:
            return (f"{n} bodies ({shown}) are alive, more than the {MAX_BODIES} a run holds: the rules make "
                    "bodies faster than they go; slow the sources or births, or add sinks")
        return (f"{n} bodies ({shown}) cover {covered / room:.0%} of the arena, more than the "
                f"{MAX_CROWDING:.0%} that bodies may fill: the rules or events make more bodies than the arena "
                "holds; make the arena larger, the bodies smaller, or the rules that make bodies slower")

    return check


def observe_items(model: Model, observe) -> tuple:
    """``RunOptions.observe`` as checked ObserveItems: items as they are, texts ('msd(A)', 'clusters,free(H)',
    as the API takes them) read as ``--observe`` reads them; ModelErrors if one is wrong."""
    observe = (observe,) if isinstance(observe, str) else tuple(observe)
    texts = [i for i in observe if isinstance(i, str)]
    items = tuple(i for i in observe if not isinstance(i, str))
    if texts:
        from lqa.runtime.observables import parse_observe

        items += parse_observe(texts, model)
    return items


def _engine_options(model: Model, opts: RunOptions) -> dict:
    """The options that the model's engine declares it takes (``run_options``), from the run's options."""
    from lqa.engines import engine_class

    offered = {"iterations": opts.iterations, "max_move": opts.max_move, "threads": opts.threads}
    takes = engine_class(model).run_options
    return {k: v for k, v in offered.items() if k in takes}


def _open_summary(model: Model, sim) -> dict:
    """For a model with sources: bodies each source could not place (no free spot), by rule."""
    refused = getattr(sim, "refused_by_rule", None)
    if refused is None or not any(r.is_source for r in model.rules):
        return {}
    return {"refused": {r.display_name: int(n) for r, n in zip(model.rules, refused) if r.is_source}}


def _closure(ts: list[float], enclosed: list[float]) -> dict:
    from lqa.chem.observe import closure_summary

    t = np.array(ts, dtype=float)
    start = 100.0 if t.size and t[-1] > 100.0 else 0.0
    out = closure_summary(t, np.array(enclosed, dtype=float), start=start)
    out["window_start"] = start
    return out


def explain_unstable(model: Model, frame, invariant: str, t: float | None, detail: str | None = None) -> str:
    """The unstable message: which invariant, which bodies, what to try.

    >>> from lqa import load_text
    >>> from lqa.runtime.frame import Frame
    >>> m = load_text("world { size 10 x 10 }\\ntype A\\n")
    >>> f = Frame(1.0, np.array([[0.0, 0.0], [40.0, 0.0]]), np.zeros(2), np.zeros(2, dtype=np.int64),
    ...           np.zeros((0, 2), dtype=np.int64))
    >>> print(explain_unstable(m, f, "escaped", 1.0).split(";")[0])
    invariant 'escaped' failed at t = 1 s: 1 body outside the walls (1 A, e.g. at (40, 0))
    """
    from lqa.engines import engine_class

    engine = engine_class(model)
    unit = " s" if engine.time_unit == "s" else f" {engine.time_unit}"
    head = f"invariant '{invariant}' failed at t = {t:g}{unit}" if t is not None else f"invariant '{invariant}' failed"
    if detail:  # what the engine itself knows (the mass account of an open model, say)
        head += f" ({detail})"
    names = [ty.name for ty in model.types]
    pos = frame.plane()  # the walls are checked in the plane
    kinds = np.asarray(frame.kinds, dtype=np.int64)
    if invariant == "nonfinite":
        bad = ~np.isfinite(pos).all(axis=1)
        what = "not finite"
    elif invariant == "escaped":
        w, h = model.world.size
        radius = np.array([ty.shape.radius for ty in model.types] or [0.0])[kinds] if kinds.size else np.zeros(0)
        bad = (np.abs(pos[:, 0]) > w / 2 + radius) | (np.abs(pos[:, 1]) > h / 2 + radius)
        arena = getattr(model.world, "arena", None)
        if arena is not None and getattr(model.world, "boundary", "walls") == "circle":
            bad = ~arena.contains(pos[:, 0], pos[:, 1], -radius)
        what = "outside the walls"
    elif invariant == "bond_stretch" and len(frame.bonds):
        b = np.asarray(frame.bonds, dtype=np.int64)
        length = np.linalg.norm(pos[b[:, 0]] - pos[b[:, 1]], axis=1)
        bad = np.zeros(len(pos), dtype=bool)
        worst = int(np.nanargmax(length)) if np.isfinite(length).any() else 0
        bad[b[worst]] = True
        what = f"bonded {float(length[worst]):.3g} apart, the longest bond"
    else:
        bad = np.zeros(len(pos), dtype=bool)
        what = ""
    detail = ""
    n = int(bad.sum())
    if n:
        by_type = np.bincount(kinds[bad], minlength=len(names))
        kinds_text = ", ".join(f"{c} {names[k]}" for k, c in enumerate(by_type.tolist()) if c)
        first = pos[np.flatnonzero(bad)[0]]
        at = f", e.g. at ({first[0]:.3g}, {first[1]:.3g})" if np.isfinite(first).all() else ""
        detail = f": {n} bod{'y' if n == 1 else 'ies'} {what} ({kinds_text}{at})"
    hint = engine.failure_hint(invariant, model, frame)
    return f"{head}{detail}; {hint}" if hint else f"{head}{detail}"
