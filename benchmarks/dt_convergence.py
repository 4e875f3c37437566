"""Is Varela's chemistry converged in dt? Many seeds per dt, one row per run, then a table.

Usage:
    nice -n 10 python benchmarks/dt_convergence.py run OUT.csv [--time 300] [--seeds 32]
        [--dts 1/60,1/480] [--workers 2] [--model models/varela.lqa] [--kick force]
    python benchmarks/dt_convergence.py table OUT.csv [--ref 1/480]

``run`` appends one CSV row per (dt, seed) as each run ends, so an interrupted
sweep keeps what it did and a re-run skips the pairs already there. The jobs
are interleaved (dt A seed 1, dt B seed 1, ...) so a sweep cut short still
has comparable seed sets. Observables, over the window [start, end] with
start = 100 s when the run is longer than 100 s (as ``lqa run`` uses):
mean L, mean bonds, the enclosed fraction, and the first closure (runs that
never close are counted, and left out of that mean).

``table`` prints, per dt, mean ± standard error of each observable and its
relative difference from the reference dt with the standard error of that
difference, as a markdown table.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from fractions import Fraction
from pathlib import Path

FIELDS = ["dt", "seed", "time", "kick", "mean_L", "mean_bonds", "mean_S", "enclosed_fraction",
          "first_closure", "ke_S", "wall_s"]


def one_run(model_path: str, dt_text: str, seed: int, time: float, kick: str | None) -> dict:
    import numpy as np

    from lqa.loader import load
    from lqa.runner import RunOptions, run

    model = load(model_path)
    if kick:
        from dataclasses import replace

        model = replace(model, world=replace(model.world, kick=kick))
    dt = float(Fraction(dt_text))
    with tempfile.TemporaryDirectory() as d:
        summary = run(model, RunOptions(time=time, seed=seed, dt=dt, every=1.0, out=d, quiet=True))
        with open(Path(d) / "counts.csv") as f:
            rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    start = 100.0 if time > 100.0 else 0.0
    w = t >= start
    col = lambda name: np.array([float(r[name]) for r in rows])[w]  # noqa: E731
    closure = summary["closure"]
    return {"dt": dt_text, "seed": seed, "time": time, "kick": kick or "default",
            "mean_L": float(col("L").mean()), "mean_bonds": float(col("bonds").mean()),
            "mean_S": float(col("S").mean()),
            "enclosed_fraction": closure["enclosed_fraction"],
            "first_closure": "" if closure["first_closure"] is None else closure["first_closure"],
            "ke_S": float(col("ke").mean()), "wall_s": summary["wall_seconds"]}


def cmd_run(args) -> int:
    out = Path(args.out)
    done = set()
    if out.exists():
        with open(out) as f:
            done = {(r["dt"], int(r["seed"]), float(r["time"]), r["kick"]) for r in csv.DictReader(f)}
    dts = args.dts.split(",")
    kick = args.kick or "default"
    jobs = [(dt, s) for s in range(1, args.seeds + 1) for dt in dts if (dt, s, args.time, kick) not in done]
    # The costly (small) dt first within each seed keeps both processes busy to the end.
    jobs.sort(key=lambda j: (j[1], float(Fraction(j[0]))))
    new = not out.exists()
    with open(out, "a", newline="") as f, ProcessPoolExecutor(args.workers) as pool:
        writer = csv.DictWriter(f, FIELDS)
        if new:
            writer.writeheader()
        futures = {pool.submit(one_run, args.model, dt, s, args.time, args.kick): (dt, s) for dt, s in jobs}
        for i, fut in enumerate(as_completed(futures), 1):
            row = fut.result()
            writer.writerow(row)
            f.flush()
            print(f"[{i}/{len(jobs)}] dt={row['dt']} seed={row['seed']} L={row['mean_L']:.2f} "
                  f"enc={row['enclosed_fraction']} first={row['first_closure']} {row['wall_s']:.1f}s",
                  file=sys.stderr, flush=True)
    return 0


def summarise(rows: list[dict], ref: str) -> list[dict]:
    """Per dt: mean and standard error of each observable, and the relative difference from ref."""
    import numpy as np

    by_dt: dict[str, list[dict]] = {}
    for r in rows:
        by_dt.setdefault(r["dt"], []).append(r)

    def stat(rs, name):
        vals = np.array([float(r[name]) for r in rs if r[name] not in ("", None)])
        if vals.size == 0:
            return math.nan, math.nan, 0
        se = vals.std(ddof=1) / math.sqrt(vals.size) if vals.size > 1 else math.nan
        return float(vals.mean()), float(se), int(vals.size)

    names = ["mean_L", "mean_bonds", "enclosed_fraction", "first_closure", "ke_S"]
    ref_stats = {n: stat(by_dt.get(ref, []), n) for n in names}
    out = []
    for dt in sorted(by_dt, key=lambda d: float(Fraction(d))):
        rs = by_dt[dt]
        entry = {"dt": dt, "runs": len(rs), "closed": sum(1 for r in rs if r["first_closure"] != "")}
        for n in names:
            m, se, k = stat(rs, n)
            rm, rse, _ = ref_stats[n]
            rel = (m - rm) / rm if rm else math.nan
            rel_se = math.hypot(se, rse) / abs(rm) if rm else math.nan
            entry[n] = (m, se, rel, rel_se)
        entry["wall_s"] = stat(rs, "wall_s")[0]
        out.append(entry)
    return out


def cmd_table(args) -> int:
    with open(args.out) as f:
        rows = list(csv.DictReader(f))
    if args.kick:
        rows = [r for r in rows if r["kick"] == args.kick]
    table = summarise(rows, args.ref)
    print("| dt | runs | closed | mean L | bonds | enclosed fraction | first closure (s) | ke, all bodies | wall s/run |")
    print("|---|---:|---:|---|---|---|---|---:|---:|")
    for e in table:
        cells = []
        for n in ("mean_L", "mean_bonds", "enclosed_fraction", "first_closure"):
            m, se, rel, rel_se = e[n]
            diff = "" if e["dt"] == args.ref else f" ({rel * 100:+.1f} ± {rel_se * 100:.1f} %)"
            cells.append(f"{m:.3g} ± {se:.2g}{diff}")
        print(f"| {e['dt']} | {e['runs']} | {e['closed']} | " + " | ".join(cells)
              + f" | {e['ke_S'][0]:.2f} | {e['wall_s']:.1f} |")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("--model", default=str(Path(__file__).resolve().parent.parent / "models" / "varela.lqa"))
    r.add_argument("--time", type=float, default=300.0)
    r.add_argument("--seeds", type=int, default=32)
    r.add_argument("--dts", default="1/60,1/480")
    r.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    r.add_argument("--kick", default=None, help="world kick scheme to use (default: the model's)")
    t = sub.add_parser("table")
    t.add_argument("out")
    t.add_argument("--ref", default="1/480")
    t.add_argument("--kick", default=None)
    args = p.parse_args(argv)
    return cmd_run(args) if args.cmd == "run" else cmd_table(args)


if __name__ == "__main__":
    raise SystemExit(main())
