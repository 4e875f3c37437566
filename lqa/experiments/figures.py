"""``lqa plot SWEEP_DIR``: each observable against each swept parameter, and heat maps for two.

Error bars are the standard deviation across seeds of the per-run window
means; with more than one swept parameter, each combination of the others is
its own line. With exactly two swept parameters every observable also gets a
heat map of its mean over the grid.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from lqa.experiments.summary import observables, point_stats

LABELS = {"enclosed_fraction": "enclosed fraction", "first_closure": "first closure (s)",
          "mean_repair_time": "mean repair time (s)", "mean_recovery_time": "mean recovery time (s)"}


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _quantities(s: dict) -> list[str]:
    qs = [f"{n}_mean" for n in observables(s["types"])] + list(LABELS)
    # a quantity no run has (no closure in this model, no damage events), or one that is the same
    # everywhere (the one catalyst), would only be an empty or flat panel
    keep = []
    for q in qs:
        means = [p["stats"][q]["mean"] for p in s["points"] if p["stats"][q]["mean"] is not None]
        sds = [p["stats"][q]["sd"] or 0.0 for p in s["points"] if p["stats"][q]["mean"] is not None]
        if means and (max(means) > min(means) or max(sds) > 0 or q == "enclosed_fraction"):
            keep.append(q)
    return keep


def _label(q: str) -> str:
    return LABELS.get(q, q[:-5] + " (mean count)" if q.endswith("_mean") else q)


def plot_sweep(folder: Path | str, fmt: str = "png") -> list[Path]:
    """Write the sweep's figures into its folder; returns their paths."""
    d = Path(folder)
    s = point_stats(d)
    swept, quantities = s["swept"], _quantities(s)
    out: list[Path] = []
    if not swept or not quantities:
        return out
    cols = min(3, len(quantities))
    rows = math.ceil(len(quantities) / cols)
    for name in swept:
        others = [n for n in swept if n != name]
        fig = _figure(4.2 * cols, 3.2 * rows)
        groups = sorted({tuple(p["values"][o] for o in others) for p in s["points"]})
        for k, q in enumerate(quantities):
            ax = fig.add_subplot(rows, cols, k + 1)
            for g in groups:
                pts = sorted((p for p in s["points"] if tuple(p["values"][o] for o in others) == g),
                             key=lambda p: p["values"][name])
                x = [p["values"][name] for p in pts]
                y = [p["stats"][q]["mean"] if p["stats"][q]["mean"] is not None else np.nan for p in pts]
                e = [p["stats"][q]["sd"] if p["stats"][q]["sd"] is not None else np.nan for p in pts]
                label = ", ".join(f"{o} = {v:g}" for o, v in zip(others, g)) or None
                ax.errorbar(x, y, yerr=e, marker="o", ms=4, capsize=3, lw=1.2, label=label)
            ax.set_xlabel(name)
            ax.set_ylabel(_label(q))
            ax.grid(alpha=0.3)
            if len(set(p["values"][name] for p in s["points"])) > 2 and min(p["values"][name] for p in s["points"]) > 0:
                vals = sorted(set(p["values"][name] for p in s["points"]))
                if vals[-1] / vals[0] > 20:
                    ax.set_xscale("log")
            if k == 0 and len(groups) > 1:
                ax.legend(fontsize=7, framealpha=0.8)
        n_seeds = max((p["seeds"] for p in s["points"]), default=0)
        fig.suptitle(f"{d.name}: against {name} (mean ± sd over {n_seeds} seeds, window "
                     f"{s['window'][0]:g}-{s['window'][1]:g} s)".replace("$", r"\$"))
        path = d / f"sweep-{name}.{fmt}"
        fig.savefig(path, format=fmt, dpi=110)
        out.append(path)
    if len(swept) == 2:
        out += _heat_maps(d, s, quantities, fmt)
    return out


def _heat_maps(d: Path, s: dict, quantities: list[str], fmt: str) -> list[Path]:
    a, b = s["swept"]
    xs = sorted({p["values"][a] for p in s["points"]})
    ys = sorted({p["values"][b] for p in s["points"]})
    out = []
    for q in quantities:
        grid = np.full((len(ys), len(xs)), np.nan)
        sds = np.full_like(grid, np.nan)
        for p in s["points"]:
            i, j = ys.index(p["values"][b]), xs.index(p["values"][a])
            st = p["stats"][q]
            if st["mean"] is not None:
                grid[i, j], sds[i, j] = st["mean"], st["sd"] if st["sd"] is not None else np.nan
        fig = _figure(1.2 * len(xs) + 2.6, 0.8 * len(ys) + 1.8)
        ax = fig.add_subplot()
        import matplotlib

        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.92")  # grey: a point with no completed run yet
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap,
                       vmin=0 if q == "enclosed_fraction" else None, vmax=1 if q == "enclosed_fraction" else None)
        for i, j in itertools.product(range(len(ys)), range(len(xs))):
            if not np.isfinite(grid[i, j]):
                ax.text(j, i, "no run", ha="center", va="center", fontsize=7, color="0.45")
            else:
                lo, hi = im.get_clim()
                dark = (grid[i, j] - lo) / ((hi - lo) or 1) < 0.55
                ax.text(j, i, f"{grid[i, j]:.3g}\n±{sds[i, j]:.2g}", ha="center", va="center", fontsize=7,
                        color="white" if dark else "black")
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        fig.colorbar(im, ax=ax, label=_label(q))
        ax.set_title(f"{_label(q)} (mean over seeds)".replace("$", r"\$"), fontsize=10)
        path = d / f"heatmap-{q}.{fmt}"
        fig.savefig(path, format=fmt, dpi=110)
        out.append(path)
    return out
