"""Bin counts of Galton-board runs, read from their GSD trajectories, against Binomial(9, 1/2).

    python docs/examples/galton_bins.py runs/galton-*/galton.gsd --out docs/img/galton-bins.png

Prints each run's bin counts, their mean and standard deviation (in bins), and draws the
pooled histogram over the binomial expectation.
"""
from __future__ import annotations

import argparse
import math

import gsd.hoomd
import numpy as np

BIN_WIDTH, LEFT, BINS = 1.5, -7.5, 10  # the walls of models/galton.lqa


def bins_of(path: str) -> np.ndarray:
    """Ball counts per bin in the last frame of a trajectory."""
    with gsd.hoomd.open(path) as traj:
        x = traj[-1].particles.position[:, 0]
    return np.bincount(np.floor((x - LEFT) / BIN_WIDTH).astype(int), minlength=BINS)[:BINS]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("trajectories", nargs="+")
    ap.add_argument("--out", default="galton-bins.png")
    args = ap.parse_args()
    counts = np.array([bins_of(p) for p in args.trajectories])
    k = np.arange(BINS)
    for path, c in zip(args.trajectories, counts):
        ks = np.repeat(k, c)
        print(f"{path}: {c.tolist()}  mean {ks.mean():.2f}  sd {ks.std():.2f}")
    pooled = counts.sum(axis=0)
    ks = np.repeat(k, pooled)
    print(f"pooled over {len(counts)} runs: mean {ks.mean():.2f} (binomial 4.5), sd {ks.std():.2f} (binomial 1.5)")

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    share = pooled / pooled.sum()
    ax.bar(k, share, color="#3b6fb6", alpha=0.8, label=f"balls per bin, {len(counts)} runs of 100")
    ax.plot(k, [math.comb(9, i) / 2**9 for i in k], "ko--", label="Binomial(9, 1/2)")
    ax.set_xticks(k)
    ax.set_xlabel("bin (left to right)")
    ax.set_ylabel("fraction of balls")
    ax.set_title(f"Galton board: mean {ks.mean():.2f} (4.5), sd {ks.std():.2f} (1.5)")
    ax.legend(frameon=False)
    ax.grid(alpha=0.3)
    fig.savefig(args.out, dpi=120)


if __name__ == "__main__":
    main()
