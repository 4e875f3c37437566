"""Ending an engine costs time linear in its bodies (issue 19).

pymunk frees a space by removing its shapes one by one, each removal walking
chipmunk's whole contact cache: quadratic in all, 109 s of cpu at 100 000
bodies. ``Engine.close`` frees the space without removals; the runner closes
every run's engine, ``lqa run`` keeps it alive for its ``os._exit`` instead.
"""
from __future__ import annotations

import gc
import math
import time
from pathlib import Path

import pytest

import lqa
from lqa import load_text
from lqa.engines.liquid import LiquidEngine
from lqa.runtime.runner import RunOptions, run

HERE = Path(__file__).resolve().parent
MODELS = HERE.parent / "models"


def discs(n: int) -> str:
    """Issue 19's scene: n discs at the paper's area fraction (358.3 x 358.3 for 100 000), no rules."""
    side = 30.0 * math.sqrt(n / 701)
    return (f"world {{ size {side:.3f} x {side:.3f}; brownian 15; damping 0.5; dt 1/60 }}\n"
            f"type S {{ shape circle 0.5; mass 5; friction 0.2 }}\nplace {n} S random\n")


def test_ending_a_20000_body_engine_costs_less_than_making_it():
    # A ratio of two cpu times in this process, not a time. Measured: set-up 0.65 to 0.85 s; the end
    # (close, then CPython frees the rest) 0.21 to 0.23 s, a ratio of 0.3; on the engine before
    # issue 19 (no close) 1.8 and 2.35 s after these 20 steps, a ratio of 2.1 to 3.1 that grows with N.
    # The collector's pass is kept to the engine's objects: gc.freeze() sets aside what the process held
    # before (on a fresh clone numba's compiles of the earlier tests leave enough live objects that a full
    # pass alone took 0.5 s, as long as making the engine).
    model = load_text(discs(20000))
    gc.collect()
    gc.freeze()
    try:
        t0 = time.process_time()
        sim = LiquidEngine(model, seed=1)
        made = time.process_time() - t0
        for _ in range(20):  # contacts fill chipmunk's contact cache, as in any run
            sim.step()
        t1 = time.process_time()
        sim.close()
        del sim
        gc.collect()
        ended = time.process_time() - t1
    finally:
        gc.unfreeze()
    assert ended < 1.0 * made, f"ending took {ended:.2f} s of cpu, making {made:.2f} s"


@pytest.mark.parametrize("path, threads", [("varela.lqa", 1), ("varela.lqa", 2), ("polymers.lqa", 1),
                                           ("sensing.lqa", 1), ("galton.lqa", 1)])
def test_a_closed_engine_frees_everything_safely(path, threads):
    # Bonds (constraints), tethers, walls and obstacles on the static body, sensors, the threaded
    # solver: after close the bodies are still readable, and collecting them all does not crash.
    sim = LiquidEngine(lqa.load(MODELS / path), seed=2, threads=threads)
    sim.run_until(2.0)
    particles = sim.particles
    before = [tuple(p.body.position) for p in particles[:5]]
    sim.close()
    sim.close()  # twice: nothing
    assert sim.space is None
    assert [tuple(p.body.position) for p in particles[:5]] == before
    del sim
    gc.collect()
    assert [tuple(p.body.position) for p in particles[:5]] == before
    del particles
    gc.collect()


def test_a_run_closes_its_engine_unless_the_caller_keeps_it(tmp_path, monkeypatch):
    import lqa.runtime.runner as runner

    made = []

    def making(*args, **kwargs):
        made.append(runner_make(*args, **kwargs))
        return made[-1]

    runner_make = runner.make_engine
    monkeypatch.setattr(runner, "make_engine", making)
    model = load_text(discs(50))
    assert run(model, RunOptions(time=0.5, out=tmp_path / "a", quiet=True))["status"] == "completed"
    assert made[-1].space is None  # closed by the runner
    kept: list = []
    assert run(model, RunOptions(time=0.5, out=tmp_path / "b", quiet=True), keep=kept)["status"] == "completed"
    assert kept == [made[-1]] and kept[0].space is not None  # alive, for a process that ends next
    kept[0].close()


def test_lqa_run_in_process_frees_the_engine_it_kept_for_the_fast_exit(tmp_path):
    from lqa import cli

    model = tmp_path / "d.lqa"
    model.write_text(discs(50))
    assert cli.main(["run", str(model), "--time", "0.5", "--quiet", "--out", str(tmp_path / "out")]) == 0
    assert cli._KEPT == []  # main() called in-process does not leave: the engine was closed


def test_a_simulation_closes_its_engine_at_the_end_of_a_with_block():
    with lqa.Simulation(discs(50), seed=1) as sim:
        sim.run_until(0.2)
        engine = sim.engine
        assert engine.space is not None
    assert engine.space is None
