"""Per-operation costs behind the reaction-heavy scene: a conversion, and keeping the kick rows current.

Usage: python benchmarks/floor_micro.py [N ...]   (default 2000 20000 100000)

In ``floor_scenes.reactive_text(N)`` after 1 s: the cpu time of converting 200
bodies A <-> B (same shape: retyped in place) and of the same conversions
through the remove-and-add path (what every conversion did before), each
followed by one kick (which patches, or rebuilds, the kick rows).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import floor_scenes  # noqa: E402
from lqa import load_text  # noqa: E402
from lqa.engines.liquid import LiquidEngine  # noqa: E402


def cost(sim: LiquidEngine, in_place: bool, k: int = 200) -> tuple[float, float]:
    """Seconds per conversion, and seconds of the next kick (rows patched or rebuilt)."""
    if not in_place:
        sim._same_geometry = lambda a, b: False  # the remove-and-add path
    a, b = sim.model.type_index("A"), sim.model.type_index("B")
    ps = [p for p in sim.particles if p.kind in (a, b)][:k]
    t0 = time.process_time()
    for p in ps:
        sim._convert(p, b if p.kind == a else a)
    t1 = time.process_time()
    if not in_place:
        sim._rows_dirty = True  # before this change every conversion marked the rows for a rebuild
    sim._kick()
    t2 = time.process_time()
    sim.space.step(sim.dt)
    sim._settle_retyped()
    return (t1 - t0) / k, t2 - t1


def main(argv=None) -> int:
    sizes = [int(a) for a in (argv or sys.argv[1:])] or [2000, 20000, 100000]
    print("| bodies | conversion in place | remove and add | kick after, rows patched | kick after, rows rebuilt |")
    print("|---:|---:|---:|---:|---:|")
    for n in sizes:
        sim = LiquidEngine(load_text(floor_scenes.reactive_text(n)), seed=1)
        sim.run_until(1.0)
        ip, kp = cost(sim, True)
        ra, kr = cost(sim, False)
        print(f"| {n} | {ip * 1e6:.0f} µs | {ra * 1e6:.0f} µs | {kp * 1e3:.2f} ms | {kr * 1e3:.2f} ms |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
