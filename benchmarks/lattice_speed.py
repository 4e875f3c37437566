"""Steps per cpu-second of the lattice engine at 10 x 10, 50 x 50 and 200 x 200, for docs/lattice.md (not a test).

    python benchmarks/lattice_speed.py                                # this checkout alone
    git worktree add /tmp/main-d4d8365 d4d8365                        # the code before issue 18's item 5
    nice -n 10 python benchmarks/lattice_speed.py --against /tmp/main-d4d8365

The 10 x 10 world is models/varela-ca.lqa; the larger ones are the model scaled
up, one catalyst at the reference's place in each 10 x 10 block and substrate in
every other cell. Every measurement is a fresh process that imports lqa from one
checkout (PYTHONPATH), steps past the start (50 steps, where nothing is bonded
yet) and then times a run in CPU time of that process (``time.process_time``: on
a shared machine wall time would measure the neighbours). Two loops: ``step``
alone, and ``step + row``, a step plus what ``lqa run`` does for a row of
counts.csv (``counts``, ``observe``, ``total_mass``), as it does every step by
default. With ``--against`` both checkouts run in the same round, one after the
other, for ``--rounds`` rounds; the table gives the medians and their ratio, and
whether both ended in the same state (cells, bonds and event counts: the same
seed must give the same run). ``--phases`` adds the share of a step each phase
takes in this checkout.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BASE = (ROOT / "models" / "varela-ca.lqa").read_text()

# world name -> (blocks of 10 x 10, steps timed with 'step', steps timed with 'step + row')
WORLDS = {"10 x 10": (1, 4000, 1500), "50 x 50": (5, 400, 200), "200 x 200": (20, 40, 20)}

WORKER = r"""
import hashlib, json, sys, time
from lqa import load_text
from lqa.engines import make_engine
path, steps, mode, variant = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
sim = make_engine(load_text(open(path).read(), path), seed=1)
if variant == "numpy batches":  # every batch through the numpy code, as before the Python paths
    sim.small_batch = 0
elif variant == "numpy integers":  # directions from rng.integers, not from the raw words
    sim._buffer = None
elif variant == "no caches":  # rings, enclosure and the census worked out afresh at every call
    for name in ("counts", "observe", "total_mass"):
        def fresh(*a, _f=getattr(sim, name)):
            sim._basis = sim._rings_seen = sim._census_seen = None
            return _f(*a)
        setattr(sim, name, fresh)
for _ in range(50):  # past the start, where nothing is bonded yet
    sim.step()
t0 = time.process_time()
if mode == "step":
    for _ in range(steps):
        sim.step()
else:  # a step and a row of counts.csv, as lqa run does every step by default
    for _ in range(steps):
        sim.step()
        sim.counts(); sim.observe(); sim.total_mass()
cpu = time.process_time() - t0
h = hashlib.sha1(sim.kind.tobytes() + sim.bmask.tobytes() + sim.events.tobytes()).hexdigest()[:12]
print(json.dumps({"steps_per_s": steps / cpu, "state": h}))
"""


def scaled(blocks: int) -> str:
    """varela-ca.lqa on a (10 * blocks)^2 grid with one catalyst per 10 x 10 block."""
    if blocks == 1:
        return BASE
    side = 10 * blocks
    text = BASE.replace("size 10 x 10", f"size {side} x {side}")
    places = []
    for bx in range(blocks):
        for by in range(blocks):
            # the reference's (x=4, y=4) of each block, in lqa's centred, y-up coordinates
            x = bx * 10 + 4 - side / 2 + 0.5
            y = side / 2 - 0.5 - (by * 10 + 4)
            places.append(f"place 1 K at ({x:g}, {y:g})")
    text = text.replace("place 1 K at (-0.5, 0.5)   # the reference's (x=4, y=4)", "\n".join(places))
    return text.replace("place 99 S random", f"place {side * side - blocks * blocks} S random")


# --ablate: this checkout with one of issue 18's speed-ups taken out at a time
VARIANTS = ("all", "numpy batches", "numpy integers", "no caches")


def measure(code: Path, model: Path, steps: int, mode: str, variant: str = "all") -> dict:
    """One timed run in a fresh process that imports lqa from ``code``."""
    env = dict(os.environ, PYTHONPATH=str(code))
    out = subprocess.run([sys.executable, "-c", WORKER, str(model), str(steps), mode, variant], env=env, cwd=code,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def phases(model_text: str, steps: int) -> dict[str, float]:
    """The share of a step each phase takes, in this checkout."""
    import time

    sys.path.insert(0, str(ROOT))
    from lqa import load_text
    from lqa.engines import make_engine

    sim = make_engine(load_text(model_text, "varela-ca.lqa"), seed=1)
    for _ in range(50):
        sim.step()
    spent = dict.fromkeys(("holes", "steppers", "contact", "spontaneous"), 0.0)
    for _ in range(steps):
        t = time.process_time()
        sim._holes_pull()
        t1 = time.process_time()
        sim._steppers_step()
        t2 = time.process_time()
        for cp in sim.plan.contact:
            sim._contact(cp)
        t3 = time.process_time()
        for sp in sim.plan.spontaneous:
            sim._spontaneous(sp)
        t4 = time.process_time()
        sim.steps += 1
        sim.t = float(sim.steps)
        for k, dt in zip(spent, (t1 - t, t2 - t1, t3 - t2, t4 - t3)):
            spent[k] += dt
    total = sum(spent.values())
    return {k: round(v / total, 3) for k, v in spent.items()} | {"ms_per_step": round(1000 * total / steps, 3)}


def ablate(worlds: list[str], rounds: int) -> None:
    """Steps per cpu-second of this checkout with each speed-up taken out in turn, interleaved."""
    got: dict = {}
    with tempfile.TemporaryDirectory(prefix="lqa-lattice-ablate-") as tmp:
        for _ in range(rounds):
            for w in worlds:
                f = Path(tmp) / f"varela-ca-{w.split()[0]}.lqa"
                f.write_text(scaled(WORLDS[w][0]))
                _, n_step, n_row = WORLDS[w]
                for mode, n in (("step", n_step), ("row", n_row)):
                    for v in VARIANTS:
                        if v == "no caches" and mode == "step":
                            continue  # the caches serve the rows only
                        got.setdefault((w, mode, v), []).append(measure(ROOT, f, n, mode, v)["steps_per_s"])
    print(f"steps per cpu-second of this checkout, median of {rounds} interleaved rounds; "
          "in brackets what a step (and row) costs more without the change, in cpu µs")
    print("| world | loop | " + " | ".join(VARIANTS) + " |")
    print("|---|---|" + "---:|" * len(VARIANTS))
    for w in worlds:
        for mode, label in (("step", "step"), ("row", "step + row")):
            full = statistics.median(got[(w, mode, "all")])
            cells = []
            for v in VARIANTS:
                if (w, mode, v) not in got:
                    cells.append("-")
                    continue
                x = statistics.median(got[(w, mode, v)])
                cells.append(f"{x:.0f}" if v == "all" else f"{x:.0f} ({1e6 / x - 1e6 / full:+.0f} µs)")
            print(f"| {w} | {label} | " + " | ".join(cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--against", type=Path, help="another checkout (e.g. a git worktree of an earlier commit)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--worlds", nargs="+", default=list(WORLDS), choices=list(WORLDS))
    ap.add_argument("--phases", action="store_true", help="also the share of a step each phase takes here")
    ap.add_argument("--ablate", action="store_true",
                    help="instead: this checkout with each speed-up taken out in turn (what each one saves)")
    a = ap.parse_args()
    if a.ablate:
        ablate(a.worlds, a.rounds)
        return
    codes = {"this": ROOT} | ({"against": a.against.resolve()} if a.against else {})
    got: dict = {(w, m, c): [] for w in a.worlds for m in ("step", "row") for c in codes}
    states: dict = {}
    with tempfile.TemporaryDirectory(prefix="lqa-lattice-speed-") as tmp:
        files = {}
        for w in a.worlds:
            files[w] = Path(tmp) / f"varela-ca-{w.split()[0]}.lqa"
            files[w].write_text(scaled(WORLDS[w][0]))
        for _ in range(a.rounds):  # interleaved: every world and loop, both checkouts, in each round
            for w in a.worlds:
                _, n_step, n_row = WORLDS[w]
                for mode, n in (("step", n_step), ("row", n_row)):
                    for c, code in reversed(list(codes.items())):
                        r = measure(code, files[w], n, mode)
                        got[(w, mode, c)].append(r["steps_per_s"])
                        states.setdefault((w, mode, c), set()).add(r["state"])
    med = {k: statistics.median(v) for k, v in got.items()}
    print(f"steps per cpu-second, median of {a.rounds} interleaved rounds"
          + (f"; against {a.against}" if a.against else ""))
    if a.against:
        print("| world | loop | before | now | now / before | same state |")
        print("|---|---|---:|---:|---:|---|")
        for w in a.worlds:
            for mode, label in (("step", "step"), ("row", "step + row")):
                old, new = med[(w, mode, "against")], med[(w, mode, "this")]
                same = states[(w, mode, "this")] == states[(w, mode, "against")]
                print(f"| {w} | {label} | {old:.0f} | {new:.0f} | {new / old:.2f} | {'yes' if same else 'NO'} |")
    else:
        print("| world | step | step + row |")
        print("|---|---:|---:|")
        for w in a.worlds:
            print(f"| {w} | {med[(w, 'step', 'this')]:.0f} | {med[(w, 'row', 'this')]:.0f} |")
    print("all rounds:", json.dumps({f"{w} {m} {c}": [round(x) for x in v] for (w, m, c), v in got.items()}))
    if a.phases:
        for w in a.worlds:
            print(w, phases(scaled(WORLDS[w][0]), min(WORLDS[w][1], 200)))


if __name__ == "__main__":
    main()
