"""Varela's model shows autopoiesis, and the stress scenes keep their invariants (run through the CLI)."""
from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.conftest import MODELS
from tests.test_cli import lqa


def _run(tmp_path, model, name, *extra):
    out = lqa("run", str(model), "--quiet", "--out", name, *extra, cwd=tmp_path, timeout=600)
    return out, json.loads((tmp_path / name / "run.json").read_text())


@pytest.mark.slow  # 4 runs of 300 s: 290 s; the paper's claim, by -m slow
def test_membrane_closes_in_every_seed_and_is_maintained(tmp_path):
    # Seeds 1 to 4, 300 s each, two at a time on this machine's two cores.
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda s: _run(tmp_path, MODELS / "varela.lqa", f"s{s}", "--time", "300",
                                               "--seed", str(s)), range(1, 5)))
    fractions = []
    for out, meta in results:
        assert out.returncode == 0, out.stderr
        closure = meta["closure"]
        assert closure["first_closure"] is not None and closure["first_closure"] <= 300
        assert closure["window_start"] == 100.0
        fractions.append(closure["enclosed_fraction"])
    assert sum(fractions) / len(fractions) >= 0.25, fractions


@pytest.mark.slow  # runs of 30 s: 20 to 28 s each; test_calm_scenes_are_not_substepped stays
def test_hot_and_coarse_varela_keep_their_invariants(tmp_path):
    for name in ("varela-hot", "varela-coarse"):
        out, meta = _run(tmp_path, MODELS / "stress" / f"{name}.lqa", name, "--time", "30")
        assert out.returncode == 0, out.stderr
        inv = meta["invariants"]
        assert meta["status"] == "completed"
        assert inv["escaped"] == 0 and inv["nonfinite"] == 0 and inv["mass_start"] == inv["mass_end"]


@pytest.mark.slow  # runs of 30 s: 20 to 28 s each; test_calm_scenes_are_not_substepped stays
def test_hot_coarse_needs_substeps_and_says_which_invariant_failed(tmp_path):
    model = MODELS / "stress" / "varela-hot-coarse.lqa"
    out, meta = _run(tmp_path, model, "bare", "--time", "30", "--max-move", "0")
    assert out.returncode == 1 and meta["status"] == "unstable"
    assert "invariant 'escaped' failed at t = " in out.stderr
    for name, extra in (("auto", ()), ("sub", ("--max-move", "0.5"))):
        out, meta = _run(tmp_path, model, name, "--time", "30", *extra)
        assert out.returncode == 0, out.stderr
        assert meta["substeps_taken"] > 0 and meta["invariants"]["escaped"] == 0


def test_calm_scenes_are_not_substepped(tmp_path):
    out, meta = _run(tmp_path, MODELS / "varela.lqa", "calm", "--time", "5")
    assert out.returncode == 0 and meta["max_move"] is None and meta["substeps_taken"] == 0



@pytest.mark.parametrize("name", ["mass-ratio", "sizes", "chains",
                                  pytest.param("dense", marks=pytest.mark.slow)])  # dense: 26 s
def test_stress_scenes_keep_their_invariants(tmp_path, name):
    out, meta = _run(tmp_path, MODELS / "stress" / f"{name}.lqa", name, "--time", "10")
    assert out.returncode == 0, out.stderr
    inv = meta["invariants"]
    assert meta["status"] == "completed" and inv["first_failure"] is None
    assert inv["escaped"] == 0 and inv["nonfinite"] == 0
    assert abs(inv["mass_start"] - inv["mass_end"]) < 1e-9 * inv["mass_start"]
    assert inv["max_bond_stretch"] < 1.0
