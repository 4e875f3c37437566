"""The liquid engine's speed before and after the engine split, for docs/performance.md (not a test).

    git -C /work/main archive 331ce31 | tar -x -C /tmp/lqa-old      # the last commit before the split
    nice -n 10 python benchmarks/lattice_split_speed.py --old /tmp/lqa-old --runs 5

Runs ``lqa run models/varela.lqa --time T --quiet`` as whole processes, old and
new interleaved, and reports the median CPU time (user + system of the child,
so that other jobs on a shared machine count less than in wall time) and the
ratio; it also checks that both wrote the same counts.csv.
"""
from __future__ import annotations

import argparse
import filecmp
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def one(code: Path, model: Path, seconds: float, out: Path) -> tuple[float, float]:
    env = dict(os.environ, PYTHONPATH=str(code))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "lqa", "run", str(model), "--time", str(seconds), "--quiet",
                    "--out", str(out)], env=env, cwd=code, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--old", required=True, help="a checkout of the commit before the split")
    ap.add_argument("--new", default=str(ROOT))
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--time", type=float, default=20.0, help="simulated seconds per run")
    a = ap.parse_args()
    codes = {"before (331ce31)": Path(a.old), "after (this checkout)": Path(a.new)}
    cpu: dict[str, list[float]] = {k: [] for k in codes}
    wall: dict[str, list[float]] = {k: [] for k in codes}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(a.runs):
            for name, code in codes.items():  # interleaved: old, new, old, new, ...
                c, w = one(code, Path(a.new) / "models" / "varela.lqa", a.time, Path(tmp) / f"{i}-{name[:5]}")
                cpu[name].append(c)
                wall[name].append(w)
        same = filecmp.cmp(Path(tmp) / "0-befor" / "counts.csv", Path(tmp) / "0-after" / "counts.csv", shallow=False)
    print(f"models/varela.lqa, --time {a.time:g}, {a.runs} runs each, interleaved")
    print("| code | median CPU s | median wall s | all CPU s |")
    print("|---|---:|---:|---|")
    for name in codes:
        print(f"| {name} | {statistics.median(cpu[name]):.2f} | {statistics.median(wall[name]):.2f} | "
              f"{', '.join(f'{x:.2f}' for x in cpu[name])} |")
    old, new = (statistics.median(cpu[n]) for n in codes)
    print(f"speed after / before (CPU): {old / new:.3f}; counts.csv identical: {same}")


if __name__ == "__main__":
    main()
