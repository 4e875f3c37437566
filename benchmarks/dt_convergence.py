"""Is Varela's chemistry converged in dt? The table of docs/performance.md from a sweep.

Usage:
    lqa sweep models/experiments/dt-convergence.yaml          # 4 dt x 32 seeds x 300 s
    python benchmarks/dt_convergence.py table runs/dt-convergence [--ref 1/480]
    python benchmarks/dt_convergence.py table docs/data/experiments/dt-convergence-summary.csv
    python benchmarks/dt_convergence.py table OLD.csv          # the rows of the earlier runner

The sweep (``lqa sweep``, resumable, on every core) writes one row per run to
summary.csv: over the window [100, 300] the mean L and mean bonds, the
enclosed fraction (share of samples with the catalyst inside a ring), and the
first closure over the whole run (runs that never close are counted, and left
out of that mean). ``table`` prints, per dt, mean ± standard error of each
observable over the seeds and its relative difference from the reference dt
with the standard error of that difference, as a markdown table.

``run`` is the earlier stand-alone runner (one CSV row per (dt, seed)), kept so
that the 100 s rows in docs/data/ can be re-made:
    nice -n 10 python benchmarks/dt_convergence.py run OUT.csv --time 100 --dts 1/60,1/480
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

    from lqa.lang.loader import load
    from lqa.runtime.runner import RunOptions, run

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
    for dt in sorted(by_dt, key=_order):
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


def _dt_text(value: str) -> str:
    """'0.01666666667' as the fraction it stands for ('1/60'); other values unchanged."""
    f = Fraction(value).limit_denominator(100000)
    if abs(float(f) - float(value)) >= 1e-9:
        return value
    return str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"


def _order(label: str) -> tuple:
    """Time steps in order of size; other labels (a setting) after them."""
    try:
        return (0, float(Fraction(label)))
    except (ValueError, ZeroDivisionError):
        return (1, label)


def read_rows(path: str) -> list[dict]:
    """Rows of either format, in the runner's field names: a sweep folder's summary.csv, or a runner CSV."""
    p = Path(path)
    with open(p / "summary.csv" if p.is_dir() else p) as f:
        rows = list(csv.DictReader(f))
    if rows and "status" in rows[0]:  # a sweep's summary.csv: the swept names sit between run and seed
        names = list(rows[0])[1:list(rows[0]).index("seed")]
        rows = [r for r in rows if r["status"] == "completed"]

        def label(r: dict) -> str:
            if names == ["world.dt"]:
                return _dt_text(r["world.dt"])
            return ", ".join(f"{n}={_dt_text(r[n])}" for n in names)
        return [{"dt": label(r), "seed": r["seed"], "mean_L": r["L_mean"],
                 "mean_bonds": r["bonds_mean"], "enclosed_fraction": r["enclosed_fraction"],
                 "first_closure": r["first_closure"], "ke_S": "", "wall_s": r["wall_seconds"],
                 "kick": "default"} for r in rows]
    return rows


def cmd_table(args) -> int:
    rows = [r for path in args.out for r in read_rows(path)]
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
        ke = "" if math.isnan(e["ke_S"][0]) else f"{e['ke_S'][0]:.2f}"
        print(f"| {e['dt']} | {e['runs']} | {e['closed']} | " + " | ".join(cells) + f" | {ke} | {e['wall_s']:.1f} |")
    print_ranks(rows, args.ref)
    return 0


def print_ranks(rows: list[dict], ref: str) -> None:
    """Medians of the two closure observables, whose spread is wide and skewed, and a Mann-Whitney
    rank test of each dt against the reference (scipy, from the test extra)."""
    try:
        from scipy.stats import mannwhitneyu
    except ImportError:
        print("\n(scipy is not installed: no rank tests)")
        return
    import numpy as np

    def values(dt, name):
        return np.array([float(r[name]) for r in rows if r["dt"] == dt and r[name] not in ("", None)])

    print("\n| dt | enclosed fraction, median | p against " + ref + " | first closure, median (s) | p against "
          + ref + " |")
    print("|---|---:|---:|---:|---:|")
    for dt in sorted({r["dt"] for r in rows}, key=_order):
        cells = []
        for name in ("enclosed_fraction", "first_closure"):
            a, b = values(dt, name), values(ref, name)
            p = "" if dt == ref or not (a.size and b.size) else f"{mannwhitneyu(a, b).pvalue:.3f}"
            cells += [f"{np.median(a):.3g}" if a.size else "", p]
        print(f"| {dt} | " + " | ".join(cells) + " |")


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
    t.add_argument("out", nargs="+", help="sweep folders, summary.csv files or runner CSVs, read together")
    t.add_argument("--ref", default="1/480")
    t.add_argument("--kick", default=None)
    args = p.parse_args(argv)
    return cmd_run(args) if args.cmd == "run" else cmd_table(args)


if __name__ == "__main__":
    raise SystemExit(main())
