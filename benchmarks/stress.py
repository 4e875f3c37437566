"""The numerical stress suite: run every scene of models/stress/ and report its invariants.

Usage: python benchmarks/stress.py [SECONDS] [OUT]

Prints a markdown table (scene, option, status, wall time, escaped, non-finite,
mass drift, largest bond stretch, deepest overlap, sub-steps) for docs/performance.md.
Each scene runs without and with adaptive sub-stepping (--max-move 0.5), so the
table shows what sub-stepping costs and what it buys.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from lqa import load
from lqa.runtime.runner import RunOptions, run

ROOT = Path(__file__).resolve().parent.parent


def main(seconds: float = 30.0, out: str | None = None) -> None:
    out_dir = Path(out or tempfile.mkdtemp(prefix="lqa-stress-"))
    print(f"| scene | sub-steps | status | wall s | escaped | non-finite | mass drift | bond stretch | overlap | extra sub-steps |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for path in sorted((ROOT / "models" / "stress").glob("*.lqa")):
        model = load(path)
        for max_move in (None, 0.5):
            name = path.stem + ("-mm" if max_move else "")
            # The 20 000-body scene costs about 7 s of wall time per simulated second here.
            t = min(seconds, 5.0) if "20000" in path.stem else seconds
            s = run(model, RunOptions(time=t, out=out_dir / name, quiet=True, max_move=max_move))
            inv = s["invariants"]
            drift = abs(inv["mass_end"] - inv["mass_start"]) / inv["mass_start"]
            failed = f" ({inv['first_failure']} at {inv['first_failure_t']:g} s)" if inv["first_failure"] else ""
            overlap = "n/a" if inv["max_overlap"] is None else f"{inv['max_overlap']:.3f}"
            print(f"| {path.stem} | {'max-move 0.5' if max_move else 'off'} | {s['status']}{failed} | "
                  f"{s['wall_seconds']:.2f} | {inv['escaped']} | {inv['nonfinite']} | {drift:.1e} | "
                  f"{inv['max_bond_stretch']:.3f} | {overlap} | {s['substeps_taken']} |", flush=True)


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0, sys.argv[2] if len(sys.argv) > 2 else None)
