"""The speed floor: bare pymunk stepping N discs with Brownian kicks via pymunk.batch.

Usage: python benchmarks/bare_pymunk.py [N] [STEPS]

This is the yardstick of issue 4: ``lqa run models/varela.lqa --time 100`` is
compared, as a whole process, against this one (701 discs, 6000 steps).
"""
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
    print(f"bare pymunk: {n} discs, {steps} steps, {time.perf_counter() - t0:.3f} s in loop+setup")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]))
