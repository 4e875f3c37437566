"""The speed floor of a model: the SAME scene as ``lqa run MODEL``, without its chemistry, in bare pymunk.

Usage:
    python benchmarks/bare_pymunk.py MODEL [--time T] [--seed S] [--dt DT]
    python benchmarks/bare_pymunk.py MODEL --time 2 --check   # and show lqa gives the same trajectory

Everything that sets the cost of a pymunk step is lqa's: the same bodies
(shapes, masses, moments, friction, elasticity, filters, sensors, tethers),
the same walls (thick static boxes outside the arena), the same start (lqa's
own placement and its thermalised velocities, from the same random stream),
the same Brownian kick (the exact OU kick applied as a one-step force through
``pymunk.batch``), iterations, damping and dt. What is left out is all that
the rules need: no collision handlers, no reactions, no bonds, no samples,
no output. The loop is hand-written, not lqa's, so it is a floor; ``--check``
also runs lqa's engine on the model with its rules removed and prints how far
the two trajectories are apart (they are the same to the last bit when pymunk
is given the same operations in the same order).

The process leaves with ``os._exit`` once its line is printed, as ``lqa run``
does: freeing a large space costs chipmunk more than linear time.

The older plain-discs floor (discs from rest on a square grid, the kick added
to the velocity) is ``benchmarks/floor_plain.py``; docs/performance.md says
why the two differ.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from fractions import Fraction
from pathlib import Path

import numpy as np
import pymunk
import pymunk.batch as batch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lqa.engines.liquid import ALL_CATEGORIES, kick_scale, stationary_sigma  # noqa: E402
from lqa.lang.loader import load  # noqa: E402
from lqa.chem.placement import place_all  # noqa: E402


def build(model, seed: int, dt: float):
    """The scene as lqa builds it, minus the rules: (space, kick scale per batch row, kicked rows)."""
    w = model.world
    rng = np.random.default_rng(seed)
    space = pymunk.Space()
    space.iterations = int(w.iterations)
    space.damping = w.damping
    space.gravity = w.gravity
    types = model.types
    n_kinds = len(types)
    cat = (lambda k: 1 << k) if n_kinds < 32 else (lambda k: ALL_CATEGORIES)
    if w.boundary == "walls":  # lqa's walls: boxes one arena thick, outside the arena
        sw, sh = w.size
        t = max(sw, sh)
        for cx, cy, bw, bh in ((0, sh / 2 + t / 2, sw + 2 * t, t), (0, -sh / 2 - t / 2, sw + 2 * t, t),
                               (sw / 2 + t / 2, 0, t, sh), (-sw / 2 - t / 2, 0, t, sh)):
            box = pymunk.Poly(space.static_body, [(cx - bw / 2, cy - bh / 2), (cx + bw / 2, cy - bh / 2),
                                                  (cx + bw / 2, cy + bh / 2), (cx - bw / 2, cy + bh / 2)])
            box.friction = 0.2
            space.add(box)
    filters = []
    for k, me in enumerate(types):
        mask = ALL_CATEGORIES
        if n_kinds < 32:
            for i, other in enumerate(types):
                if other.name in me.passes or me.name in other.passes:
                    mask &= ~(1 << i)
        filters.append(pymunk.ShapeFilter(categories=cat(k), mask=mask))
    kind_of: dict[int, int] = {}
    kinds, xy, angles = place_all(model, rng)
    for k, (x, y), a in zip(kinds.tolist(), xy.tolist(), angles.tolist()):
        t = types[k]
        s = t.shape
        if s.kind == "circle":
            body = pymunk.Body(t.mass, pymunk.moment_for_circle(t.mass, 0, s.size))
            shape: pymunk.Shape = pymunk.Circle(body, s.size)
        else:
            body = pymunk.Body(t.mass, pymunk.moment_for_poly(t.mass, s.vertices()))
            shape = pymunk.Poly(body, s.vertices())
        body.position, body.angle, body.velocity = (x, y), a, (0.0, 0.0)
        shape.friction, shape.elasticity = t.friction, t.elasticity
        shape.collision_type = k + 1
        shape.filter = filters[k]
        shapes = [shape]
        if t.sensor:  # no rule watches it any more: it meets nothing, as in lqa without rules
            sensor = pymunk.Circle(body, t.sensor)
            sensor.sensor = True
            sensor.collision_type = n_kinds + k + 1
            sensor.filter = pymunk.ShapeFilter(categories=cat(k), mask=0)
            shapes.append(sensor)
        space.add(body, *shapes)
        if t.tether > 0:
            space.add(pymunk.DampedSpring(space.static_body, body, (x, y), (0, 0), 0.0, t.tether, 0.0))
        kind_of[body.id] = k
    gamma = w.gamma
    delta = np.array([t.delta(w) for t in types], float)
    mass = np.array([t.mass for t in types], float)
    force = np.array([kick_scale(d, m, gamma, dt) * m / dt for d, m in zip(delta, mass)])
    buf = batch.Buffer()
    batch.get_space_bodies(space, batch.BodyFields.BODY_ID, buf)
    ids = np.frombuffer(buf.int_buf(), dtype=np.int64)
    row_kind = np.array([kind_of.get(i, -1) for i in ids.tolist()], dtype=np.int64)  # the static body: -1
    real = row_kind >= 0
    scale = np.repeat(np.where(real, force[row_kind], 0.0), 2)
    if np.any(scale > 0):  # the thermalised start
        sigma = np.array([stationary_sigma(d, m, gamma) for d, m in zip(delta, mass)])
        v = np.repeat(np.where(real, sigma[row_kind], 0.0), 2) * rng.standard_normal(2 * ids.size)
        out = batch.Buffer()
        out.set_float_buf(v)
        batch.set_space_bodies(space, batch.BodyFields.VELOCITY, out)
    kicked = np.flatnonzero(scale)
    return space, rng, scale, (kicked if kicked.size < 0.9 * scale.size else None)


def run(space, rng, scale, kicked, dt: float, steps: int) -> None:
    """The stepping loop: one kick as a force, one pymunk step."""
    out = batch.Buffer()
    brownian = bool(np.any(scale > 0))
    for _ in range(steps):
        if brownian:
            if kicked is None:
                noise = rng.standard_normal(scale.size)
                noise *= scale
            else:
                noise = np.zeros(scale.size)
                noise[kicked] = rng.standard_normal(kicked.size) * scale[kicked]
            out.set_float_buf(noise)
            batch.set_space_bodies(space, batch.BodyFields.FORCE, out)
        space.step(dt)


def positions(space) -> np.ndarray:
    buf = batch.Buffer()
    batch.get_space_bodies(space, batch.BodyFields.POSITION, buf)
    return np.frombuffer(buf.float_buf(), dtype=np.float64).copy()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model")
    p.add_argument("--time", type=float, default=100.0)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--dt", default=None, help="time step, e.g. 1/60 (default: the model's)")
    p.add_argument("--check", action="store_true", help="also run lqa's engine without rules and compare")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    model = load(args.model)
    seed = model.world.seed if args.seed is None else args.seed
    dt = float(model.world.dt if args.dt is None else Fraction(args.dt))
    steps = int(round(args.time / dt))
    space, rng, scale, kicked = build(model, seed, dt)
    run(space, rng, scale, kicked, dt, steps)
    n = len(space.bodies)
    print(f"same-scene floor: {args.model}, {n} bodies, {steps} steps, {time.perf_counter() - t0:.3f} s", flush=True)
    if args.check:
        from lqa.engines.liquid import LiquidEngine

        bare = positions(space)
        sim = LiquidEngine(replace(model, rules=()), seed=seed, dt=dt)
        for _ in range(steps):
            sim.step()
        lqa = positions(sim.space)
        diff = float(np.max(np.abs(bare - lqa))) if bare.shape == lqa.shape else math.inf
        print(f"lqa's engine on the model without rules: max |position difference| = {diff:.3g} "
              f"after {steps} steps", flush=True)
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
