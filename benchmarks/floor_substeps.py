"""Does automatic sub-stepping cost more than the equally accurate smaller dt? (docs/performance.md)

Usage: nice -n 10 python benchmarks/floor_substeps.py [--repeats 5] [--time 50]

The ``thermostat`` scene of ``lqa bench`` (2000 elastic frictionless discs,
delta 15, damping 0.5, area fraction 0.0003) for 50 simulated seconds at
dt = 1/10 with ``max_move`` auto (which sub-steps it), and at the plain time
steps 1/60 and 1/10·1/n̄, where n̄ is the mean number of sub-steps the auto
run took per step (the equally fine plain dt). CPU seconds of the process
(not wall: the machine is shared), interleaved, median of the repeats, with
each run's mean kinetic energy against delta²/(2 gamma m) = 32.46.
``LQA_CODE=/path/to/checkout`` measures another version of lqa (e.g. before a change).
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, os.environ.get("LQA_CODE", str(Path(__file__).resolve().parent.parent)))

from bench import temperature_model  # noqa: E402  (benchmarks/bench.py, beside this script)
from lqa.engines.liquid import LiquidEngine  # noqa: E402


def one(model, dt: float, max_move, t_end: float) -> tuple[float, float, float]:
    sim = LiquidEngine(model, seed=1, dt=dt, max_move=max_move)
    t0 = time.process_time()
    ke = []
    every = max(1, int(round(1.0 / dt)))
    n_steps = int(round(t_end / dt))
    for i in range(n_steps):
        sim.step()
        if i % every == 0:
            ke.append(sim.observe()["ke"])
    return time.process_time() - t0, (sim.substeps_taken + sim.steps) / sim.steps, statistics.fmean(ke)


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--time", type=float, default=50.0)
    args = p.parse_args(argv)
    model = temperature_model(2000, 0.0003)
    print(f"load average before: {os.getloadavg()}")
    _, nbar, _ = one(model, 0.1, "auto", 5.0)
    fine = 1 / (10 * math.ceil(nbar * 10) / 10)  # 1/10 divided by n̄ rounded up: at least as fine
    settings = [("dt 1/10, max_move auto", 0.1, "auto"), ("dt 1/60", 1 / 60, None),
                (f"dt 1/{1 / fine:.0f} (as fine as auto's mean sub-step)", fine, None)]
    cpu: dict[str, list[float]] = {s[0]: [] for s in settings}
    info = {}
    for _ in range(args.repeats):
        for label, dt, mm in settings:
            c, n, ke = one(model, dt, mm, args.time)
            cpu[label].append(c)
            info[label] = (n, ke)
    base = settings[0][0]
    print(f"| setting | pymunk steps per dt | cpu s per {args.time:g} s (median) | runs | auto / this | mean KE (32.46) |")
    print("|---|---:|---:|---|---:|---:|")
    for label, ts in cpu.items():
        n, ke = info[label]
        print(f"| {label} | {n:.2f} | {statistics.median(ts):.2f} | {', '.join(f'{x:.2f}' for x in ts)} | "
              f"{statistics.median([a / b for a, b in zip(cpu[base], ts)]):.2f} | {ke:.2f} |")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
