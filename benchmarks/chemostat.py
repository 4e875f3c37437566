"""The open chemostat against its analytic steady state: N* = k_in * Area / k_out.

Runs models/chemostat.lqa (0 -> A @ k_in, A -> 0 @ k_out) for several seeds
with ``lqa.runtime.runner.run`` (as ``lqa run`` does), then

- the steady-state count: each seed's time average of A over [warmup, time]
  is one independent estimate; their mean and its standard error over seeds
  are compared with N* (the issue asks for agreement within 2 %);
- the approach: the mean over seeds of A(t) against N*(1 - exp(-k_out t));
- the fluctuations: the pooled steady-state counts against Poisson(N*), the
  stationary law of an immigration-death process;
- the books: mass_end = mass_start + mass_in - mass_out on every run.

    nice -n 10 python benchmarks/chemostat.py                 # 12 seeds x 1080 s, ~4 min
    nice -n 10 python benchmarks/chemostat.py --seeds 2 --time 200   # a quick look

Writes runs/chemostat/seed-N/ (counts.csv, run.json), runs/chemostat/summary.json
and the figure docs/img/chemostat.png.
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
from lqa.lang.open import source_region  # noqa: E402
from lqa.runtime.runner import RunOptions, run  # noqa: E402


def rates(model) -> tuple[float, float, float]:
    """k_in, the source's area and k_out, read from the model's two rules."""
    source = next(r for r in model.rules if r.is_source)
    sink = next(r for r in model.rules if r.is_sink)
    return float(source.rate), source_region(source, model.world).area, float(sink.rate)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=str(ROOT / "models" / "chemostat.lqa"))
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--time", type=float, default=1080.0)
    ap.add_argument("--warmup", type=float, default=80.0, help="seconds left out before averaging (default 80)")
    ap.add_argument("--out", default=str(ROOT / "runs" / "chemostat"))
    ap.add_argument("--figure", default=str(ROOT / "docs" / "img" / "chemostat.png"))
    args = ap.parse_args(argv)

    model = load(args.model)
    k_in, area, k_out = rates(model)
    n_star = k_in * area / k_out
    out = Path(args.out)
    series, estimates, books = [], [], []
    t = None
    for seed in range(1, args.seeds + 1):
        d = out / f"seed-{seed}"
        summary = run(model, RunOptions(time=args.time, seed=seed, every=1.0, out=d, quiet=True))
        data = np.genfromtxt(d / "counts.csv", delimiter=",", names=True)
        t, a = data["t"], data["A"]
        series.append(a)
        estimates.append(float(a[t >= args.warmup].mean()))
        inv = summary["invariants"]
        books.append(inv["mass_end"] - (inv["mass_start"] + inv["mass_in"] - inv["mass_out"]))
        print(f"seed {seed}: mean A over [{args.warmup:g}, {args.time:g}] s = {estimates[-1]:.2f}, "
              f"refused {summary['refused']['inflow']}, books off by {books[-1]:g}", flush=True)
    est = np.array(estimates)
    mean = float(est.mean())
    se = float(est.std(ddof=1) / math.sqrt(est.size)) if est.size > 1 else float("nan")
    rel = mean / n_star - 1
    pooled = np.concatenate([s[t >= args.warmup] for s in series])
    result = {
        "model": args.model, "seeds": args.seeds, "time": args.time, "warmup": args.warmup,
        "k_in": k_in, "area": area, "k_out": k_out, "n_star": n_star,
        "mean": mean, "standard_error": se, "relative_error": rel, "within_2_percent": abs(rel) < 0.02,
        "z": (mean - n_star) / se if se > 0 else None,
        "variance_over_mean": float(pooled.var() / pooled.mean()),
        "per_seed": estimates, "books_max_error": float(max(abs(b) for b in books)),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"N* = {k_in:g} * {area:g} / {k_out:g} = {n_star:g}; measured {mean:.2f} +- {se:.2f} (s.e. over "
          f"{est.size} seeds), {100 * rel:+.2f} % ({result['z']:+.2f} s.e.); variance/mean = "
          f"{result['variance_over_mean']:.3f} (Poisson: 1); books off by at most {result['books_max_error']:g}")
    figure(t, np.array(series), pooled, n_star, k_out, args, mean, se)
    return 0 if result["within_2_percent"] else 1


def figure(t, series, pooled, n_star, k_out, args, mean, se) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, hx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    for s in series:
        ax.plot(t, s, lw=0.5, alpha=0.35, color="#1f77b4")
    ax.plot(t, series.mean(axis=0), lw=1.5, color="#1f77b4", label=f"mean of {len(series)} seeds")
    ax.plot(t, n_star * (1 - np.exp(-k_out * t)), "k--", lw=1.2, label=r"$N^*(1-e^{-k_{out}t})$")
    ax.axhline(n_star, color="k", lw=0.6)
    ax.axvspan(args.warmup, t[-1], color="0.9", zorder=0, label="averaged")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("A")
    ax.set_title(f"Open chemostat: N* = {n_star:g}, measured {mean:.1f} ± {se:.1f}")
    ax.legend(loc="lower right", fontsize=8)
    lo, hi = int(pooled.min()), int(pooled.max())
    bins = np.arange(lo, hi + 2) - 0.5
    hx.hist(pooled, bins=bins, density=True, color="#1f77b4", alpha=0.6, label="steady state, pooled")
    k = np.arange(lo, hi + 1)
    pmf = np.exp(k * math.log(n_star) - n_star - np.array([math.lgamma(x + 1) for x in k]))
    hx.plot(k, pmf, "k-", lw=1.2, label=f"Poisson({n_star:g})")
    hx.set_xlabel("A")
    hx.set_ylabel("probability")
    hx.legend(fontsize=8)
    fig.tight_layout()
    Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    print(args.figure)


if __name__ == "__main__":
    raise SystemExit(main())
