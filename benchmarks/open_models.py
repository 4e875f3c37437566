"""Lotka-Volterra and Michaelis-Menten in the liquid, against mass action.

Each runs its model in models/ over several seeds through the engine interface
(as ``lqa run`` does), and measures the effective second-order rate constant
of its contact rule straight from the run: the number of firings divided by
the integral over time of (count of hubs) x (count of partners) / Area,

    k' = firings / integral(N_hub N_partner / Area dt)     (an area per second),

integrated at every step. With k' the mass-action ODE has no free parameter.

    nice -n 10 python benchmarks/open_models.py mm    # Michaelis-Menten: P(t) against the ODE, docs/img/mm-ode.png
    nice -n 10 python benchmarks/open_models.py lv    # Lotka-Volterra over seeds, docs/img/lv-open.png

The numbers go to standard output and runs/open-models/{mm,lv}.json.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa import load  # noqa: E402
from lqa.engines import make_engine  # noqa: E402

OUT = ROOT / "runs" / "open-models"


def rk4(f, y0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Classic fourth-order Runge-Kutta on the grid t (fine enough for these smooth ODEs)."""
    ys = [np.asarray(y0, float)]
    for t0, t1 in zip(t[:-1], t[1:]):
        h, y = t1 - t0, ys[-1]
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        ys.append(y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    return np.array(ys)


def simulate(model, seed: int, time: float, every: float, hub: str, partner: str, rule: str,
             stop=None) -> dict:
    """Counts at every sample, and the pieces of k' for one contact rule, integrated per step."""
    sim = make_engine(model, seed=seed)
    names = [t.name for t in model.types]
    index = [r.name for r in model.rules].index(rule)
    area = model.world.size[0] * model.world.size[1]
    per_sample = int(round(every / sim.dt))
    n_steps = int(round(time / sim.dt))
    rows, exposure = [], 0.0
    for step in range(n_steps + 1):
        c = sim.counts()
        if step % per_sample == 0:
            rows.append([sim.t] + [c[n] for n in names])
            if stop is not None and stop(c):
                break
        if step == n_steps:
            break
        exposure += c[hub] * c[partner] / area * sim.dt  # the mass-action rate's integral, step by step
        sim.step()
    inv = sim.invariants
    books = sim.total_mass() - inv.expected_mass()
    return {"rows": np.array(rows, float), "names": names, "firings": int(sim.events[index]),
            "exposure": exposure, "events": {r.name: int(n) for r, n in zip(model.rules, sim.events)},
            "books": books}


def contact_ring(model, hub: str, partner: str) -> float:
    """Area of the ring where the partner's outline is within the hub's sensor but does not overlap its body."""
    h, p = model.type(hub), model.type(partner)
    reach = (h.sensor or h.shape.radius) + p.shape.radius
    return math.pi * (reach**2 - (h.shape.radius + p.shape.radius) ** 2)


# ---- Michaelis-Menten -------------------------------------------------------
def michaelis_menten(args) -> dict:
    model = load(ROOT / "models" / "michaelis-menten.lqa")
    rate = {r.name: r.rate for r in model.rules}
    area = model.world.size[0] * model.world.size[1]
    runs = [simulate(model, s, args.time, 1.0, "E", "S", "binding") for s in range(1, args.seeds + 1)]
    k1_each = np.array([r["firings"] / r["exposure"] for r in runs])
    k1 = float(k1_each.mean())
    k1_se = float(k1_each.std(ddof=1) / math.sqrt(k1_each.size))
    ring = contact_ring(model, "E", "S")
    names = runs[0]["names"]
    n = min(len(r["rows"]) for r in runs)
    t = runs[0]["rows"][:n, 0]
    mean = np.mean([r["rows"][:n, 1:] for r in runs], axis=0)
    col = {nm: i for i, nm in enumerate(names)}
    e0, s0 = mean[0, col["E"]], mean[0, col["S"]]
    km1, k2 = rate["unbinding"], rate["catalysis"]

    def ode(kb):
        def f(y):
            s, es, p = y
            e = e0 - es
            bind = kb * e * s / area
            return np.array([-bind + km1 * es, bind - (km1 + k2) * es, k2 * es])
        fine = np.linspace(0, t[-1], 20 * len(t) - 19)
        return rk4(f, [s0, 0.0, 0.0], fine)[::20]

    sol, sol_geo = ode(k1), ode(rate["binding"] * ring)
    p_sim = mean[:, col["P"]]
    dev = np.abs(p_sim - sol[:, 2]) / s0
    p_sd = np.std([r["rows"][:n, 1 + col["P"]] for r in runs], axis=0, ddof=1) / math.sqrt(len(runs))
    result = {"seeds": args.seeds, "time": args.time, "area": area, "E0": e0, "S0": s0,
              "k1_per_contact": rate["binding"], "k_minus1": km1, "k2": k2,
              "k1_eff": k1, "k1_eff_se": k1_se, "k1_geometric": rate["binding"] * ring, "contact_ring": ring,
              "K_M_ode_counts": (km1 + k2) / k1 * area,
              "max_abs_dP_over_S0": float(dev.max()), "rms_dP_over_S0": float(np.sqrt(np.mean(dev**2))),
              "max_se_P_over_S0": float(p_sd.max() / s0),
              "books_max_error": max(abs(r["books"]) for r in runs)}
    print(f"Michaelis-Menten over {args.seeds} seeds, {args.time:g} s: k1' measured = {k1:.3f} +- {k1_se:.3f} "
          f"(area/s), geometric k1 x ring = {rate['binding']:g} x {ring:.3f} = {rate['binding'] * ring:.3f}; "
          f"K_M = (k-1 + k2) Area / k1' = {result['K_M_ode_counts']:.0f} bodies")
    print(f"  P(t) against the ODE with the measured k1': max |dP| / S0 = {dev.max():.4f}, "
          f"rms {result['rms_dP_over_S0']:.4f} (s.e. of the mean P at most {result['max_se_P_over_S0']:.4f} S0)")
    fig_mm(t, mean, col, sol, sol_geo, runs, n, result, args.figure or str(ROOT / "docs" / "img" / "mm-ode.png"))
    return result


def fig_mm(t, mean, col, sol, sol_geo, runs, n, res, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    colors = {"S": "#8fb3d9", "ES": "#9467bd", "P": "#2ca02c"}
    for nm, j in (("S", 0), ("ES", 1), ("P", 2)):
        for r in runs:
            ax.plot(t, r["rows"][:n, 1 + col[nm]], color=colors[nm], lw=0.4, alpha=0.3)
        ax.plot(t, mean[:, col[nm]], color=colors[nm], lw=2, label=f"{nm}, mean of {len(runs)} seeds")
        ax.plot(t, sol[:, j], "k--", lw=1)
        ax.plot(t, sol_geo[:, j], "k:", lw=1)
    ax.plot([], [], "k--", label=f"ODE, measured k1' = {res['k1_eff']:.2f}")
    ax.plot([], [], "k:", label=f"ODE, geometric k1' = {res['k1_geometric']:.2f}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("bodies")
    ax.set_title("Michaelis-Menten in the liquid against mass action")
    ax.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(path)


# ---- Lotka-Volterra -----------------------------------------------------------
def lotka_volterra(args) -> dict:
    model = load(ROOT / "models" / "lotka-volterra.lqa")
    rate = {r.name: r.rate for r in model.rules}
    area = model.world.size[0] * model.world.size[1]
    # A run ends early when a species dies out (or the prey, freed of predators, fill the arena).
    stop = lambda c: c["Y"] == 0 or c["X"] == 0 or c["X"] > 2000  # noqa: E731
    runs = [simulate(model, s, args.time, 1.0, "X", "Y", "predation", stop) for s in range(1, args.seeds + 1)]
    b_each = np.array([r["firings"] / r["exposure"] for r in runs])
    b = float(b_each.mean())
    a, c = rate["birth"], rate["death"]
    periods, survived = [], []
    for r in runs:
        rows = r["rows"]
        survived.append(float(rows[-1, 0]))
        p = _acf_period(rows[:, 0], rows[:, 1])
        if p is not None:
            periods.append(p)
    result = {"seeds": args.seeds, "time": args.time, "area": area, "a": a, "c": c,
              "predation_per_contact": rate["predation"], "b_eff": b,
              "b_eff_se": float(b_each.std(ddof=1) / math.sqrt(b_each.size)),
              "b_geometric": rate["predation"] * contact_ring(model, "X", "Y"),
              "x_star": c * area / b, "y_star": a * area / b,
              "period_linear": 2 * math.pi / math.sqrt(a * c),
              "period_measured": float(np.mean(periods)) if periods else None,
              "period_se": float(np.std(periods, ddof=1) / math.sqrt(len(periods))) if len(periods) > 1 else None,
              "periods_per_seed": periods, "t_end_per_seed": survived,
              "extinct": [("Y" if r["rows"][-1, 2] == 0 else "X" if r["rows"][-1, 1] == 0 else None) for r in runs],
              "books_max_error": max(abs(r["books"]) for r in runs)}
    print(f"Lotka-Volterra over {args.seeds} seeds: b' measured = {b:.3f} +- {result['b_eff_se']:.3f} (area/s), "
          f"geometric {result['b_geometric']:.3f}; fixed point x* = {result['x_star']:.0f}, y* = {result['y_star']:.0f}")
    pm = result["period_measured"]
    print(f"  period (autocorrelation of X): {pm:.1f} +- {result['period_se'] or 0:.1f} s over {len(periods)} seeds "
          f"(linearised mass action 2 pi / sqrt(a c) = {result['period_linear']:.1f} s); runs ended at "
          f"{', '.join(f'{x:g}' for x in survived)} s, extinct: {result['extinct']}" if pm else "  no full cycle")
    fig_lv(runs, result, args.figure or str(ROOT / "docs" / "img" / "lv-open.png"))
    return result


def _acf_period(t: np.ndarray, x: np.ndarray) -> float | None:
    """The period of a noisy oscillation: the lag of the first maximum of its autocorrelation
    after the first negative lobe (None if the run is too short to show one)."""
    if len(x) < 20:
        return None
    y = x - x.mean()
    acf = np.correlate(y, y, mode="full")[len(y) - 1:]
    acf = acf / acf[0]
    neg = np.flatnonzero(acf < 0)
    if not neg.size:
        return None
    after = acf[neg[0]:len(y) // 2 + 1]
    if after.size < 3:
        return None
    i = int(np.argmax(after)) + neg[0]
    if acf[i] <= 0 or i >= len(y) // 2:
        return None
    return float(i * (t[1] - t[0]))


def fig_lv(runs, res, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=[2, 1])
    one, every, ph = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[:, 1])
    cmap = plt.get_cmap("tab10")
    rows = runs[0]["rows"]
    one.plot(rows[:, 0], rows[:, 1], color="#2ca02c", lw=1.3, label="prey X")
    one.plot(rows[:, 0], rows[:, 2], color="#d62728", lw=1.3, label="predator Y")
    one.axhline(res["x_star"], color="k", lw=0.6, ls=":", label="mass-action fixed point")
    one.set_ylabel("bodies")
    one.set_title("Lotka-Volterra with births and deaths: seed 1")
    one.legend(fontsize=8, loc="upper left")
    for i, r in enumerate(runs):
        rows = r["rows"]
        every.plot(rows[:, 0], rows[:, 1], color=cmap(i), lw=1.0, label=f"seed {i + 1}")
        ph.plot(rows[:, 1], rows[:, 2], color=cmap(i), lw=0.6)
    every.set_xlim(one.get_xlim())
    every.set_xlabel("t (s)")
    every.set_ylabel("prey X")
    every.set_title(f"prey over {len(runs)} seeds (a run stops when a species dies out)")
    every.legend(fontsize=7, ncol=3, loc="upper left")
    ph.plot([res["x_star"]], [res["y_star"]], "k*", ms=12, label="mass-action fixed point")
    ph.set_xlabel("prey X")
    ph.set_ylabel("predator Y")
    ph.set_title("phase plane, every seed")
    ph.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("which", choices=("mm", "lv"))
    ap.add_argument("--seeds", type=int, default=None, help="default 8 (mm), 6 (lv)")
    ap.add_argument("--time", type=float, default=None, help="default 120 s (mm), 200 s (lv)")
    ap.add_argument("--figure", default=None)
    args = ap.parse_args(argv)
    if args.which == "mm":
        args.seeds, args.time = args.seeds or 8, args.time or 120.0
        result = michaelis_menten(args)
    else:
        args.seeds, args.time = args.seeds or 6, args.time or 200.0
        result = lotka_volterra(args)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{args.which}.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
