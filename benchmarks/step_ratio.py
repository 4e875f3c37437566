"""lqa's step loop against its same-scene floor's, in one process, with set-up left out.

Usage: python benchmarks/step_ratio.py MODEL STEPS [--rounds 2]

A check of a per-step figure of scaling.py, which is the difference of two
whole-process times and so carries the noise of both. Each round builds lqa's
engine and the floor's scene (``bare_pymunk.build``: the same bodies, start and
kicks), then times STEPS steps of each in cpu time. No samples are taken.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bare_pymunk  # noqa: E402

from lqa.engines import make_engine  # noqa: E402
from lqa.lang.loader import load  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("steps", type=int)
    p.add_argument("--rounds", type=int, default=2)
    args = p.parse_args(argv)
    model = load(args.model)
    for _ in range(args.rounds):
        t0 = time.process_time()
        engine = make_engine(model)
        t1 = time.process_time()
        for _ in range(args.steps):
            engine.step()
        t2 = time.process_time()
        space, rng, scale, kicked = bare_pymunk.build(model, model.world.seed, model.world.dt)
        t3 = time.process_time()
        bare_pymunk.run(space, rng, scale, kicked, model.world.dt, args.steps)
        t4 = time.process_time()
        print(f"lqa: build {t1 - t0:.2f} s, steps {t2 - t1:.2f} s | floor: build {t3 - t2:.2f} s, "
              f"steps {t4 - t3:.2f} s | step ratio {(t2 - t1) / (t4 - t3):.3f}", flush=True)
        del engine, space
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
