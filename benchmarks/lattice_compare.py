"""The same rules on two engines: lattice (models/varela-ca.lqa) against liquid (models/varela.lqa).

    for s in 1 2 3 4; do nice -n 10 lqa run models/varela.lqa --time 300 --seed $s --out runs/liquid/s$s --quiet; done
    nice -n 10 python benchmarks/lattice_compare.py --liquid runs/liquid/s1 runs/liquid/s2 runs/liquid/s3 runs/liquid/s4

Runs the lattice model for ``--seeds`` seeds through the runner (lqa.runtime.runner.run,
the code of ``lqa run``) and reads the liquid runs' folders; both are summarised
by the same code: counts over the second half of each run, and the closure
measures the runner writes to run.json (first closure, enclosed fraction from
the window start, breaks and repair times).
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa.lang.loader import load  # noqa: E402
from lqa.runtime.runner import RunOptions, run  # noqa: E402


def summarise(folder: Path) -> dict:
    info = json.loads((folder / "run.json").read_text())
    with open(folder / "counts.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    half = t >= t[-1] / 2
    col = lambda k: np.array([float(r[k]) for r in rows])[half]  # noqa: E731
    c = info["closure"]
    return {"S": col("S").mean(), "L": col("L").mean(), "bonds": col("bonds").mean(),
            "first": c["first_closure"], "frac": c["enclosed_fraction"], "window": c.get("window_start", 0),
            "breaks": c["breaks"], "repair": c["mean_repair_time"], "end": t[-1], "unit": info.get("time_unit", "s")}


def table(name: str, runs: list[dict]) -> list[str]:
    def ms(key):
        x = np.array([r[key] for r in runs if r[key] is not None], dtype=float)
        if not x.size:
            return "-"
        return f"{x.mean():.3g} ± {x.std(ddof=1):.2g}" if x.size > 1 else f"{x[0]:.3g}"
    u = runs[0]["unit"]
    closed = sum(r["first"] is not None for r in runs)
    return [f"| {name} | {len(runs)} | {runs[0]['end']:g} {u} | {ms('S')} | {ms('L')} | {ms('bonds')} | "
            f"{closed}/{len(runs)} | {ms('first')} {u} | {ms('frac')} (from {runs[0]['window']:g}) | "
            f"{ms('breaks')} | {ms('repair')} {u} |"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--liquid", nargs="+", required=True, help="run folders of models/varela.lqa")
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--steps", type=int, default=200)
    a = ap.parse_args()
    model = load(ROOT / "models" / "varela-ca.lqa")
    lattice = []
    with tempfile.TemporaryDirectory() as tmp:
        for s in range(1, a.seeds + 1):
            out = Path(tmp) / f"s{s}"
            run(model, RunOptions(time=a.steps, seed=s, out=out, quiet=True))
            lattice.append(summarise(out))
    liquid = [summarise(Path(d)) for d in a.liquid]
    print("| engine | seeds | run | S (2nd half) | L (2nd half) | bonds (2nd half) | closed | first closure | "
          "enclosed fraction | breaks | mean repair |")
    print("|---|---:|---|---|---|---|---|---|---|---|---|")
    for line in table("lattice, varela-ca.lqa", lattice) + table("liquid, varela.lqa", liquid):
        print(line)


if __name__ == "__main__":
    main()
