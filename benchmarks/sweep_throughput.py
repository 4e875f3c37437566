"""Sweep throughput: the same 16-run sweep on 2 local worker processes against 1, whole-sweep wall time.

How a sweep's cost is shared out: one run is one task (``lqa.experiments.sweep``), handed to a
``ProcessPoolExecutor`` worker; nothing inside a run is split. With 16 runs of equal cost on 2
workers the ideal ratio is 2; the target is at least 1.8 on a quiet 2-core machine.

    python benchmarks/sweep_throughput.py                # the 16 x 60 s sweep of models/experiments/throughput.yaml
    python benchmarks/sweep_throughput.py --time 5       # the same sweep with 5 s runs: a quick check that it works
    python benchmarks/sweep_throughput.py --repeat 2     # 1, 2, 1, 2 workers: interleaved, so load drifts cancel

Each repetition runs into a fresh temporary folder (nothing is resumed). Prints one line per sweep
and the ratio of the mean wall times; ``--json FILE`` writes them too.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
EXPERIMENT = ROOT / "models" / "experiments" / "throughput.yaml"


def one_sweep(workers: int, time_s: float | None) -> tuple[float, int]:
    """Wall seconds of the whole sweep on ``workers`` local processes, and how many runs completed."""
    from lqa.experiments import run_sweep

    spec = yaml.safe_load(EXPERIMENT.read_text())
    spec["model"] = str(ROOT / spec["model"])
    if time_s is not None:
        spec["time"] = time_s
    out = Path(tempfile.mkdtemp(prefix=f"lqa-throughput-{workers}-"))
    try:
        t0 = time.perf_counter()
        outcome = run_sweep(spec, workers=workers, out=out, quiet=True)
        return time.perf_counter() - t0, outcome.completed
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--time", type=float, default=None, help="simulated seconds per run (default: the file's, 60)")
    p.add_argument("--repeat", type=int, default=1, help="interleaved repetitions of (1 worker, 2 workers)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the timings as JSON")
    args = p.parse_args(argv)
    walls: dict[int, list[float]] = {1: [], 2: []}
    print(f"{os.cpu_count()} cores; sweep: {EXPERIMENT.relative_to(ROOT)}"
          + (f" with time {args.time:g} s" if args.time else ""), flush=True)
    for rep in range(args.repeat):
        for workers in (1, 2):
            wall, done = one_sweep(workers, args.time)
            walls[workers].append(wall)
            print(f"  repeat {rep + 1}: {workers} worker{'s' if workers > 1 else ' '}  {wall:7.2f} s  "
                  f"({done} runs completed)", flush=True)
            if done != 16:
                print("  not every run completed: the timing is not a throughput", file=sys.stderr)
                return 1
    m1, m2 = statistics.mean(walls[1]), statistics.mean(walls[2])
    print(f"2 workers against 1: {m1 / m2:.2f}x (mean wall {m1:.2f} s vs {m2:.2f} s; target >= 1.8x on 2 idle cores)")
    if args.json:
        Path(args.json).write_text(json.dumps({"walls": walls, "ratio": m1 / m2, "time": args.time}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
