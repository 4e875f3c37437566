"""cpu µs per particle-step: world spheres against the liquid engine on the same scene, interleaved in one run.

Scenes (issue 16): discs of radius 0.5 at area fraction 0.3 in walls, D = 0.05 per type (``diffusion``,
so the liquid's δ follows from the free-particle relation), dt = 1/60; "diffusion" has one type and no
rules, "A + B <-> C" has ``A + B -> C @ 1`` (per contact per second) and ``C -> A + B @ 0.1``.
For each N both engines are built (start-up cpu timed on its own: placement, pymunk bodies, the
numba cache load), stepped a little to warm up, then stepped in alternating blocks, ``--rounds``
times; the figure is the median over rounds of cpu seconds per (body x step), from
``time.process_time``, so both sides run under the same machine load. ReaDDy and Smoldyn are
timed only if they can be imported (they are not installed here: the script says so).

    python benchmarks/spheres_speed.py                  # N = 10^3, 10^4, 10^5
    python benchmarks/spheres_speed.py --n 1000 --rounds 2 --quick
    python benchmarks/spheres_speed.py --memory 1000000   # 10^6 bodies: cost and peak memory per body
"""
from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import time

from lqa import load_text
from lqa.engines import make_engine

FRACTION = 0.3
FRACTION_3D = 0.2  # 3D: random sequential addition places spheres readily up to 0.25 (jamming 0.38)
RADIUS = 0.5


def scene(engine: str, n: int, reactions: bool, dims: int = 2) -> str:
    """The model text of a scene of n bodies at area (volume) fraction 0.3 on an engine."""
    world = "world spheres" if engine == "spheres" else "world"
    if dims == 3:
        side = (n * 4 / 3 * math.pi * RADIUS**3 / FRACTION_3D) ** (1 / 3)
        size, shape, extra = f"dims 3; size {side:.6g} x {side:.6g} x {side:.6g}", "sphere", ""
    else:
        side = math.sqrt(n * math.pi * RADIUS**2 / FRACTION)
        size, shape, extra = f"size {side:.6g} x {side:.6g}", "circle", ""
    head = f"{world} {{ {size}; boundary walls; damping 0.5; dt 1/60; seed 1{extra} }}\n"
    if not reactions:
        return head + f"type A {{ shape {shape} {RADIUS}; diffusion 0.05 }}\nplace {n} A random\n"
    return (head + f"type A {{ shape {shape} {RADIUS}; diffusion 0.05 }}\ntype B {{ shape {shape} {RADIUS}; diffusion 0.05 }}\n"
            f"type C {{ shape {shape} {RADIUS}; mass 2; diffusion 0.05 }}\n"
            f"place {n // 2} A random\nplace {n - n // 2} B random\nbind: A + B -> C @ 1\nunbind: C -> A + B @ 0.1\n")


def _bodies(sim) -> int:
    return int(sum(v for k, v in sim.counts().items() if k != "bonds"))


def measure(n: int, reactions: bool, rounds: int, steps: int, engines=("spheres", "liquid"), dims: int = 2) -> dict:
    """Start-up cpu and the median cpu µs per particle-step of each engine on one scene."""
    sims, startup = {}, {}
    for e in engines:
        t0 = time.process_time()
        sims[e] = make_engine(load_text(scene(e, n, reactions, dims)))
        startup[e] = time.process_time() - t0
        for _ in range(3):
            sims[e].step()
    per: dict[str, list[float]] = {e: [] for e in engines}
    for _ in range(rounds):
        for e in engines:  # interleaved: each round times every engine under the same load
            sim = sims[e]
            bodies = _bodies(sim)
            t0 = time.process_time()
            for _ in range(steps):
                sim.step()
            per[e].append((time.process_time() - t0) / (steps * max(bodies, 1)) * 1e6)
    for sim in sims.values():
        sim.close()
    return {e: {"us_per_particle_step": statistics.median(per[e]), "startup_s": startup[e]} for e in engines}


def compile_time() -> float:
    """cpu seconds to compile the kernels in a fresh process without the cache (numba's first run)."""
    import os
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        code = ("import time; t = time.process_time(); from lqa import load_text; from lqa.engines import make_engine\n"
                f"s = make_engine(load_text({scene('spheres', 200, True)!r})); s.step(); print(time.process_time() - t)")
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        first = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1])
        again = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                     check=True).stdout.split()[-1])
    return first, again


def memory(n: int) -> str:
    """Start-up, cpu per particle-step and peak memory per body of an n-body 2D diffusion run on world
    spheres, in a fresh process (so the peak is this run's)."""
    import subprocess
    import sys

    code = f"""
import resource, time
from lqa import load_text
from lqa.engines import make_engine
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.process_time()
sim = make_engine(load_text({scene('spheres', n, False)!r}))
t1 = time.process_time()
for _ in range(3):
    sim.step()
t2 = time.process_time()
for _ in range(10):
    sim.step()
t3 = time.process_time()
r1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(f"N={n}: start-up {{t1 - t0:.1f}} s, {{(t3 - t2) / 10 / {n} * 1e6:.3f}} us/particle-step, "
      f"peak memory {{(r1 - r0) * 1024 / {n}:.0f}} bytes per body")
"""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 10_000, 100_000])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer steps per block (a smoke run)")
    ap.add_argument("--no-compile", action="store_true", help="skip the first-run compile measurement")
    ap.add_argument("--memory", type=int, metavar="N", help="only: start-up, cost and peak memory of N bodies")
    args = ap.parse_args(argv)
    if args.memory:
        print(memory(args.memory))
        return
    for name in ("readdy", "smoldyn"):
        if importlib.util.find_spec(name) is None:
            print(f"# {name}: not importable here, not measured")
    if not args.no_compile:
        first, again = compile_time()
        print(f"# start-up of a 200-body spheres run in a fresh process: {first:.2f} s cpu compiling, "
              f"{again:.2f} s from the cache")
    print("| scene | N | spheres µs/particle-step | liquid µs/particle-step | liquid / spheres | "
          "start-up spheres s | start-up liquid s |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for reactions in (False, True):
        for n in args.n:
            budget = 2e6 if not args.quick else 2e5  # body-steps of the liquid per block: a few seconds
            steps = max(3, min(200, int(budget / n)))
            r = measure(n, reactions, args.rounds, steps)
            s, q = r["spheres"], r["liquid"]
            label = "A + B <-> C" if reactions else "diffusion"
            print(f"| {label} | {n} | {s['us_per_particle_step']:.3f} | {q['us_per_particle_step']:.3f} | "
                  f"{q['us_per_particle_step'] / s['us_per_particle_step']:.1f} | {s['startup_s']:.2f} | "
                  f"{q['startup_s']:.2f} |", flush=True)
    for n in args.n:  # 3D: spheres only (the liquid engine is 2D)
        steps = max(3, min(200, int((2e6 if not args.quick else 2e5) / n)))
        for reactions in (False, True):
            r = measure(n, reactions, args.rounds, steps, engines=("spheres",), dims=3)["spheres"]
            label = "3D A + B <-> C" if reactions else "3D diffusion"
            print(f"| {label} | {n} | {r['us_per_particle_step']:.3f} | – | – | {r['startup_s']:.2f} | – |", flush=True)


if __name__ == "__main__":
    main()
