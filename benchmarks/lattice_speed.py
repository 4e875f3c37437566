"""Steps per second of the lattice engine at 10 x 10 and 200 x 200, for docs/lattice.md (not a test).

    nice -n 10 python benchmarks/lattice_speed.py

The 200 x 200 world is models/varela-ca.lqa scaled up: 400 catalysts, one at
the reference's place in each 10 x 10 block, and substrate in every other
cell. Each size is timed (CPU time of this process, so that other jobs on a
shared machine do not count) three times, interleaved, and the median is kept:
``step`` alone, and ``step`` plus ``observe`` every step (what ``lqa run``
does with a row every step). Also the share of a step spent in each phase.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa import load_text  # noqa: E402
from lqa.engines import make_engine  # noqa: E402

BASE = (ROOT / "models" / "varela-ca.lqa").read_text()


def scaled(blocks: int) -> str:
    """varela-ca.lqa on a (10 * blocks)^2 grid with one catalyst per 10 x 10 block."""
    side = 10 * blocks
    text = BASE.replace("size 10 x 10", f"size {side} x {side}")
    places = []
    for bx in range(blocks):
        for by in range(blocks):
            # the reference's (x=4, y=4) of each block, in lqa's centred, y-up coordinates
            x = bx * 10 + 4 - side / 2 + 0.5
            y = side / 2 - 0.5 - (by * 10 + 4)
            places.append(f"place 1 K at ({x:g}, {y:g})")
    text = text.replace("place 1 K at (-0.5, 0.5)   # the reference's (x=4, y=4)", "\n".join(places))
    return text.replace("place 99 S random", f"place {side * side - blocks * blocks} S random")


def timed(model, steps: int, observe: bool, warm: int) -> float:
    sim = make_engine(model, seed=1)
    for _ in range(warm):  # past the start, where nothing is bonded yet
        sim.step()
    t0 = time.process_time()  # CPU time: the machine is shared, wall time would measure the neighbours
    for _ in range(steps):
        sim.step()
        if observe:
            sim.observe()
    return steps / (time.process_time() - t0)


def phases(model, steps: int, warm: int) -> dict[str, float]:
    sim = make_engine(model, seed=1)
    for _ in range(warm):
        sim.step()
    spent = dict.fromkeys(("holes", "steppers", "contact", "spontaneous"), 0.0)
    for _ in range(steps):
        t = time.process_time()
        sim._holes_pull()
        t1 = time.process_time()
        sim._steppers_step()
        t2 = time.process_time()
        for cp in sim.plan.contact:
            sim._contact(cp)
        t3 = time.process_time()
        for sp in sim.plan.spontaneous:
            sim._spontaneous(sp)
        t4 = time.process_time()
        sim.steps += 1
        sim.t = float(sim.steps)
        for k, dt in zip(spent, (t1 - t, t2 - t1, t3 - t2, t4 - t3)):
            spent[k] += dt
    total = sum(spent.values())
    return {k: round(v / total, 3) for k, v in spent.items()} | {"ms_per_step": round(1000 * total / steps, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    worlds = {"10 x 10 (1 K, 99 S)": (load_text(BASE, "varela-ca.lqa"), 2000, 50),
              "200 x 200 (400 K, 39600 S)": (load_text(scaled(20), "varela-ca-200.lqa"), 100, 50)}
    results: dict = {name: {"step": [], "step+observe": []} for name in worlds}
    for _ in range(a.repeats):
        for name, (model, steps, warm) in worlds.items():
            results[name]["step"].append(timed(model, steps, False, warm))
            results[name]["step+observe"].append(timed(model, max(steps // 2, 20), True, warm))
    print("| world | steps/s, step only | steps/s, step + observe |")
    print("|---|---:|---:|")
    for name, r in results.items():
        print(f"| {name} | {statistics.median(r['step']):.0f} | {statistics.median(r['step+observe']):.0f} |")
    for name, (model, steps, warm) in worlds.items():
        print(name, phases(model, min(steps, 100), warm))


if __name__ == "__main__":
    main()
