"""Figures from a run folder: counts, rates, reactions for any model; the paper's phase and closure figures.

Every figure is titled with the model's title. The counts and rates figures
draw every type (or a chosen list) and the bonds; ``reactions`` draws each
rule's cumulative firings. The paper's figures that need roles (the -2 dL
overlay, the phase plot of substrate against bonds) are drawn only when a
substrate and a link are known: implied by the model's structure, or given.

matplotlib is imported inside the functions, and figures are drawn on an Agg
canvas without pyplot, so ``import lqa.analysis.plot`` stays cheap and never touches a
user's interactive backend.

>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> rows = "".join(f"{t},{700 - 2 * t},{t},1,{t // 2},0\\n" for t in range(30))
>>> _ = (d / "counts.csv").write_text("t,S,L,K,bonds,ke\\n" + rows)
>>> [p.name for p in plot_run(d)]
['counts.png', 'rates.png', 'phase.png']
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lqa.analysis.stats import STOPPED, Run, conservation, default_window, load_run, moving_rate, stop_reason

__all__ = ["plot_run", "plot_counts", "plot_rates", "plot_phase", "plot_closure", "plot_reactions", "phase_field"]

_COLOURS = {"substrate": "tab:blue", "link": "tab:orange", "bonds": "tab:green",
            "rings": "tab:purple", "enclosed": "tab:red"}


def _figure(width: float = 8.0, height: float = 4.5) -> Any:
    """A Figure bound to an Agg canvas: no pyplot, no global backend state."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


MAX_EVENT_LABELS = 8  # beyond this many event times, the key names how many, not each


def read_events(folder: Path) -> dict[float, list[str]]:
    """events.csv as {time: [what happened, ...]}, the events of one time together (a damaged row skipped)."""
    import csv

    path = Path(folder) / "events.csv"
    if not path.is_file():
        return {}
    with open(path, newline="", encoding="utf-8", errors="replace") as f:  # marks only: a damaged row is skipped
        rows = list(csv.DictReader(line.replace("\0", "") for line in f))
    times: dict[float, list[str]] = {}
    for r in rows:
        try:
            times.setdefault(float(r["t"]), []).append(r["event"].split(":", 1)[-1].strip())
        except (KeyError, ValueError, AttributeError, TypeError):  # a cell missing or cut short
            continue
    return dict(sorted(times.items()))


def wrap(text: str, width: int) -> str:
    """``text`` in lines of at most ``width`` characters (a long word stays whole), so no title or label
    runs off a figure of any size."""
    import textwrap

    width = max(width, 12)
    lines = textwrap.wrap(text, width, break_on_hyphens=False)
    # Balanced: the narrowest width that needs no more lines, so a title never ends in a lone word.
    while len(lines) > 1 and width > 12:
        narrower = textwrap.wrap(text, width - 1, break_on_hyphens=False)
        if len(narrower) > len(lines):
            break
        width, lines = width - 1, narrower
    return "\n".join(lines) or text


def _chars(fig: Any, fontsize: float = 10.0, share: float = 1.0) -> int:
    """About how many characters of ``fontsize`` points fit across ``share`` of the figure's width."""
    return int(fig.get_figwidth() * share * 72 / (0.62 * fontsize))


def mark_events(fig: Any, folder: Path, unit: str = "s") -> None:
    """The run's perturbations (events.csv) on every time axis: one dotted line and one numbered marker
    per time, however many events share it, and a key under the figure that lists each time with all
    its events, wrapped to the figure's width (none is cut)."""
    from matplotlib.lines import Line2D

    times = read_events(folder)
    axes = [ax for ax in fig.axes if ax.get_xlabel().startswith("time")]
    if not times or not axes:
        return
    numbered = len(times) <= MAX_EVENT_LABELS
    for ax in axes:
        for i, t in enumerate(times):
            ax.axvline(t, color="0.3", ls=":", lw=1.0, zorder=0.5)
            if numbered:
                # inside the top of the axes: above it the number would run into the title
                ax.annotate(str(i + 1), (t, 1.0), xycoords=ax.get_xaxis_transform(), xytext=(2, -2),
                            textcoords="offset points", ha="left", va="top", fontsize=7, color="0.2",
                            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 0.5})
    width = _chars(fig, 8, 0.9)
    if numbered:
        labels = [wrap(f"{i + 1}: t = {t:g} {unit}: " + "; ".join(what), width).replace("$", r"\$")
                  for i, (t, what) in enumerate(times.items())]
    else:
        labels = [f"{sum(len(w) for w in times.values())} events at {len(times)} times (events.csv)"]
    handles = [Line2D([], [], color="0.3", ls=":", lw=1.0) for _ in labels]
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, frameon=False, ncol=1,
               title="events", title_fontsize=8, alignment="left")


def legend_below(ax: Any, **kw: Any) -> Any:
    """A legend under the axes, below its tick labels and x label (:func:`_place_below` keeps it there
    whatever the figure's size and fonts: a fixed offset would run into the label of a short axes)."""
    legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False, **kw)
    legend._lqa_below = True
    return legend


def _place_below(fig: Any) -> bool:
    """Anchor each :func:`legend_below` legend just under its axes' x axis as now laid out; whether one moved."""
    renderer = fig.canvas.get_renderer()
    moved = False
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None or not getattr(legend, "_lqa_below", False) or ax.bbox.height <= 0:
            continue
        bottom = ax.xaxis.get_tightbbox(renderer)
        y = (bottom.y0 - ax.bbox.y0) / ax.bbox.height - 0.01 if bottom is not None else -0.13
        old = legend.get_bbox_to_anchor().transformed(ax.transAxes.inverted()).y0
        if abs(old - y) > 1e-3:
            legend.set_bbox_to_anchor((0.5, y), transform=ax.transAxes)
            moved = True
    return moved


def _draw(fig: Any) -> bool:
    """Draw the figure (the constrained layout is made at drawing time); False if the layout could not be
    made because the text leaves the axes no room (matplotlib's "axes sizes collapsed" warning, which
    fit_text mends by shrinking the text, so it is not passed on)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fig.draw_without_rendering()  # the layout and every text's extent, no pixels
    collapsed = False
    for w in caught:
        if "constrained_layout not applied" in str(w.message):
            collapsed = True
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return not collapsed


def overflow(fig: Any) -> list[str]:
    """What the figure draws outside itself (each axes' tight box: its labels, ticks, title and legend;
    the suptitle and the figure's legends), as short descriptions; empty when everything fits. Legends
    under an axes are first moved under its x axis as laid out."""
    laid_out = _draw(fig)
    if _place_below(fig):  # a legend moved under its x axis: the layout makes room for it anew
        laid_out = _draw(fig)
    if not laid_out:
        return ["the layout (no room left for the axes)"]
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    parts = [(f"axes {ax.get_title()[:30]!r}", ax.get_tightbbox(renderer)) for ax in fig.axes]
    parts += [("suptitle", fig._suptitle.get_window_extent(renderer))] if fig._suptitle is not None else []
    parts += [("legend", lg.get_window_extent(renderer)) for lg in fig.legends]
    return [what for what, e in parts if e is not None and (e.x0 < box.x0 - 1 or e.x1 > box.x1 + 1
                                                            or e.y0 < box.y0 - 1 or e.y1 > box.y1 + 1)]


def fit_text(fig: Any, smallest: float = 0.45) -> None:
    """Shrink every text of a figure, a step at a time, until nothing it draws leaves it: titles and
    labels are wrapped to its width already, but a small figure can still be too short for them."""
    from matplotlib.text import Text

    scale = 1.0
    while overflow(fig) and scale * 0.85 >= smallest:
        scale *= 0.85
        for t in fig.findobj(Text):
            t.set_fontsize(t.get_fontsize() * 0.85)
        for ax in fig.axes:  # tick labels are made anew at each drawing, from the axis' own size
            for axis in (ax.xaxis, ax.yaxis):
                size = axis.get_majorticklabels()[0].get_fontsize() if axis.get_majorticklabels() else None
                if size:
                    axis.set_tick_params(which="both", labelsize=size)


def _save(fig: Any, path: Path, unit: str = "s") -> Path:
    fmt = path.suffix.lstrip(".")
    mark_events(fig, Path(path).parent, unit)
    fit_text(fig)
    fig.savefig(path, format=fmt, dpi=120)
    return path


def _label(run: Run, name: str) -> str:
    """``substrate (S)``: the type's label or role, with its column name."""
    label = ""
    for entry in run.meta.get("types", []) if isinstance(run.meta.get("types"), list) else []:
        if isinstance(entry, dict) and entry.get("name") == name:
            label = str(entry.get("label") or "")
    role = run.roles.get(name, "")
    word = label or (role if role and role != "other" else "")
    text = f"{word} ({name})" if word and word != name else name
    return text.replace("$", r"\$")  # a stray "$" would start mathtext


def _title(run: Run, what: str) -> str:
    seed = run.meta.get("seed")
    tail = f"{run.title}, seed {seed}" if isinstance(seed, int) else run.title
    status = run.meta.get("status")
    if status in STOPPED:  # a run cut short says so on its figures, not only in run.json
        tail += f" (stopped: {status} at t = {run.t[-1]:g} {run.time_unit})" if len(run.t) else f" (stopped: {status})"
    return f"{what} - {tail}".replace("$", r"\$")


def _ncol(fig: Any, labels: list[str], fontsize: float, most: int) -> int:
    """Columns for a legend under the axes: as many as fit across the figure (a legend is never shrunk
    by the layout, so one too wide would run off a small figure), at most ``most``."""
    if not labels:
        return 1
    entry = max(len(x) for x in labels) + 6  # the handle and the gap between columns, in characters
    return max(1, min(most, len(labels), _chars(fig, fontsize, 0.95) // entry))


def _set_title(ax: Any, text: str, fontsize: float = 12.0) -> None:
    """An axes title wrapped to the figure's width, so a long model title is never cut."""
    ax.set_title(wrap(text, _chars(ax.figure, fontsize, 0.95)), fontsize=fontsize)


def _unit(run) -> str:
    """The run's time unit: ``s``, or ``steps`` for an engine that counts steps (run.json ``time_unit``)."""
    unit = run.meta.get("time_unit")
    return unit if isinstance(unit, str) and unit else "s"


def _time_label(run: Run) -> str:
    """``time (s)``, or ``time (steps)`` for an engine that counts steps (run.json ``time_unit``)."""
    unit = run.meta.get("time_unit")
    return f"time ({unit})" if isinstance(unit, str) and unit else "time (s)"


def _series(run: Run, types: list[str] | None) -> list[str]:
    """The type columns to draw (all, or the chosen ones in that order), then bonds if any were made."""
    names = list(run.types) if types is None else [n for n in types if n in run.columns]
    if "bonds" in run.columns and np.nanmax(np.r_[run.columns["bonds"], 0]) > 0:
        names.append("bonds")
    return names


def _colour(run: Run, name: str) -> str:
    """A type in its snapshot colour; bonds in the snapshot's bond blue; else the paper's roles' colours
    and the tab10 cycle in column order (a run with no colours recorded)."""
    colours = run.colors
    if name == "bonds":
        from lqa.drawing.colors import BOND_COLOR, _hex

        return _hex(BOND_COLOR)
    if name in colours:
        return colours[name]
    role = run.roles.get(name)
    if role in ("substrate", "link"):
        return _COLOURS[role]
    cycle = ["tab:red", "tab:cyan", "tab:brown", "tab:pink", "tab:olive", "tab:gray", "tab:purple", "k"]
    others = [n for n in run.types if run.roles.get(n) not in ("substrate", "link")]
    return cycle[others.index(name) % len(cycle)] if name in others else "k"


def _split_by_scale(run: Run, names: list[str]) -> tuple[list[str], list[str]]:
    """Series for the left axis (the large ones) and the right axis (those under 1/8 of the largest)."""
    peaks = {n: float(np.nanmax(np.r_[np.abs(run.columns[n]), 0])) for n in names}
    top = max(peaks.values(), default=0.0)
    left = [n for n in names if peaks[n] >= top / 8]
    right = [n for n in names if n not in left]
    return left, right


def _no_data(ax: Any, text: str) -> None:
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.4")


def plot_counts(run: Run, path: Path, types: list[str] | None = None) -> Path:
    """Counts of every type (or ``types``) and bonds against time.

    Series smaller than an eighth of the largest go on a right-hand axis, so a
    700-strong substrate does not flatten a few dozen links (the paper's figure 3).
    """
    fig = _figure()
    ax = fig.add_subplot()
    t = run.t
    names = _series(run, types)
    left, right = _split_by_scale(run, names)
    handles = []
    marker = "." if len(t) < 20 else None
    for axis, group in ((ax, left), (ax.twinx() if right else None, right)):
        if axis is None:
            continue
        for name in group:
            handles += axis.plot(t, run.columns[name], color=_colour(run, name), marker=marker,
                                 label=_label(run, name))
        words = ", ".join(group)
        axis.set_ylabel(f"{words} (count)" if len(words) < 40 else "count")
    ax.set_xlabel(_time_label(run))
    _set_title(ax, _title(run, "Counts"))
    if len(t) == 0:
        _no_data(ax, "no samples")
    if handles:
        # Below the axes: inside, it would sit on the plateau of some curve.
        legend_below(ax, handles=handles, ncol=_ncol(fig, [h.get_label() for h in handles], 10, 5))
    ax.grid(alpha=0.3)
    return _save(fig, path, run.time_unit)


def plot_rates(run: Run, path: Path, window: float | None = None, types: list[str] | None = None) -> Path:
    """Rates of change per unit of time of every drawn series, centred ``window`` moving average (default
    a tenth of the run: :func:`default_window`).

    With a known substrate S and link L (and the rule that turns one into the
    other, k S per L), ``-k dL/dt`` is drawn over ``dS/dt``: the paper's figure 4.
    """
    fig = _figure()
    ax = fig.add_subplot()
    t = run.t
    window = default_window(t) if window is None else window
    sub, link = run.column_for("substrate"), run.column_for("link")
    names = _series(run, types)
    drawn = False
    for name in names:
        tm, rate = moving_rate(t, run.columns[name], window)
        if len(tm) == 0:
            continue
        # Substrate is drawn wide and pale so the -k dL/dt line on top stays visible.
        style = {"lw": 3.0, "alpha": 0.55} if name == sub else {"lw": 1.5}
        ax.plot(tm, rate, color=_colour(run, name), marker="." if len(tm) < 20 else None,
                label=f"{_label(run, name)}: d{name}/dt", **style)
        drawn = True
    note = None
    ratio = run.stoichiometry(sub, link) if sub in names and link in names else None
    if ratio is not None and len(t) >= 2:
        tm, rl = moving_rate(t, run.columns[link], window)
        # Drawn over dS/dt: where the two coincide, dS = -k dL holds.
        ax.plot(tm, -ratio * rl, color="black", lw=0.9, ls=(0, (4, 3)), marker="x" if len(tm) < 20 else None,
                label=f"-{ratio:g} d{link}/dt")
        c = conservation(t, run.columns[sub], run.columns[link], window, ratio)
        # Plain Unicode, not mathtext: type names may hold "_" or "^".
        note = (f"\u0394{sub} = \u2212{ratio:g} \u0394{link} ({ratio:g} {sub} per {link}): "
                f"fitted slope {c['slope']:.3f}, max |\u0394{sub} + {ratio:g}\u0394{link}| = {c['max_residual']:.3g}")
    ax.axhline(0, color="0.5", lw=0.6)
    if len(t) >= 2 and t[-1] > t[0]:
        ax.set_xlim(t[0], t[-1])  # the same time span as the counts figure
    if not drawn:
        _no_data(ax, "too few samples for rates")
    else:
        shown = [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        legend_below(ax, ncol=_ncol(fig, shown, 9, 3),
                  fontsize=9, title=wrap(note, _chars(fig, 9, 0.9)) if note else None, title_fontsize=9)
    ax.set_xlabel(_time_label(run))
    unit = _unit(run)
    ax.set_ylabel(f"rate of change (per {unit.rstrip('s') if unit == 'steps' else unit})")
    _set_title(ax, _title(run, f"Rates of change ({window:.3g} {unit} centred moving average)" if window > 0
                            else "Rates of change (between samples, not smoothed)"))
    ax.grid(alpha=0.3)
    return _save(fig, path, run.time_unit)


def plot_reactions(run: Run, path: Path) -> Path:
    """Cumulative firings of each rule against time (from reactions.csv); the slope is the rule's rate."""
    fig = _figure()
    ax = fig.add_subplot()
    t = run.reactions.get("t", np.zeros(0))
    cycle = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray"]
    for i, name in enumerate(run.rule_names):
        n = run.reactions[name]
        finite = n[np.isfinite(n)]  # a garbled cell is read as nan: the last count that was read
        total = int(finite[-1]) if len(finite) else 0
        rate = total / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else float("nan")
        per = "step" if run.time_unit == "steps" else run.time_unit
        label = f"{name}: {total} ({rate:.3g}/{per})" if np.isfinite(rate) else f"{name}: {total}"
        ax.plot(t, n, color=cycle[i % len(cycle)], marker="." if len(t) < 20 else None, label=label.replace("$", r"\$"))
    if len(t) == 0:
        _no_data(ax, "no samples")
    else:
        ax.legend(loc="upper left", framealpha=0.8, fontsize=8, title="rule: firings (mean rate)",
                  title_fontsize=8)
    ax.set_xlabel(_time_label(run))
    ax.set_ylabel("firings since t = 0")
    _set_title(ax, _title(run, "Reactions"))
    ax.grid(alpha=0.3)
    return _save(fig, path, run.time_unit)


def phase_field(db: np.ndarray, ds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean direction of travel at each visited state of (dbonds, dsubstrate).

    ``db``, ``ds`` are integer differences between successive samples; state i
    is (db[i], ds[i]) and its step is state i+1 minus state i. Returns the
    distinct states that have a next step, (K,2), and their mean step, (K,2).

    >>> s, v = phase_field(np.array([2, 0, 2, 0]), np.array([-1, 0, -1, 0]))
    >>> s.tolist(), v.tolist()
    ([[0.0, 0.0], [2.0, -1.0]], [[2.0, -1.0], [-2.0, 1.0]])
    """
    states = np.column_stack([np.asarray(db, float), np.asarray(ds, float)])
    if len(states) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    here, step = states[:-1], np.diff(states, axis=0)
    uniq, inv = np.unique(here, axis=0, return_inverse=True)
    inv = inv.ravel()
    total = np.zeros_like(uniq)
    np.add.at(total, inv, step)
    count = np.bincount(inv, minlength=len(uniq)).astype(float)
    return uniq, total / count[:, None]


def plot_phase(run: Run, path: Path) -> Path:
    """Figure 5: phase plot of dsubstrate against dbonds, unit arrows coloured by magnitude."""
    fig = _figure(7.0, 6.0)
    ax = fig.add_subplot()
    sub = run.column_for("substrate")
    t = run.t
    dt = float(np.median(np.diff(t))) if len(t) >= 2 else float("nan")
    states = vec = visited = np.zeros((0, 2))
    if sub is not None and "bonds" in run.columns and len(t) >= 2:
        ok = np.isfinite(run.columns[sub]) & np.isfinite(run.columns["bonds"])
        # Counts are integers; round so float noise in the CSV cannot split a state.
        db = np.diff(np.rint(run.columns["bonds"][ok]))
        ds = np.diff(np.rint(run.columns[sub][ok]))
        visited = np.column_stack([db, ds])
        ax.scatter(db, ds, s=8, color="0.75", zorder=1, label="visited states")
        states, vec = phase_field(db, ds)
    if len(states):
        mag = np.hypot(vec[:, 0], vec[:, 1])
        safe = np.where(mag > 0, mag, 1.0)
        u, v = vec[:, 0] / safe, vec[:, 1] / safe
        # Unit arrows: angles follow the data axes, lengths are fixed on paper,
        # so the direction reads correctly even when the axes scale differently.
        q = ax.quiver(states[:, 0], states[:, 1], u, v, mag, angles="xy", scale_units="inches",
                      scale=1 / 0.3, width=0.004, cmap="viridis", zorder=3, pivot="tail")
        still = mag == 0
        if still.any():
            ax.scatter(states[still, 0], states[still, 1], s=14, c=mag[still], cmap="viridis",
                       vmin=q.get_clim()[0], vmax=q.get_clim()[1], zorder=3, marker="o")
        cb = fig.colorbar(q, ax=ax)
        cb.set_label("magnitude of mean step (particles per sample)")
    else:
        ax.text(0.5, 0.92, "too few samples for a phase plot", transform=ax.transAxes, ha="center",
                color="0.4")
    ax.scatter([0], [0], marker="+", s=80, color="black", zorder=4, label="origin")
    pts = np.vstack([visited, [[0.0, 0.0]]])
    pad_x = max(1.0, 0.08 * np.ptp(pts[:, 0]))
    pad_y = max(1.0, 0.08 * np.ptp(pts[:, 1]))
    ax.set_xlim(pts[:, 0].min() - pad_x, pts[:, 0].max() + pad_x)
    ax.set_ylim(pts[:, 1].min() - pad_y, pts[:, 1].max() + pad_y)
    from matplotlib.ticker import MaxNLocator

    # States are integer differences: fractional ticks would suggest otherwise.
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(loc="upper right", framealpha=0.8, fontsize=8)
    step = f"{dt:g} {run.time_unit}" if np.isfinite(dt) else "one sample"
    bonds_name = "bonds"
    ax.set_xlabel(f"\u0394{bonds_name} per sample interval ({step}), count")
    ax.set_ylabel(f"\u0394{sub or 'substrate'} per sample interval ({step}), particles")
    _set_title(ax, _title(run, "Phase plot: mean direction of travel"))
    ax.grid(alpha=0.3)
    return _save(fig, path, run.time_unit)


def plot_closure(run: Run, path: Path) -> Path:
    """Closure timeline: rings and enclosed catalysts against time, shaded while enclosed."""
    from matplotlib.patches import Patch

    fig = _figure(8.0, 3.5)
    ax = fig.add_subplot()
    t = run.t
    handles = []
    for key, lw in (("rings", 4.0), ("enclosed", 1.5)):
        if key in run.columns:
            # Rings wide underneath: the two series are often equal (one ring, one catalyst).
            label = "closed rings" if key == "rings" else "enclosed catalysts"
            handles += ax.step(t, run.columns[key], where="post", color=_COLOURS[key], lw=lw,
                               alpha=0.6 if key == "rings" else 1.0, label=label)
    if "enclosed" in run.columns and len(t):
        on = np.nan_to_num(run.columns["enclosed"]) > 0
        if on.any():
            ax.fill_between(t, 0, 1, where=on, step="post", transform=ax.get_xaxis_transform(),
                            color=_COLOURS["enclosed"], alpha=0.12, lw=0)
            handles.append(Patch(color=_COLOURS["enclosed"], alpha=0.12, label="catalyst enclosed"))
            t0 = float(t[np.argmax(on)])
            handles.append(ax.axvline(t0, color="black", ls="--", lw=1, label=f"first closure, t = {t0:.3g} {run.time_unit}"))
    if len(t) == 0:
        _no_data(ax, "no samples")
    peak = max((np.nanmax(run.columns[k]) for k in ("rings", "enclosed") if k in run.columns and len(t)
                and np.isfinite(run.columns[k]).any()), default=1.0)
    ax.set_ylim(0, max(1.0, float(peak)) * 1.15)  # headroom, so a step at the top is not clipped
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel(_time_label(run))
    ax.set_ylabel("count")
    _set_title(ax, _title(run, "Structural closure"))
    if handles:
        ax.legend(handles=handles, loc="upper left", framealpha=0.8, fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path, run.time_unit)


def plot_run(dir: Path | str, window: float | None = None, fmt: str = "png", types: list[str] | None = None,
             roles: dict[str, str] | None = None, notes: list[str] | None = None) -> list[Path]:
    """Write the figures that this run supports next to its counts.csv; returns their paths.

    Always ``counts`` and ``rates`` (every type, or ``types``, and bonds);
    ``reactions`` when reactions.csv exists; ``phase`` when a substrate is known
    (from run.json, the paper's letters, or ``roles``) and bonds were made;
    ``closure`` when the run bonded or enclosed anything. Why a figure was
    left out is appended to ``notes``.
    """
    d = Path(dir)
    ext = fmt.lower().lstrip(".")
    run = load_run(d, roles=roles)
    notes = notes if notes is not None else []
    if stop_reason(run.meta):
        notes.append(f"this run stopped before its end: {stop_reason(run.meta)}")
    out = [plot_counts(run, d / f"counts.{ext}", types), plot_rates(run, d / f"rates.{ext}", window, types)]
    if run.rule_names:
        out.append(plot_reactions(run, d / f"reactions.{ext}"))
    bonded = any(c in run.columns and np.nanmax(np.r_[run.columns[c], 0]) > 0 for c in ("bonds", "rings", "enclosed"))
    sub = run.column_for("substrate")
    link = run.column_for("link")
    if sub is not None and (bonded or link):
        out.append(plot_phase(run, d / f"phase.{ext}"))
    elif sub is None and (bonded or link):
        notes.append(f"phase.{ext} left out: it plots the substrate's change against the bonds', and the model "
                     "implies no single substrate (name one: --roles TYPE=substrate)")
    if "enclosed" in run.columns and (bonded or link):  # closure: rings that can hold a catalyst
        out.append(plot_closure(run, d / f"closure.{ext}"))
    from lqa.analysis.observed import plot_observed  # the observe block's tables: clusters, density, g(r), MSD

    return out + plot_observed(d, ext)
