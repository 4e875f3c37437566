"""Varela in 3D: does a shell close? The table and pictures of docs/spheres.md from run folders.

    python benchmarks/varela_3d_shell.py RUN_FOLDER [RUN_FOLDER ...] [--pictures docs/img]

(--pictures: the last frame of each run, links, bonds and the catalyst only, as varela-3d-seedN.png.)

Each folder is a ``lqa run models/varela-spheres-3d.lqa --seed N --out FOLDER --trajectory
FOLDER/t.gsd``. For each: L and bonds at the last sample, rings and the enclosed fraction over the
samples (counts.csv), and from the last frame of the trajectory the links bonded into the
catalyst's neighbourhood, the largest bonded cluster, and the *coverage*: the share of 4000
directions from the catalyst's centre (a Fibonacci sphere) along which a substrate would meet a
bonded link within 6 radii of the catalyst (a ray passing within r_link + r_S of a bonded link's
centre). Coverage 1 is necessary for closure, not sufficient (a substrate can pass between two
links that each block a cone of directions).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

MODEL = Path(__file__).resolve().parents[1] / "models" / "varela-spheres-3d.lqa"

def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return np.column_stack((np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)))


def coverage(center: np.ndarray, links: np.ndarray, reach: float, within: float, n: int = 4000) -> float:
    """Share of directions from ``center`` whose ray passes within ``reach`` of a link nearer than ``within``."""
    rel = links - center
    rel = rel[np.linalg.norm(rel, axis=1) < within]
    if not len(rel):
        return 0.0
    u = fibonacci_sphere(n)
    t = u @ rel.T  # (n, m): the ray's closest approach parameter to each link
    d2 = (rel ** 2).sum(axis=1)[None, :] - t ** 2
    hit = (t > 0) & (d2 < reach ** 2)
    return float(hit.any(axis=1).mean())


def largest_cluster(n: int, bonds: np.ndarray) -> int:
    parent = list(range(n))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a
    for a, b in bonds.tolist():
        parent[find(a)] = find(b)
    roots = [find(i) for i in np.unique(bonds).tolist()]
    return int(np.bincount(roots).max()) if roots else 0


def summarize(folder: Path, pictures: Path | None) -> dict:
    import gsd.hoomd

    from lqa import load_text
    from lqa.runtime.counts import read_counts

    run = json.loads((folder / "run.json").read_text())
    model = load_text(MODEL.read_text())
    counts = read_counts(folder / "counts.csv")
    last = {k: v[-1] for k, v in counts.items()}
    with gsd.hoomd.open(str(folder / "t.gsd")) as traj:
        g = traj[-1]
    types = list(g.particles.types)
    pos = np.asarray(g.particles.position, dtype=float)
    tid = np.asarray(g.particles.typeid)
    bonds = np.asarray(g.bonds.group, dtype=np.int64).reshape(-1, 2)
    k = pos[tid == types.index("K")][0]
    bonded = np.unique(bonds)
    r_l, r_s, r_k = 0.9, 0.5, 1.2
    near = bonded[np.linalg.norm(pos[bonded] - k, axis=1) < r_k + 2 * r_l + 0.5]
    out = {"seed": run.get("seed"), "t": float(last["t"]), "L": int(last["L"]), "bonds": int(last["bonds"]),
           "rings_max": int(counts["rings"].max()), "enclosed_fraction": float((counts["enclosed"] > 0).mean()),
           "bonded_near_K": int(near.size), "largest_cluster": largest_cluster(len(pos), bonds),
           "coverage": coverage(k, pos[bonded], r_l + r_s, 6 * r_k)}
    if pictures is not None:
        from lqa.drawing.spheres_draw import SpheresPainter
        from lqa.runtime.frame import Frame

        # the links, their bonds and the catalyst only: 450 substrates in front would hide them
        keep = tid != types.index("S")
        row = np.cumsum(keep) - 1
        frame = Frame(float(g.log["lqa/t"][0]), pos[keep], np.zeros(int(keep.sum())), tid[keep].astype(np.int64),
                      row[bonds])
        pictures.mkdir(parents=True, exist_ok=True)
        SpheresPainter(model, pixels=500).render(frame).save(pictures / f"varela-3d-seed{out['seed']}.png")
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--pictures", type=Path, default=None, help="write varela-3d-seedN.png here")
    args = ap.parse_args(argv)
    rows = [summarize(f, args.pictures) for f in args.folders]
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in r.values()) + " |")


if __name__ == "__main__":
    main()
