"""Why pymunk's cost per body-step grows with N, and what changes it: the floor's options, measured.

Usage:
    nice -n 10 python benchmarks/floor_growth.py [--sizes 1000,10000,100000] [--steps 60] [--rounds 2]
        [--variants tree,hash,morton,morton+hash]

The scene is the floor of benchmarks/event_cost.py: discs of radius 0.5 at area fraction 0.3 in a
walled square, brownian 15, damping 0.5, dt 1/60, lqa's placement, its thermalised start and its
kick as a one-step force (benchmarks/bare_pymunk.py's build and loop). Variants:

  tree         as lqa builds it: bodies added in placement order, chipmunk's bounding-box tree
  hash         the same bodies, ``space.use_spatial_hash(dim, count)``: cells of one diameter, and
               as many cells as bodies times 4 (chipmunk's advice: dim about the shapes' size,
               count about 10x the objects; 4x measured as good as 10x here)
  morton       the bodies added in Morton (Z-curve) order of their starting positions, so that
               neighbours in space are neighbours in memory (the tree as in 'tree')
  morton+hash  both
  hash2        the spatial hash with cells of two diameters and as many cells as bodies
  iter1        'tree' with 1 solver iteration instead of the model's 10: the difference, over 9, is
               what one pass of the solver over the contacts costs; the rest is collision detection,
               integration and the kick

Each round builds every variant's space (not timed) and times ``--steps`` steps of each after 30
steps of warm-up, in cpu time (``time.process_time``), interleaved; printed: cpu per body-step
(median over rounds), the contacts per body (pymunk's arbiters at the end), and the ratio to 'tree'.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pymunk
import pymunk.batch as batch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

import bare_pymunk  # noqa: E402
import event_cost  # noqa: E402

from lqa import load_text  # noqa: E402
from lqa.engines.liquid import morton_order  # noqa: E402


def build(model, variant: str):
    """bare_pymunk's scene, its bodies placed in Morton order for the 'morton' variants."""
    if "morton" in variant:
        import lqa.chem.placement as placement

        real = placement.place_all

        def sorted_place(m, rng):
            kinds, xy, angles = real(m, rng)
            order = morton_order(np.asarray(xy, dtype=float))
            return kinds[order], xy[order], angles[order]

        bare_pymunk.place_all = sorted_place
        try:
            built = bare_pymunk.build(model, model.world.seed, model.world.dt)
        finally:
            bare_pymunk.place_all = real
    else:
        built = bare_pymunk.build(model, model.world.seed, model.world.dt)
    n = len(built[0].bodies)
    if variant == "hash2":
        built[0].use_spatial_hash(2.0, n)
    elif "hash" in variant:
        built[0].use_spatial_hash(1.0, 4 * n)
    if variant == "iter1":
        built[0].iterations = 1
    return built


def contacts_per_body(space: pymunk.Space) -> float:
    buf = batch.Buffer()
    batch.get_space_arbiters(space, batch.ArbiterFields.DISTANCE_1, buf)
    return len(np.frombuffer(buf.float_buf(), dtype=np.float64)) * 2 / max(len(space.bodies), 1)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="1000,10000,100000")
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--variants", default="tree,hash,morton,morton+hash")
    args = p.parse_args(argv)
    variants = args.variants.split(",")
    rows = []
    for n in (int(s) for s in args.sizes.split(",")):
        model = load_text(event_cost.scene("floor", n))
        dt = model.world.dt
        per: dict[str, list[float]] = {v: [] for v in variants}
        contacts: dict[str, float] = {}
        for r in range(args.rounds):
            for v in variants:
                space, rng, scale, kicked = build(model, v)
                bare_pymunk.run(space, rng, scale, kicked, dt, 30)
                t0 = time.process_time()
                bare_pymunk.run(space, rng, scale, kicked, dt, args.steps)
                cpu = time.process_time() - t0
                per[v].append(cpu / (n * args.steps) * 1e6)
                contacts[v] = contacts_per_body(space)
                print(f"N={n} round {r + 1} {v}: {per[v][-1]:.3f} us per body-step, "
                      f"{contacts[v]:.2f} contacts per body", flush=True)
                del space
        base = statistics.median(per[variants[0]])
        for v in variants:
            rows.append((n, v, statistics.median(per[v]), statistics.median(per[v]) / base, contacts[v]))
    print()
    print(f"| N | variant | µs per body-step | against {variants[0]} | contacts per body |")
    print("|---:|---|---:|---:|---:|")
    for n, v, us, ratio, c in rows:
        print(f"| {n} | {v} | {us:.3f} | {ratio:.2f} | {c:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
