"""models/spheres-million.lqa: cost per step, peak memory, and its counts against the steady state.

Two parts (docs/spheres.md, "A million bodies, open"):

    python benchmarks/spheres_million.py cost --steps 80        # in this process: start-up, cpu per step, RSS
    python benchmarks/spheres_million.py counts runs/spheres-million --from 6   # a run folder's counts

``cost`` builds the engine (placement of 10^6 discs included), takes one step (a cold numba cache
compiles there) and then times ``--steps`` steps with ``time.process_time``; memory is the peak
resident set size of the process (``ru_maxrss``), before the engine and at the end. ``counts`` reads
counts.csv of a run of the model (``lqa run models/spheres-million.lqa --time 12 --out DIR``) and
sets the mean from ``--from`` on against N* = k_in·Area/k_out and the step-sampled S/p, with the
model's standard error: a Poisson count whose samples Δt apart correlate as exp(−k_out Δt).
"""
from __future__ import annotations

import argparse
import csv
import math
import resource
import time
from pathlib import Path

MODEL = Path(__file__).resolve().parent.parent / "models" / "spheres-million.lqa"


def peak_rss_bytes() -> int:
    """Peak resident set size of this process (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def cost(steps: int) -> None:
    from lqa import load
    from lqa.engines import make_engine

    model = load(str(MODEL))
    import numba  # noqa: F401  (imported before the first reading, so it counts as the interpreter's)

    rss0 = peak_rss_bytes()
    t0 = time.process_time()
    with make_engine(model) as sim:
        t1 = time.process_time()
        sim.step()
        t2 = time.process_time()
        for _ in range(steps):
            sim.step()
        t3 = time.process_time()
        n = sim._n
    rss1 = peak_rss_bytes()
    per_step = (t3 - t2) / steps
    print(f"bodies at the end: {n}")
    print(f"start-up (placement and engine): {t1 - t0:.2f} s cpu; first step (compile or cache load): {t2 - t1:.2f} s")
    print(f"cpu per step over {steps} steps: {per_step:.4f} s = {per_step / n * 1e6:.3f} us per particle-step")
    print(f"peak RSS: {rss0 / 2**20:.0f} MiB before the engine, {rss1 / 2**20:.0f} MiB at the end; "
          f"{(rss1 - rss0) / n:.0f} bytes per body over the pre-engine RSS, {rss1 / n:.0f} in all")


def counts(folder: Path, start: float, k_in: float = 0.24, area: float = 4e6, k_out: float = 1.0,
           dt: float = 1 / 40) -> None:
    with open(folder / "counts.csv", newline="") as f:
        rows = [(float(r["t"]), int(r["A"])) for r in csv.DictReader(f)]
    x = [a for t, a in rows if t >= start]
    m = sum(x) / len(x)
    var = sum((a - m) ** 2 for a in x) / (len(x) - 1)
    lag = sum((x[i] - m) * (x[i + 1] - m) for i in range(len(x) - 1)) / ((len(x) - 1) * var) if var else 0.0
    n_star = k_in * area / k_out
    s_over_p = k_in * area * dt / (1 - math.exp(-k_out * dt))
    # The standard error from the model, not from a handful of samples: a Poisson(S/p) count whose
    # samples Δt apart correlate as exp(−k_out Δt) (an immigration-death process).
    rho = math.exp(-k_out * (rows[1][0] - rows[0][0]))
    se = math.sqrt(s_over_p / len(x) * (1 + rho) / (1 - rho))
    print("t, A:", ", ".join(f"{t:g}: {a}" for t, a in rows))
    print(f"mean of A from {start:g} s on ({len(x)} samples): {m:.0f} ± {se:.0f} (sd {math.sqrt(var):.0f}, "
          f"lag-1 autocorrelation {lag:.2f}; the model's: Poisson sd {math.sqrt(s_over_p):.0f}, "
          f"autocorrelation {rho:.2f})")
    print(f"N* = k_in·Area/k_out = {n_star:.0f}: {(m / n_star - 1) * 100:+.2f} % ({(m - n_star) / se:+.1f} s.e.)")
    print(f"S/p = k_in·Area·dt/(1 − e^(−k_out dt)) = {s_over_p:.0f}: {(m / s_over_p - 1) * 100:+.3f} % "
          f"({(m - s_over_p) / se:+.1f} s.e.)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("cost")
    c.add_argument("--steps", type=int, default=80)
    k = sub.add_parser("counts")
    k.add_argument("folder", type=Path)
    k.add_argument("--from", dest="start", type=float, default=6.0)
    args = ap.parse_args(argv)
    if args.what == "cost":
        cost(args.steps)
    else:
        counts(args.folder, args.start)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
