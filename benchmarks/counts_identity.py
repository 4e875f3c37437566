"""Is every shipped model's counts.csv what an earlier version wrote? (the check of a refactoring)

    python benchmarks/counts_identity.py --rev 785c2cd [--python /tmp/oldvenv/bin/python] [--time 20]

Runs each model in models/*.lqa with this checkout and with REV (a git worktree of it, run by a
Python that has REV installed: ``--python``, else a venv made for it), for ``--time`` (seconds, or
5x that many steps on a lattice), and compares the columns both wrote, byte for byte. Columns that
only one of them writes are listed (a model that forms no bond no longer writes rings/enclosed).
"""
from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _run(python: str, checkout: Path, model: Path, time: float, out: Path) -> list[dict]:
    subprocess.run([python, "-m", "lqa", "run", str(model), "--time", f"{time:g}", "--out", str(out), "--quiet",
                    "--force"], cwd=checkout, check=True, capture_output=True)
    with open(out / "counts.csv", newline="") as f:
        return list(csv.DictReader(f))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", required=True)
    ap.add_argument("--python", help="a Python with REV installed (pip install REV's checkout)")
    ap.add_argument("--time", type=float, default=20.0)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="lqa-identity-") as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(old), args.rev], cwd=ROOT, check=True)
        try:
            python = args.python
            if python is None:
                subprocess.run([sys.executable, "-m", "venv", str(Path(tmp) / "venv")], check=True)
                python = str(Path(tmp) / "venv" / "bin" / "python")
                subprocess.run([python, "-m", "pip", "install", "-q", str(old)], check=True)
            print(f"{'model':18s} rows  same  columns only the old version writes")
            different = 0
            for model in sorted((ROOT / "models").glob("*.lqa")):
                lattice = "world lattice" in model.read_text()
                t = args.time * 5 if lattice else args.time
                then = _run(python, old, old / "models" / model.name, t, Path(tmp) / f"old-{model.stem}")
                now = _run(sys.executable, ROOT, model, t, Path(tmp) / f"new-{model.stem}")
                cols = [c for c in now[0] if c in then[0]]
                same = len(then) == len(now) and all(a[c] == b[c] for a, b in zip(then, now) for c in cols)
                different += not same
                print(f"{model.stem:18s} {len(now):4d}  {'yes' if same else 'NO ':4s}  "
                      f"{', '.join(c for c in then[0] if c not in now[0]) or '-'}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, check=False)
    return 1 if different else 0


if __name__ == "__main__":
    raise SystemExit(main())
