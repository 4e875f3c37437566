"""The figures of docs/analysis.md's observables, from the shipped models (issue 15, items 1 and 7).

    python benchmarks/observables_figures.py [--out runs/observables] [--img docs/img]

Runs, with the models' own seeds:
- models/self-assembly.lqa for 100 s: clusters, bonds by pair, free heads, MSD, g(r)
  -> analysis-clusters.png, analysis-rdf.png, analysis-msd.png; prints the commonest compositions;
- models/autocatalytic-feed.lqa for 100 s with move = 0.5 and move = 6: density maps
  -> analysis-density.png (X and F at four times, slow against fast);
- models/well-mixed/bimolecular.lqa and models/bimolecular.lqa for 100 s with --observe rate(...):
  -> analysis-rate.png (the effective constants per sample against the written one); prints both.
About 40 s of cpu on this machine.
"""
from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def lqa(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "lqa", *args], check=True, cwd=ROOT)


def figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def self_assembly(out: Path, img: Path) -> None:
    run = out / "self-assembly"
    lqa("run", "models/self-assembly.lqa", "--time", "100", "--out", str(run), "--force", "--quiet")
    lqa("plot", str(run))
    for name in ("clusters", "rdf", "msd"):
        shutil.copy(run / f"{name}.png", img / f"analysis-{name}.png")
    with open(run / "compositions.csv", newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if float(r["t"]) == 100.0]
    common = Counter({r["composition"]: int(r["count"]) for r in rows}).most_common(8)
    print("self-assembly at t = 100 s, commonest complexes:", ", ".join(f"{k} x{v}" for k, v in common))
    last = list(csv.DictReader(open(run / "counts.csv", newline="", encoding="utf-8")))[-1]
    print("  ", {k: last[k] for k in ("clusters", "cluster_mean", "cluster_max", "bonds(H-T)", "bonds(T-T)",
                                      "free(H)", "free(T)", "msd(H)", "D(H)")})
    info = json.loads((run / "run.json").read_text())["observables"]["D(H)"]
    print(f"   D(H) over 50-100 s: {info['D']:.4g} +- {info['D_se']:.2g} (n = {info['bodies']})")


def feed(out: Path, img: Path) -> None:
    moves = ("0.5", "6")
    data = {}
    for m in moves:
        run = out / f"feed-move{m}"
        lqa("run", "models/autocatalytic-feed.lqa", "--time", "100", "--out", str(run), "--force", "--quiet",
            "--set", f"move={m}")
        with np.load(run / "density.npz") as d:
            data[m] = {k: d[k] for k in d.files}
        info = json.loads((run / "run.json").read_text())
        k = info["observables"]["rate(grow)"]
        print(f"feed, move {m}: counts at 100 s {info['counts']}; rate(grow) = {k['k']:.4g} +- {k['k_se']:.2g} "
              f"{k['units']}")
    times = (0, 25, 50, 100)
    fig = figure(11, 9)
    axes = fig.subplots(4, len(times))
    for row, (m, name) in enumerate((("0.5", "X"), ("0.5", "F"), ("6", "X"), ("6", "F"))):
        d = data[m]
        j = [str(x) for x in d["types"]].index(name)
        top = max(float(data[mm]["maps"][:, [str(x) for x in data[mm]["types"]].index(name)].max()) for mm in moves)
        extent = (d["x_edges"][0], d["x_edges"][-1], d["y_edges"][0], d["y_edges"][-1])
        for i, t in enumerate(times):
            k = int(np.argmin(np.abs(d["t"] - t)))
            ax = axes[row, i]
            image = ax.imshow(d["maps"][k, j], origin="lower", extent=extent, cmap="magma", vmin=0, vmax=top)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{name}, move {m}, t = {d['t'][k]:g} s", fontsize=9)
        fig.colorbar(image, ax=list(axes[row]), shrink=0.9, label=f"{name} per unit area")
    fig.suptitle("Density - Open autocatalytic feed: slow (move 0.5) against fast (move 6) motion", fontsize=12)
    fig.savefig(img / "analysis-density.png")


def rates(out: Path, img: Path) -> None:
    fig = figure(8, 4.2)
    ax = fig.subplots()
    for model, rule, label in (("models/well-mixed/bimolecular.lqa", "bind", "well mixed"),
                               ("models/bimolecular.lqa", "association", "liquid")):
        run = out / f"rate-{label.replace(' ', '-')}"
        lqa("run", model, "--time", "100", "--out", str(run), "--force", "--quiet", "--observe", f"rate({rule})")
        rows = list(csv.DictReader(open(run / "counts.csv", newline="", encoding="utf-8")))
        t = np.array([float(r["t"]) for r in rows])
        k = np.array([float(r[f"rate({rule})"]) for r in rows])
        info = json.loads((run / "run.json").read_text())["observables"][f"rate({rule})"]
        ax.plot(t, k, marker=".", lw=0.8, label=f"{label}: rate({rule}) per sample")
        ax.axhline(info["k"], ls="--", lw=1, color=ax.lines[-1].get_color(),
                   label=f"{label}: whole run {info['k']:.3g} ± {info['k_se']:.2g} {info['units']}")
        print(f"{label} {rule}: k' = {info['k']:.4g} +- {info['k_se']:.2g} {info['units']} "
              f"(per set of reactants: {info['per_set']:.4g}; {info['firings']} firings, area {info['area']:g})")
    ax.axhline(0.001 * 900, color="black", lw=1, ls=":", label="well mixed as written: 0.001 per pair x 900")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("effective rate constant (length² / s)")
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("Rate constants - A + B <-> C, well mixed and in the liquid", fontsize=12)
    fig.savefig(img / "analysis-rate.png")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/observables")
    ap.add_argument("--img", default=str(ROOT / "docs" / "img"))
    args = ap.parse_args()
    out, img = Path(args.out), Path(args.img)
    if not out.is_absolute():
        out = ROOT / out
    out.mkdir(parents=True, exist_ok=True)
    self_assembly(out, img)
    feed(out, img)
    rates(out, img)


if __name__ == "__main__":
    main()
