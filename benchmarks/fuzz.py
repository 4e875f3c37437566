"""Long fuzzing of lqa, outside CI: random valid models and mutations, checked and run.

Each input is a random model from ``tests/test_fuzz.py``'s grammar-aware
generator, mutated with probability ``--mutate``. It is checked; a model that is
accepted is run for one simulated second through the runner. Inputs go to a
worker process, so a hard crash (a Chipmunk abort) or a hang (no answer within
``--timeout`` seconds) is caught and counted, and the worker is replaced.

Outcomes per input:

- ``refused``: ModelErrors, every error located inside the text;
- ``unlocated``: an error without a line and column inside the text (a bug);
- ``completed`` / ``unstable``: accepted and run (``unstable`` is a deliberate stop);
- ``failed``: the run raised (a bug: the runner reports it as status ``failed``);
- ``traceback``: check or run raised something else (a bug);
- ``mass``: a completed run whose mass is not exactly start + in - out (a bug);
- ``crash``: the worker process died; ``hang``: no answer within the timeout.

    nice -n 10 python benchmarks/fuzz.py --minutes 10 --out fuzz-out

writes ``fuzz-out/summary.json`` and, for each finding, the input that caused it.
"""
from __future__ import annotations

import argparse
import json
import random
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, TimeoutError as FutureTimeout
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

BUGS = ("unlocated", "failed", "traceback", "mass", "crash", "hang")


def one(text: str) -> tuple[str, str]:
    """Check and (if accepted) run one input; its outcome and a detail."""
    from lqa.lang.source import ModelErrors
    from tests.test_fuzz import errors_are_located, mass_change, run_one_second

    try:
        problems = errors_are_located(text)
        if problems:
            return "unlocated", "; ".join(problems)
        try:
            from lqa.lang.loader import load_text

            load_text(text)
        except ModelErrors:
            return "refused", ""
        summary = run_one_second(text)
        if summary["status"] == "failed":
            return "failed", str(summary["error"])
        inv = summary.get("invariants", {})
        if summary["status"] == "completed" and mass_change(inv) != 0.0:
            return "mass", f"mass off by {mass_change(inv)}: {inv}"
        return summary["status"], str(summary.get("error") or "")
    except Exception:  # noqa: BLE001 - any other exception is a finding
        return "traceback", traceback.format_exc(limit=6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="wall-clock budget (default 10)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--mutate", type=float, default=0.7, help="fraction of inputs mutated (default 0.7)")
    ap.add_argument("--timeout", type=float, default=60.0, help="seconds before an input counts as a hang")
    ap.add_argument("--max-bodies", type=int, default=60)
    ap.add_argument("--out", default="fuzz-out")
    args = ap.parse_args()

    from tests.test_fuzz import mutate, random_model

    out = Path(args.out)
    (out / "findings").mkdir(parents=True, exist_ok=True)
    rnd = random.Random(args.seed)
    counts: dict[str, int] = {}
    findings: list[dict] = []
    t_end = time.time() + 60 * args.minutes
    pool = ProcessPoolExecutor(max_workers=1)
    tried = 0
    cpu0 = time.process_time()
    while time.time() < t_end:
        text = random_model(rnd, max_bodies=args.max_bodies)
        if rnd.random() < args.mutate:
            text = mutate(rnd, text)
        tried += 1
        future = pool.submit(one, text)
        try:
            outcome, detail = future.result(timeout=args.timeout)
        except FutureTimeout:
            outcome, detail = "hang", f"no answer in {args.timeout:g} s"
        except BrokenProcessPool:
            outcome, detail = "crash", "the worker process died"
        if outcome in ("hang", "crash"):
            for p in list(getattr(pool, "_processes", {}).values()):
                p.kill()
            pool.shutdown(wait=False, cancel_futures=True)
            pool = ProcessPoolExecutor(max_workers=1)
        counts[outcome] = counts.get(outcome, 0) + 1
        if outcome in BUGS:
            name = f"{len(findings):04d}-{outcome}.lqa"
            (out / "findings" / name).write_text(text, encoding="utf-8", errors="surrogateescape")
            findings.append({"file": name, "outcome": outcome, "detail": detail[-2000:]})
        if tried % 100 == 0:
            print(f"{tried} inputs: {counts}", flush=True)
    pool.shutdown(wait=True)
    summary = {"inputs": tried, "outcomes": counts, "bugs": sum(counts.get(b, 0) for b in BUGS),
               "minutes": args.minutes, "seed": args.seed, "mutate": args.mutate, "timeout": args.timeout,
               "max_bodies": args.max_bodies, "parent_cpu_s": round(time.process_time() - cpu0, 1),
               "findings": findings}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps({k: v for k, v in summary.items() if k != "findings"}, indent=2))
    return 1 if summary["bugs"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
