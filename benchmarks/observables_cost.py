"""What asking for observables costs: models/self-assembly.lqa for 100 s with its observe block and without.

    python benchmarks/observables_cost.py [--rounds 3]

The two runs alternate (both under the same load) and each is timed in cpu seconds
(time.process_time); the ratio of the medians is what the block costs. Measured on this 2-core
machine: 2.36 s against 1.94 s of cpu, a ratio of 1.22 for nine observables (clusters, two
bonds(A-B), two free(A), msd, D and two rdf) at every one of 101 samples: about 4 ms a sample.
"""
from __future__ import annotations

import argparse
import re
import statistics
import tempfile
import time
from pathlib import Path

from lqa import load_text
from lqa.runtime.runner import RunOptions, run

MODEL = Path(__file__).resolve().parents[1] / "models" / "self-assembly.lqa"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    text = MODEL.read_text(encoding="utf-8")
    models = {"observed": load_text(text), "bare": load_text(re.sub(r"^observe .*$", "", text, flags=re.M))}
    cpu: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(args.rounds):
        for name, model in models.items():
            with tempfile.TemporaryDirectory() as d:
                t0 = time.process_time()
                run(model, RunOptions(time=100, out=d, quiet=True))
                cpu[name].append(time.process_time() - t0)
    for name, values in cpu.items():
        print(f"{name:9s} cpu s: {' '.join(f'{v:.2f}' for v in values)}  median {statistics.median(values):.2f}")
    print(f"ratio observed / bare: {statistics.median(cpu['observed']) / statistics.median(cpu['bare']):.3f}")


if __name__ == "__main__":
    main()
