"""The ``lqa`` command: check, run, plot, stats, view and bench models.

Model errors are printed as ``FILE:LINE:COL: message`` with the line and a
caret, and exit 1; no traceback reaches the user for a wrong model.
"""
from __future__ import annotations

import signal
import sys

# A signal in the first moments of the command, while Python imports it, must not end in an import
# traceback (Ctrl-C) or a silent kill (SIGHUP, SIGTERM): when this module is loaded to be the program
# (the 'lqa' script or 'python -m lqa'), they are held from here until main() has its own handlers,
# and main() then ends the command as a signal during a run would (message, exit 128 + the signal).
_HELD_AT_START: list[int] = []


def _hold(signum, frame) -> None:
    _HELD_AT_START.append(signum)


def _hold_start_signals() -> bool:
    main_file = getattr(sys.modules.get("__main__"), "__file__", None) or ""
    main_spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if main_file.replace("\\", "/").rsplit("/", 1)[-1] not in ("lqa", "lqa.exe", "lqa-script.py") \
            and getattr(main_spec, "name", None) != "lqa.__main__":
        return False  # imported by a program of its own (the tests, a user's script): its signals are its own
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        # A signal ignored from the start stays ignored: 'nohup lqa ...' must outlive the terminal (SIGHUP),
        # a background job of a script ignores Ctrl-C. Every handler lqa sets below skips those too.
        if hasattr(signal, name) and signal.getsignal(getattr(signal, name)) != signal.SIG_IGN:
            try:
                signal.signal(getattr(signal, name), _hold)
            except ValueError:  # not the main thread
                return False
    return True


_HOLDING_AT_START = _hold_start_signals()

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
import shutil  # noqa: E402
from fractions import Fraction  # noqa: E402
from pathlib import Path  # noqa: E402

from lqa import __version__  # noqa: E402
from lqa.lang.source import ModelErrors  # noqa: E402


# lqa run's options whose default is not None: an option at its default was not given, so an engine
# that does not take it has nothing to refuse.
RUN_DEFAULTS = {"threads": 1, "max_move": "auto"}


def _positive(kind, most: float = 1e9):
    def parse(text: str):
        try:
            # Fraction reads "1/60" as the language does, without evaluating arbitrary text.
            value = kind(Fraction(text)) if "/" in text else kind(text)
        except (ValueError, ZeroDivisionError, OverflowError):
            raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, not {text}")
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be positive, not {text}")
        if value > most:
            raise argparse.ArgumentTypeError(f"must be at most {most:g}, not {text}")
        return value
    return parse


def _limited(key: str):
    """A value with the range the language gives the same world item (lqa/lang/limits.py)."""
    from lqa.lang.limits import LIMITS

    rng = LIMITS[key]

    def parse(text: str):
        try:
            value = int(text) if rng.whole else float(Fraction(text)) if "/" in text else float(text)
        except (ValueError, ZeroDivisionError, OverflowError):
            kind = "a whole number" if rng.whole else "a number"
            raise argparse.ArgumentTypeError(f"'{text}' is not {kind}") from None
        problem = rng.problem(value)
        if problem is not None:
            raise argparse.ArgumentTypeError(problem)
        return value
    return parse


def _pixels(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if not 100 <= value <= 4000:
        raise argparse.ArgumentTypeError(f"must be from 100 to 4000, not {text}")
    return value


def _threads(text: str) -> int:
    from lqa.lang.limits import MAX_THREADS

    if not text.isdigit() or not 1 <= int(text) <= MAX_THREADS:
        raise argparse.ArgumentTypeError(f"a whole number from 1 to {MAX_THREADS}, not {text}")
    return int(text)


def _max_move(text: str):
    if text == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number or 'auto'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number or 'auto', not {text}")
    if value < 0:
        raise argparse.ArgumentTypeError("must be 0 (off), positive, or 'auto'")
    return value or None


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="lqa", description="Liquid automata: particle chemistries written as reaction "
                                "rules (K + 2S -> K + L), run on a 2D physics engine.")
    p.add_argument("--version", action="version", version=f"lqa {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    c = sub.add_parser("check", help="parse and check models (exit 0, or 1 with located errors)",
                       description="Parse and check each model: names, mass conservation, rates, sizes, placements.")
    c.add_argument("models", nargs="+", metavar="MODEL")
    c.add_argument("--explain", action="store_true",
                   help="also say what the model means physically: each type's diffusion coefficient D")

    r = sub.add_parser("run", help="run a model and record counts.csv and run.json",
                       description="Run a model, writing counts.csv (a row per sample) and run.json in --out.")
    r.add_argument("model", metavar="MODEL")
    r.add_argument("--time", type=_positive(float), default=None,
                   help="simulated seconds to run (default 100; on a lattice, steps: default 200)")
    r.add_argument("--seed", type=_limited("seed"), default=None, help="random seed (default: the model's)")
    r.add_argument("--dt", type=_limited("dt"), default=None,
                   help="time step in s, e.g. 1/60, at most 1 and at most --time (default: the model's)")
    r.add_argument("--every", type=_positive(float), default=1.0, help="seconds between rows of counts.csv (default 1)")
    r.add_argument("--out", default=None, help="output folder (default runs/MODEL-NAME); an existing run folder "
                   "is refused unless --force")
    r.add_argument("--force", action="store_true", help="replace the --out folder if it holds an earlier run")
    r.add_argument("--snapshot", metavar="FILE.png", help="draw the final state to a PNG (a bare file name goes "
                   "into the --out folder; missing folders of a path are made)")
    r.add_argument("--movie", metavar="FILE.gif", help="record a movie (.gif, or .mp4 where ffmpeg exists; "
                   "a bare file name goes into the --out folder)")
    r.add_argument("--trajectory", metavar="FILE.gsd",
                   help="write positions, orientations, types and bonds at every sample to a GSD file "
                        "(HOOMD-blue's format, read by OVITO, freud, MDAnalysis)")
    r.add_argument("--observe", action="append", default=[], metavar="NAME[,NAME]",
                   help="observables to write besides the model's observe block: clusters, bonds(A-B), bound(A), "
                        "free(A), msd(A), D(A), rdf(A,B), density(A), rate(RULE) (docs/analysis.md)")
    r.add_argument("--frame-every", type=_positive(float), default=0.5, help="seconds between movie frames (default 0.5)")
    r.add_argument("--pixels", type=_pixels, default=600,
                   help="width of --snapshot and --movie pictures, 100 to 4000 (default 600)")
    r.add_argument("--max-move", type=_max_move, default=RUN_DEFAULTS["max_move"], metavar="R",
                   help="sub-step when a body would move more than R times the smallest radius in one step; "
                        "0 turns it off; default 'auto': at 1 radius, only for scenes hot or coarse enough to need it")
    r.add_argument("--iterations", type=_limited("iterations"), default=None,
                   help="pymunk solver iterations, 1 to 1000 (default: the model's)")
    r.add_argument("--threads", type=_threads, default=RUN_DEFAULTS["threads"],
                   help="threads (default 1). The liquid engine's pymunk solver takes 1 or 2, and with 2 a run is "
                        "NOT reproducible (the same seed can give different counts); world spheres takes up to "
                        "64 and gives the same counts for any number")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")
    r.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                   help="override a parameter or setting, repeatable: decay=0.01, world.brownian=10, "
                        "disintegration.rate=0.06, place.S=500, S.mass=5 (recorded in run.json)")

    pl = sub.add_parser("plot", help="draw the paper's figures from a run folder",
                        description="Write counts, rates, phase and closure figures next to a run's counts.csv.")
    pl.add_argument("run_dir", metavar="DIR")
    pl.add_argument("--window", type=_positive(float), default=None,
                    help="moving-average window of the rates, in the run's time unit (default: a tenth of the run)")
    pl.add_argument("--format", choices=("png", "svg", "pdf"), default="png")
    pl.add_argument("--types", default=None, metavar="X,Y", help="type columns to draw (default: all)")
    pl.add_argument("--roles", default=None, metavar="S=substrate,...",
                    help="roles for figures that need them (substrate, link, catalyst), where the model "
                         "does not imply them")

    st = sub.add_parser("stats", help="the paper's statistics for one or more run folders",
                        description="Means, Pearson r with p-values, the check dS = -2 dL, closure statistics; "
                                    "with several folders, the mean and spread across them.")
    st.add_argument("run_dirs", nargs="+", metavar="DIR")
    st.add_argument("--window", type=_positive(float), default=None,
                    help="moving-average window of the smoothed rates (default: a tenth of each run)")
    st.add_argument("--include-failed", action="store_true",
                    help="count runs that stopped (unstable, interrupted) in the means across runs")
    st.add_argument("--json", action="store_true", help="print JSON for machines")
    st.add_argument("--types", default=None, metavar="X,Y", help="type columns to report (default: all)")
    st.add_argument("--roles", default=None, metavar="S=substrate,...",
                    help="roles for the substrate/link check, where the model does not imply them")
    st.add_argument("--mixed", action="store_true",
                    help="average runs of different models too (refused by default)")

    v = sub.add_parser("view", help="watch a model run live in a window",
                       description="Open a window where the model runs. Keys: space pause, s step, +/- speed, q quit.")
    v.add_argument("model", metavar="MODEL")
    v.add_argument("--seed", type=_limited("seed"), default=None)
    v.add_argument("--dt", type=_limited("dt"), default=None)

    sw = sub.add_parser("sweep", help="run an experiment: parameter grid x seeds, on every core or a Dask cluster",
                        description="Run every point x seed of an experiment file (YAML; see docs/experiments.md) as "
                                    "ordinary run folders under its 'out', skipping runs already done, and write "
                                    "summary.csv. Exit 1 if any run failed; on a signal, as lqa run: 130 on Ctrl-C, "
                                    "143 on SIGTERM, 129 on SIGHUP.")
    sw.add_argument("experiment", metavar="EXPERIMENT.yaml")
    sw.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="send the runs to an existing Dask scheduler, e.g. tcp://127.0.0.1:8786")
    sw.add_argument("--out", default=None, help="output folder (default: the file's 'out')")
    sw.add_argument("--quiet", action="store_true", help="no progress bar and no summary line")

    b = sub.add_parser("bench", help="run time against error for a ladder of settings (not a test)",
                       description="Benchmark wall time per simulated second against error; writes CSV and a plot.")
    b.add_argument("--quick", action="store_true", help="a small ladder, under a minute")
    b.add_argument("--out", default="bench", help="output folder (default bench/)")
    b.add_argument("--only", default=None, help="comma-separated benchmark names")
    return p


def _load(path: str):
    from lqa.lang.loader import load

    return load(path)


def cmd_check(args) -> int:
    status = 0
    for path in args.models:
        try:
            m = _load(path)
        except ModelErrors as err:
            print(err.render(), file=sys.stderr)
            n = len(err.errors)
            print(f"{path}: {n} error{'s' if n != 1 else ''}", file=sys.stderr)
            status = 1
            continue
        bodies = sum(p.count for p in m.placements)
        def n(k: int, one: str, many: str) -> str:
            return f"{k} {one if k == 1 else many}"

        print(f"{path}: ok ({n(len(m.types), 'type', 'types')}, {n(bodies, 'body', 'bodies')}, "
              f"{n(len(m.rules), 'rule', 'rules')})")
        from lqa.lang.open import open_rules_summary

        opened = open_rules_summary(m)
        if opened:
            print(f"{path}: {opened}")
        if args.explain:
            _explain(path, m)
    return status


def _explain(path: str, m) -> None:
    """``lqa check --explain``: each type's free-particle D and where it comes from (engines that move bodies),
    and what each mass-action rule fires (its Doi λ and ρ, or k / V in a well-mixed reactor), then what the
    engine chose (world spheres: its sub-steps and each pair's repulsion)."""
    from lqa.engines.doi import conversions
    from lqa.lang.model import diffusion_table

    if "diffusion" in _engine(m).type_keys:
        for name, row in diffusion_table(m).items():
            # a free body's mean-square displacement is 2 d D t: D in the world's length units squared a second
            print(f"{path}: type {name}: D = {row['D']:.6g} length^2/s (from {row['from']})")
    for c in conversions(m).values():
        print(f"{path}: {c.explain(m)}")
    for line in _engine(m).explain(m):
        print(f"{path}: {line}")


def cmd_run(args) -> int:
    try:
        model = _load(args.model)
    except ModelErrors as err:
        print(err.render(), file=sys.stderr)
        return 1
    for target, exts in ((args.snapshot, (".png", ".jpg", ".jpeg")), (args.movie, (".gif", ".mp4")),
                         (args.trajectory, (".gsd",))):
        if target and Path(target).suffix.lower() not in exts:
            print(f"lqa run: {target}: expected a file ending in {' or '.join(exts)}", file=sys.stderr)
            return 2
    if args.movie and args.movie.lower().endswith(".mp4"):
        from lqa.drawing.draw import ffmpeg_exe

        if ffmpeg_exe() is None:
            print("lqa run: mp4 needs ffmpeg, which is not installed here; use --movie FILE.gif", file=sys.stderr)
            return 2
    if args.time is None:  # the engine's own: a lattice counts steps, 200 of them show Varela's automaton settle
        args.time = _engine(model).default_time
    # The runner itself, as lqa.api.run calls it, without lqa.api: it would import pandas (half a
    # second of every run's start-up) only to read back the summary that the runner returns.
    from lqa.lang.overrides import OverrideError, apply_overrides, parse_assignment
    from lqa.runtime.runner import RunOptions, run as run_folder

    try:  # the model as it will run, --set applied: its errors come before any about the outputs
        overrides = dict(parse_assignment(a) for a in args.overrides)
        checked = apply_overrides(model, overrides)
    except OverrideError as err:
        print(f"lqa run: --set {err.name or ''}: {err}".replace("--set : ", "--set: "), file=sys.stderr)
        return 2
    except ModelErrors as err:
        print(err.render(), file=sys.stderr)
        return 1
    observe: tuple = ()
    if args.observe:
        from lqa.runtime.observables import parse_observe

        try:
            observe = parse_observe(args.observe, checked)
        except ModelErrors as err:
            print(err.render(), file=sys.stderr)
            return 2
    out = args.out or str(Path("runs") / Path(args.model).stem)
    from lqa.lang.paths import into_run_folder, make_folder

    # a bare file name goes into the run folder; a path's missing folders are made once all is checked
    args.snapshot, args.movie, args.trajectory = (into_run_folder(f, out) for f in (args.snapshot, args.movie,
                                                                                    args.trajectory))
    problem = _check_run_values(args, checked) or _check_output_file(args.snapshot, "--snapshot") \
        or _check_output_file(args.movie, "--movie") or _check_output_file(args.trajectory, "--trajectory") \
        or _prepare_out(out, args.force)
    for flag, target in (("--snapshot", args.snapshot), ("--movie", args.movie), ("--trajectory", args.trajectory)):
        folder = Path(target).parent if target else None
        if problem is None and folder is not None and not folder.is_dir():
            made = make_folder(folder)
            problem = f"{flag} {target}: {made}" if made else None
    if problem:
        print(f"lqa run: {problem}", file=sys.stderr)
        return 2
    # The overrides were applied and checked above; a run's own failures land in run.json.
    summary = run_folder(checked, RunOptions(
        time=args.time, seed=args.seed, every=args.every, out=out, quiet=args.quiet,
        overrides={k: float(v) for k, v in overrides.items()}, dt=args.dt, snapshot=args.snapshot,
        movie=args.movie, trajectory=args.trajectory, frame_every=args.frame_every, pixels=args.pixels,
        max_move=args.max_move, iterations=args.iterations, threads=args.threads, observe=observe), keep=_KEPT)
    counts = " ".join(f"{k}={v}" for k, v in summary["counts"].items())
    speed = summary["t_end"] / max(summary["wall_seconds"], 1e-9)
    unit = _engine(model).time_unit
    line = (f"{args.model}: {summary['status']} t={summary['t_end']:g} {unit} in {summary['wall_seconds']:.2f} s "
            + (f"({speed:.0f} steps/s), " if unit == "steps" else f"({speed:.0f}x real time), ") + f"{counts} -> {out}")
    if not args.quiet or summary["status"] != "completed":
        print(line)
    if summary["error"]:
        print(f"lqa run: {summary['error']}", file=sys.stderr)
    if summary["status"] == "interrupted":
        import signal

        # As a shell reports a process ended by a signal: 128 + its number (130 for Ctrl-C).
        return 128 + int(getattr(signal, summary.get("signal") or "SIGINT", signal.SIGINT))
    return 0 if summary["status"] == "completed" else 1


def _sweep_dir(path: str) -> Path | None:
    """A folder written by 'lqa sweep' (it holds summary.csv), or None."""
    d = Path(path)
    return d if (d / "summary.csv").is_file() and (d / "experiment.json").is_file() else None


def cmd_sweep(args) -> int:
    from lqa.experiments import SweepError, run_sweep

    from lqa.lang.limits import MAX_WORKERS

    if args.workers is not None and args.workers < 1:
        print("lqa sweep: --workers must be at least 1", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers > MAX_WORKERS:  # each one a process of its own
        print(f"lqa sweep: --workers must be at most {MAX_WORKERS}, not {args.workers}", file=sys.stderr)
        return 2
    try:
        outcome = run_sweep(args.experiment, workers=args.workers, scheduler=args.scheduler, out=args.out,
                            quiet=args.quiet)
    except ModelErrors as err:
        print(err.render(), file=sys.stderr)
        return 1
    except SweepError as err:
        print(f"lqa sweep: {err}", file=sys.stderr)
        return 1
    ran = outcome.completed - outcome.skipped
    line = (f"{args.experiment}: {outcome.completed} of {outcome.total} runs completed"
            f" ({ran} now, {outcome.skipped} done before), {outcome.failed} failed -> {outcome.summary_path}")
    if outcome.interrupted:
        print(f"lqa sweep: interrupted: {outcome.completed} runs completed and kept, {outcome.remaining} remain; "
              f"run the same command again to do only those", file=sys.stderr)
        # as lqa run ends on a signal: 128 + its number (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP)
        return 128 + (outcome.signum or 2)
    if not args.quiet or outcome.failed:
        print(line)
    if outcome.failed:
        failed = [r for r in outcome.rows if r["status"] not in ("completed", "pending")]
        for r in failed[:5]:
            print(f"lqa sweep: {r['run']}: {r['status']}: {r.get('error') or ''}", file=sys.stderr)
        if len(failed) > 5:
            print(f"lqa sweep: ... and {len(failed) - 5} more failed runs (see summary.csv)", file=sys.stderr)
        return 1
    return 0


def _check_run_values(args, model) -> str | None:
    """Values that are each fine but do not go together: a run shorter than one step, or too many steps."""
    from lqa.lang.limits import MAX_STEPS

    from lqa.engines import ENGINES

    engine = _engine(model)
    for option in ("dt", "iterations", "threads", "max_move"):
        given = getattr(args, option, None)
        if given is not None and given != RUN_DEFAULTS.get(option) and option not in engine.run_options:
            flag = "--" + option.replace("_", "-")
            takers = [k for k in ENGINES if option in ENGINES[k].run_options]
            return f"{flag}: the {engine.kind} engine takes no {flag}; the engines that do: {', '.join(takers)}"
    most = engine.max_threads
    if getattr(args, "threads", 1) > most:
        more = [k for k in ENGINES if ENGINES[k].max_threads >= args.threads]
        return (f"--threads {args.threads}: the {engine.kind} engine runs on at most {most} threads"
                + (f"; the engines that take {args.threads}: {', '.join(more)}" if more else ""))
    dt = engine.time_step(model, args.dt)
    unit = engine.time_unit
    if args.time < dt:
        return (f"--time {args.time:g} is shorter than one step ({dt:g} {unit}): nothing would run; "
                f"give a --time of at least {dt:g}" + (", or a smaller --dt" if "dt" in engine.run_options else ""))
    if args.time / dt > MAX_STEPS:
        return f"--time {args.time:g} at {dt:g} {unit} a step is {args.time / dt:.3g} steps; a run takes at most {MAX_STEPS:.0e}"
    from lqa.runtime.events import firings_problem

    return firings_problem(model, args.time)  # the run's events are planned before it starts


def _engine(model):
    """The class of the engine that runs a model: what it takes, its time unit, its defaults."""
    from lqa.engines import ENGINES

    return ENGINES[model.world.kind]


def _check_output_file(target: str | None, flag: str) -> str | None:
    """--snapshot and --movie: checked before the run, so a long run is not lost at the end."""
    if not target:
        return None
    path = Path(target)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        return f"{flag} {target}: is a folder; give a file name"
    from lqa.lang.paths import can_make, probe_folder

    if not folder.exists():  # made before the run, if it can be: nothing is made until all is checked
        problem = can_make(folder)
        return f"{flag} {target}: {problem}" if problem else None
    if not folder.is_dir():
        return f"{flag} {target}: {folder} is a file, not a folder"

    problem = probe_folder(folder)
    return f"{flag} {target}: {problem}" if problem else None


def _prepare_out(out: str, force: bool) -> str | None:
    """Make the --out folder, or say why not. An earlier run there is replaced only with --force."""
    from lqa.lang.paths import in_the_way, make_folder

    d = Path(out)
    problem = in_the_way(d)
    if problem:
        return f"--out {out}: {problem}"
    if d.is_dir() and any(d.iterdir()):
        is_run = (d / "run.json").exists() or (d / "counts.csv").exists()
        if not is_run:
            return f"--out {out}: the folder exists and does not hold a run; not writing into it"
        if not force:
            return f"--out {out}: holds an earlier run; give --force to replace it, or another --out"
        try:
            shutil.rmtree(d)
        except OSError as err:
            return f"--out {out}: cannot remove the earlier run: {err.strerror}"
        print(f"lqa run: replacing the earlier run in {out}", file=sys.stderr)
    problem = make_folder(d)
    return f"--out {out}: {problem}" if problem else None


def _run_dir(path: str) -> Path | None:
    """A folder written by ``lqa run`` whose files can be read, or None after saying why not."""
    d = Path(path)
    if not (d / "counts.csv").is_file():
        print(f"{path}: no counts.csv here: give a folder written by 'lqa run'", file=sys.stderr)
        return None
    problem = _unreadable_run(d)
    if problem:
        print(f"{path}: {problem}", file=sys.stderr)
        return None
    return d


def _analysis_options(args, dirs: list[Path]) -> tuple[list[str] | None, dict | None] | None:
    """``--types`` and ``--roles`` checked against the runs' columns; None (after a message) if wrong."""
    from lqa.analysis.stats import load_run, parse_roles

    types = [x.strip() for x in args.types.split(",") if x.strip()] if args.types else None
    try:
        roles = parse_roles(args.roles) if args.roles else None
        for d in dirs:
            run = load_run(d, roles=roles)
            missing = [x for x in types or () if x not in run.types]
            if missing:
                raise ValueError(f"--types names {', '.join(missing)}, not a type of {d} "
                                 f"(its types are {', '.join(run.types) or 'none'})")
    except ValueError as err:
        print(f"lqa {args.command}: {err}", file=sys.stderr)
        return None
    return types, roles


def _unreadable_run(d: Path) -> str | None:
    """Why counts.csv or run.json cannot be read (binary, truncated, not a table), or None."""
    try:
        data = (d / "counts.csv").read_bytes()
    except OSError as err:
        return f"cannot read counts.csv: {err.strerror}"
    bad = data.find(b"\x00")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        bad = err.start if bad < 0 else min(bad, err.start)
        text = ""
    if bad >= 0:
        return f"counts.csv is not a text table: binary data at byte {bad}"
    if not text.startswith("t,") and text.strip() != "t":
        return "counts.csv does not start with the header 't,...' that 'lqa run' writes"
    js = d / "run.json"
    if js.exists():
        try:
            meta = json.loads(js.read_text(encoding="utf-8"))
        except UnicodeDecodeError as err:
            return f"run.json is not text: binary data at byte {err.start}; move it away to use counts.csv alone"
        except OSError as err:
            return f"cannot read run.json: {err.strerror or err}"
        except json.JSONDecodeError as err:
            return (f"run.json is not valid JSON (line {err.lineno}, column {err.colno}: {err.msg}); "
                    "it may have been cut short: move it away to use counts.csv alone")
        except RecursionError:
            return "run.json is nested too deeply to be what 'lqa run' wrote: move it away to use counts.csv alone"
        if not isinstance(meta, dict):
            return "run.json does not hold a JSON object"
    return None


def _run_meta(d: Path) -> dict:
    js = d / "run.json"
    return json.loads(js.read_text(encoding="utf-8")) if js.exists() else {}


def _mixed_models(dirs: list[Path]) -> str | None:
    """Runs of different models (by the model file's sha256, else its title) must not be averaged unasked."""
    seen: dict[str, Path] = {}
    for d in dirs:
        meta = _run_meta(d)
        key = meta.get("model_sha256") or meta.get("title")
        if key:
            seen.setdefault(str(key), d)
    if len(seen) > 1:
        names = ", ".join(f"{d} ({_run_meta(d).get('model', '?')})" for d in seen.values())
        return (f"these runs are of {len(seen)} different models: {names}; "
                "give --mixed to average them anyway")
    return None


def cmd_plot(args) -> int:
    sweep = _sweep_dir(args.run_dir)
    if sweep is not None:
        from lqa.experiments.figures import plot_sweep

        try:
            files = plot_sweep(sweep, fmt=args.format)
        except (ValueError, OSError, RecursionError) as err:  # a damaged file: SweepFolderError names it
            print(f"lqa plot: {_sweep_problem(sweep, err)}", file=sys.stderr)
            return 1
        for f in files:
            print(f)
        return 0
    d = _run_dir(args.run_dir)
    if d is None:
        return 1
    chosen = _analysis_options(args, [d])
    if chosen is None:
        return 2
    from lqa.analysis.plot import plot_run

    notes: list[str] = []
    try:
        files = plot_run(d, window=args.window, fmt=args.format, types=chosen[0], roles=chosen[1], notes=notes)
    except (ValueError, OSError) as err:
        print(f"{args.run_dir}: cannot plot: {err}", file=sys.stderr)
        return 1
    for f in files:
        print(f)
    for note in notes:
        print(f"lqa plot: {note}", file=sys.stderr)
    return 0


def cmd_stats(args) -> int:
    sweeps = [_sweep_dir(p) for p in args.run_dirs]
    if len(args.run_dirs) == 1 and sweeps[0] is not None:
        from lqa.experiments.summary import format_point_stats, point_stats

        try:
            s = point_stats(sweeps[0], include_failed=args.include_failed)
        except (ValueError, OSError, RecursionError) as err:  # a damaged file: SweepFolderError names it
            print(f"lqa stats: {_sweep_problem(sweeps[0], err)}", file=sys.stderr)
            return 1
        print(json.dumps(s, indent=2, default=_jsonable) if args.json else format_point_stats(s))
        return 0
    dirs = [_run_dir(p) for p in args.run_dirs]
    if any(d is None for d in dirs):
        return 1
    if not args.mixed:
        problem = _mixed_models(dirs)
        if problem:
            print(f"lqa stats: {problem}", file=sys.stderr)
            return 1
    chosen = _analysis_options(args, dirs)
    if chosen is None:
        return 2
    from lqa.analysis.stats import format_stats, jsonable, run_stats

    try:
        result = run_stats(dirs, window=args.window, types=chosen[0], roles=chosen[1],
                           include_failed=args.include_failed)
    except (ValueError, OSError) as err:
        print(f"lqa stats: {err}", file=sys.stderr)
        return 1
    print(json.dumps(jsonable(result), indent=2, default=_jsonable) if args.json else format_stats(result))
    return 0


def _sweep_problem(folder: Path, err: Exception) -> str:
    """A damaged sweep folder's file in one line: SweepFolderError names it, anything else is named here."""
    from lqa.experiments.summary import SweepFolderError

    if isinstance(err, SweepFolderError):
        return str(err)
    if isinstance(err, RecursionError):
        return f"{folder}: a file of this sweep is nested too deeply to be what lqa wrote"
    where = getattr(err, "filename", None)
    return f"{where or folder}: cannot read this sweep: {getattr(err, 'strerror', None) or err}"


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def cmd_view(args) -> int:
    try:
        model = _load(args.model)
    except ModelErrors as err:
        print(err.render(), file=sys.stderr)
        return 1
    from lqa.api import Simulation  # the engine with the model's events ('at T: ...') applied as they fall due
    from lqa.drawing.draw import make_painter
    from lqa.drawing.view import NoDisplay, view

    if args.dt is not None and "dt" not in _engine(model).run_options:
        print(f"lqa view: --dt: the {model.world.kind} engine takes no --dt", file=sys.stderr)
        return 2
    try:
        sim = Simulation(model, seed=args.seed, dt=args.dt)
        with sim.engine:  # closed when the window is: linear in N
            view(sim, make_painter(model, resample="box"))
    except NoDisplay as err:
        print(f"lqa view: {err}", file=sys.stderr)
        return 1
    return 0


def cmd_bench(args) -> int:
    only = None
    if args.only is not None:  # '--only ""' or '--only ,' names nothing: not the same as no --only at all
        only = [n.strip() for n in args.only.split(",") if n.strip()]
        if not only:
            print(f"lqa bench: --only {args.only!r} names no benchmark; give names separated by commas, "
                  f"or leave --only out to run them all", file=sys.stderr)
            return 2
    from lqa.lang.paths import make_folder  # made here: a file in the way is said in a line

    problem = make_folder(Path(args.out))
    if problem:
        print(f"lqa bench: --out {args.out}: {problem}", file=sys.stderr)
        return 2
    from lqa.shipped import bench_module  # benchmarks/bench.py, installed as lqa.benchmarks.bench

    bench_main = bench_module().main

    return bench_main(quick=args.quick, out=Path(args.out), only=only)


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    handler = {"check": cmd_check, "run": cmd_run, "plot": cmd_plot, "stats": cmd_stats,
               "view": cmd_view, "bench": cmd_bench, "sweep": cmd_sweep}[args.command]
    problem = _path_args_problem(args)
    if problem:
        print(f"lqa {args.command}: {problem}", file=sys.stderr)
        return 2
    _terminate_like_ctrl_c()
    leaving = False
    try:
        _end_if_signalled_at_start()
        _import_deferring_signals({"check": ("lqa.lang.loader",), "run": ("lqa.lang.loader", "lqa.runtime.runner", "lqa.lang.overrides"),
                                   "view": ("lqa.lang.loader",),
                                   # a sweep plans every run (the runner's run_key) before its pool starts
                                   "sweep": ("lqa.experiments", "lqa.lang.loader", "lqa.lang.overrides",
                                             "lqa.runtime.runner")}.get(args.command, ()))
        code = handler(args)
        # A command that a signal ended leaves at once too: a KeyboardInterrupt that escaped code run by
        # eval() or exec() (namedtuple's, inside an import) makes CPython end the process by SIGINT at
        # exit (exit -2) even when lqa caught it, which the seed-10 fuzz run found.
        leaving = argv is None and (args.command == "run" or code > 128)
    except KeyboardInterrupt as err:
        from lqa.runtime.pending import taken

        taken()  # delivered, not lost: no later run in this process should stop on it
        print("interrupted", file=sys.stderr)
        code = 128 + getattr(err, "signum", 2)
        leaving = argv is None
    except BrokenPipeError:
        return 0
    finally:
        while _KEPT and not leaving:  # the process goes on (main called in-process) or ends slowly: free them
            _KEPT.pop().close()
    if leaving:
        _leave(code)
    return code


# The path arguments of each command, checked before anything touches them (the model files are
# the loader's: it reports them as unreadable models).
_PATH_ARGS = {"run": ("out", "snapshot", "movie", "trajectory"), "plot": ("run_dir",), "stats": ("run_dirs",),
              "sweep": ("out",), "bench": ("out",)}


# The positional files and folders of each command (an empty one is refused here; the rest are the loader's).
_NAMED_FILES = ("models", "model", "run_dir", "run_dirs", "experiment")


def _path_args_problem(args) -> str | None:
    """A path argument the system cannot hold (a name too long, ...), said in one line, or None."""
    from lqa.lang.paths import path_problem

    for dest in (*_PATH_ARGS.get(args.command, ()), *_NAMED_FILES):
        value = getattr(args, dest, None)
        for path in value if isinstance(value, list) else [value]:
            if path == "" and dest in _NAMED_FILES:  # the system reads '' as '.': the message would name nothing
                return "an empty path names no file; give the file or folder"
            if path == "":  # (an option given as '' is not the option left out: its default would be a surprise)
                return f"--{dest.replace('_', '-')} '': an empty path names no file or folder; give one, or leave the option out"
            problem = path_problem(path) if path else None
            if problem:
                flag = f"--{dest.replace('_', '-')} " if dest not in ("run_dir", "run_dirs") else ""
                shown = path if len(path) <= 60 else path[:57] + "..."
                return f"{flag}{shown}: {problem}"
    return None


def _end_if_signalled_at_start() -> None:
    """Give Ctrl-C back its usual handler, and end the command now if a signal came during start-up."""
    global _HOLDING_AT_START
    if _HOLDING_AT_START:  # SIGTERM, SIGHUP and SIGINT have theirs already (_terminate_like_ctrl_c)
        if signal.getsignal(signal.SIGINT) is _hold:  # (not taken by it: not the main thread)
            signal.signal(signal.SIGINT, signal.default_int_handler)
        _HOLDING_AT_START = False
    if _HELD_AT_START:
        raise _Terminated(_HELD_AT_START.pop(0))


# The engine of this process's 'lqa run', kept alive past the run for _leave: its os._exit frees it at no
# cost, where CPython would free it first (linear in N with Engine.close, but still work for nothing).
_KEPT: list = []


def _leave(code: int) -> None:
    """End the ``lqa run`` process now that its outputs are closed, its engine (``_KEPT``) still alive:
    nothing is left to do, and the operating system reclaims the memory at no cost (issue 19). A command
    a signal ended leaves so too (its outputs are closed; a sweep's workers are already stopped)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _import_deferring_signals(modules: tuple[str, ...]) -> None:
    """Import the heavy modules a command needs with Ctrl-C, SIGTERM and SIGHUP held back.

    A KeyboardInterrupt raised inside an extension's import (numpy's, pymunk's)
    comes out as an ImportError with a traceback; held back (lqa.runtime.pending's
    ``signals_held``, as the engine registry imports too), it reaches lqa's own
    handlers after the imports and ends the command cleanly.
    """
    import importlib

    from lqa.runtime.pending import signals_held

    with signals_held():
        for name in modules:
            importlib.import_module(name)


class _Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where Ctrl-C would be: the command ends the same way."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _terminate_like_ctrl_c() -> None:
    """Before a run has its own handlers (lqa.runtime.runner.StopOnSignal), SIGTERM and SIGHUP end lqa as
    Ctrl-C does: a message and exit code 128 + the signal, not a silent kill."""
    import signal

    from lqa.runtime.pending import note, quiet_lost_signals

    owner = os.getpid()

    def forked(signum: int) -> bool:
        """A process forked from lqa's (a sweep's worker) before it set its own handlers: SIGTERM and SIGHUP
        end it as by default, silently (the sweep stops its workers so), Ctrl-C is the sweep's to handle."""
        if os.getpid() == owner:
            return False
        if signum != signal.SIGINT:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
        return True

    def raise_it(signum, frame):
        if forked(signum):
            return
        note(signum)  # if this exception is lost (raised in a cffi callback), the run's handler still stops it
        raise _Terminated(signum)

    def interrupt(signum, frame):
        if forked(signum):
            return
        note(signum)  # Ctrl-C: the same, then Python's own KeyboardInterrupt
        signal.default_int_handler(signum, frame)

    quiet_lost_signals()
    # Python's own handler, or the one that held Ctrl-C during start-up (_hold), whose place this takes
    # (a sweep found Ctrl-C not noted: lost in a finalizer, it left the sweep waiting for its runs)
    if signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _hold):  # not where ignored or taken
        try:
            signal.signal(signal.SIGINT, interrupt)
        except ValueError:  # not the main thread
            return
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name) and signal.getsignal(getattr(signal, name)) != signal.SIG_IGN:  # nohup: ignored
            try:
                signal.signal(getattr(signal, name), raise_it)
            except ValueError:  # not the main thread (lqa.cli.main called from a thread)
                return


if __name__ == "__main__":
    raise SystemExit(main())
