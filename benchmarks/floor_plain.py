"""The plain-discs floor: bare pymunk stepping N discs with Brownian kicks via pymunk.batch.

Usage: python benchmarks/floor_plain.py [N] [STEPS]

This was the yardstick of issue 4 (then ``benchmarks/bare_pymunk.py``). It is
NOT the scene lqa runs: its walls are segments of radius 1 centred on the
arena's edge (the free arena is 28 x 28, not 30 x 30), the discs start at rest
on a square grid, and the kick is added to the velocity before the step (also
to the static body's). A step's cost depends on the state of the crowd, which
these choices set; the floor of lqa's own scene is ``benchmarks/bare_pymunk.py``.
Kept to show that difference (docs/performance.md).
"""
import os
import sys
import time

import numpy as np
import pymunk
import pymunk.batch


def main(n: int = 701, steps: int = 6000) -> None:
    t0 = time.perf_counter()
    # Same density as the paper's scene: 701 discs in 30 x 30.
    side = 30.0 * (n / 701) ** 0.5
    space = pymunk.Space()
    space.damping = 0.5
    h = side / 2
    for a, b in [((-h, -h), (h, -h)), ((h, -h), (h, h)), ((h, h), (-h, h)), ((-h, h), (-h, -h))]:
        space.add(pymunk.Segment(space.static_body, a, b, 1.0))
    rng = np.random.default_rng(1)
    k = int(np.ceil(n ** 0.5))
    xs = np.linspace(-h + 0.6, h - 0.6, k)
    for i in range(n):
        body = pymunk.Body(5.0, pymunk.moment_for_circle(5.0, 0, 0.5))
        body.position = (float(xs[i % k]), float(xs[i // k]))
        space.add(body, pymunk.Circle(body, 0.5))
    dt = 1 / 60
    fields = pymunk.batch.BodyFields.VELOCITY
    get_buf, set_buf = pymunk.batch.Buffer(), pymunk.batch.Buffer()
    scale = 15.0 / 5.0 * dt ** 0.5
    for _ in range(steps):
        get_buf.clear()
        pymunk.batch.get_space_bodies(space, fields, get_buf)
        v = np.frombuffer(get_buf.float_buf(), dtype=np.float64)
        v = v + scale * rng.standard_normal(v.shape[0])
        set_buf.set_float_buf(v)
        pymunk.batch.set_space_bodies(space, fields, set_buf)
        space.step(dt)
    print(f"plain-discs floor: {n} discs, {steps} steps, {time.perf_counter() - t0:.3f} s in loop+setup", flush=True)
    os._exit(0)  # as lqa run and the same-scene floor: freeing a large space is not linear in chipmunk


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
