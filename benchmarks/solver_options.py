"""Which pymunk options pay on this machine: threaded solver, spatial hash.

Usage: python benchmarks/solver_options.py [SECONDS]

Runs models/varela.lqa (701 bodies) and a 20 000-body scene at the same
density for SECONDS simulated seconds with each option, interleaved, best of
three, and prints wall time relative to the default (one thread, bbtree).
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from lqa import load, load_text
from lqa.engines.liquid import LiquidEngine as Simulation

ROOT = Path(__file__).resolve().parent.parent


def big_model(n: int = 20000):
    side = 30 * math.sqrt((n + 1) / 701)
    text = (ROOT / "models" / "varela.lqa").read_text()
    text = text.replace("size 30 x 30", f"size {side:.3f} x {side:.3f}").replace("place 700 S random", f"place {n} S random")
    return load_text(text, "varela-20000")


def timed(model, seconds: float, option: str) -> float:
    sim = Simulation(model, threads=2 if option == "threads 2" else 1)
    if option == "spatial hash":
        # Cell about two substrate diameters; count well above the number of shapes.
        sim.space.use_spatial_hash(2.0, 4 * len(sim.particles))
    t0 = time.perf_counter()
    sim.run_until(seconds)
    return time.perf_counter() - t0


def main(seconds: float = 10.0) -> None:
    options = ["default", "threads 2", "spatial hash"]
    for name, model, secs in (("varela 701", load(ROOT / "models" / "varela.lqa"), seconds),
                              ("20 000 bodies", big_model(), seconds / 10)):
        best = {o: math.inf for o in options}
        for _ in range(3):
            for o in options:
                best[o] = min(best[o], timed(model, secs, o))
        base = best["default"]
        print(f"{name} ({secs:g} s simulated): " + ", ".join(f"{o} {best[o]:.2f} s ({best[o] / base:.2f}x)" for o in options))


if __name__ == "__main__":
    main(*(float(a) for a in sys.argv[1:2]))
