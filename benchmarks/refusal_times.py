"""How long the things that must be quick take: the timings the test suite no longer asserts.

Tests check behaviour (what is refused, how much work placement does); how long it takes depends on
the machine's load, so it is measured here, in cpu seconds of this process (``time.process_time``),
each case ``--repeat`` times, interleaved, and compared with the budget it once had as a test
assertion. Also the cost of ``lqa check`` as the events of a model grow (issue 17: quadratic before).

    python benchmarks/refusal_times.py            # every case, 3 repeats
    python benchmarks/refusal_times.py --events   # lqa check of 500 ... 5000 parameter events only
    PYTHONPATH=OLD_CHECKOUT python benchmarks/refusal_times.py --events --sizes 500,1000,2000   # before

Exit status 1 if a median is over its budget.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path


def _tiny_bodies() -> None:
    from lqa import load_text

    load_text("world { size 10000 x 10000 }\ntype A { shape circle 0.001 }\nplace 500 A at (0, 0)\n"
              "place 50 A random within 0.1 of (5, 5)\n")


def _impossible_crowd() -> None:
    from lqa import load_text
    from lqa.lang.source import ModelErrors

    try:
        load_text("world { size 20 x 14 }\ntype M { shape triangle 0.154 }\nplace 100000 M random within 3.4 of (0, 0)\n")
    except ModelErrors:
        return
    raise AssertionError("the crowd was not refused")


def _bad_output_path() -> None:
    import contextlib
    import io

    from lqa.cli import main
    from lqa.shipped import shipped

    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stderr(io.StringIO()):
        Path(d, "afile").write_text("x")
        code = main(["run", str(shipped("models", "decay.lqa")), "--time", "50", "--quiet", "--out", str(Path(d, "afile"))])
    assert code == 2


def _tiny_bench() -> None:
    from lqa.shipped import bench_module

    bench = bench_module()
    bench.bench_temperature(bench.Config.tiny())


def _bench_main() -> None:
    import contextlib
    import io

    from lqa.shipped import bench_module

    bench = bench_module()
    with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        assert bench.main(quick=True, out=Path(d), only=["decay"], config=bench.Config.tiny()) == 0


# (name, what it does, budget in cpu seconds: the wall-clock bound the test suite used to assert)
CASES: list[tuple[str, Callable[[], None], float]] = [
    ("tiny bodies in a 10^4 x 10^4 arena placed", _tiny_bodies, 5.0),
    ("100 000 bodies in a disc holding 390 refused", _impossible_crowd, 10.0),
    ("lqa run --out AFILE refused", _bad_output_path, 5.0),
    ("bench_temperature(Config.tiny())", _tiny_bench, 5.0),
    ("bench.main(only=decay, tiny)", _bench_main, 10.0),
]


def events_model(n: int) -> str:
    """A model with ``n`` parameter events of distinct values (the worst case of issue 17)."""
    text = "world { size 10 x 10 }\nparam k = 0.1\ntype A\ntype B\nplace 5 A random\ndecay: A -> B @ k\n"
    return text + "".join(f"at {i * 0.01:g}: k = {0.1 + i * 1e-5:.7g}\n" for i in range(n))


def check_cost(ns: tuple[int, ...] = (500, 1000, 2000, 5000)) -> list[tuple[int, float]]:
    from lqa import load_text

    out = []
    for n in ns:
        text = events_model(n)
        t0 = time.process_time()
        load_text(text, "m.lqa")
        out.append((n, time.process_time() - t0))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--events", action="store_true", help="only the cost of lqa check as events grow")
    ap.add_argument("--sizes", default="500,1000,2000,5000", help="numbers of events (default 500,1000,2000,5000)")
    args = ap.parse_args(argv)
    over = False
    if not args.events:
        times: dict[str, list[float]] = {name: [] for name, _, _ in CASES}
        for name, fn, _ in CASES:  # warm the imports once, outside the timings
            fn()
        for _ in range(args.repeat):  # interleaved: every case sees the same load
            for name, fn, _ in CASES:
                t0 = time.process_time()
                fn()
                times[name].append(time.process_time() - t0)
        print(f"{'case':48s} {'median cpu s':>12s} {'budget':>7s}")
        for name, _, budget in CASES:
            med = statistics.median(times[name])
            over |= med > budget
            print(f"{name:48s} {med:12.3f} {budget:7.1f}{'  OVER' if med > budget else ''}")
    print(f"\n{'events':>7s} {'lqa check cpu s':>16s} {'per event ms':>13s}")
    for n, t in check_cost(tuple(int(x) for x in args.sizes.split(","))):
        print(f"{n:7d} {t:16.2f} {1000 * t / n:13.2f}")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
