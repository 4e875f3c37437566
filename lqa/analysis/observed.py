"""Figures of the asked observables in a run folder (``observe { ... }``): clusters, density, g(r), MSD.

:func:`plot_observed` draws what the folder holds and returns the paths:

- ``clusters.png`` from clusters.csv and counts.csv: the share of bodies in complexes of each size
  class over time, and the mean and largest complex;
- ``density.png`` from density.npz: heat maps of each observed type at four times, one colour scale
  per type, and ``density.gif``, a movie of the maps, a frame per sample;
- ``rdf.png`` from rdf.csv: g(r) of each pair, with the ideal gas's 1;
- ``msd.png`` from counts.csv and run.json: each msd(A) against time with the fitted 2 d D t + c.

matplotlib is imported inside the functions and drawn on an Agg canvas, as in :mod:`lqa.analysis.plot`.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from lqa.runtime.counts import read_counts

SIZE_CLASSES = ((1, 1), (2, 2), (3, 4), (5, 8), (9, 16), (17, 32), (33, 10**9))


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _meta(d: Path) -> dict:
    try:
        return json.loads((d / "run.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def _title(meta: dict, what: str) -> str:
    title = meta.get("title") or ""
    return (f"{what} - {title}" if title else what).replace("$", r"\$")


def plot_observed(dir: Path | str, fmt: str = "png") -> list[Path]:
    """Every figure of the asked observables that the folder has the tables for."""
    d = Path(dir)
    meta = _meta(d)
    out = []
    if (d / "clusters.csv").is_file():
        out.append(plot_clusters(d, d / f"clusters.{fmt}", meta))
    if (d / "density.npz").is_file():
        out.append(plot_density(d / "density.npz", d / f"density.{fmt}", meta))
        out.append(density_movie(d / "density.npz", d / "density.gif"))
    if (d / "rdf.csv").is_file():
        out.append(plot_rdf(d / "rdf.csv", d / f"rdf.{fmt}", meta))
    cols = read_counts(d / "counts.csv") if (d / "counts.csv").is_file() else {}
    if any(c.startswith("msd(") for c in cols):
        out.append(plot_msd(cols, d / f"msd.{fmt}", meta))
    return out


def size_shares(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """From clusters.csv rows: the sample times and, per size class, the share of bodies in such complexes.

    >>> t, share = size_shares([{"t": "0", "size": "1", "count": "4"}, {"t": "1", "size": "1", "count": "2"},
    ...                         {"t": "1", "size": "2", "count": "1"}])
    >>> t.tolist(), share[:2].tolist()
    ([0.0, 1.0], [[1.0, 0.5], [0.0, 0.5]])
    """
    times = sorted({float(r["t"]) for r in rows})
    at = {t: j for j, t in enumerate(times)}
    bodies = np.zeros((len(SIZE_CLASSES), len(times)))
    for r in rows:
        size, count = int(r["size"]), int(r["count"])
        k = next(i for i, (lo, hi) in enumerate(SIZE_CLASSES) if lo <= size <= hi)
        bodies[k, at[float(r["t"])]] += size * count
    total = bodies.sum(axis=0)
    return np.array(times), np.divide(bodies, total, out=np.zeros_like(bodies), where=total > 0)


def plot_clusters(d: Path, path: Path, meta: dict) -> Path:
    with open(d / "clusters.csv", newline="", encoding="utf-8") as f:
        t, share = size_shares(list(csv.DictReader(f)))
    cols = read_counts(d / "counts.csv")
    unit = meta.get("time_unit") or "s"
    fig = _figure(9, 6.5)
    top, bottom = fig.subplots(2, 1, sharex=True)
    labels = [f"{lo}" if lo == hi else (f"{lo}-{hi}" if hi < 10**9 else f"> {lo - 1}") for lo, hi in SIZE_CLASSES]
    colours = [getattr(__import__("matplotlib").cm, "viridis")(x) for x in np.linspace(0.05, 0.95, len(labels))]
    keep = share.max(axis=1) > 0
    top.stackplot(t, share[keep], labels=[f"size {x}" for x, k in zip(labels, keep) if k],
                  colors=[c for c, k in zip(colours, keep) if k])
    top.set_ylim(0, 1)
    top.set_ylabel("share of bodies")
    top.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8, title="in complexes of")
    top.set_title(_title(meta, "Bonded complexes"), fontsize=12)
    for name, style in (("cluster_mean", "-"), ("cluster_max", "--")):
        if name in cols:
            bottom.plot(cols["t"], cols[name], style, color="black", label=name.replace("_", " ") + " size")
    if "clusters" in cols:
        twin = bottom.twinx()
        twin.plot(cols["t"], cols["clusters"], color="tab:orange", label="complexes of 2 or more")
        twin.set_ylabel("complexes of 2 or more", color="tab:orange")
    bottom.set_ylabel("bodies in a complex (2 or more)")
    bottom.set_xlabel(f"time ({unit})")
    bottom.legend(loc="upper left", fontsize=8)
    fig.savefig(path)
    return path


def _load(npz: Path) -> dict:
    with np.load(npz) as data:
        return {k: data[k] for k in data.files}


def plot_density(npz: Path, path: Path, meta: dict, times: int = 4) -> Path:
    """Heat maps of each type's density at ``times`` sample times (first to last), a colour scale per type."""
    data = _load(npz)
    t, maps, types = data["t"], data["maps"], [str(x) for x in data["types"]]
    unit = str(data.get("time_unit", "s"))
    picks = np.unique(np.linspace(0, len(t) - 1, min(times, len(t))).round().astype(int))
    extent = (data["x_edges"][0], data["x_edges"][-1], data["y_edges"][0], data["y_edges"][-1])
    fig = _figure(2.6 * len(picks) + 1.2, 2.5 * len(types) + 0.8)
    axes = np.atleast_2d(fig.subplots(len(types), len(picks), squeeze=False))
    for j, name in enumerate(types):
        top = float(maps[:, j].max()) or 1.0
        for i, k in enumerate(picks):
            ax = axes[j, i]
            image = ax.imshow(maps[k, j], origin="lower", extent=extent, cmap="magma", vmin=0, vmax=top)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{name}, t = {t[k]:g} {unit}", fontsize=9)
        fig.colorbar(image, ax=list(axes[j]), shrink=0.9, label=f"{name} per unit area")
    fig.suptitle(_title(meta, "Density"), fontsize=12)
    fig.savefig(path)
    return path


def density_movie(npz: Path, path: Path, pixels: int = 480, ms: int = 120) -> Path:
    """A GIF of the density maps, the observed types side by side, a frame per sample (magma, scaled per type)."""
    from matplotlib import colormaps
    from PIL import Image

    data = _load(npz)
    maps = data["maps"]  # (samples, types, ny, nx)
    cmap = colormaps["magma"]
    top = np.maximum(maps.max(axis=(0, 2, 3)), 1e-12)[None, :, None, None]
    rgb = (cmap(maps / top)[..., :3] * 255).astype(np.uint8)  # (samples, types, ny, nx, 3)
    ny, nx = maps.shape[2:]
    scale = max(1, pixels // max(nx * maps.shape[1], 1))
    frames = []
    for s in range(maps.shape[0]):
        row = np.concatenate([np.pad(rgb[s, j][::-1], ((0, 0), (0, 1), (0, 0)), constant_values=255)
                              for j in range(maps.shape[1])], axis=1)  # north up; a white line between types
        frames.append(Image.fromarray(np.kron(row, np.ones((scale, scale, 1), dtype=np.uint8))))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=ms, loop=0)
    return path


def plot_rdf(csv_path: Path, path: Path, meta: dict) -> Path:
    with open(csv_path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array([[float(x) for x in r] for r in rows[1:]])
    fig = _figure(7, 4.2)
    ax = fig.subplots()
    for j, name in enumerate(header[1:], start=1):
        ax.plot(body[:, 0], body[:, j], label=name)
    ax.axhline(1.0, color="grey", lw=1, ls=":", label="ideal gas")
    ax.set_xlabel("r (length)")
    ax.set_ylabel("g(r)")
    ax.legend(fontsize=8)
    ax.set_title(_title(meta, "Pair correlation"), fontsize=12)
    fig.savefig(path)
    return path


def plot_msd(cols: dict, path: Path, meta: dict) -> Path:
    unit = meta.get("time_unit") or "s"
    fits = meta.get("observables") or {}
    fig = _figure(7, 4.2)
    ax = fig.subplots()
    t = cols["t"]
    colors = {e.get("name"): e.get("color") for e in meta.get("types") or [] if isinstance(e, dict)}
    for name in [c for c in cols if c.startswith("msd(")]:
        # each type in the colour its snapshots draw it in (run.json's types, lqa.drawing.colors)
        line, = ax.plot(t, cols[name], label=name, color=colors.get(name[4:-1]))
        fit = fits.get(name) or fits.get("D" + name[3:]) or {}
        d = fit.get("D")
        if isinstance(d, (int, float)):
            dims = 2
            late = t >= t[-1] / 2
            c = float(np.nanmean(cols[name][late] - 2 * dims * d * t[late]))
            ax.plot(t[late], 2 * dims * d * t[late] + c, ls="--", color=line.get_color(),
                    label=f"2 d D t + c, D = {d:.3g} ± {fit.get('D_se') or float('nan'):.2g}")
    ax.set_xlabel(f"time ({unit})")
    ax.set_ylabel("mean-square displacement (length²)")
    ax.legend(fontsize=8)
    ax.set_title(_title(meta, "Mean-square displacement"), fontsize=12)
    fig.savefig(path)
    return path
