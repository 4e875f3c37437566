"""``lqa plot SWEEP_DIR``: each observable against each swept parameter, and heat maps for two.

Error bars are the standard deviation across seeds of the per-run window
means; with more than one swept parameter, each combination of the others is
its own line. With exactly two swept parameters every observable also gets a
heat map of its mean over the grid.
"""
from __future__ import annotations

import itertools
import json
import math
import warnings
from pathlib import Path

import numpy as np

from lqa.analysis.plot import fit_text, legend_below
from lqa.experiments.summary import SweepFolderError, observables, parse_summary, point_stats, read_json_object

MAX_TIMESERIES_POINTS = 8  # beyond this many points a time-series figure is a tangle: the swept figures say more
LABELS = {"enclosed_fraction": "enclosed fraction", "first_closure": "first closure (s)",
          "mean_repair_time": "mean repair time (s)", "mean_recovery_time": "mean recovery time (s)"}


def geometric(values) -> bool:
    """Whether a grid is log-spaced: three or more positive values with one ratio between neighbours
    (to 1 %), spanning more than a factor of 3.

    >>> geometric([0.1, 0.2, 0.4, 0.8]), geometric([1, 2, 3, 4]), geometric([1, 10])
    (True, False, False)
    """
    v = np.unique(np.asarray([x for x in values if x is not None], dtype=float))
    if v.size < 3 or v[0] <= 0:
        return False
    ratios = v[1:] / v[:-1]
    return bool(np.ptp(np.log(ratios)) < 0.01 * np.log(ratios).mean() and v[-1] / v[0] > 3)


def x_scale(s: dict, name: str) -> str:
    """"log" or "linear" for a swept name: the experiment's 'scale', else log where its grid is log-spaced."""
    given = (s.get("scale") or {}).get(name)
    if given in ("log", "linear"):
        return given
    return "log" if geometric([p["values"][name] for p in s["points"]]) else "linear"


def column_of(q: str) -> str | None:
    """The type (or bonds) a quantity is about: ``I_mean`` and ``peak(I)`` are about I."""
    if q.endswith("_mean"):
        return q[:-5]
    try:
        return parse_summary(q).name
    except ValueError:
        return None


def shades(color: str | None, n: int) -> list:
    """``n`` colours for the lines of one type: its own colour, then darker and lighter versions of it, so
    every line of a type reads as that type (the colour of its snapshot)."""
    from matplotlib.colors import to_rgb

    if color is None:
        cycle = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray"]
        return [cycle[i % len(cycle)] for i in range(n)]
    base = np.array(to_rgb(color))
    if n == 1:
        return [tuple(base)]
    out = []
    for k in np.linspace(-0.55, 0.55, n):  # dark to light around the type's own colour
        out.append(tuple(base * (1 + k) if k < 0 else base + (1 - base) * k))
    return out


def _set_x_scale(ax, scale: str, values: list[float]) -> None:
    """A log axis ticked at the grid's own values (a grid within one decade would otherwise get crowded
    minor labels such as 2x10^-1, 3x10^-1 that run into each other)."""
    ax.set_xscale(scale)
    if scale == "log" and len(values) <= 12:
        from matplotlib.ticker import NullFormatter

        ax.set_xticks(values, [f"{v:g}" for v in values])
        ax.xaxis.set_minor_formatter(NullFormatter())


def file_part(q: str) -> str:
    """A quantity as part of a file name, without a shell's special characters.

    >>> file_part("enclosed_fraction"), file_part("peak(I)"), file_part("time_to(I>=50)")
    ('enclosed_fraction', 'peak_I', 'time_to_I_ge_50')
    """
    import re

    for op, word in ((">=", "_ge_"), ("<=", "_le_"), (">", "_gt_"), ("<", "_lt_")):
        q = q.replace(op, word)
    return re.sub(r"[^\w.-]+", "_", q).strip("_").replace("__", "_")


def wrap(text: str, width: int) -> str:
    """A title or label in lines of at most ``width`` characters, so none is cut at the figure's edge."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False)) or text


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _quantities(s: dict) -> list[str]:
    if s.get("summary"):  # the time-course summaries asked for are what the figures are about
        return list(s["summary"])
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


def _label(q: str, unit: str = "s") -> str:
    if q in LABELS:
        return LABELS[q].replace("(s)", f"({unit})")
    if q.endswith("_mean"):
        return q[:-5] + " (mean count)"
    try:
        return parse_summary(q).label(unit)
    except ValueError:
        return q


def plot_sweep(folder: Path | str, fmt: str = "png") -> list[Path]:
    """Write the sweep's figures into its folder; returns their paths."""
    d = Path(folder)
    s = point_stats(d)
    swept, quantities = s["swept"], _quantities(s)
    out: list[Path] = []
    if len(s["points"]) <= MAX_TIMESERIES_POINTS:
        out += _timeseries(d, s, fmt)
    out += _recovery(d, s, fmt)
    if not swept or not quantities:
        return out
    cols = 2 if len(quantities) == 4 else min(3, len(quantities))  # four panels as 2 x 2, not 3 + 1
    rows = math.ceil(len(quantities) / cols)
    unit, colors = s.get("time_unit", "s"), s.get("colors") or {}
    for name in swept:
        others = [n for n in swept if n != name]
        fig = _figure(4.2 * cols, 3.2 * rows + 0.5)
        groups = sorted({tuple(p["values"][o] for o in others) for p in s["points"]})
        for k, q in enumerate(quantities):
            ax = fig.add_subplot(rows, cols, k + 1)
            for g, color in zip(groups, shades(colors.get(column_of(q)), len(groups))):
                pts = sorted((p for p in s["points"] if tuple(p["values"][o] for o in others) == g),
                             key=lambda p: p["values"][name])
                x = [p["values"][name] for p in pts]
                y = [p["stats"][q]["mean"] if p["stats"][q]["mean"] is not None else np.nan for p in pts]
                e = [p["stats"][q]["sd"] if p["stats"][q]["sd"] is not None else np.nan for p in pts]
                label = ", ".join(f"{o} = {v:g}" for o, v in zip(others, g)) or None
                ax.errorbar(x, y, yerr=e, marker="o", ms=4, capsize=3, lw=1.2, label=label, color=color)
                for p, xv, yv in zip(pts, x, y):  # a level some seeds never reached: how many did
                    n = p["stats"][q]["n"]
                    if np.isfinite(yv) and 0 < n < p["seeds"]:
                        ax.annotate(f"{n} of {p['seeds']} seeds", (xv, yv), xytext=(6, -3), textcoords="offset points", va="top",
                                    fontsize=7, color="0.3")
            ax.set_xlabel(wrap(name, 40))
            ax.set_ylabel(wrap(_label(q, unit).replace("$", r"\$"), 30))
            ax.grid(alpha=0.3)
            _set_x_scale(ax, x_scale(s, name), sorted({p["values"][name] for p in s["points"]}))
            if len(groups) > 1:  # in every panel: each is drawn in shades of its own type's colour
                ax.legend(fontsize=7, framealpha=0.8)
        n_seeds = max((p["seeds"] for p in s["points"]), default=0)
        fig.suptitle(wrap(f"{s.get('title') or d.name}: against {name} (mean ± sd over {n_seeds} "
                          f"seed{'s' if n_seeds != 1 else ''}, window "
                          f"{s['window'][0]:g}-{s['window'][1]:g} {unit})", int(30 * cols)).replace("$", r"\$"))
        path = d / f"sweep-{name}.{fmt}"
        fit_text(fig)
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
        fig.colorbar(im, ax=ax, label=wrap(_label(q, s.get("time_unit", "s")), 30))
        ax.set_title(wrap(f"{s.get('title') or d.name}: {_label(q, s.get('time_unit', 's'))} (mean over seeds)",
                          int(12 * (1.2 * len(xs) + 2.6))).replace("$", r"\$"), fontsize=10)
        path = d / f"heatmap-{file_part(q)}.{fmt}"
        fit_text(fig)
        fig.savefig(path, format=fmt, dpi=110)
        out.append(path)
    return out


def _runs_of(d: Path, p: dict) -> list[Path]:
    return [d / r["run"] for r in p["runs"] if (d / r["run"] / "counts.csv").is_file()]


def _timeseries(d: Path, s: dict, fmt: str) -> list[Path]:
    """Each observable against time: per point the mean over its seeds, shaded ± sd, events marked."""
    from lqa.runtime.counts import read_counts
    from lqa.experiments.summary import SweepFolderError
    from lqa.analysis.plot import mark_events

    def _read_counts(path: Path) -> dict:
        try:
            return read_counts(path)
        except (OSError, ValueError) as err:  # read_counts names the file
            raise SweepFolderError(str(err) if str(path) in str(err) else f"{path}: {err}") from None

    series = [n for n in observables(s["types"])] + ["enclosed"]
    data = []
    for p in s["points"]:
        runs = [_read_counts(f / "counts.csv") for f in _runs_of(d, p)]
        if not runs:
            continue
        n = min(len(r["t"]) for r in runs)
        data.append((p, runs[0]["t"][:n], {k: np.array([r[k][:n] for r in runs if k in r]) for k in series}))
    if not data:
        return []
    shown = [k for k in series if any(v[k].size and np.nanmax(v[k]) != np.nanmin(v[k]) for _, _, v in data)]
    if not shown:
        return []
    cols = min(2, len(shown))
    rows = math.ceil(len(shown) / cols)
    fig = _figure(6.0 * cols, 2.8 * rows + 0.5)
    unit, colors = s.get("time_unit", "s"), s.get("colors") or {}
    for k, name in enumerate(shown):
        ax = fig.add_subplot(rows, cols, k + 1)
        for (p, t, v), color in zip(data, shades(colors.get(name), len(data))):
            with warnings.catch_warnings():  # a time no seed (or one seed) reached: a gap, not a warning
                warnings.simplefilter("ignore", RuntimeWarning)
                m = np.nanmean(v[name], axis=0)
                sd = np.nanstd(v[name], axis=0, ddof=1) if v[name].shape[0] > 1 else np.zeros_like(m)
            label = ", ".join(f"{n} = {x:g}" for n, x in p["values"].items()) or f"{v[name].shape[0]} seeds"
            line, = ax.plot(t, m, lw=1.2, label=label, color=color)
            ax.fill_between(t, m - sd, m + sd, color=line.get_color(), alpha=0.18, lw=0)
        ax.set_xlabel(f"time ({unit})")
        ax.set_ylabel("enclosed catalysts" if name == "enclosed" else f"{name} (count)")
        ax.grid(alpha=0.3)
        if k == 0 or (len(data) > 1 and colors.get(name)):  # shades of each panel's own colour: its own key
            ax.legend(fontsize=7, framealpha=0.8)
    first = _runs_of(d, data[0][0])
    if first:
        mark_events(fig, first[0], unit)  # every run of a sweep has the same events
    n_seeds = max(p["seeds"] for p, _, _ in data)
    fig.suptitle(wrap(f"{s.get('title') or d.name}: mean over up to {n_seeds} seeds, shaded ± sd",
                      int(60 * cols)).replace("$", r"\$"))
    path = d / f"timeseries.{fmt}"
    fit_text(fig)
    fig.savefig(path, format=fmt, dpi=110)
    return [path]


def _recovery_record(r) -> bool:
    """A damage event's record in run.json, as lqa writes it: a time, booleans, a time or null."""
    def number(x) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

    return (isinstance(r, dict) and number(r.get("t")) and isinstance(r.get("broken"), bool)
            and isinstance(r.get("enclosed_before"), bool)
            and (r.get("recovery_time") is None or number(r.get("recovery_time"))))


def _recovery(d: Path, s: dict, fmt: str) -> list[Path]:
    """Recovery after damage events: for each run, the time until the catalyst was enclosed again."""
    points = []
    for p in s["points"]:
        for f in _runs_of(d, p):
            info = read_json_object(f / "run.json")
            for r in info.get("recovery") or []:
                if not _recovery_record(r):
                    raise SweepFolderError(f"{f / 'run.json'}: 'recovery' holds {json.dumps(r)[:60]}, not the "
                                           f"record of a damage event that lqa writes")
                points.append((r["t"], r, info.get("seed"), p["values"]))
    if not points:
        return []
    fig = _figure(7.5, 4.0)
    ax = fig.add_subplot()
    broke = [(t, r["recovery_time"]) for t, r, _, _ in points if r["broken"] and r["recovery_time"] is not None]
    never = [t for t, r, _, _ in points if r["broken"] and r["recovery_time"] is None]
    held = [t for t, r, _, _ in points if r["enclosed_before"] and not r["broken"]]
    open_before = sum(1 for _, r, _, _ in points if not r["enclosed_before"])
    rng = np.random.default_rng(0)  # a little sideways jitter so equal times do not hide each other
    if broke:
        x, y = np.array(broke).T
        ax.plot(x + rng.uniform(-1.5, 1.5, x.size), y, "o", color="tab:blue", ms=5, alpha=0.8,
                label=f"broken and mended ({len(broke)}): mean {np.mean(y):.3g} s")
    top = max([y for _, y in broke] + [10.0]) * 1.1
    if never:
        ax.plot(np.array(never) + rng.uniform(-1.5, 1.5, len(never)), [top] * len(never), "x", color="tab:red",
                ms=7, label=f"broken, not mended by the end ({len(never)})")
    if held:
        ax.plot(held, [0] * len(held), "s", color="tab:green", ms=5, label=f"held ({len(held)})")
    unit = s.get("time_unit", "s")
    ax.set_xlabel(f"time of the damage event ({unit})")
    ax.set_ylabel(f"time until enclosed again ({unit})")
    ax.set_ylim(-2, top * 1.08)
    ax.grid(alpha=0.3)
    if broke or never or held:
        legend_below(ax, fontsize=8, ncol=3)
    else:
        ax.text(0.5, 0.5, "the catalyst was not enclosed at any damage event", transform=ax.transAxes,
                ha="center", va="center", color="0.4")
    ax.set_title(wrap(f"{s.get('title') or d.name}: recovery after damage ({len(points)} events, {open_before} when "
                      f"the catalyst was not enclosed)", 90).replace("$", r"\$"), fontsize=10)
    path = d / f"recovery.{fmt}"
    fit_text(fig)
    fig.savefig(path, format=fmt, dpi=110)
    return [path]
