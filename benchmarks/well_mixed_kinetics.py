"""The well-mixed engine's mean trajectories against the mass-action ODE.

Three models of models/well-mixed/ (A + B <-> C, Michaelis-Menten,
Lotka-Volterra) run over many seeds through the engine interface, as ``lqa run``
does; the mean count of each type at each second is held against the solution
of the model's mass-action ODE (scipy's solve_ivp, rtol 1e-10), in which each
rule ``@ k`` contributes ``k x prod_T n_T^m_T / m_T!`` per second: the
deterministic limit of the same propensities. For each type it prints

- the largest |mean - ODE| over the sampled times, in bodies;
- the same divided by the standard error of the mean at that time (the
  seeds' standard deviation over sqrt(seeds)): about 2 to 3 for a curve that
  agrees within noise over a hundred samples;
- the largest standard error.

The SSA's mean is not the ODE's solution for rules of two bodies: it differs by
terms of relative order 1/N (the exact equilibrium of A + B <-> C is 100.11, not
100), so with enough seeds it shows. Lotka-Volterra's ODE cycles are neutral,
and demographic noise spreads the seeds' phases and grows their amplitudes, so
its mean departs from the ODE cycle within a period or two: that is expected,
and shown over the first period and over four.

    python benchmarks/well_mixed_kinetics.py            # ~30 s on one core
    python benchmarks/well_mixed_kinetics.py --seeds 100 --no-figure

The numbers land in runs/well-mixed-kinetics/summary.json, the figure in
docs/img/well-mixed-kinetics.png.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time as clock
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa import load  # noqa: E402
from lqa.engines import make_engine  # noqa: E402
from lqa.chem.rulekinds import kind_of  # noqa: E402

MODELS = ROOT / "models" / "well-mixed"
OUT = ROOT / "runs" / "well-mixed-kinetics"
FIGURE = ROOT / "docs" / "img" / "well-mixed-kinetics.png"

CASES = {  # model file, time, windows over which the deviation is reported
    "bimolecular": ("bimolecular.lqa", 60.0, [(0.0, 60.0)]),
    "michaelis-menten": ("michaelis-menten.lqa", 120.0, [(0.0, 120.0)]),
    "lotka-volterra": ("lotka-volterra.lqa", 125.0, [(0.0, 31.4), (0.0, 125.0)]),
}


def mass_action(model):
    """dn/dt of the model's mass-action ODE, in counts, and the initial counts."""
    names = [t.name for t in model.types]
    index = {n: i for i, n in enumerate(names)}
    area = model.world.size[0] * model.world.size[1]
    terms = []  # (k, [(type, m)], change vector)
    for r in model.rules:
        change = np.zeros(len(names))
        take: dict[int, int] = {}
        for t in r.reactants:
            change[index[t.type]] -= t.count
            take[index[t.type]] = take.get(index[t.type], 0) + t.count
        for t in r.products:
            change[index[t.type]] += t.count
        k = float(r.rate) * (area if kind_of(r).name == "source" else 1.0)
        terms.append((k, [(i, m, math.factorial(m)) for i, m in take.items()], change))

    def f(_t, y):
        dy = np.zeros_like(y)
        for k, take, change in terms:
            rate = k
            for i, m, fact in take:
                rate *= max(y[i], 0.0) ** m / fact
            dy += rate * change
        return dy

    y0 = np.zeros(len(names))
    for p in model.placements:
        y0[index[p.type]] += p.count
    return f, y0, names


def exact_ab_equilibrium(model) -> float:
    """The mean of C in the stationary law of the chemical master equation of A + B <-> C (closed, A = B)."""
    k, kb = (float(r.rate) for r in model.rules)
    n = sum(p.count for p in model.placements if p.type == "A")
    logp = np.concatenate(([0.0], np.cumsum([math.log(k * (n - c) ** 2 / (kb * (c + 1))) for c in range(n)])))
    pi = np.exp(logp - logp.max())
    return float((pi / pi.sum() * np.arange(n + 1)).sum())


def ensemble(model, seeds: int, time: float) -> np.ndarray:
    """Counts (seeds, samples, types) at t = 0, 1, ..., time."""
    n = int(round(time)) + 1
    names = [t.name for t in model.types]
    out = np.zeros((seeds, n, len(names)))
    for s in range(seeds):
        sim = make_engine(model, seed=s + 1)
        for j in range(n):
            sim.run_until(float(j))
            c = sim.counts()
            out[s, j] = [c[x] for x in names]
    return out


def compare(name: str, seeds: int) -> dict:
    file, time, windows = CASES[name]
    model = load(MODELS / file)
    t = np.arange(int(round(time)) + 1, dtype=float)
    wall = clock.perf_counter()
    counts = ensemble(model, seeds, time)
    wall = clock.perf_counter() - wall
    f, y0, names = mass_action(model)
    ode = solve_ivp(f, (0.0, time), y0, t_eval=t, rtol=1e-10, atol=1e-10, method="LSODA").y.T
    mean = counts.mean(axis=0)
    se = counts.std(axis=0, ddof=1) / math.sqrt(seeds)
    out = {"model": f"models/well-mixed/{file}", "seeds": seeds, "time": time, "wall_seconds": wall,
           "t": t.tolist(), "mean": mean.tolist(), "se": se.tolist(), "ode": ode.tolist(), "types": names,
           "windows": []}
    for lo, hi in windows:
        w = (t >= lo) & (t <= hi + 1e-9)
        per = {}
        for i, n in enumerate(names):
            dev = np.abs(mean[w, i] - ode[w, i])
            z = dev / np.where(se[w, i] > 0, se[w, i], np.inf)
            j = int(np.argmax(dev))
            per[n] = {"max_dev": float(dev.max()), "at_t": float(t[w][j]), "max_dev_over_se": float(z.max()),
                      "rms_dev_over_se": float(np.sqrt(np.mean(z ** 2))), "max_se": float(se[w, i].max()),
                      "max_ode": float(np.abs(ode[w, i]).max())}
        out["windows"].append({"window": [lo, hi], "types": per})
    if name == "bimolecular":  # the equilibrium: each seed's time average over [20, 60] s (6 relaxation times in)
        w = t >= 20
        per_seed = counts[:, w, names.index("C")].mean(axis=1)
        out["equilibrium"] = {"mean": float(per_seed.mean()), "se": float(per_seed.std(ddof=1) / math.sqrt(seeds)),
                              "exact": exact_ab_equilibrium(model), "mass_action": float(ode[-1, names.index("C")])}
    if name == "lotka-volterra":
        out["extinct_by_end"] = int(((counts[:, -1, 0] == 0) | (counts[:, -1, 1] == 0)).sum())
    return out


def report(name: str, r: dict) -> None:
    print(f"\n{name}: {r['model']}, {r['seeds']} seeds x {r['time']:g} s ({r['wall_seconds']:.1f} s of CPU)")
    for w in r["windows"]:
        lo, hi = w["window"]
        print(f"  t in [{lo:g}, {hi:g}] s")
        print(f"    {'type':<6} {'max |mean - ODE|':>17} {'at t':>6} {'/ s.e.':>7} {'rms / s.e.':>10} "
              f"{'max s.e.':>9} {'max ODE':>8}")
        for n, v in w["types"].items():
            print(f"    {n:<6} {v['max_dev']:>17.2f} {v['at_t']:>6g} {v['max_dev_over_se']:>7.2f} "
                  f"{v['rms_dev_over_se']:>10.2f} {v['max_se']:>9.2f} {v['max_ode']:>8.1f}")
    if "equilibrium" in r:
        e = r["equilibrium"]
        print(f"  equilibrium C, time average over [20, 60] s: {e['mean']:.2f} +- {e['se']:.2f} (s.e.); "
              f"master equation {e['exact']:.2f}, mass action {e['mass_action']:.2f}")
    if "extinct_by_end" in r:
        print(f"  seeds in which a species died out by t = {r['time']:g} s: {r['extinct_by_end']}")


def figure(results: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, (name, r) in zip(axes, results.items()):
        t = np.array(r["t"])
        mean, se, ode = np.array(r["mean"]), np.array(r["se"]), np.array(r["ode"])
        for i, n in enumerate(r["types"]):
            line, = ax.plot(t, mean[:, i], lw=1.5, label=f"{n}: mean of {r['seeds']} seeds")
            ax.fill_between(t, mean[:, i] - 2 * se[:, i], mean[:, i] + 2 * se[:, i], color=line.get_color(),
                            alpha=0.25, lw=0)
            ax.plot(t, ode[:, i], "k--", lw=0.9)
        ax.plot([], [], "k--", lw=0.9, label="mass-action ODE")
        ax.set_title(name)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("count")
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("well-mixed engine (Gillespie): mean ± 2 s.e. over seeds, against the mass-action ODE")
    fig.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(FIGURE, dpi=90)
    print(f"\nfigure: {FIGURE.relative_to(ROOT)}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=400, help="seeds per model (default 400)")
    ap.add_argument("--only", choices=sorted(CASES), action="append", help="run only these models")
    ap.add_argument("--no-figure", action="store_true")
    args = ap.parse_args(argv)
    results = {}
    for name in args.only or CASES:
        results[name] = compare(name, args.seeds)
        report(name, results[name])
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "summary.json").write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nnumbers: {(OUT / 'summary.json').relative_to(ROOT)}")
    if not args.no_figure and len(results) == len(CASES):
        figure(results)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
