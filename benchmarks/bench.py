"""Benchmarks: wall time per simulated second against error, for a ladder of settings.

Not a test suite: tests assert behaviour, benchmarks measure what a setting
costs and what it gets wrong. Each benchmark runs one small scene at several
time steps ``dt``, solver iterations and with adaptive sub-stepping
(``max_move``) on or off, and compares an observable with an analytic value
or with a run at a much finer dt:

- ``temperature``: a dilute Brownian gas; mean kinetic energy against
  δ²/(2γm) and the diffusion coefficient (from the mean squared
  displacement) against D = kT/(mγ).
- ``decay``: ``A -> B @ k``; counts against N·exp(−kt).
- ``contact``: ``A + B -> C`` with and without ``@ rate``; the time for half
  of A to react against dt = 1/480.
- ``varela``: models/varela.lqa; mean S, L, bonds and the closure fraction
  over a window, against a dt = 1/240 ensemble.
- ``bonds``: chains of spring-bonded monomers; mean and max |length/rest − 1|.
- ``speed``: ``lqa run models/varela.lqa`` as a whole process against
  ``benchmarks/bare_pymunk.py``, the bare-pymunk floor (ratios only).

Wall times on a shared machine are noisy: compare the ``rel`` column (wall
time over that of dt = 1/60 with 10 iterations in the same benchmark and the
same run), not seconds across runs.

>>> pareto_front([(1.0, 0.5), (2.0, 0.1), (3.0, 0.2), (0.5, 1.0)])
[3, 0, 1]
>>> dt_label(1 / 60)
'1/60'
"""
from __future__ import annotations

import csv
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

import lqa

PACKAGE = Path(lqa.__file__).resolve().parent  # lqa/ as installed or checked out
ROOT = PACKAGE.parent  # the checkout, or the site-packages folder, that holds it


from lqa.shipped import shipped  # noqa: E402  (models/ and benchmarks/, installed or in a checkout)

VARELA = shipped("models", "varela.lqa")
BARE = shipped("benchmarks", "bare_pymunk.py")
BASE_DT = 1 / 60  # the models' dt: the "rel" column divides by this setting's wall time
BASE_ITERATIONS = 10
MAX_MOVE = 0.5  # sub-stepping threshold, in smallest radii, when max_move is on
ERROR_FLOOR = 1e-4  # errors below this are drawn at this height on the log axis


# ---- settings and results ----------------------------------------------------
def dt_label(dt: float) -> str:
    """``1/60`` for a dt whose inverse is (nearly) whole, else the plain number."""
    inv = 1 / dt
    return f"1/{round(inv)}" if abs(inv - round(inv)) < 1e-6 * inv else f"{dt:g}"


@dataclass(frozen=True)
class Setting:
    """One rung of a ladder: time step, solver iterations, sub-stepping threshold (None: off)."""

    dt: float
    iterations: int = BASE_ITERATIONS
    max_move: float | None = None

    @property
    def label(self) -> str:
        mm = "off" if self.max_move is None else f"{self.max_move:g}"
        return f"dt={dt_label(self.dt)} it={self.iterations} mm={mm}"

    @property
    def is_base(self) -> bool:
        return abs(self.dt - BASE_DT) < 1e-12 and self.iterations == BASE_ITERATIONS and self.max_move is None

    def simulation(self, model, seed: int):
        from lqa.engines import make_engine  # the bench's models are liquid: its settings are the solver's

        return make_engine(model, seed=seed, dt=self.dt, iterations=self.iterations, max_move=self.max_move)


@dataclass
class Result:
    """One row of bench.csv: a benchmark's metric at one setting."""

    benchmark: str
    metric: str
    setting: str
    dt: float
    iterations: int
    max_move: float | None
    wall_per_sim_s: float  # wall seconds per simulated second (mean over seeds)
    value: float  # the measured observable
    reference: float  # what it is compared with (analytic or fine-dt)
    error: float  # relative error (closure: absolute difference of fractions)
    noise: float = math.nan  # one standard error of `error` from finite statistics (nan: unknown)
    rel_wall: float = math.nan  # wall_per_sim_s over that of the base setting, same benchmark and run
    note: str = ""


COLUMNS = [f.name for f in fields(Result)]


def ladder(dts: Iterable[float], iterations: Iterable[int] = (), iterations_at: Iterable[float] = (BASE_DT,),
           max_move_at: Iterable[float] = ()) -> list[Setting]:
    """dt at 10 iterations; other iteration counts at the dts in ``iterations_at``; max_move at ``max_move_at``."""
    out = [Setting(dt) for dt in dts]
    out += [Setting(dt, it) for dt in iterations_at for it in iterations if it != BASE_ITERATIONS]
    out += [Setting(dt, BASE_ITERATIONS, MAX_MOVE) for dt in max_move_at]
    seen: list[Setting] = []
    for s in out:
        if s not in seen:
            seen.append(s)
    return seen


def fill_rel_wall(results: list[Result]) -> None:
    """Set ``rel_wall`` against the base setting (dt 1/60, 10 iterations) of the same benchmark."""
    base = {r.benchmark: r.wall_per_sim_s for r in results if r.benchmark != "speed"
            and Setting(r.dt, r.iterations, r.max_move).is_base and r.wall_per_sim_s > 0}
    for r in results:
        b = base.get(r.benchmark)
        r.rel_wall = r.wall_per_sim_s / b if b else math.nan


# ---- the Pareto front, the table, the CSV, the plot -----------------------------
def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points (cost, error) that no other point beats on both, by increasing cost.

    A point is dominated when another costs no more and errs no more, and is
    better in one of the two. Points with a nan are never on the front.

    >>> pareto_front([(1, 1), (1, 1), (2, 2)])
    [0, 1]
    """
    ok = [i for i, (c, e) in enumerate(points) if not (math.isnan(c) or math.isnan(e))]
    front = []
    for i in ok:
        ci, ei = points[i]
        dominated = any(points[j][0] <= ci and points[j][1] <= ei and (points[j][0] < ci or points[j][1] < ei)
                        for j in ok if j != i)
        if not dominated:
            front.append(i)
    return sorted(front, key=lambda i: (points[i][0], points[i][1]))


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if v == 0:
        return "0"
    if abs(v) >= 1e4 or abs(v) < 1e-3:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits}g}"


TABLE_HEADER = ["benchmark", "metric", "setting", "wall s/sim s", "rel", "value", "reference", "error", "noise"]


def format_table(results: Sequence[Result]) -> str:
    """A plain-text table, one row per result, columns aligned (also valid Markdown)."""
    rows = [[r.benchmark, r.metric, r.setting, _fmt(r.wall_per_sim_s), _fmt(r.rel_wall), _fmt(r.value, 4),
             _fmt(r.reference, 4), _fmt(r.error), _fmt(r.noise, 2)] for r in results]
    widths = [max(len(h), *(len(row[i]) for row in rows)) if rows else len(h) for i, h in enumerate(TABLE_HEADER)]
    left = {0, 1, 2}

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in
                                 enumerate(zip(cells, widths))) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ("-" if i in left else ":")) for i, w in enumerate(widths)) + "|"
    return "\n".join([line(TABLE_HEADER), sep] + [line(r) for r in rows])


def format_notes(results: Sequence[Result]) -> str:
    """The notes of a table: one shared by every row once, the others per setting."""
    notes = [r.note for r in results if r.note]
    if not notes:
        return ""
    if len(set(notes)) == 1 and len(notes) == len(results):
        return f"  (all rows: {notes[0]})"
    return "\n".join(dict.fromkeys(f"  {r.benchmark} {r.setting}: {r.note}" for r in results if r.note))


def write_csv(results: Sequence[Result], path: Path) -> None:
    """bench.csv: one row per result, the columns of :class:`Result`."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in results:
            w.writerow(["" if v is None else (repr(v) if isinstance(v, float) else v)
                        for v in (getattr(r, c) for c in COLUMNS)])


def read_csv(path: Path) -> list[Result]:
    """The results written by :func:`write_csv`."""
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            kw = {}
            for fd in fields(Result):
                v = row[fd.name]
                if fd.name in ("benchmark", "metric", "setting", "note"):
                    kw[fd.name] = v
                elif fd.name == "iterations":
                    kw[fd.name] = int(v)
                elif fd.name == "max_move":
                    kw[fd.name] = float(v) if v else None
                else:
                    kw[fd.name] = float(v)
            out.append(Result(**kw))
    return out


NOT_PLOTTED = {("varela", "S"), ("varela", "closure")}  # S mirrors L; closure is mostly 0 in short windows


def short_label(r: Result) -> str:
    """``1/60``, ``1/60 it5``, ``1/10 mm``: a setting in a few characters, for the plot."""
    out = dt_label(r.dt)
    if r.iterations != BASE_ITERATIONS:
        out += f" it{r.iterations}"
    if r.max_move is not None:
        out += " mm"
    return out


PANELS = (("thermostat, decay and bonds", ("temperature", "decay", "bonds")),
          ("reactions: contact rules and Varela's model", None))  # None: every other benchmark


def plot_pareto(results: Sequence[Result], path: Path) -> None:
    """Wall time per simulated second against error, log axes, a colour per benchmark, fronts marked.

    Two panels (the physics; the reactions) share one colour per benchmark.
    Each (benchmark, metric) series gets its own marker and its own Pareto
    front (a dashed step line; front points ringed in black and labelled with
    their setting). A hollow marker is a result within two standard errors of
    its reference: statistical noise, not a measured error. Errors below
    ``ERROR_FLOOR`` are drawn on a dotted floor line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    pts = [r for r in results if not math.isnan(r.error) and r.wall_per_sim_s > 0
           and (r.benchmark, r.metric) not in NOT_PLOTTED]
    benches = list(dict.fromkeys(r.benchmark for r in pts))
    colour_of = {b: plt.get_cmap("tab10")(i % 10) for i, b in enumerate(benches)}
    named = {b for _, group in PANELS if group for b in group}
    panels = []
    for title, group in PANELS:
        members = [b for b in benches if (b in group if group else b not in named)]
        if members:
            panels.append((title, members))
    markers = "os^DvP*Xh<>"
    fig, axes = plt.subplots(1, max(1, len(panels)), figsize=(6.0 * max(1, len(panels)), 6.2), dpi=90,
                             sharex=True, sharey=True, squeeze=False)
    for ax, (title, members) in zip(axes[0], panels):
        handles = []
        for b in members:
            colour = colour_of[b]
            metrics = list(dict.fromkeys(r.metric for r in pts if r.benchmark == b))
            for mi, m in enumerate(metrics):
                series = [r for r in pts if r.benchmark == b and r.metric == m]
                xs = [r.wall_per_sim_s for r in series]
                ys = [max(abs(r.error), ERROR_FLOOR) for r in series]
                noisy = [not math.isnan(r.noise) and abs(r.error) < 2 * r.noise for r in series]
                mk = markers[mi % len(markers)]
                for x, y, n in zip(xs, ys, noisy):
                    ax.scatter([x], [y], marker=mk, s=30, zorder=3, linewidths=1.0,
                               facecolors="none" if n else colour, edgecolors=colour)
                front = pareto_front(list(zip(xs, ys)))
                fx, fy = [xs[i] for i in front], [ys[i] for i in front]
                ax.step(fx, fy, where="post", color=colour, lw=1.0, ls="--", alpha=0.7, zorder=2)
                ax.scatter(fx, fy, marker="o", s=80, facecolors="none", edgecolors="black", lw=0.6, zorder=4)
                for i in front:
                    ax.annotate(short_label(series[i]), (xs[i], ys[i]), xytext=(4, 3), textcoords="offset points",
                                fontsize=6, color=colour, zorder=5)
                handles.append(Line2D([], [], marker=mk, ls="--", lw=1.0, color=colour, markersize=5,
                                      label=f"{b}: {m}"))
        handles.append(Line2D([], [], marker="o", ls="", markerfacecolor="none", markeredgecolor="grey",
                              markersize=5, label="hollow: within 2 s.e. (noise)"))
        handles.append(Line2D([], [], marker="o", ls="", markerfacecolor="none", markeredgecolor="black",
                              markersize=8, label="ringed: Pareto front"))
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):  # ticks at 1, 2, 5 per decade, written as plain numbers
            axis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("wall time per simulated second (s)")
        ax.grid(True, which="major", alpha=0.3)
        if any(abs(r.error) < ERROR_FLOOR for r in pts if r.benchmark in members):
            ax.axhline(ERROR_FLOOR, color="grey", lw=0.6, ls=":")
        ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2,
                  frameon=False)
    axes[0][0].set_ylabel("error (relative)")
    fig.suptitle("lqa bench: cost against error; labels give dt, solver iterations (it) and sub-stepping (mm)",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


# ---- configuration -------------------------------------------------------------
FULL_DTS = (1 / 240, 1 / 120, 1 / 60, 1 / 30, 1 / 15, 1 / 10)


@dataclass
class Config:
    """Sizes of every benchmark: ``full()`` for docs, ``quick()`` for a minute, ``tiny()`` for tests."""

    name: str = "full"
    dts: tuple[float, ...] = FULL_DTS
    iterations: tuple[int, ...] = (5, 10, 20)
    # temperature: N discs at area fraction phi, run for `time` s, MSD at lag `lag` s
    temp_n: int = 2000
    temp_phi: float = 0.0003  # collisions would lower D by ~1.3 % per 0.001 of area fraction
    temp_time: float = 40.0
    temp_lag: float = 6.0
    temp_max_move_at: tuple[float, ...] = (1 / 30, 1 / 15, 1 / 10)
    # decay: N bodies, rate k, counts at `times`, over `seeds` seeds
    decay_n: int = 2000
    decay_rate: float = 0.2
    decay_times: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 5.0)
    decay_seeds: int = 3
    # contact: bimolecular.lqa's scene, half-time against dt 1/480
    contact_n: int = 300
    contact_rate: float = 2.0
    contact_sensor_rate: float = 0.5  # the rate of the variant with a reach
    contact_sensor: float = 1.0  # radius of A's sensor disc in that variant
    contact_seeds: int = 6
    contact_ref_seeds: int = 8
    contact_ref_dt: float = 1 / 480
    contact_extra_dts: tuple[float, ...] = (1 / 960,)  # finer than the reference: is it converged?
    contact_max_move_at: tuple[float, ...] = (1 / 15, 1 / 10)
    contact_tmax: float = 60.0
    # varela: window of means, seeds, reference ensemble at dt 1/240
    varela_window: tuple[float, float] = (30.0, 150.0)
    varela_seeds: int = 5
    varela_ref_seeds: int = 6
    varela_ref_dt: float = 1 / 240
    varela_dts: tuple[float, ...] = (1 / 120, 1 / 60, 1 / 30, 1 / 15, 1 / 10)
    varela_max_move_at: tuple[float, ...] = (1 / 10,)
    # bonds: the polymer scene with spring bonds
    bonds_n: int = 250
    bonds_time: float = 30.0
    bonds_window_start: float = 10.0
    bonds_iterations_at: tuple[float, ...] = FULL_DTS
    bonds_max_move_at: tuple[float, ...] = (1 / 10,)
    # speed: whole processes, best of `speed_repeats`, interleaved
    speed_time: float = 100.0
    speed_repeats: int = 3
    speed_big: bool = True
    speed_big_n: int = 20000
    speed_big_time: float = 5.0

    @classmethod
    def full(cls) -> "Config":
        return cls()

    @classmethod
    def quick(cls) -> "Config":
        return cls(name="quick", dts=(1 / 240, 1 / 60, 1 / 15, 1 / 10),
                   temp_n=600, temp_time=16.0, temp_lag=5.0, temp_max_move_at=(1 / 10,),
                   decay_n=1000, decay_seeds=2,
                   contact_seeds=3, contact_ref_seeds=3, contact_extra_dts=(), contact_max_move_at=(),
                   varela_window=(20.0, 60.0), varela_seeds=1, varela_ref_seeds=2,
                   varela_dts=(1 / 60, 1 / 10), varela_max_move_at=(),
                   bonds_time=20.0, bonds_iterations_at=(BASE_DT,), bonds_max_move_at=(),
                   speed_time=20.0, speed_big=False)

    @classmethod
    def tiny(cls) -> "Config":
        """Seconds, not minutes: for the tests of the machinery."""
        return cls(name="tiny", dts=(1 / 60, 1 / 10), iterations=(10,),
                   temp_n=60, temp_phi=0.01, temp_time=3.0, temp_lag=1.0, temp_max_move_at=(),
                   decay_n=100, decay_times=(0.5, 1.0), decay_seeds=1,
                   contact_n=40, contact_seeds=1, contact_ref_seeds=1, contact_ref_dt=1 / 120,
                   contact_extra_dts=(), contact_max_move_at=(), contact_tmax=5.0,
                   varela_window=(1.0, 3.0), varela_seeds=1, varela_ref_seeds=1, varela_ref_dt=1 / 60,
                   varela_dts=(1 / 10,), varela_max_move_at=(),
                   bonds_n=40, bonds_time=2.0, bonds_window_start=1.0, bonds_iterations_at=(), bonds_max_move_at=(),
                   speed_time=1.0, speed_repeats=1, speed_big=False)

    @property
    def steps_iterations(self) -> tuple[int, ...]:
        return tuple(i for i in self.iterations if i != BASE_ITERATIONS)


def _load_text(text: str):
    from lqa import load_text

    return load_text(text)


def _stepper(sim, every: float) -> tuple[int, float]:
    """Steps between samples and the sampling interval they make (a whole number of steps)."""
    n = max(1, int(round(every / sim.dt)))
    return n, n * sim.dt


def _advance(sim, n: int) -> float:
    """Step ``n`` times; the wall time it took."""
    t0 = time.perf_counter()
    for _ in range(n):
        sim.step()
    return time.perf_counter() - t0


def _rel(value: float, ref: float) -> float:
    return value / ref - 1 if ref else math.nan


# ---- 1. temperature: a dilute Brownian gas ---------------------------------------
TEMPERATURE_DELTA, TEMPERATURE_MASS, TEMPERATURE_DAMPING, TEMPERATURE_RADIUS = 15.0, 5.0, 0.5, 0.5


def temperature_model(n: int, phi: float):
    side = math.sqrt(n * math.pi * TEMPERATURE_RADIUS ** 2 / phi)
    return _load_text(f"""
world {{ size {side:.2f} x {side:.2f}; brownian {TEMPERATURE_DELTA:g}; damping {TEMPERATURE_DAMPING:g} }}
type S {{ shape circle {TEMPERATURE_RADIUS:g}; mass {TEMPERATURE_MASS:g}; friction 0; elasticity 1 }}
place {n} S random
""")


def bench_temperature(cfg: Config) -> list[Result]:
    """Mean KE against δ²/(2γm) and D from MSD(τ) = 4D(τ − (1 − e^(−γτ))/γ) against kT/(mγ).

    Each disc's time average (KE) and its own MSD (D) are independent in a
    dilute gas, so the standard error is the spread over discs over √N.
    """
    model = temperature_model(cfg.temp_n, cfg.temp_phi)
    gamma = -math.log(TEMPERATURE_DAMPING)
    m = TEMPERATURE_MASS
    kt = TEMPERATURE_DELTA ** 2 / (2 * gamma * m)  # mean translational KE in 2D, = kT
    d_ref = kt / (m * gamma)
    out = []
    for s in ladder(cfg.dts, max_move_at=cfg.temp_max_move_at):
        sim = s.simulation(model, seed=1)
        sim.observe()
        real = sim._row_real.copy()
        n_step, every = _stepper(sim, 0.2)
        n_samples = int(round(cfg.temp_time / every))
        pos = np.empty((n_samples + 1, int(real.sum()), 2))
        ke = np.zeros(int(real.sum()))
        wall = 0.0
        for k in range(n_samples + 1):
            _, p, v = sim.state()
            pos[k] = p[real]
            if k:
                ke += 0.5 * m * np.einsum("ij,ij->i", v[real], v[real])
            if k < n_samples:
                wall += _advance(sim, n_step)
        ke /= n_samples
        lag = max(1, int(round(cfg.temp_lag / every)))
        tau = lag * every
        disp = pos[lag:] - pos[:-lag]
        msd = np.einsum("tij,tij->ti", disp, disp).mean(axis=0)
        d_each = msd / (4 * (tau - (1 - math.exp(-gamma * tau)) / gamma))
        wps = wall / sim.t
        nb = len(ke)
        note = f"tau {tau:g} s" + (f", {sim.substeps_taken} extra substeps" if s.max_move else "")
        sim.close()  # every engine a benchmark makes is closed when it is done with: linear in its bodies
        out.append(Result("temperature", "ke", s.label, s.dt, s.iterations, s.max_move, wps, float(ke.mean()), kt,
                          _rel(float(ke.mean()), kt), float(ke.std() / math.sqrt(nb) / kt), note=note))
        out.append(Result("temperature", "D", s.label, s.dt, s.iterations, s.max_move, wps, float(d_each.mean()),
                          d_ref, _rel(float(d_each.mean()), d_ref), float(d_each.std() / math.sqrt(nb) / d_ref),
                          note=note))
    return out


# ---- 2. decay: A -> B @ k ------------------------------------------------------
def decay_model(n: int, k: float):
    side = math.sqrt(n * math.pi * 0.4 ** 2 / 0.1)  # area fraction 0.1
    return _load_text(f"""
world {{ size {side:.2f} x {side:.2f}; brownian 2; damping 0.5 }}
type A {{ shape circle 0.4; mass 1 }}
type B {{ shape circle 0.4; mass 1 }}
place {n} A random
A -> B @ {k:g}
""")


def bench_decay(cfg: Config) -> list[Result]:
    """Max over the check times of |mean count of A / N·exp(−kt) − 1|, mean over seeds."""
    model = decay_model(cfg.decay_n, cfg.decay_rate)
    times = sorted(cfg.decay_times)
    expect = np.array([cfg.decay_n * math.exp(-cfg.decay_rate * t) for t in times])
    p = expect / cfg.decay_n
    total = cfg.decay_n * cfg.decay_seeds
    noise_each = np.sqrt((1 - p) / (total * p))  # binomial standard error of the relative count
    out = []
    for s in ladder(cfg.dts):
        counts = np.zeros(len(times))
        wall = 0.0
        for seed in range(1, cfg.decay_seeds + 1):
            sim = s.simulation(model, seed)
            for i, t in enumerate(times):
                t0 = time.perf_counter()
                sim.run_until(t)
                wall += time.perf_counter() - t0
                counts[i] += sim.counts()["A"]
            sim.close()
        counts /= cfg.decay_seeds
        rel = counts / expect - 1
        worst = int(np.argmax(np.abs(rel)))
        out.append(Result("decay", "count", s.label, s.dt, s.iterations, s.max_move,
                          wall / (times[-1] * cfg.decay_seeds), float(counts[worst]), float(expect[worst]),
                          float(abs(rel[worst])), float(noise_each[worst]),
                          note=f"worst at t={times[worst]:g} s"))
    return out


# ---- 3. contact: A + B -> C, with and without a rate --------------------------
def contact_model(n: int, rate: float | None, sensor: float | None = None):
    """bimolecular.lqa's scene without the back reaction; ``sensor`` gives A a reaction reach."""
    side = 40.0 * math.sqrt(n / 300)
    at = f" @ {rate:g}" if rate else ""
    reach = f"; sensor {sensor:g}" if sensor else ""
    return _load_text(f"""
world {{ size {side:.2f} x {side:.2f}; brownian 3; damping 0.5 }}
type A {{ shape circle 0.5; mass 1{reach} }}
type B {{ shape circle 0.5; mass 2 }}
type C {{ shape circle 0.7; mass 3 }}
place {n} A random
place {n} B random
A + B -> C{at}
""")


def half_time(sim, n0: int, tmax: float) -> tuple[float, float]:
    """Simulated time at which A first falls to n0/2 (interpolated within the step) and the wall time taken."""
    half = n0 / 2
    prev_t, prev = sim.t, sim.counts()["A"]
    t0 = time.perf_counter()
    while prev > half and sim.t < tmax:
        sim.step()
        now = sim.counts()["A"]
        if now <= half:
            wall = time.perf_counter() - t0
            return prev_t + (sim.t - prev_t) * (prev - half) / (prev - now), wall
        prev_t, prev = sim.t, now
    return (sim.t if prev <= half else math.nan), time.perf_counter() - t0


def _half_times(model, s: Setting, seeds: Iterable[int], n0: int, tmax: float) -> tuple[np.ndarray, float]:
    ts, wall, sim_t = [], 0.0, 0.0
    for seed in seeds:
        sim = s.simulation(model, seed)
        t, w = half_time(sim, n0, tmax)
        ts.append(t)
        wall += w
        sim_t += sim.t
        sim.close()
    return np.array(ts), wall / max(sim_t, 1e-12)


def bench_contact(cfg: Config) -> list[Result]:
    """Half-time of A in A + B -> C against dt 1/480: on touch, at a rate while touching, at a rate within a reach.

    The third variant gives A a sensor disc (radius ``contact_sensor``): B
    then spends a finite time within reach even as dt -> 0, so a rate per
    second has a limit; a bare touch between hard discs lasts about a step.
    """
    out = []
    variants = [("contact", None, None), (f"contact@{cfg.contact_rate:g}", cfg.contact_rate, None),
                (f"contact@{cfg.contact_sensor_rate:g}+sensor", cfg.contact_sensor_rate, cfg.contact_sensor)]
    for name, rate, sensor in variants:
        model = contact_model(cfg.contact_n, rate, sensor)
        ref_s = Setting(cfg.contact_ref_dt)
        ref_t, ref_wall = _half_times(model, ref_s, range(101, 101 + cfg.contact_ref_seeds), cfg.contact_n,
                                      cfg.contact_tmax)
        ref = float(np.mean(ref_t))
        ref_se = float(np.std(ref_t, ddof=1) / math.sqrt(len(ref_t))) if len(ref_t) > 1 else math.nan
        settings = ladder(tuple(cfg.contact_extra_dts) + tuple(cfg.dts), cfg.steps_iterations,
                          max_move_at=cfg.contact_max_move_at if rate is None else ())
        rows = [(ref_s, ref_t, ref_wall, "reference")]
        for s in settings:
            t, w = _half_times(model, s, range(1, 1 + cfg.contact_seeds), cfg.contact_n, cfg.contact_tmax)
            rows.append((s, t, w, ""))
        for s, t, w, note in rows:
            mean = float(np.mean(t))
            se = float(np.std(t, ddof=1) / math.sqrt(len(t))) if len(t) > 1 else math.nan
            noise = math.sqrt(se ** 2 + ref_se ** 2) / ref if note == "" else ref_se / ref
            out.append(Result(name, "t_half", s.label, s.dt, s.iterations, s.max_move, w, mean, ref,
                              abs(_rel(mean, ref)) if note == "" else math.nan, noise,
                              note=f"reference, {len(ref_t)} seeds; ladder {cfg.contact_seeds} seeds" if note else ""))
    return out


# ---- 4. varela: the paper's model ---------------------------------------------
def varela_window_means(model, s: Setting, seed: int, window: tuple[float, float]) -> tuple[dict, float]:
    """Means of S, L, bonds over the window and the share of samples (one a second) that are enclosed."""
    from lqa.chem.observe import closure_summary

    from lqa.runtime.simulation import Operation, Periodic, Simulation

    sim = s.simulation(model, seed)
    n_step, every = _stepper(sim, 1.0)
    w0, w1 = window
    ts, enclosed, rows = [], [], []

    def sample(loop: Simulation) -> None:
        if sim.steps and sim.t >= w0 - 1e-9:
            c = sim.counts()
            obs = sim.observe(("enclosed",))
            ts.append(sim.t)
            enclosed.append(obs["enclosed"])
            rows.append((c["S"], c["L"], c["bonds"]))

    t0 = time.perf_counter()  # the one run loop, as lqa run steps it (its samples cost little beside the steps)
    Simulation(model, sim).run(int(math.ceil((w1 - 1e-9) / sim.dt / n_step)) * n_step,
                               [Operation(Periodic(n_step), sample)])
    wall = time.perf_counter() - t0
    a = np.array(rows, dtype=float)
    frac = closure_summary(np.array(ts), np.array(enclosed, dtype=float), start=w0)["enclosed_fraction"]
    sim.close()
    return {"S": a[:, 0].mean(), "L": a[:, 1].mean(), "bonds": a[:, 2].mean(),
            "closure": 0.0 if frac is None else frac}, wall / sim.t


def _ensemble(model, s: Setting, seeds: Iterable[int], window) -> tuple[dict, dict, float]:
    per, walls = [], []
    for seed in seeds:
        m, w = varela_window_means(model, s, seed, window)
        per.append(m)
        walls.append(w)
    keys = per[0].keys()
    mean = {k: float(np.mean([p[k] for p in per])) for k in keys}
    se = {k: (float(np.std([p[k] for p in per], ddof=1) / math.sqrt(len(per))) if len(per) > 1 else math.nan)
          for k in keys}
    return mean, se, float(np.mean(walls))


def bench_varela(cfg: Config) -> list[Result]:
    """Window means of S, L, bonds (relative error) and closure fraction (absolute) against dt 1/240."""
    if not VARELA.exists():
        print(f"varela: {VARELA} not found, skipped", flush=True)
        return []
    from lqa import load

    model = load(VARELA)
    ref_s = Setting(cfg.varela_ref_dt)
    ref, ref_se, ref_wall = _ensemble(model, ref_s, range(101, 101 + cfg.varela_ref_seeds), cfg.varela_window)
    rows = [(ref_s, ref, ref_se, ref_wall, True)]
    for s in ladder(cfg.varela_dts, cfg.steps_iterations, max_move_at=cfg.varela_max_move_at):
        mean, se, wall = _ensemble(model, s, range(1, 1 + cfg.varela_seeds), cfg.varela_window)
        rows.append((s, mean, se, wall, False))
    out = []
    w0, w1 = cfg.varela_window
    for s, mean, se, wall, is_ref in rows:
        for k in ("S", "L", "bonds", "closure"):
            absolute = k == "closure"
            scale = 1.0 if absolute else (ref[k] or math.nan)
            err = abs(mean[k] - ref[k]) / scale
            noise = (ref_se[k] if is_ref else math.hypot(se[k], ref_se[k])) / scale
            out.append(Result("varela", k, s.label, s.dt, s.iterations, s.max_move, wall, mean[k], ref[k],
                              math.nan if is_ref else err, noise,
                              note=("reference, " if is_ref else "") + f"window {w0:g}-{w1:g} s"))
    return out


# ---- 5. bonds: spring-bonded chains -------------------------------------------
def bonds_model(n: int):
    side = 30.0 * math.sqrt(n / 250)
    return _load_text(f"""
world {{ size {side:.2f} x {side:.2f}; brownian 4; damping 0.3 }}
type M {{ shape circle 0.6; mass 2; valence 2; bond spring 4 0.5 }}
type W {{ shape circle 0.6; mass 2 }}
place {n} M random
bonding: M^n + M -> M^(n+1)  where ring >= 5
wear:    M -> W @ 0.01
renew:   W -> M @ 0.05
""")


def bond_stretches(sim) -> list[float]:
    """|length / rest − 1| of every bond (springs between two bodies; tethers to the static body skipped)."""
    import pymunk

    static = sim.space.static_body
    out = []
    for c in sim.space.constraints:
        if isinstance(c, pymunk.DampedSpring) and c.a is not static and c.b is not static and c.rest_length > 0:
            out.append(abs((c.a.position - c.b.position).length / c.rest_length - 1))
    return out


def bench_bonds(cfg: Config) -> list[Result]:
    """Mean and max bond stretch sampled every 0.5 s after the chains have formed."""
    model = bonds_model(cfg.bonds_n)
    out = []
    for s in ladder(cfg.dts, cfg.steps_iterations, iterations_at=cfg.bonds_iterations_at or (BASE_DT,),
                    max_move_at=cfg.bonds_max_move_at):
        sim = s.simulation(model, seed=1)
        n_step, _ = _stepper(sim, 0.5)
        stretch: list[float] = []
        rests: list[float] = []
        wall = 0.0
        while sim.t < cfg.bonds_time - 1e-9:
            wall += _advance(sim, n_step)
            if sim.t >= cfg.bonds_window_start - 1e-9:
                stretch += bond_stretches(sim)
                rests += [c.rest_length for p in sim.particles for c in p.bonds.values()]
        a = np.array(stretch) if stretch else np.array([math.nan])
        note = f"{sim.n_bonds} bonds, mean rest {np.mean(rests):.3f}" if rests else "no bonds"
        wps = wall / sim.t
        sim.close()
        out.append(Result("bonds", "mean", s.label, s.dt, s.iterations, s.max_move, wps, float(np.mean(a)), 0.0,
                          float(np.mean(a)), note=note))
        out.append(Result("bonds", "max", s.label, s.dt, s.iterations, s.max_move, wps, float(np.max(a)), 0.0,
                          float(np.max(a)), note=note))
    return out


# ---- 6. speed: whole processes against bare pymunk -----------------------------
def _process_seconds(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {done.stderr.strip()[-500:]}")
    return wall


def big_varela_text(n: int) -> str:
    """varela.lqa with n S at the paper's density: a square arena of side 30·√(n/701), one K."""
    text = VARELA.read_text()
    side = 30.0 * math.sqrt(n / 701)
    text, k1 = re.subn(r"size\s+30\s*x\s*30", f"size {side:.3f} x {side:.3f}", text)
    text, k2 = re.subn(r"place\s+700\s+S\s+random", f"place {n} S random", text)
    if not (k1 and k2):
        raise RuntimeError("models/varela.lqa no longer has 'size 30 x 30' and 'place 700 S random'")
    return text


def speed_pair(lqa_cmd: list[str], bare_cmd: list[str], repeats: int) -> tuple[float, float]:
    """Median of ``repeats`` for each command, run alternately so that both see the same load."""
    a, b = [], []
    for _ in range(repeats):
        a.append(_process_seconds(lqa_cmd))
        b.append(_process_seconds(bare_cmd))
    return float(np.median(a)), float(np.median(b))


def bench_speed(cfg: Config) -> list[Result]:
    """``python -m lqa run`` of varela as a whole process against ``benchmarks/bare_pymunk.py``."""
    if not (VARELA.exists() and BARE.exists()):
        print("speed: models/varela.lqa or benchmarks/bare_pymunk.py not found, skipped", flush=True)
        return []
    py = sys.executable
    out = []
    cases = [(701, VARELA, cfg.speed_time)]
    with tempfile.TemporaryDirectory(prefix="lqa-bench-") as tmp:
        if cfg.speed_big:
            big = Path(tmp) / "varela_big.lqa"
            big.write_text(big_varela_text(cfg.speed_big_n))
            cases.append((cfg.speed_big_n + 1, big, cfg.speed_big_time))
        for n, path, t in cases:
            lqa_cmd = [py, "-m", "lqa", "run", str(path), "--time", f"{t:g}", "--quiet", "--force", "--out",
                       str(Path(tmp) / f"run{n}")]
            bare_cmd = [py, str(BARE), str(path), "--time", f"{t:g}"]  # the same scene without its rules
            lqa_s, bare_s = speed_pair(lqa_cmd, bare_cmd, cfg.speed_repeats)
            ratio = lqa_s / bare_s
            out.append(Result("speed", "process_s", f"{n} bodies, {t:g} s at dt=1/60", 1 / 60, BASE_ITERATIONS, None,
                              lqa_s / t, lqa_s, bare_s, math.nan,
                              note=f"lqa/bare = {ratio:.2f} (median of {cfg.speed_repeats}, interleaved)"))
    return out


BENCHMARKS: dict[str, Callable[[Config], list[Result]]] = {
    "temperature": bench_temperature,
    "decay": bench_decay,
    "contact": bench_contact,
    "varela": bench_varela,
    "bonds": bench_bonds,
    "speed": bench_speed,
}


def _machine() -> str:
    import platform

    import pymunk

    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import hashlib

    engine = hashlib.sha1((PACKAGE / "engines" / "liquid.py").read_bytes()).hexdigest()[:10]
    load = f", load average {os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else ""
    return (f"{os.cpu_count()} cpus ({cpu}), python {platform.python_version()}, pymunk {pymunk.version}, "
            f"engines/liquid.py sha1 {engine}{load}")


def main(quick: bool, out: Path, only: list[str] | None, config: Config | None = None) -> int:
    """Run the benchmarks, print a table for each, write OUT/bench.csv and OUT/pareto.png.

    ``config`` overrides the sizes that ``quick`` picks (the tests use ``Config.tiny()``).
    """
    cfg = config or (Config.quick() if quick else Config.full())
    names = list(BENCHMARKS) if not only else [n.strip() for n in only if n.strip()]
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        print(f"lqa bench: unknown benchmark {', '.join(unknown)}; choose from {', '.join(BENCHMARKS)}",
              file=sys.stderr)
        return 2
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"lqa bench ({cfg.name}): {_machine()}", flush=True)
    results: list[Result] = []
    t_all = time.perf_counter()
    for name in names:
        t0 = time.perf_counter()
        rows = BENCHMARKS[name](cfg)
        fill_rel_wall(rows)
        results += rows
        print(f"\n## {name} ({time.perf_counter() - t0:.1f} s)\n", flush=True)
        if rows:
            print(format_table(rows), flush=True)
            print(format_notes(rows), flush=True)
        write_csv(results, out / "bench.csv")  # after each benchmark: a crash keeps what was measured
    plotted = [r for r in results if not math.isnan(r.error)]
    if plotted:
        plot_pareto(plotted, out / "pareto.png")
    print(f"\nwrote {out / 'bench.csv'}" + (f" and {out / 'pareto.png'}" if plotted else "")
          + f" in {time.perf_counter() - t_all:.1f} s", flush=True)
    return 0
