"""lqa against its floors, as whole processes, interleaved, median of 5: the ratio table of docs/performance.md.

Usage:
    nice -n 10 python benchmarks/floor_ratios.py [--repeats 5] [--only varela,reactive-20000,...]
        [--threads] [--movie] [--markdown]

Each case runs its commands in turn (A B C A B C ...), so that all of them
see the same load, and reports for each the median cpu time (user + system of
the whole process: start-up, set-up, stepping, sampling, output and exit) and
the median wall time, the ratio of the medians and the median of the
per-round ratios. On a shared machine the cpu time is the steadier of the two.
The load average is printed before and after.

Cases (``floor_scenes.py`` writes the scenes):
  varela           models/varela.lqa, 100 s: lqa, its same-scene floor, the plain-discs floor
  reactive-20000   A -> B @ 0.05 and B + C -> A + C at 20 000 bodies, 2 s
  reactive-100000  the same at 100 000 bodies, 1 s
  varela-100000    Varela's scene at 100 000 bodies, 0.5 s (exit included)
  discs-100000     issue 19's scene, 100 000 discs and no rules, 2 s (120 steps; exit included)
  threads          varela at 701 and 20 000 bodies with --threads 1 and 2 (--threads)
  movie            varela 100 s without and with --movie (--movie)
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


def measure(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and cpu seconds (user + system, the process and the children it waited for).

    From the process's start to its exit (``os.wait4``), never the run's own
    ``wall_seconds`` or its summary line: issue 19's cost (freeing the pymunk
    space) came after the summary line was printed.
    """
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        _, status, usage = os.wait4(proc.pid, 0)
        seconds = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {err.read().decode()[-800:]}")
    return seconds, usage.ru_utime + usage.ru_stime


def lqa_run(model: Path, t: float, out: Path, *extra: str) -> list[str]:
    return [PY, "-m", "lqa", "run", str(model), "--time", f"{t:g}", "--quiet", "--out", str(out), "--force", *extra]


def same_floor(model: Path, t: float) -> list[str]:
    return [PY, str(HERE / "bare_pymunk.py"), str(model), "--time", f"{t:g}"]


def plain_floor(n: int, t: float, dt: float = 1 / 60) -> list[str]:
    return [PY, str(HERE / "floor_plain.py"), str(n), str(int(round(t / dt)))]


def _model_dt(path: Path) -> float:
    """The model's own dt, so the plain floor takes as many steps as the run does."""
    from lqa.lang.loader import load

    return float(load(str(path)).world.dt)


def cases(tmp: Path, names: set[str]) -> list[tuple[str, dict[str, list[str]]]]:
    out = []
    varela = ROOT / "models" / "varela.lqa"
    if "varela" in names:
        out.append(("varela 701 bodies, 100 s", {"lqa": lqa_run(varela, 100, tmp / "v"),
                                                "same-scene floor": same_floor(varela, 100),
                                                "plain floor": plain_floor(701, 100, _model_dt(varela))}))
    for n, t in ((20000, 2), (100000, 1)):
        if f"reactive-{n}" in names:
            m = floor_scenes.write("reactive", n, tmp)
            out.append((f"reactive {n:,} bodies, {t} s".replace(",", " "), {"lqa": lqa_run(m, t, tmp / f"r{n}"),
                                                        "same-scene floor": same_floor(m, t)}))
    if "varela-100000" in names:
        m = floor_scenes.write("varela", 100000, tmp)
        out.append(("varela 100 000 bodies, 0.5 s", {"lqa": lqa_run(m, 0.5, tmp / "v100k"),
                                                     "same-scene floor": same_floor(m, 0.5)}))
    if "discs-100000" in names:
        # No rules, so no collision handler holds the engine in a reference cycle: CPython frees it as
        # soon as the run returns, inside the measured process. With rules (the scenes above) it was
        # left for the collector, which os._exit came before: they could not see issue 19's exit cost.
        m = floor_scenes.write("discs", 100000, tmp)
        out.append(("discs 100 000 bodies, 2 s", {"lqa": lqa_run(m, 2, tmp / "d100k"),
                                                  "same-scene floor": same_floor(m, 2)}))
    if "threads" in names:
        m = floor_scenes.write("varela", 20001, tmp)
        for label, model, t in (("701", varela, 100), ("20 001", m, 5)):
            out.append((f"varela {label} bodies, {t} s: threads", {
                "threads 1": lqa_run(model, t, tmp / "t1"), "threads 2": lqa_run(model, t, tmp / "t2", "--threads", "2")}))
    if "movie" in names:
        out.append(("varela 701 bodies, 100 s: movie", {
            "no movie": lqa_run(varela, 100, tmp / "m0"),
            "movie": lqa_run(varela, 100, tmp / "m1", "--movie", str(tmp / "m1.gif")),
            "movie and snapshot": lqa_run(varela, 100, tmp / "m2", "--movie", str(tmp / "m2.gif"),
                                          "--snapshot", str(tmp / "m2.png"))}))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--repeats-big", type=int, default=None, help="repeats for the 100 000-body cases (default --repeats)")
    p.add_argument("--only", default="varela,reactive-20000,reactive-100000,varela-100000,discs-100000")
    args = p.parse_args(argv)
    names = set(args.only.split(","))
    print(f"load average before: {os.getloadavg()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="lqa-floor-") as d:
        tmp = Path(d)
        for title, cmds in cases(tmp, names):
            walls: dict[str, list[float]] = {k: [] for k in cmds}
            cpus: dict[str, list[float]] = {k: [] for k in cmds}
            big = "100 000" in title
            repeats = args.repeats_big if (big and args.repeats_big) else args.repeats
            for _ in range(repeats):
                for k, cmd in cmds.items():
                    w, c = measure(cmd)
                    walls[k].append(w)
                    cpus[k].append(c)
            print(f"\n{title}  ({len(walls[next(iter(cmds))])} rounds, load average now {os.getloadavg()[0]:.2f})")
            for what, times in (("cpu", cpus), ("wall", walls)):
                base = next(iter(cmds))
                print(f"| command | median {what} s | runs ({what} s) | first / this, median of rounds |"
                      " first / this, of medians |")
                print("|---|---:|---|---:|---:|")
                for k, ts in times.items():
                    ratios = [a / b for a, b in zip(times[base], ts)]
                    print(f"| {k} | {statistics.median(ts):.2f} | {', '.join(f'{x:.2f}' for x in ts)} | "
                          f"{statistics.median(ratios):.3f} | "
                          f"{statistics.median(times[base]) / statistics.median(ts):.3f} |", flush=True)
            if "movie" in title:
                print(f"GIF: {(tmp / 'm1.gif').stat().st_size / 1e6:.2f} MB", flush=True)
    print(f"\nload average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
