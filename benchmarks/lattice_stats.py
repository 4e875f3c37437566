"""Statistics of models/varela-ca.lqa over many seeds, for docs/lattice.md (not a test).

    python benchmarks/lattice_stats.py --seeds 200 --steps 200 --out docs/data/lattice-stats.json

For each seed it runs the lattice engine for ``--steps`` steps, observing every
step (counts, rings, enclosed), and reports:

* mean and sd of S, L and bonds at steps 10, 25, 50, 100, 200;
* the fraction of seeds whose catalyst is enclosed by a ring (inside a closed
  cycle of bonds, point-in-polygon of cell centres: lqa.chem.observe) within 16 and
  within ``--steps`` steps;
* the enclosed fraction of the steps from first closure to the end;
* the size of the smallest enclosing ring at first closure;
* repair times (lqa.chem.observe.closure_summary, the runner's own code);
* "sealed": no 4-connected path of cells free of bonded links from the catalyst
  to the wall, a looser notion that does not need a closed cycle of bonds;
* where the catalyst ends: its mean row and column (rows counted from the top,
  as the reference does; it starts at row 4, column 4) and its mean distance to
  the nearest wall (the reference: 2.6 at step 200);
* the seeds in which a three-link ring (a triangle) existed at some step, and
  the steps with one (only ``rebond`` can close one: the bonding rule's
  ``angle >= 90`` refuses the 45-degree bends every triangle on the grid has).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter, deque
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa.engines import make_engine  # noqa: E402
from lqa.lang.loader import load  # noqa: E402
from lqa.chem.observe import closure_summary, points_in_polygon, ring_cycles  # noqa: E402

STEPS_AT = (10, 25, 50, 100, 200)


def enclosing_ring_size(sim) -> int | None:
    """Bodies in the smallest basis ring whose polygon holds a catalyst, or None."""
    f = sim.frame()
    if not len(f.bonds):
        return None
    cat = f.positions[sim._catalyst[f.kinds]]
    sizes = [len(c) for c in ring_cycles(f.bonds) if len(c) >= 3 and points_in_polygon(cat, f.positions[c]).any()]
    return min(sizes) if sizes else None


def sealed(sim) -> bool:
    """No 4-connected path from a catalyst to a border cell avoiding bonded links."""
    W, H = sim.W, sim.H
    wall = sim.bmask != 0
    start = [int(c) for c in np.flatnonzero(sim._catalyst[np.where(sim.kind < 0, 0, sim.kind)] & (sim.kind >= 0))]
    seen = set(start)
    todo = deque(start)
    while todo:
        i = todo.popleft()
        r, c = divmod(i, W)
        if r in (0, H - 1) or c in (0, W - 1):
            return False
        for j in (i - 1, i + 1, i - W, i + W):
            if j not in seen and not wall[j]:
                seen.add(j)
                todo.append(j)
    return True


def triangles(sim) -> int:
    """Three-link rings: a body with two bonds whose partners are bonded to each other, counted once."""
    n = 0
    for i in np.flatnonzero(sim.bmask).tolist():
        ps = sim.partners(i)
        if len(ps) == 2 and ps[1] in sim.partners(ps[0]):
            n += 1
    return n // 3


def one_seed(model, seed: int, steps: int) -> dict:
    sim = make_engine(model, seed=seed)
    counts, enclosed, first_ring, sealed_16, triangle_steps = {}, [], None, False, 0
    obs = sim.observe()
    enclosed.append(obs["enclosed"])
    for s in range(1, steps + 1):
        sim.step()
        obs = sim.observe()
        enclosed.append(obs["enclosed"])
        if obs["enclosed"] and first_ring is None:
            first_ring = enclosing_ring_size(sim)
        if s <= 16 and not sealed_16:
            sealed_16 = sealed(sim)
        triangle_steps += triangles(sim) > 0
        if s in STEPS_AT:
            c = sim.counts()
            counts[s] = (c["S"], c["L"], c["bonds"])
    t = np.arange(steps + 1, dtype=float)
    e = np.array(enclosed, dtype=float)
    summary = closure_summary(t, e)
    first = summary["first_closure"]
    after = float(np.mean(e[int(first):] > 0)) if first is not None else None
    inv = sim.invariants
    r, c = divmod(int(np.flatnonzero(sim._catalyst[np.where(sim.kind < 0, 0, sim.kind)] & (sim.kind >= 0))[0]), sim.W)
    return {"seed": seed, "counts": counts, "first_closure": first, "enclosed_after_first": after,
            "catalyst_end": (r, c, min(r, c, sim.H - 1 - r, sim.W - 1 - c)),
            "ring_at_first": first_ring, "repair_times": summary["repair_times"], "sealed_16": sealed_16,
            "triangle_steps": triangle_steps,
            "ok": inv.first_failure is None and inv.holes_equal == ["L"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--model", default=str(ROOT / "models" / "varela-ca.lqa"))
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    model = load(a.model)
    t0 = time.perf_counter()
    runs = [one_seed(model, s, a.steps) for s in range(1, a.seeds + 1)]
    wall = time.perf_counter() - t0
    n = len(runs)
    table = {}
    for s in STEPS_AT:
        if s > a.steps:
            continue
        x = np.array([r["counts"][s] for r in runs], dtype=float)
        table[s] = {k: [round(float(x[:, i].mean()), 2), round(float(x[:, i].std(ddof=1)), 2)]
                    for i, k in enumerate(("S", "L", "bonds"))}
    firsts = [r["first_closure"] for r in runs]
    closed = [f for f in firsts if f is not None]
    after = [r["enclosed_after_first"] for r in runs if r["enclosed_after_first"] is not None]
    rings = Counter(r["ring_at_first"] for r in runs if r["ring_at_first"] is not None)
    repairs = [x for r in runs for x in r["repair_times"]]
    out = {
        "model": a.model, "seeds": n, "steps": a.steps, "wall_seconds": round(wall, 1),
        "counts": table,
        "enclosed_within_16": round(sum(f is not None and f <= 16 for f in firsts) / n, 3),
        "enclosed_within_end": round(len(closed) / n, 3),
        "first_closure_median": float(np.median(closed)) if closed else None,
        "first_closure_mean_sd": [round(float(np.mean(closed)), 1), round(float(np.std(closed, ddof=1)), 1)] if len(closed) > 1 else None,
        "enclosed_after_first_mean_sd": [round(float(np.mean(after)), 3), round(float(np.std(after, ddof=1)), 3)] if len(after) > 1 else None,
        "ring_size_at_first_closure": dict(sorted(rings.items())),
        "repair_time_median": float(np.median(repairs)) if repairs else None,
        "repair_time_mean": round(float(np.mean(repairs)), 1) if repairs else None,
        "repairs": len(repairs),
        "sealed_within_16": round(sum(r["sealed_16"] for r in runs) / n, 3),
        "catalyst_end_row_col_wall_mean_se": [[round(float(x.mean()), 3), round(float(x.std(ddof=1) / np.sqrt(n)), 3)]
                                              for x in np.array([r["catalyst_end"] for r in runs], dtype=float).T],
        "seeds_with_a_triangle": sum(r["triangle_steps"] > 0 for r in runs),
        "steps_with_a_triangle": sum(r["triangle_steps"] for r in runs),
        "invariants_ok": all(r["ok"] for r in runs),
    }
    text = json.dumps(out, indent=2)
    print(text)
    if a.out:
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
