"""Varela's chemistry with disc links (world spheres) against the liquid engine's, over seeds.

Reads the sweep folders of models/experiments/varela-spheres-*.yaml (any subset; a variant with no
completed run is skipped; a variant may pool several folders, NAME=DIR,DIR), prints a markdown table of per-statistic means ± standard errors with a
Welch t test and a Mann–Whitney U test of each variant against the liquid engine, and draws the mean
± s.e. of L and of the enclosed fraction against time (docs/spheres.md, "Varela's chemistry with disc
links"):

    python benchmarks/varela_spheres_seeds.py --plot docs/img/varela-spheres-vs-liquid.png \\
        liquid=runs/varela-spheres-liquid \\
        spheres=runs/varela-spheres-seeds,runs/varela-spheres-seeds-b,runs/varela-spheres-seeds-c \\
        langevin=runs/varela-spheres-langevin

The first folder is the reference the others are tested against. Statistics per run: L and bonds at
the run's end, their means over the sweep's window, the time of first closure (runs that never close
are left out of its mean and counted), and the enclosed fraction over the window (summary.csv's
columns, the sweep's own numbers).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np

STATS = (("final(L)", "L at the end"), ("L_mean", "L, window mean"), ("final(bonds)", "bonds at the end"),
         ("bonds_mean", "bonds, window mean"), ("first_closure", "first closure (s)"),
         ("enclosed_fraction", "enclosed fraction, window"))


def _completed(folders: list[Path]) -> list[tuple[Path, dict]]:
    """The completed rows of the sweeps' summary.csv files, each with its folder, one a seed (the first
    folder that has a seed gives it)."""
    out, seen = [], set()
    for folder in folders:
        if not (folder / "summary.csv").exists():
            continue
        with open(folder / "summary.csv", newline="") as f:
            for r in csv.DictReader(f):
                if r["status"] == "completed" and r["seed"] not in seen:
                    seen.add(r["seed"])
                    out.append((folder, r))
    return out


def load(folders: list[Path]) -> dict[str, np.ndarray]:
    """Each statistic of the completed runs of sweep folders, one value a run (nan where a run has none)."""
    rows = [r for _, r in _completed(folders)]
    out = {key: np.array([float(r[key]) if r[key] != "" else math.nan for r in rows]) for key, _ in STATS}
    out["seed"] = np.array([int(r["seed"]) for r in rows])
    return out


def mean_se(x: np.ndarray) -> tuple[float, float, int]:
    """Mean, standard error and count of the finite values.

    >>> mean_se(np.array([1.0, 3.0, math.nan]))
    (2.0, 1.0, 2)
    """
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, 0
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)) if x.size > 1 else math.nan, int(x.size)


def p_values(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Two-sided p of Welch's t test and of the Mann–Whitney U test, finite values only."""
    from scipy import stats

    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return math.nan, math.nan
    t = stats.ttest_ind(a, b, equal_var=False)
    u = stats.mannwhitneyu(a, b, alternative="two-sided")
    return float(t.pvalue), float(u.pvalue)


def _p(p: float) -> str:
    return "–" if not math.isfinite(p) else (f"{p:.1e}" if p < 1e-3 else f"{p:.3f}")


def table(data: dict[str, dict[str, np.ndarray]]) -> str:
    """The markdown table: a row a statistic, a column a variant; p values against the first variant."""
    names = list(data)
    ref = names[0]
    head = ["statistic"] + [f"{n} ({data[n]['seed'].size} seeds)" for n in names]
    head += [f"p {n} vs {ref} (Welch; Mann–Whitney)" for n in names[1:]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, label in STATS:
        cells = [label]
        for n in names:
            m, se, k = mean_se(data[n][key])
            cell = f"{m:.2f} ± {se:.2f}" if k > 1 else ("–" if k == 0 else f"{m:.2f}")
            if key == "first_closure":
                cell += f" ({k} of {data[n]['seed'].size} close)"
            cells.append(cell)
        for n in names[1:]:
            pt, pu = p_values(data[n][key], data[ref][key])
            cells.append(f"{_p(pt)}; {_p(pu)}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def courses(folders: list[Path], column: str) -> tuple[np.ndarray, np.ndarray]:
    """Times and a (runs, times) array of one counts.csv column over the completed runs of sweeps."""
    series = []
    t = None
    for folder, r in _completed(folders):
        with open(folder / r["run"] / "counts.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        t = np.array([float(r["t"]) for r in rows])
        series.append([float(r[column]) for r in rows])
    return t, np.array(series)


def plot(data_folders: dict[str, list[Path]], path: Path) -> None:
    """L and the share of runs with the catalyst enclosed against time, mean ± s.e. over seeds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for (name, folder), colour in zip(data_folders.items(), ("#444444", "#d62728", "#1f77b4", "#2ca02c")):
        for ax, column in zip(axes, ("L", "enclosed")):
            t, y = courses(folder, column)
            if column == "enclosed":
                y = (y > 0).astype(float)
            m = y.mean(axis=0)
            se = y.std(axis=0, ddof=1) / math.sqrt(y.shape[0]) if y.shape[0] > 1 else 0 * m
            ax.plot(t, m, color=colour, label=f"{name} ({y.shape[0]} seeds)")
            ax.fill_between(t, m - se, m + se, color=colour, alpha=0.25, linewidth=0)
    axes[0].set_ylabel("links L (mean ± s.e. over seeds)")
    axes[1].set_ylabel("share of runs with the catalyst enclosed (± s.e.)")
    for ax in axes:
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes[1].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    fig.suptitle("Varela's chemistry: the liquid engine's square links against disc links (world spheres)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", help="NAME=SWEEP_FOLDER[,SWEEP_FOLDER...], the reference first")
    ap.add_argument("--plot", type=Path, help="write the time-course figure here")
    ap.add_argument("--json", action="store_true", help="print the per-run values as JSON too")
    args = ap.parse_args(argv)
    folders = {}
    for item in args.folders:
        name, _, listed = item.partition("=")
        paths = [Path(f) for f in listed.split(",")]
        if _completed(paths):
            folders[name] = paths
    data = {n: load(p) for n, p in folders.items()}
    for n, p in folders.items():
        window = json.loads((p[0] / "experiment.json").read_text()).get("window")
        print(f"{n}: {', '.join(map(str, p))}, seeds {sorted(data[n]['seed'].tolist())}, window {window}")
    print()
    print(table(data))
    if args.json:
        print(json.dumps({n: {k: v.tolist() for k, v in d.items()} for n, d in data.items()}))
    if args.plot:
        plot(folders, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
