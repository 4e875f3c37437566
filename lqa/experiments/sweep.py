"""Run an experiment: every point x seed as one ordinary run, on local worker processes or a Dask cluster.

How the work is shared out: one run is one task. A task is a :class:`RunSpec`
(the model text, the overrides, the seed and the options: plain data), and a
worker runs it with :func:`execute`, a pure function of the spec, into a
temporary folder whose files it hands back. The client writes them into
``out/POINT/seed-N``, so the same code serves local processes
(``concurrent.futures.ProcessPoolExecutor``, one per core by default) and a
Dask cluster (``distributed.Client``), and workers need no shared disk.

Resume: run.json holds ``key``, a hash of the resolved model, the seed and
the options (:func:`lqa.runtime.runner.run_key`); a folder whose run.json is completed
with the key a run would have is not run again.
"""
from __future__ import annotations

import math
import os
import shutil
import signal
import sys
import tempfile
import time as clock
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from lqa.experiments.schema import Experiment, ExperimentErrors, parse_experiment, read_experiment
from lqa.experiments.summary import (EXPERIMENT_JSON, SUMMARY_CSV, SweepFolderError, run_row, summary_columns,
                                     write_points, write_summary)
from lqa.lang.limits import NAME_MAX
from lqa.lang.source import LqaError, ModelErrors, Source, Span

RUN_FILES = ("counts.csv", "reactions.csv", "events.csv", "run.json")
DASK_CONNECT_TIMEOUT = "20s"  # how long to wait for a scheduler to answer before saying it is not there


@dataclass(frozen=True)
class RunSpec:
    """One task: everything a worker needs to make one run, as plain data."""

    model_text: str
    model_path: str
    overrides: dict
    seed: int
    time: float
    every: float
    options: dict
    key: str = ""


@dataclass
class Planned:
    """A run of the sweep: where it goes, and its spec (or why it cannot run)."""

    point: dict
    seed: int
    folder: str  # relative to out
    spec: RunSpec | None = None
    error: str | None = None
    row: dict | None = None  # filled in when the run is done (or found done)


@dataclass
class SweepOutcome:
    """What a sweep did: the summary's path and counts of runs."""

    out: Path
    summary_path: Path
    total: int = 0
    completed: int = 0
    skipped: int = 0
    failed: int = 0
    remaining: int = 0
    interrupted: bool = False
    signum: int = 0  # the signal that interrupted the sweep (SIGINT, SIGTERM, SIGHUP)
    rows: list[dict] = field(default_factory=list)


def _options(spec: RunSpec, out: str | Path, quiet: bool = True):
    from lqa.runtime.runner import RunOptions

    return RunOptions(time=spec.time, seed=spec.seed, every=spec.every, out=out, quiet=quiet,
                      overrides=dict(spec.overrides), **spec.options)


def execute(spec: RunSpec) -> dict:
    """Run one task and return its files (a pure function of the spec: same spec, same counts.csv).

    Errors of the model or its overrides come back as a failed result, not an
    exception, so every backend reports them alike.
    """
    from lqa.lang.loader import load_text
    from lqa.lang.overrides import OverrideError, apply_overrides
    from lqa.runtime.runner import run

    t0 = clock.perf_counter()
    try:
        model = apply_overrides(load_text(spec.model_text, spec.model_path), spec.overrides)
    except ModelErrors as err:
        return {"status": "failed", "error": first_error(err), "files": {}, "wall_seconds": clock.perf_counter() - t0}
    except OverrideError as err:
        return {"status": "failed", "error": str(err), "files": {}, "wall_seconds": clock.perf_counter() - t0}
    with tempfile.TemporaryDirectory(prefix="lqa-task-") as tmp:
        summary = run(model, _options(spec, tmp))
        files = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
    return {"status": summary["status"], "error": summary["error"], "files": files,
            "wall_seconds": summary["wall_seconds"]}


def first_error(err: ModelErrors) -> str:
    """A model error in one line for the summary: location, message and hint."""
    e = err.errors[0]
    where = f"{err.source.path}:{e.span.line}:{e.span.column}: " if e.span else f"{err.source.path}: "
    more = f" (and {len(err.errors) - 1} more)" if len(err.errors) > 1 else ""
    return where + e.message + (f" ({e.hint})" if e.hint else "") + more


def _value_text(v: float) -> str:
    """A value in a folder name: ten digits where they say it exactly (the names sweeps have always had),
    else every digit it takes, so two distinct values never share a folder (0.1 and 0.10000000000001)."""
    short = f"{v:.10g}"
    return short if float(short) == v else repr(float(v))


def point_folder(point: dict) -> str:
    """The folder of a point, named by its values: ``disintegration.rate=0.005,world.brownian=10``."""
    return ",".join(f"{k}={_value_text(v)}" for k, v in point.items())


def _model_path(exp: Experiment) -> Path:
    p = Path(exp.model)
    if not p.is_absolute() and not p.exists() and exp.path and not exp.path.startswith("<"):
        beside = Path(exp.path).parent / p
        if beside.exists():
            return beside.resolve()
    return p.resolve()


def plan(exp: Experiment) -> tuple[list[Planned], Any]:
    """Every run of the experiment, each with its spec; names and events checked against the model."""
    from lqa.lang.loader import _not_utf8, load_text
    from lqa.lang.overrides import OverrideError, apply_overrides, resolve
    from lqa.runtime.runner import run_key

    path = _model_path(exp)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise exp.error(f"cannot read the model '{exp.model}': {err.strerror}", ("model",)) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelErrors(*_not_utf8(str(path), data, err.start)) from None
    base = load_text(text, str(path))  # a wrong model file: its own located errors
    _check_events_alone(exp)
    # Events from the experiment join the model's own, parsed and checked like them.
    lines = text.count("\n") + (0 if text.endswith("\n") else 1)
    full = text + ("" if text.endswith("\n") else "\n") + "".join(e + "\n" for e in exp.events)
    try:
        model = load_text(full, str(path))
    except ModelErrors as err:
        raise _event_errors(exp, err, lines) from None
    errors = []
    for block, names in (("set", exp.set), ("grid", exp.grid), ("zip", exp.zip)):
        for name in names:
            try:
                resolve(model, name)
            except OverrideError as err:
                errors.append(LqaError(f"{err.message} in model {exp.model}", exp.marks.get((block, name, "key")),
                                       err.hint))
    errors += _summary_errors(exp, model)
    if errors:
        raise ExperimentErrors(Source(exp.path, exp.text), errors)
    seeds = exp.seeds or [base.world.seed]
    runs: list[Planned] = []
    for point in exp.points():
        overrides = {**exp.set, **point}
        folder = point_folder(point)
        if len(os.fsencode(folder)) > NAME_MAX:
            raise exp.error(f"the folder of a point is named by its values, and {folder[:40]}... would be "
                            f"{len(os.fsencode(folder))} bytes long; names on this system are at most {NAME_MAX}",
                            ("grid" if exp.grid else "zip", "key"), "sweep fewer names at once, or shorter values")
        def at_setting(name: str | None) -> str:
            mark = next((exp.marks[(block, name, "key")] for block in ("grid", "zip", "set")
                         if (block, name, "key") in exp.marks), None)
            return f"{exp.path}:{mark.line}:{mark.column}: " if mark else f"{exp.path}: "

        try:
            resolved = apply_overrides(model, overrides)
            error = None
        except ModelErrors as err:  # the model refuses a value (iterations 1001): said at the setting that gave it
            culprit = next((name for name, value in overrides.items() if _refused(model, name, value)), None)
            said = first_error(err)
            if not err.errors[0].span:  # a value's refusal has no place in the model file: only the setting's
                said = said.removeprefix(f"{err.source.path}: ")
            resolved, error = None, at_setting(culprit) + said
        except OverrideError as err:  # a value the setting cannot take: said at the setting in the file
            resolved, error = None, at_setting(err.name) + str(err)
        if resolved is not None:
            _check_settings(exp, resolved, point)
        for seed in seeds:
            where = f"{folder}/seed-{seed}" if folder else f"seed-{seed}"
            spec = RunSpec(full, str(path), overrides, seed, exp.time, exp.every, dict(exp.options))
            if resolved is not None:
                spec = RunSpec(full, str(path), overrides, seed, exp.time, exp.every, dict(exp.options),
                               run_key(resolved, _options(spec, "")))
            runs.append(Planned(point, seed, where, spec if error is None else None, error))
    return runs, base


def _refused(model, name: str, value) -> bool:
    """Whether the model alone refuses ``name = value`` (which of a point's settings a refusal is of)."""
    from lqa.lang.overrides import OverrideError, apply_overrides

    try:
        apply_overrides(model, {name: value})
    except (ModelErrors, OverrideError):
        return True
    return False


def _check_settings(exp: Experiment, model, point: dict) -> None:
    """A run's time against its step, as lqa run checks --time against --dt: a run shorter than one step
    would complete with no step, and one of more than MAX_STEPS steps would not end in reasonable time."""
    from lqa.engines import engine_class
    from lqa.lang.limits import MAX_STEPS

    engine = engine_class(model)
    for option, given in exp.options.items():  # as lqa run refuses --dt on a lattice: not used, or a failed run
        if given != {"max_move": "auto"}.get(option) and option not in engine.run_options:
            from lqa.engines import engines_that

            takers = engines_that(lambda e: option in e.run_options)
            raise exp.error(f"the {engine.kind} engine takes no '{option}'; the engines that do: {', '.join(takers)}",
                            (option,), f"remove '{option}', or sweep a model of one of those engines")
    dt = engine.time_step(model, exp.options.get("dt"))  # the lattice's step is 1 whatever the dt
    where = ("time",) if ("time",) in exp.marks else ("dt",) if "dt" in exp.options else ()
    at = f" at the point {point_folder(point)}" if point else ""
    if exp.time < dt:
        raise exp.error(f"time {exp.time:g} is shorter than one step (dt = {dt:g} {engine.time_unit}){at}: "
                        "nothing would run",
                        where, "give a time of at least dt, or a smaller dt")
    if exp.time / dt > MAX_STEPS:
        raise exp.error(f"time {exp.time:g} at dt = {dt:g} {engine.time_unit}{at} is {exp.time / dt:.3g} steps; a run takes at "
                        f"most {MAX_STEPS:.0e}", where, "give a shorter time, or a larger dt")


_NOT_EVENTS = (("types", "a type"), ("rules", "a rule"), ("placements", "a place statement"),
               ("params", "a param"), ("obstacles", "a wall"))


def _check_events_alone(exp: Experiment) -> None:
    """Each string of 'events:' must be one event statement, not a rule, a type or a place that would be
    added to every run unseen. (Its own errors are found with the model, where its names are known.)"""
    from lqa.lang.parser import parse_partial

    errors = []
    for i, ev in enumerate(exp.events):
        alone, problems = parse_partial(Source("<event>", ev + "\n"))
        if problems:
            continue  # a syntax error: reported with the model, located in the string
        what = [label for attr, label in _NOT_EVENTS if getattr(alone, attr, ())]
        if getattr(alone.world, "spans", None):
            what.append("a world block")
        if alone.title:
            what.append("a title")
        if what or len(alone.events) != 1:
            found = f"this is {what[0]}" if what else f"this holds {len(alone.events)} events"
            errors.append(LqaError(f"'events' takes one event per string, 'at T: ACTION'; {found}",
                                   exp.marks.get(("events", i)), "put the rest in the model file"))
    if errors:
        raise ExperimentErrors(Source(exp.path, exp.text), errors)


def _event_errors(exp: Experiment, err: ModelErrors, lines: int) -> ModelErrors:
    """Errors in the experiment's events, moved from the joined model text to the YAML items."""
    moved = []
    for e in err.errors:
        if e.span is None or e.span.line <= lines:
            return err  # an error of the model file itself
        i = e.span.line - lines - 1
        mark = exp.marks.get(("events", i))
        span = None
        if mark is not None:
            col = mark.column + (1 if exp.text.splitlines()[mark.line - 1][mark.column - 1:mark.column] in "'\"" else 0)
            span = Span(mark.line, col + e.span.column - 1, mark.line,
                        col + (e.span.end_column or e.span.column + 1) - 1)
        moved.append(LqaError(e.message, span, e.hint))
    return ExperimentErrors(Source(exp.path, exp.text), moved)


def _summary_errors(exp: Experiment, model) -> list[LqaError]:
    """Each 'summary:' item must read a column the runs write: a type of the model, or bonds."""
    from lqa.engines import engine_class
    from lqa.runtime.observables import run_columns

    columns = [t.name for t in model.types] + ["bonds", *run_columns(model, engine_class(model))]
    errors = []
    for i, s in enumerate(exp.summary):
        if s.name not in columns:
            import difflib

            near = difflib.get_close_matches(s.name, columns, n=1, cutoff=0.5)
            where = exp.marks.get(("summary", i)) or exp.marks.get(("summary",))
            errors.append(LqaError(f"'{s.text}': the runs of {exp.model} have no column '{s.name}'", where,
                                   f"did you mean '{near[0]}'?" if near else "columns: " + ", ".join(columns)))
    return errors


def figure_title(model, model_path: str) -> str:
    """What a sweep's figures are titled with: the model's title, else its file's name."""
    return model.title.strip() if getattr(model, "title", "") and model.title.strip() else Path(model_path).stem


def is_done(folder: Path, key: str) -> bool:
    """Resume: a completed run.json of the same resolved model, seed and options."""
    import json

    try:
        info = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):  # not there, cut short, damaged: run it again
        return False
    if not isinstance(info, dict):
        return False
    return info.get("status") == "completed" and info.get("key") == key and (folder / "counts.csv").is_file()


def _save(folder: Path, files: dict[str, bytes]) -> None:
    """Write a finished run's files; run.json last, so a half-written folder never looks done."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in RUN_FILES:
        if name not in files and (folder / name).exists():
            (folder / name).unlink()
    for name, data in sorted(files.items(), key=lambda kv: kv[0] == "run.json"):
        tmp = folder / (name + ".part")
        tmp.write_bytes(data)
        tmp.replace(folder / name)


# ---- backends -------------------------------------------------------------
def _quiet_worker(parent: int | None = None) -> None:
    # Ctrl-C is the client's to handle: it stops the sweep and ends the workers itself.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for s in (signal.SIGTERM, signal.SIGHUP):  # lqa.cli's handlers, forked: a worker the sweep stops with
        if callable(signal.getsignal(s)):      # SIGTERM just ends, not with a traceback (nohup's SIG_IGN stays)
            signal.signal(s, signal.SIG_DFL)
    if parent is not None:
        _die_with(parent)


PR_SET_PDEATHSIG = 1  # prctl(2): the signal this process gets when the thread that made it ends


def _die_with(parent: int) -> None:
    """End this worker when the sweep's process ends, however it ends (SIGKILL, a crash), so no worker is
    left behind blocked on a pipe: the kernel's PR_SET_PDEATHSIG on Linux, else a thread that watches
    the parent. The pool makes its workers from the main thread, whose end is the process's."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):  # not Linux
        armed = False
    if os.getppid() != parent:  # the parent ended before the signal was armed
        os._exit(1)
    if not armed:
        import threading

        def watch() -> None:
            while os.getppid() == parent:
                clock.sleep(1.0)
            os._exit(1)

        threading.Thread(target=watch, name="lqa-watch-parent", daemon=True).start()


def _started_task(spec: RunSpec, marker: str) -> dict:
    """A task as a local worker runs it: first a marker file (so a worker that dies can be traced to the
    run it was making), then :func:`execute` (looked up when called, so tests can stand in for it)."""
    Path(marker).write_text(str(os.getpid()))
    return execute(spec)


class LocalBackend:
    """Worker processes on this machine, one run per task.

    A worker that dies (killed, out of memory, a crash in native code) breaks a
    ProcessPoolExecutor for every run in it. The runs it had started are then
    tried again one at a time, each in a pool of its own: the one that kills
    its worker again is recorded as failed, the others complete; the runs not
    yet started go on in a fresh pool.
    """

    def __init__(self, workers: int | None):
        from lqa.lang.limits import MAX_WORKERS

        self.workers = workers or os.cpu_count() or 1
        if not 1 <= self.workers <= MAX_WORKERS:  # lqa.sweep(workers=...) as the CLI and the file check it
            raise SweepError(f"workers must be from 1 to {MAX_WORKERS}, not {self.workers}")
        self.pool = self._pool(self.workers)
        self.name = f"{self.workers} local worker process{'es' if self.workers != 1 else ''}"
        self.markers = Path(tempfile.mkdtemp(prefix="lqa-sweep-"))

    @staticmethod
    def _pool(n: int):
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(max_workers=n, initializer=_quiet_worker, initargs=(os.getpid(),))

    def _round(self, pool, specs: dict[int, RunSpec], done: dict) -> Iterator[tuple[int, dict]]:
        """Run specs on a pool; yields results; leaves in ``done['broken']`` whether the pool broke."""
        from concurrent.futures.process import BrokenProcessPool

        futures = {pool.submit(_started_task, spec, str(self.markers / f"{i}.started")): i for i, spec in specs.items()}
        done["broken"] = False
        for fut in _completed_or_signalled(futures):
            i = futures[fut]
            try:
                result = fut.result()
            except BrokenProcessPool:
                done["broken"] = True
                continue
            except Exception as err:  # a result that would not pickle, ...
                result = {"status": "failed", "error": f"{type(err).__name__}: {err}", "files": {}}
            done[i] = True
            yield i, result

    def run(self, specs: dict[int, RunSpec]) -> Iterator[tuple[int, dict]]:
        pending = dict(specs)
        while pending:
            state: dict = {}
            for i, result in self._round(self.pool, pending, state):
                pending.pop(i, None)
                yield i, result
            if not state.get("broken"):
                return
            self.pool.shutdown(wait=False, cancel_futures=True)
            suspects = [i for i in pending if (self.markers / f"{i}.started").exists()]
            for i in suspects:  # alone, so a death is this run's own
                solo = self._pool(1)
                state = {}
                got = list(self._round(solo, {i: pending[i]}, state))
                solo.shutdown(wait=True)
                pending.pop(i)
                yield i, got[0][1] if got else {"status": "failed", "files": {},
                                                "error": "the worker process making this run died"}
            self.pool = self._pool(self.workers)

    def stop(self) -> None:
        workers = list((getattr(self.pool, "_processes", None) or {}).values())  # the ones this sweep started
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in workers:
            p.terminate()
        shutil.rmtree(self.markers, ignore_errors=True)

    def close(self) -> None:
        self.pool.shutdown(wait=True)
        shutil.rmtree(self.markers, ignore_errors=True)


WAIT_SLICE = 0.25  # s: how long a sweep waits for its runs between looks at the signals noted


def _completed_or_signalled(futures) -> Iterator:
    """The futures as they complete (concurrent.futures' or distributed's: each tells a queue when it is
    done), as ``as_completed`` gives them, but waited for in slices of WAIT_SLICE: between slices, a
    Ctrl-C, SIGTERM or SIGHUP whose exception Python lost (one raised in a finalizer such as pymunk's
    ffi.gc callback is dropped) is raised again (lqa.runtime.pending), so the sweep stops as asked
    instead of waiting for every run (a fuzzing finding: it hung)."""
    import queue

    from lqa.runtime.pending import raise_if_noted

    done: queue.SimpleQueue = queue.SimpleQueue()
    futures = list(futures)
    for fut in futures:
        fut.add_done_callback(done.put)  # (at once, in this thread, for one already done)
    for _ in range(len(futures)):
        while True:
            raise_if_noted()
            try:
                fut = done.get(timeout=WAIT_SLICE)
                break
            except queue.Empty:
                continue
        yield fut


class DaskBackend:
    """An existing Dask distributed cluster: ``distributed.Client(ADDRESS)``, one run per task."""

    def __init__(self, address: str):
        try:
            from distributed import Client
        except ImportError:
            raise SweepError("--scheduler needs dask's 'distributed' package: pip install distributed") from None
        try:
            self.client = Client(address, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError, ValueError, TypeError) as err:  # no one there, or not an address
            raise SweepError(f"cannot reach the Dask scheduler at {address}: {err}") from None
        self.name = f"the Dask scheduler at {address}"
        self.futures: dict = {}

    def run(self, specs: dict[int, RunSpec]) -> Iterator[tuple[int, dict]]:
        self.futures = {self.client.submit(execute, spec, pure=False, key=f"lqa-run-{i}-{spec.key}"): i
                        for i, spec in specs.items()}
        for fut in _completed_or_signalled(self.futures):
            try:
                yield self.futures[fut], fut.result()
            except Exception as err:  # a worker that died (KilledWorker), a lost connection
                yield self.futures[fut], {"status": "failed", "error": f"{type(err).__name__}: {err}", "files": {}}

    def stop(self) -> None:
        self.client.cancel(list(self.futures))
        self.close()

    def close(self) -> None:
        self.client.close()


class SweepError(Exception):
    """A sweep that cannot start (no scheduler, ...)."""


class RunsProgress:
    """A progress bar over runs on a terminal: done, failed, estimated time left."""

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled
        self.start = clock.perf_counter()
        self.done = self.failed = 0

    def update(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self.show()

    def show(self) -> None:
        if not self.enabled:
            return
        wall = clock.perf_counter() - self.start
        left = wall / self.done * (self.total - self.done) if self.done else math.nan
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        eta = f"{left:5.0f} s left" if math.isfinite(left) else "  ... s left"
        sys.stderr.write(f"\r[{bar}] {self.done}/{self.total} runs, {self.failed} failed, {eta}\033[K")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def scheduler_problem(address: str) -> str | None:
    """Why ``address`` cannot be a Dask scheduler's address (tcp://HOST:PORT, ...), or None."""
    from urllib.parse import urlsplit

    if "\x00" in address or not address.strip():
        return "not an address such as tcp://127.0.0.1:8786"
    try:
        parts = urlsplit(address if "://" in address else "tcp://" + address)
        port = parts.port
    except ValueError as err:
        return f"not an address such as tcp://127.0.0.1:8786 ({err})"
    if parts.scheme not in ("tcp", "tls", "inproc", "ucx", "ws", "wss") or not (parts.hostname or parts.scheme == "inproc"):
        return "not an address such as tcp://127.0.0.1:8786"
    if parts.scheme in ("tcp", "tls") and port is None:
        return "it names no port; give one, as in tcp://127.0.0.1:8786"
    return None


def _make_out(d: Path) -> str | None:
    """Make the sweep's folder, or say why not (a bad name, a file in the way, a place where nothing can be written)."""
    from lqa.lang.paths import make_folder, path_problem

    return path_problem(str(d)) or make_folder(d)


def load_experiment(source: str | Path | dict) -> Experiment:
    """An Experiment from a YAML file or a dict of the same schema."""
    if isinstance(source, dict):
        return parse_experiment(source)
    return read_experiment(source)


def run_sweep(source: str | Path | dict, workers: int | None = None, scheduler: str | None = None,
              out: str | Path | None = None, quiet: bool = True) -> SweepOutcome:
    """Run every point x seed of an experiment not already done; write summary.csv; return what happened.

    KeyboardInterrupt stops the sweep: completed runs stay, summary.csv lists
    the rest as ``pending``, and ``outcome.interrupted`` is set.
    """
    import json

    exp = load_experiment(source)
    address = scheduler or exp.scheduler
    problem = scheduler_problem(address) if address else None
    if problem:
        raise SweepError(f"scheduler {address!r}: {problem}")
    runs, base = plan(exp)
    out_dir = Path(out if out is not None else exp.out)
    problem = _make_out(out_dir)
    if problem:
        raise SweepError(f"out {out_dir}: {problem}")
    types = [t.name for t in base.types]
    from lqa.runtime.observables import encloses

    columns = summary_columns(exp.swept, types, exp.summary, closure=encloses(base))
    window = exp.summary_window
    from lqa.drawing.colors import type_colors
    from lqa.engines import engine_class

    (out_dir / EXPERIMENT_JSON).write_text(json.dumps({
        "experiment": exp.path, "model": exp.model, "swept": exp.swept, "types": types, "window": list(window),
        "time": exp.time, "every": exp.every, "seeds": exp.seeds or [base.world.seed], "set": exp.set,
        "events": exp.events, "points": exp.points(),
        # what the figures and tables are shaped by: the model's title, its types' colours (those of its
        # snapshots), the engine's time unit, the summaries asked for, the axes' scales where given
        "title": figure_title(base, exp.model), "colors": type_colors(base),
        "time_unit": engine_class(base).time_unit, "summary": [s.text for s in exp.summary],
        "scale": exp.scale}, indent=2) + "\n")
    outcome = SweepOutcome(out_dir, out_dir / SUMMARY_CSV, total=len(runs))

    def row_of(r: Planned) -> dict:
        base_row = {"run": r.folder, **r.point, "seed": r.seed}
        return {**base_row, **(r.row or {"status": "pending"})}

    def flush() -> None:
        outcome.rows = [row_of(r) for r in runs]
        write_summary(outcome.summary_path, columns, outcome.rows, exact=tuple(exp.swept))

    todo: dict[int, RunSpec] = {}
    for i, r in enumerate(runs):
        if r.spec is None:
            r.row = {"status": "failed", "error": r.error}
        elif is_done(out_dir / r.folder, r.spec.key):
            r.row = run_row(out_dir / r.folder, types, window, exp.summary)
            outcome.skipped += 1
        else:
            todo[i] = r.spec
    # Seed by seed: every point gets its first seed before any gets its second, so a sweep cut short
    # (Ctrl-C, a deadline) still covers the whole grid.
    seed_rank = {s: k for k, s in enumerate(dict.fromkeys(r.seed for r in runs))}
    todo = dict(sorted(todo.items(), key=lambda kv: (seed_rank[runs[kv[0]].seed], kv[0])))
    flush()
    progress = RunsProgress(len(todo), enabled=not quiet and sys.stderr.isatty())
    backend = None
    try:
        if todo:
            scheduler = scheduler or exp.scheduler
            backend = DaskBackend(scheduler) if scheduler else LocalBackend(workers or exp.workers)
            if not quiet:
                print(f"lqa sweep: {len(todo)} runs on {backend.name}"
                      + (f" ({outcome.skipped} done already)" if outcome.skipped else ""), file=sys.stderr)
            progress.show()
            for i, result in backend.run(todo):
                r = runs[i]
                if result.get("files"):
                    _save(out_dir / r.folder, result["files"])
                    r.row = run_row(out_dir / r.folder, types, window, exp.summary)
                else:
                    r.row = {"status": result.get("status", "failed"), "error": result.get("error"),
                             "wall_seconds": result.get("wall_seconds")}
                progress.update(r.row["status"] == "completed")
                flush()
            backend.close()
    except KeyboardInterrupt as err:  # Ctrl-C, or SIGTERM and SIGHUP raised as it (lqa.cli)
        from lqa.runtime.pending import taken

        taken()  # delivered: a later sweep in this process must not stop on it
        outcome.interrupted = True
        outcome.signum = int(getattr(err, "signum", signal.SIGINT))
        if backend is not None:
            backend.stop()
    finally:
        progress.close()
        flush()
        try:
            write_points(out_dir)
        except SweepFolderError as err:  # a damaged run folder kept from before: the runs stand, the table not
            print(f"lqa sweep: points.csv not written: {err}", file=sys.stderr)
    statuses = [r.row["status"] if r.row else "pending" for r in runs]
    outcome.completed = statuses.count("completed")
    outcome.remaining = statuses.count("pending")
    outcome.failed = len(runs) - outcome.completed - outcome.remaining
    return outcome
