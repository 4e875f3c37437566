"""Ending a run, whole processes from start to exit, against a bare-pymunk floor (issue 19).

Usage:
    nice -n 10 python benchmarks/teardown.py [--rounds 3] [--only sizes,loop,sweep]
        [--sizes 10000,100000,200000] [--big 100000] [--time 2] [--loop-rounds R] [--sweep-rounds R]
    python benchmarks/teardown.py loop MODEL --runs 5 --time 2     # (one process: lqa.run 5 times)

The scene is issue 19's: N discs at the paper's density, no rules
(``floor_scenes.discs_text``), 2 s at dt 1/60 = 120 steps. Without rules
nothing holds the engine in a reference cycle, so before issue 19 CPython
freed its pymunk space as soon as the run returned, in time quadratic in N
(chipmunk's shape removal walks its whole contact cache), before ``lqa run``
reached its ``os._exit``.

Cases, each run in turn with its floor (A B A B ...), cpu time = user +
system of the whole process and the children it waited for (``os.wait4``):
  sizes  ``lqa run`` at each N against ``bare_pymunk.py`` on the same scene
         (which leaves with ``os._exit``); also the wall seconds from lqa's
         summary line to the end of its process ("after the line")
  loop   one Python process calling ``lqa.run`` 5 times at 100 000 bodies
         (a normal exit: the API closes each engine), against 5 floor processes
  sweep  ``lqa sweep`` of 4 seeds at 100 000 bodies on 2 workers, against 4
         floor processes (seeds 1 to 4) run 2 at a time
Reported: the median cpu s of each side, the median of the rounds' ratios and
the ratio of the medians; the wall times likewise.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import floor_scenes  # noqa: E402

PY = sys.executable


def start(cmd: list[str]) -> tuple[subprocess.Popen, float]:
    err = tempfile.TemporaryFile(mode="w+")  # a file, not a pipe: a chatty stderr cannot block the child
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=err, text=True)
    proc.err = err
    return proc, time.perf_counter()


def finish(proc: subprocess.Popen, t0: float, cmd: list[str]) -> dict:
    """Wait for the process, reading its output: wall and cpu seconds, and the wall seconds from its
    last line of output to its end (for ``lqa run``, the summary line)."""
    last = t0
    for _ in proc.stdout:
        last = time.perf_counter()
    _, status, usage = os.wait4(proc.pid, 0)
    end = time.perf_counter()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        proc.err.seek(0)
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.err.read()[-800:]}")
    proc.err.close()
    return {"wall": end - t0, "cpu": usage.ru_utime + usage.ru_stime, "after_line": end - last}


def measure(cmd: list[str]) -> dict:
    return finish(*start(cmd), cmd)


def measure_parallel(cmds: list[list[str]], at_once: int) -> dict:
    """Run the commands ``at_once`` at a time (the next starts when one ends): summed cpu, wall of all."""
    t0 = time.perf_counter()
    todo = list(cmds)
    running: list[tuple[subprocess.Popen, float, list[str]]] = []
    cpu = 0.0
    while todo or running:
        while todo and len(running) < at_once:
            cmd = todo.pop(0)
            running.append((*start(cmd), cmd))
        proc, t, cmd = running.pop(0)  # the oldest: they take about the same time
        cpu += finish(proc, t, cmd)["cpu"]
    return {"wall": time.perf_counter() - t0, "cpu": cpu, "after_line": 0.0}


def measure_serial(cmds: list[list[str]]) -> dict:
    return measure_parallel(cmds, 1)


def lqa_run(model: Path, t: float, out: Path) -> list[str]:
    return [PY, "-m", "lqa", "run", str(model), "--time", f"{t:g}", "--out", str(out), "--force"]


def floor(model: Path, t: float, seed: int | None = None) -> list[str]:
    return [PY, str(HERE / "bare_pymunk.py"), str(model), "--time", f"{t:g}"] + \
        ([] if seed is None else ["--seed", str(seed)])


def sweep_file(model: Path, t: float, seeds: int, out: Path) -> Path:
    path = out.parent / f"{out.name}.yaml"
    path.write_text(f"model: {model}\ntime: {t:g}\nseeds: {seeds}\nout: {out}\n")
    return path


def report(title: str, sides: dict[str, list[dict]]) -> None:
    names = list(sides)
    base = names[0]
    rounds = len(sides[base])
    print(f"\n{title}  ({rounds} round{'s' * (rounds != 1)}, load average now {os.getloadavg()[0]:.2f})")
    for what in ("cpu", "wall"):
        print(f"| command | median {what} s | runs ({what} s) | first / this, median of rounds | "
              f"first / this, of medians |")
        print("|---|---:|---|---:|---:|")
        for k in names:
            ts = [r[what] for r in sides[k]]
            ratios = [a[what] / b[what] for a, b in zip(sides[base], sides[k])]
            of_medians = statistics.median(r[what] for r in sides[base]) / statistics.median(ts)
            print(f"| {k} | {statistics.median(ts):.2f} | {', '.join(f'{x:.2f}' for x in ts)} | "
                  f"{statistics.median(ratios):.3f} | {of_medians:.3f} |")
    if base == "lqa run":
        tails = [r["after_line"] for r in sides[base]]
        print(f"lqa run: wall s from its summary line to its exit: {', '.join(f'{x:.2f}' for x in tails)}")
    sys.stdout.flush()


def interleave(cmds: dict[str, object], rounds: int) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {k: [] for k in cmds}
    for _ in range(rounds):
        for k, go in cmds.items():
            for attempt in range(3):  # a process killed from outside (on a shared machine) is run again
                try:
                    out[k].append(go())
                    break
                except RuntimeError as err:
                    if "failed (-" not in str(err) or attempt == 2:
                        raise
                    print(f"({k}: killed by a signal, run again: {str(err)[:200]})", flush=True)
    return out


def cmd_bench(args) -> int:
    only = set(args.only.split(","))
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"load average before: {os.getloadavg()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="lqa-teardown-") as d:
        tmp = Path(d)
        if "sizes" in only:
            for n in sizes:
                m = floor_scenes.write("discs", n, tmp)
                sides = interleave({"lqa run": lambda m=m: measure(lqa_run(m, args.time, tmp / "run")),
                                    "floor": lambda m=m: measure(floor(m, args.time))}, args.rounds)
                report(f"{n} discs, {args.time:g} s: lqa run against the same-scene floor", sides)
        big = floor_scenes.write("discs", args.big, tmp)
        if "loop" in only:
            loop = [PY, str(Path(__file__).resolve()), "loop", str(big), "--runs", "5", "--time", f"{args.time:g}"]
            floors = [floor(big, args.time, seed) for seed in (1, 2, 3, 4, 5)]
            sides = interleave({"lqa.run x 5, one process": lambda: measure(loop),
                                "floor x 5 processes": lambda: measure_serial(floors)},
                               args.loop_rounds or args.rounds)
            report(f"{args.big} discs, {args.time:g} s, 5 runs: lqa.run in a loop against 5 floors", sides)
        if "sweep" in only:
            rounds = iter(range(1000))

            def sweep() -> dict:  # a new folder each round, or the sweep would resume: nothing to run
                exp = sweep_file(big, args.time, 4, tmp / f"sweep-{next(rounds)}")
                return measure([PY, "-m", "lqa", "sweep", str(exp), "--workers", "2", "--quiet"])

            floors = [floor(big, args.time, seed) for seed in (1, 2, 3, 4)]
            sides = interleave({"lqa sweep, 4 runs on 2 workers": sweep,
                                "4 floors, 2 at a time": lambda: measure_parallel(floors, 2)},
                               args.sweep_rounds or args.rounds)
            report(f"{args.big} discs, {args.time:g} s, 4 seeds: a sweep on 2 workers against 4 floors on 2 processes",
                   sides)
    print(f"\nload average after: {os.getloadavg()}")
    return 0


def cmd_loop(args) -> int:
    """The API as a notebook uses it: several runs in one process, each engine ended by lqa.run itself."""
    sys.path.insert(0, str(ROOT))
    import lqa

    model = lqa.load(args.model)
    for i in range(args.runs):
        r = lqa.run(model, time=args.time, seed=i + 1)
        print(f"run {i + 1}: {r.status} t={r.info['t_end']:g}", flush=True)
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["loop"]:
        p = argparse.ArgumentParser(prog="teardown.py loop")
        p.add_argument("model")
        p.add_argument("--runs", type=int, default=5)
        p.add_argument("--time", type=float, default=2.0)
        return cmd_loop(p.parse_args(argv[1:]))
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--loop-rounds", type=int, default=None, help="rounds of the loop case (default --rounds)")
    p.add_argument("--sweep-rounds", type=int, default=None, help="rounds of the sweep case (default --rounds)")
    p.add_argument("--only", default="sizes,loop,sweep")
    p.add_argument("--sizes", default="10000,100000,200000")
    p.add_argument("--big", type=int, default=100000, help="bodies in the loop and sweep cases")
    p.add_argument("--time", type=float, default=2.0, help="simulated seconds (120 steps at dt 1/60)")
    return cmd_bench(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
