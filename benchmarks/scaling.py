"""Cost against the number of bodies, 50 to 100 000, for lqa and both floors: docs/img/scaling.png.

Usage:
    nice -n 10 python benchmarks/scaling.py run OUT.csv [--repeats 3] [--sizes 50,200,...] [--scene discs]
    python benchmarks/scaling.py plot OUT.csv docs/img/scaling.png

Varela's scene at the paper's density with N bodies (``floor_scenes.varela_text``)
is run as whole processes by ``lqa run``, by its same-scene floor
(``bare_pymunk.py``) and by the plain-discs floor (``floor_plain.py``), each
twice: one step, and ``STEPS(N)`` steps (about 600 000 body-steps, at least
30 steps). The cpu time of the first is the fixed cost (start-up, model check,
placement, output, exit); the difference divided by the extra steps is the
cost of a step. Both are plotted against N on log axes with a line of slope 1:
nothing may grow faster than N. Rounds are interleaved; each point is the
median of --repeats.

Every command is measured from its start to its exit (``os.wait4``). In
Varela's scene the rules' collision handlers hold the engine in a reference
cycle, so a run never freed its space before ``lqa run``'s ``os._exit``;
``--scene discs`` (issue 19's scene, no rules) has the engine freed inside
the process when the run returns, which is where issue 19's quadratic cost
was, and the fixed cost then includes it.
"""
from __future__ import annotations

import argparse
import csv
import os
import statistics
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import floor_ratios  # noqa: E402
import floor_scenes  # noqa: E402

SIZES = (50, 200, 700, 2000, 7000, 20000, 50000, 100000)
BODY_STEPS = 600_000
VARIANTS = ("lqa", "same-scene floor", "plain floor")


def steps_for(n: int) -> int:
    return max(30, min(3000, BODY_STEPS // n))


def commands(variant: str, n: int, steps: int, model: Path, out: Path) -> list[str]:
    t = steps / 60
    if variant == "lqa":
        return floor_ratios.lqa_run(model, t, out)
    if variant == "same-scene floor":
        return floor_ratios.same_floor(model, t)
    return [floor_ratios.PY, str(HERE / "floor_plain.py"), str(n), str(steps)]


def cmd_run(args) -> int:
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    print(f"load average before: {os.getloadavg()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="lqa-scaling-") as d:
        tmp = Path(d)
        for n in sizes:
            model = floor_scenes.write(args.scene, n, tmp)
            steps = steps_for(n)
            cpu: dict[tuple[str, int], list[float]] = {}
            for _ in range(args.repeats):
                for v in VARIANTS:
                    for k in (1, steps):
                        _, c = floor_ratios.measure(commands(v, n, k, model, tmp / "run"))
                        cpu.setdefault((v, k), []).append(c)
            for v in VARIANTS:
                fixed = statistics.median(cpu[(v, 1)])
                total = statistics.median(cpu[(v, steps)])
                per_step = max(total - fixed, 0.0) / (steps - 1)
                rows.append({"variant": v, "n": n, "steps": steps, "fixed_cpu_s": fixed, "total_cpu_s": total,
                             "step_cpu_s": per_step})
                print(f"N={n:6d} {v:17s} fixed {fixed:7.2f} s  per step {per_step * 1e3:8.3f} ms  "
                      f"({per_step / n * 1e6:.2f} us per body-step)", flush=True)
    with open(args.out, "w", newline="") as f:
        w = csv.DictWriter(f, list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"load average after: {os.getloadavg()}")
    return 0


def cmd_plot(args) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(args.out) as f:
        rows = list(csv.DictReader(f))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    styles = {"lqa": ("#d62728", "o"), "same-scene floor": ("#1f77b4", "s"), "plain floor": ("#7f7f7f", "^")}
    for ax, key, title in ((axes[0], "step_cpu_s", "cpu per step"),
                           (axes[1], "fixed_cpu_s", "fixed cpu per run (start-up, placement, exit)")):
        for v in VARIANTS:
            pts = sorted((int(r["n"]), float(r[key])) for r in rows if r["variant"] == v)
            if not pts:
                continue
            color, marker = styles[v]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker=marker, color=color, label=v)
        pts = sorted((int(r["n"]), float(r[key])) for r in rows if r["variant"] == "same-scene floor")
        if pts:  # a line of slope 1 through the floor's largest point
            n1, y1 = pts[-1]
            ns = [p[0] for p in pts]
            ax.plot(ns, [y1 * n / n1 for n in ns], ":", color="black", label="∝ N")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("bodies N")
        ax.set_ylabel("cpu seconds")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Varela's scene at the paper's density, whole processes (benchmarks/scaling.py)")
    fig.tight_layout()
    fig.savefig(args.png, dpi=120)
    print(args.png)
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("out")
    r.add_argument("--repeats", type=int, default=3)
    r.add_argument("--sizes", default=",".join(map(str, SIZES)))
    r.add_argument("--scene", choices=("varela", "discs"), default="varela",
                   help="discs: issue 19's scene without rules, whose engine is freed inside the process")
    pl = sub.add_parser("plot")
    pl.add_argument("out")
    pl.add_argument("png")
    args = p.parse_args(argv)
    return cmd_run(args) if args.cmd == "run" else cmd_plot(args)


if __name__ == "__main__":
    raise SystemExit(main())
