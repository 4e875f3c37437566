"""What one reaction event costs on the liquid engine: (cpu of the run - cpu of its same-scene floor) / events.

Usage:
    nice -n 10 python benchmarks/event_cost.py [--sizes 1000,10000,100000] [--rounds 3]
        [--only ab,births,deaths,shape] [--code DIR [--code DIR2 ...]] [--markdown]

Every run is a whole ``lqa run`` process (start-up, check, placement, stepping, samples, output,
exit), its cpu time (user + system) read from ``os.wait4``; its events are the last row of the
reactions.csv it writes, summed over the rules. Scenes, at N bodies (discs at area fraction 0.3
in a walled square, brownian 15, damping 0.5, dt 1/60):

  ab      ``bind: A + B -> C`` on contact, ``split: C -> A + B @ 1``, started near its steady state
          (0.3 N A, 0.3 N B, 0.4 N C): a binding destroys a body, a split creates one beside its parent
  births  ``birth: 0 -> A`` (a source over the arena) matched by ``death: A -> 0 @ 0.5``: N stays level
  deaths  ``death: C -> 0 @ 1.5`` alone, for 1 s at every N (60 steps: a death can happen once per
          body, so a longer run would only add floor): N falls by about a quarter
  shape   ``grow: A -> T @ 0.5`` and ``shrink: T -> A @ 0.5``, T a disc of radius 0.7: shape changes

The floor of ab, births and deaths is their common scene (the same model text, the same seeded
placement of A, B, C) with no rules; shape's floor is its own A and T bodies with no rules. A scene
whose body count drifts (deaths) pays for fewer bodies than its floor: the floor is scaled to the
run's body-steps (from counts.csv) with the floor's own cost per body-step, measured from a floor
run twice as long. Rounds are interleaved (all the scenes of a round, then the next round), and the
figure is the median over rounds of the per-round cost per event.

``--steps-only KIND N STEPS`` steps one scene in this process between two marker calls, for
valgrind's instruction counts (:func:`steps_only`).

``--code DIR`` runs the lqa found in DIR (a checkout, e.g. ``git archive`` of an earlier commit)
instead of this one, for before/after tables; given more than once (``.`` is this tree), the trees
take turns within each round, so that the machine's load falls on both alike.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PY = sys.executable
PHI = 0.3  # area fraction of the discs
DT = 1 / 60


def side(n: int, area_each: float = math.pi * 0.25) -> float:
    """The side of the square arena that holds n discs of radius 0.5 at area fraction PHI.

    >>> round(side(10000), 1)
    161.8
    """
    return math.sqrt(n * area_each / PHI)


def scene(kind: str, n: int) -> str:
    """The model text of a scene (``floor`` and ``shape-floor`` are the scenes without rules).

    >>> "place 3000 A random" in scene("ab", 10000), "->" in scene("floor", 10000)
    (True, False)
    """
    size = side(n, math.pi * (0.25 + 0.49) / 2) if kind.startswith("shape") else side(n)
    head = f"world {{ size {size:.3f} x {size:.3f}; boundary walls; brownian 15; damping 0.5; dt 1/60; seed 1 }}\n"
    if kind.startswith("shape"):
        body = ("type A { shape circle 0.5; mass 5; friction 0.2 }\n"
                "type T { shape circle 0.7; mass 5; friction 0.2 }\n"
                f"place {n // 2} A random\nplace {n - n // 2} T random\n")
        rules = "grow: A -> T @ 0.5\nshrink: T -> A @ 0.5\n" if kind == "shape" else ""
        return head + body + rules
    n_a = n_b = round(0.3 * n)
    body = ("type A { shape circle 0.5; mass 5; friction 0.2 }\n"
            "type B { shape circle 0.5; mass 5; friction 0.2 }\n"
            "type C { shape circle 0.5; mass 10; friction 0.2 }\n"
            f"place {n_a} A random\nplace {n_b} B random\nplace {n - n_a - n_b} C random\n")
    area = side(n) ** 2
    rules = {
        "ab": "bind: A + B -> C\nsplit: C -> A + B @ 1\n",
        # births per unit area and second that replace the deaths of 0.3 N A at 0.5 each per second
        "births": f"birth: 0 -> A @ {0.5 * n_a / area:.6g}\ndeath: A -> 0 @ 0.5\n",
        "deaths": "death: C -> 0 @ 1.5\n",
        "floor": "",
    }[kind]
    return head + body + rules


def floor_of(kind: str) -> str:
    return "shape-floor" if kind.startswith("shape") else "floor"


def measure(cmd: list[str], env: dict) -> float:
    """Cpu seconds (user + system) of a whole process, from its start to its exit."""
    with tempfile.TemporaryFile() as err:
        # (run from the tree whose lqa is measured: ``python -m`` puts the working folder first)
        proc = subprocess.Popen(cmd, cwd=env.get("LQA_TREE", ROOT), stdout=subprocess.DEVNULL, stderr=err, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        if os.waitstatus_to_exitcode(status) != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed: {err.read().decode()[-800:]}")
    return usage.ru_utime + usage.ru_stime


def events_of(out: Path) -> int:
    """Firings of all rules over the run: the last row of reactions.csv (cumulative counts)."""
    path = out / "reactions.csv"
    if not path.exists():
        return 0
    rows = list(csv.reader(path.open()))
    return sum(int(x) for x in rows[-1][1:]) if len(rows) > 1 else 0


def body_steps(out: Path, time: float) -> float:
    """Bodies summed over the steps of a run, from counts.csv's type columns (trapezoid between rows)."""
    with (out / "counts.csv").open() as f:
        rows = list(csv.DictReader(f))
    skip = {"t", "bonds", "ke", "rings", "enclosed"}
    t = [float(r["t"]) for r in rows]
    n = [sum(float(v) for k, v in r.items() if k not in skip) for r in rows]
    total = sum((t1 - t0) * (n0 + n1) / 2 for t0, t1, n0, n1 in zip(t, t[1:], n, n[1:]))
    return total / DT * (time / max(t[-1], 1e-12))


def run_once(kind: str, n: int, time: float, folder: Path, env: dict) -> tuple[float, int, float]:
    """(cpu seconds, events, body-steps) of one ``lqa run`` of a scene."""
    model = folder / f"{kind}-{n}.lqa"
    model.write_text(scene(kind, n))
    out = folder / f"run-{kind}-{n}-{time:g}"
    cmd = [PY, "-m", "lqa", "run", str(model), "--time", f"{time:g}", "--every", f"{time / 10:g}",
           "--out", str(out), "--force", "--quiet"]
    cpu = measure(cmd, env)
    return cpu, events_of(out), body_steps(out, time)


def run_time(n: int, kind: str = "ab") -> float:
    """Simulated seconds per size: long enough for thousands of events, short enough for 10^5 bodies."""
    if kind == "deaths":
        return 1.0
    return {1000: 20.0, 10000: 4.0}.get(n, 1.0 if n <= 100000 else 0.5)


def tree_env(code: str | None) -> tuple[str, dict]:
    """(label, environment) for running the lqa of a source tree (None: this one)."""
    env = dict(os.environ)
    if code is None:
        return "this", env
    tree = str(Path(code).resolve())
    env["PYTHONPATH"] = tree + os.pathsep + env.get("PYTHONPATH", "")
    env["LQA_TREE"] = tree
    return Path(code).name or tree, env


def steps_only(kind: str, n: int, steps: int, warm: int = 10) -> int:
    """Step a scene in this process between two marker calls, for an instruction count that load
    does not move: under ``valgrind --tool=callgrind --zero-before=cpMomentForBox
    --dump-before=cpMomentForSegment``, the dump's ``totals:`` line counts the ``steps`` alone."""
    from pymunk._chipmunk import lib

    from lqa import load_text
    from lqa.engines.liquid import LiquidEngine

    sim = LiquidEngine(load_text(scene(kind, n)), seed=1)
    for _ in range(warm):
        sim.step()
    before = int(sim.events.sum())
    lib.cpMomentForBox(1.0, 1.0, 1.0)  # callgrind zeroes its counts here
    for _ in range(steps):
        sim.step()
    lib.cpMomentForSegment(1.0, (0.0, 0.0), (1.0, 1.0), 0.0)  # and dumps them here
    print("events", int(sim.events.sum()) - before, flush=True)
    os._exit(0)  # (the teardown is not counted either way)


def main(argv=None) -> int:
    if argv is None and sys.argv[1:2] == ["--steps-only"]:
        kind, n, steps = sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
        return steps_only(kind, n, steps)
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="1000,10000,100000")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--only", default="ab,births,deaths,shape")
    p.add_argument("--code", action="append", default=None,
                   help="run the lqa of this source tree instead ('.' is this one); given twice or more, "
                        "the trees take turns within each round")
    p.add_argument("--markdown", action="store_true")
    args = p.parse_args(argv)
    trees = [tree_env(None if c in (None, ".") else c) for c in (args.code or [None])]
    kinds = args.only.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for n in (int(s) for s in args.sizes.split(",")):
            # each scene against the floor of its bodies run for as long: (floor scene, seconds)
            floors = sorted({(floor_of(k), run_time(n, k)) for k in kinds})
            per: dict[tuple, list[float]] = {(t, k): [] for t, _ in trees for k in kinds}
            info: dict[tuple, list] = {}
            for r in range(args.rounds):
                for label, env in trees:  # (interleaved: every tree once in each round)
                    got = {}
                    for name in kinds:
                        got[name] = run_once(name, n, run_time(n, name), folder, env)
                    for f, t in floors:
                        got[f, t] = run_once(f, n, t, folder, env)
                    for f in sorted({f for f, _ in floors}):  # the floor's cpu per body-step: a run twice
                        t = max(t for g, t in floors if g == f)  # as long, less the first
                        cpu2, _, steps2 = run_once(f, n, 2 * t, folder, env)
                        cpu1, _, steps1 = got[f, t]
                        got[f + "/body-step"] = (cpu2 - cpu1) / max(steps2 - steps1, 1.0)
                    for k in kinds:
                        time = run_time(n, k)
                        cpu, ev, steps = got[k]
                        fcpu, _, fsteps = got[floor_of(k), time]
                        floor = fcpu + (steps - fsteps) * got[floor_of(k) + "/body-step"]
                        per[label, k].append((cpu - floor) / max(ev, 1))
                        info.setdefault((label, k), []).append((cpu, floor, ev, steps / (time / DT)))
                        print(f"N={n} round {r + 1} {label} {k}: cpu {cpu:.2f} s, floor {floor:.2f} s, {ev} events, "
                              f"{(cpu - floor) / max(ev, 1) * 1e6:.1f} us/event, ratio {cpu / floor:.2f}", flush=True)
            for label, _ in trees:
                for k in kinds:
                    got = info[label, k]
                    cpu = statistics.median(i[0] for i in got)
                    floor = statistics.median(i[1] for i in got)
                    ev = statistics.median(i[2] for i in got)
                    bodies = statistics.median(i[3] for i in got)
                    rows.append((label, k, n, bodies, run_time(n, k), ev, cpu, floor,
                                 statistics.median(per[label, k]) * 1e6))
    print()
    print("| code | scene | N | mean bodies | s | events | cpu s | floor s | run / floor | µs per event |")
    print("|" + "---|" * 10)
    for label, k, n, bodies, time, ev, cpu, floor, us in rows:
        print(f"| {label} | {k} | {n} | {bodies:.0f} | {time:g} | {ev:.0f} | {cpu:.2f} | {floor:.2f} | "
              f"{cpu / floor:.2f} | {us:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
