"""cpu µs per particle-step: world spheres against the liquid engine on the same scene, interleaved in one run.

Scenes (issue 16): discs of radius 0.5 at area fraction 0.3 in walls, D = 0.05 per type (``diffusion``,
so the liquid's δ follows from the free-particle relation), dt = 1/60; "diffusion" has one type and no
rules, "A + B <-> C" has ``A + B -> C @ 1`` (per contact per second) and ``C -> A + B @ 0.1``.
For each N both engines are built (start-up cpu timed on its own: placement, pymunk bodies, the
numba cache load), stepped a little to warm up, then stepped in alternating blocks, ``--rounds``
times; the figure is the median over rounds of cpu seconds per (body x step), from
``time.process_time``, so both sides run under the same machine load. ReaDDy and Smoldyn are
timed only if they can be imported (they are not installed here: the script says so).

The scene's D = 0.05 (length²/s) at dt = 1/60 moves a disc 0.04 (0.08 radius) rms per axis a step:
one sub-step for the diffusion scene, two for A + B <-> C (its C, of mass 2 at the same D, is twice as
hot, so the chosen repulsion is twice as stiff). Both engines run the same model text; only the world
line differs.

    python benchmarks/spheres_speed.py                  # N = 10^3, 10^4, 10^5; spheres on 1 and 2 threads
    python benchmarks/spheres_speed.py --n 1000 --rounds 2 --quick
    python benchmarks/spheres_speed.py --memory 1000000   # 10^6 bodies: cost and memory per body
    python benchmarks/spheres_speed.py --plot docs/img/spheres-cost.png   # cost against N, 10^3 to 10^6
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
    """Start-up cpu and the median µs per particle-step of each engine on one scene, by cpu time and by
    the wall clock (the median over rounds of each).

    An engine named ``spheres@2`` is world spheres on 2 threads. Its cpu time adds up both threads' work;
    its gain over one thread is the ratio of wall times, each round timing both under the same load.
    """
    sims, startup = {}, {}
    for e in engines:
        kind, _, threads = e.partition("@")
        t0 = time.process_time()
        sims[e] = make_engine(load_text(scene(kind, n, reactions, dims)), **({"threads": int(threads)} if threads else {}))
        startup[e] = time.process_time() - t0
        for _ in range(3):
            sims[e].step()
    cpu: dict[str, list[float]] = {e: [] for e in engines}
    wall: dict[str, list[float]] = {e: [] for e in engines}
    for _ in range(rounds):
        for e in engines:  # interleaved: each round times every engine under the same load
            sim = sims[e]
            bodies = max(_bodies(sim), 1)
            t0, w0 = time.process_time(), time.perf_counter()
            for _ in range(steps):
                sim.step()
            cpu[e].append((time.process_time() - t0) / (steps * bodies) * 1e6)
            wall[e].append((time.perf_counter() - w0) / (steps * bodies) * 1e6)
    for sim in sims.values():
        sim.close()
    return {e: {"us_per_particle_step": statistics.median(cpu[e]), "wall_us": statistics.median(wall[e]),
                "startup_s": startup[e], "cpu_rounds": cpu[e], "wall_rounds": wall[e]} for e in engines}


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


def memory(n: int, dims: int = 2) -> str:
    """Start-up, cpu per particle-step and memory per body of an n-body diffusion run on world spheres,
    in a fresh process: the peak RSS (ru_maxrss) while it runs, less the RSS just before the engine is
    built (lqa, numba and the cached kernels loaded by a 200-body run first), divided by n; and the
    whole process's peak divided by n."""
    import subprocess
    import sys

    code = f"""
import resource, time
from lqa import load_text
from lqa.engines import make_engine
warm = make_engine(load_text({scene('spheres', 200, False, dims)!r}))
warm.step(); warm.close(); del warm
def rss():  # now, from /proc (ru_maxrss is the peak)
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()
text = {scene('spheres', n, False, dims)!r}
model = load_text(text)
r0 = rss()
t0 = time.process_time()
sim = make_engine(model)
t1 = time.process_time()
for _ in range(3):
    sim.step()
t2 = time.process_time()
for _ in range(10):
    sim.step()
t3 = time.process_time()
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(f"N={n} ({dims}D): start-up {{t1 - t0:.2f}} s, {{(t3 - t2) / 10 / {n} * 1e6:.3f}} us/particle-step, "
      f"peak memory of the run {{(peak - r0) / {n}:.0f}} bytes per body (peak {{peak / 2**20:.0f}} MiB, "
      f"{{r0 / 2**20:.0f}} MiB before the engine: {{peak / {n}:.0f}} bytes per body in all)")
"""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


PLOT_SIZES = (1000, 3000, 10_000, 30_000, 100_000, 300_000, 1_000_000)


def cost_curve(sizes=PLOT_SIZES, rounds: int = 3, threads=(1, 2)) -> list[dict]:
    """µs per particle-step against N for 2D and 3D diffusion and 2D A + B <-> C, on each thread count
    (wall clock, the threads of one N interleaved round by round)."""
    rows = []
    for label, reactions, dims in (("2D diffusion", False, 2), ("3D diffusion", False, 3), ("2D A + B <-> C", True, 2)):
        for n in sizes:
            steps = max(3, min(100, int(1e6 / n)))
            engines = tuple(f"spheres@{t}" for t in threads)
            r = measure(n, reactions, rounds, steps, engines=engines, dims=dims)
            for t in threads:
                m = r[f"spheres@{t}"]
                rows.append({"scene": label, "n": n, "threads": t, "wall_us": m["wall_us"], "cpu_us": m["us_per_particle_step"]})
                print(f"{label:16s} N={n:8d} threads={t}: {m['wall_us']:.3f} us/particle-step (wall), "
                      f"{m['us_per_particle_step']:.3f} (cpu)", flush=True)
    return rows


def plot(rows: list[dict], out: str) -> None:
    """docs/img/spheres-cost.png: log-log µs per particle-step (wall) against N, a line per scene and threads."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    colors = {"2D diffusion": "tab:blue", "3D diffusion": "tab:green", "2D A + B <-> C": "tab:red"}
    for (scene_name, t) in sorted({(r["scene"], r["threads"]) for r in rows}):
        pts = sorted((r["n"], r["wall_us"]) for r in rows if r["scene"] == scene_name and r["threads"] == t)
        ax.plot(*zip(*pts), marker="o", color=colors.get(scene_name), linestyle="-" if t == 1 else "--",
                label=f"{scene_name}, {t} thread{'s' if t > 1 else ''}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("bodies N")
    ax.set_ylabel("µs per particle-step (wall clock)")
    ax.set_title("world spheres: cost per particle-step against N (flat = linear cost)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=None, help="N (default 10^3, 10^4, 10^5; --plot: 10^3 to 10^6)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer steps per block (a smoke run)")
    ap.add_argument("--no-compile", action="store_true", help="skip the first-run compile measurement")
    ap.add_argument("--no-3d", action="store_true", help="skip the 3D rows")
    ap.add_argument("--memory", type=int, metavar="N", help="only: start-up, cost and memory of N bodies (2D and 3D)")
    ap.add_argument("--plot", metavar="PNG", help="only: cost against N, 10^3 to 10^6, on 1 and 2 threads, into PNG")
    args = ap.parse_args(argv)
    if args.memory:
        print(memory(args.memory, 2))
        print(memory(args.memory, 3))
        return
    if args.plot:
        rows = cost_curve(sizes=args.n or PLOT_SIZES, rounds=args.rounds)
        import csv

        with open(args.plot.rsplit(".", 1)[0] + ".csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        plot(rows, args.plot)
        return
    args.n = args.n or [1000, 10_000, 100_000]
    for name in ("readdy", "smoldyn"):
        if importlib.util.find_spec(name) is None:
            print(f"# {name}: not importable here, not measured")
    if not args.no_compile:
        first, again = compile_time()
        print(f"# start-up of a 200-body spheres run in a fresh process: {first:.2f} s cpu compiling, "
              f"{again:.2f} s from the cache")
    print("| scene | N | spheres µs/particle-step (cpu) | liquid µs/particle-step (cpu) | liquid / spheres | "
          "2 threads: wall gain | start-up spheres s | start-up liquid s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for reactions in (False, True):
        for n in args.n:
            budget = 2e6 if not args.quick else 2e5  # body-steps of the liquid per block: a few seconds
            steps = max(3, min(200, int(budget / n)))
            r = measure(n, reactions, args.rounds, steps, engines=("spheres", "liquid", "spheres@2"))
            s, q, s2 = r["spheres"], r["liquid"], r["spheres@2"]
            label = "A + B <-> C" if reactions else "diffusion"
            print(f"| {label} | {n} | {s['us_per_particle_step']:.3f} | {q['us_per_particle_step']:.3f} | "
                  f"{q['us_per_particle_step'] / s['us_per_particle_step']:.1f} | {s['wall_us'] / s2['wall_us']:.2f} | "
                  f"{s['startup_s']:.2f} | {q['startup_s']:.2f} |", flush=True)
    for n in ([] if args.no_3d else args.n):  # 3D: spheres only (the liquid engine is 2D)
        steps = max(3, min(200, int((2e6 if not args.quick else 2e5) / n)))
        for reactions in (False, True):
            r = measure(n, reactions, args.rounds, steps, engines=("spheres", "spheres@2"), dims=3)
            s, s2 = r["spheres"], r["spheres@2"]
            label = "3D A + B <-> C" if reactions else "3D diffusion"
            print(f"| {label} | {n} | {s['us_per_particle_step']:.3f} | – | – | {s['wall_us'] / s2['wall_us']:.2f} | "
                  f"{s['startup_s']:.2f} | – |", flush=True)


if __name__ == "__main__":
    main()
