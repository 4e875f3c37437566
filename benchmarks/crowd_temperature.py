"""Where the crowd's temperature goes: mean kinetic energy of the substrate in Varela's dense scene.

Usage: nice -n 10 python benchmarks/crowd_temperature.py [--time 40] [--burn 10] [--seeds 2]

Varela's scene (701 bodies in 30 x 30, area fraction 0.61) with its rules
removed, so that nothing but the physics sets the temperature. The mean
kinetic energy per S (two degrees of freedom: kT) is averaged from --burn to
--time seconds, every half second, over the seeds, and compared with the
thermostat's delta²/(2 gamma m) = 32.46, which a free body reaches exactly.
Settings varied: the kick scheme (``force``: the OU kick as a one-step
force, lqa's default; ``velocity``: added to the velocity before the step,
``world { kick velocity }``), the contacts (inelastic with friction 0.2 as in
varela.lqa, or elastic and frictionless), pymunk's position correction
(``collision_bias``, ``collision_slop``) and dt.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa.engines.liquid import LiquidEngine  # noqa: E402
from lqa.lang.loader import load  # noqa: E402


def scene(elastic: bool):
    m = load(ROOT / "models" / "varela.lqa")
    types = tuple(replace(t, elasticity=1.0, friction=0.0) if elastic else t for t in m.types)
    return replace(m, types=types, rules=())


def mean_ke(model, kick: str, dt: float, t_end: float, burn: float, seeds: int,
            bias: float | None = None, slop: float | None = None, iterations: int = 10) -> tuple[float, float]:
    s_kind = model.type_index("S")
    m_s = model.types[s_kind].mass
    means = []
    for seed in range(1, seeds + 1):
        sim = LiquidEngine(model, seed=seed, dt=dt, kick=kick, iterations=iterations)
        if bias is not None:
            sim.space.collision_bias = bias
        if slop is not None:
            sim.space.collision_slop = slop
        is_s = np.array([p.kind == s_kind for p in sim.particles])
        samples = []
        t = burn
        while t <= t_end + 1e-9:
            sim.run_until(t)
            v = np.array([tuple(p.body.velocity) for p in sim.particles])[is_s]
            samples.append(0.5 * m_s * float(np.mean(np.einsum("ij,ij->i", v, v))))
            t += 0.5
        means.append(statistics.fmean(samples))
    se = statistics.stdev(means) / len(means) ** 0.5 if len(means) > 1 else float("nan")
    return statistics.fmean(means), se


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--time", type=float, default=40.0)
    p.add_argument("--burn", type=float, default=10.0)
    p.add_argument("--seeds", type=int, default=2)
    args = p.parse_args(argv)
    w = load(ROOT / "models" / "varela.lqa").world
    target = 15.0**2 / (2 * w.gamma * 5.0)
    rows = [
        ("force", False, 1 / 60, None, None),
        ("force", False, 1 / 240, None, None),
        ("force", True, 1 / 60, None, None),
        ("velocity", False, 1 / 60, None, None),
        ("velocity", False, 1 / 240, None, None),
        ("velocity", True, 1 / 60, None, None),
        ("velocity", True, 1 / 240, None, None),
        ("velocity", True, 1 / 60, 1.0, 0.0, 10),   # no position correction at all
        ("velocity", True, 1 / 240, 1.0, 0.0, 10),
        ("force", True, 1 / 60, 1.0, 0.0, 10),
        ("velocity", True, 1 / 240, None, None, 40),  # a converged solver
        ("velocity", False, 1 / 60, None, None, 40),
    ]
    rows = [r if len(r) == 6 else (*r, 10) for r in rows]
    print(f"load average before: {os.getloadavg()}")
    print(f"| kick | contacts | dt | collision_bias, slop | iterations | mean KE of S | ± s.e. | KE / {target:.2f} |")
    print("|---|---|---|---|---:|---:|---:|---:|")
    for kick, elastic, dt, bias, slop, iterations in rows:
        ke, se = mean_ke(scene(elastic), kick, dt, args.time, args.burn, args.seeds, bias, slop, iterations)
        contacts = "elastic, frictionless" if elastic else "inelastic, friction 0.2"
        pc = "pymunk default (0.0018, 0.1)" if bias is None else f"{bias:g}, {slop:g}"
        print(f"| {kick} | {contacts} | 1/{1 / dt:.0f} | {pc} | {iterations} | {ke:.2f} | {se:.2f} | {ke / target:.3f} |",
              flush=True)
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
