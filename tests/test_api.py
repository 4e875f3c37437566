"""The Python API: lqa.load, lqa.run, lqa.Simulation (and docs/api.md's examples run as written)."""
from __future__ import annotations

import re

import pandas as pd
import pytest

import lqa
from tests.conftest import ROOT

TINY = """\
world { size 10 x 10; brownian 2 }
type A { shape circle 0.4 }
type B { shape circle 0.4 }
place 15 A random
decay: A -> B @ 0.5
"""


def test_load_reads_a_path_or_text(tmp_path):
    p = tmp_path / "t.lqa"
    p.write_text(TINY)
    assert lqa.load(p).rules == lqa.load(str(p)).rules == lqa.load(TINY).rules


def test_run_returns_counts_as_a_dataframe_and_info_as_the_run_json(tmp_path):
    r = lqa.run(lqa.load(TINY), time=3, seed=4, set={"decay.rate": 2.0}, out=tmp_path / "r")
    assert isinstance(r.counts, pd.DataFrame)
    assert list(r.counts.columns) == (tmp_path / "r" / "counts.csv").read_text().splitlines()[0].split(",")
    assert r.info["status"] == "completed" and r.info["seed"] == 4 and r.info["overrides"] == {"decay.rate": 2.0}
    assert (r.counts["A"] + r.counts["B"] == 15).all()
    # the same run again is the same run
    again = lqa.run(TINY, time=3, seed=4, set={"decay.rate": 2.0})
    pd.testing.assert_frame_equal(r.counts, again.counts)
    assert again.path is None


def test_run_refuses_unknown_options():
    with pytest.raises(TypeError, match="unknown options colour"):
        lqa.run(TINY, time=1, colour="red")


def test_a_simulation_steps_and_observes_from_python():
    sim = lqa.Simulation(TINY, seed=1)
    sim.step(30)
    assert sim.steps == 30 and sim.t == pytest.approx(0.5)
    for _ in range(3):
        sim.run_until(sim.t + 0.5)
        sim.sample()
    table = sim.table()
    assert list(table["t"]) == pytest.approx([1.0, 1.5, 2.0])
    assert {"A", "B", "bonds", "ke", "enclosed"} <= set(table.columns)


API_DOC = ROOT / "docs" / "api.md"
BLOCKS = re.findall(r"```python\n(.*?)```", API_DOC.read_text(encoding="utf-8"), re.S) if API_DOC.is_file() else []


def test_docs_api_has_examples():
    assert len(BLOCKS) >= 3


def test_the_examples_in_docs_api_run(tmp_path, monkeypatch):
    """Every python block of docs/api.md, in order, in one namespace, from the repository root."""
    monkeypatch.chdir(ROOT)
    namespace: dict = {"OUT": tmp_path}
    for block in BLOCKS:
        exec(compile(block.replace("runs/", f"{tmp_path}/runs/"), str(API_DOC), "exec"), namespace)


def test_a_simulation_applies_the_models_events_and_takes_perturbations():
    text = TINY.replace("@ 0.5", "@ 0.000001") + "at 0.5 every 0.5: world.brownian += 1\n"
    sim = lqa.Simulation(text, seed=2)
    sim.run_until(2.0)
    assert sim.engine.model.world.brownian == pytest.approx(6.0)  # 2 + 4 x 1 (t = 0.5, 1, 1.5, 2)
    row = sim.perturb("remove 5 A")
    assert row["removed"] == 5 and sim.counts()["A"] == 10 and len(sim.event_rows) == 5
    inv = sim.engine.invariants
    assert inv.mass_removed == 5 and sim.engine.total_mass() == pytest.approx(inv.expected_mass())
