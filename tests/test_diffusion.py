"""``diffusion D`` and the D of every type (issue 15, item 2): the free-particle relation, measured.

A free body's velocity is an Ornstein-Uhlenbeck process of rate γ = -ln(damping) and
per-axis variance σ² = δ²/(2γm²); its positions diffuse with D = σ²/γ = δ²/(2m²γ²)
(docs/language.md, "The free-particle relation"). From a stationary start,

    MSD(τ) = 2·d·D·[τ − (1 − e^(−γτ))/γ]        (d = 2),

which is 2·d·D·τ up to the ballistic start. The tests hold the measured MSD against it.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lqa import load_text
from lqa.cli import main
from lqa.engines import make_engine
from lqa.lang.source import ModelErrors


def _msd_windows(model_text: str, seed: int, window: float, windows: int) -> tuple[float, float, object]:
    """Mean and standard error of |Δr|² over consecutive windows of every body, and the model."""
    m = load_text(model_text)
    with make_engine(m, seed=seed) as sim:
        steps = int(round(window / sim.dt))

        def positions() -> np.ndarray:
            ids, pos, _ = sim.state()
            return pos[np.argsort(ids)]  # the same body in the same row every time

        samples = []
        before = positions()
        for _ in range(windows):
            for _ in range(steps):
                sim.step()
            now = positions()
            samples.append(((now - before) ** 2).sum(axis=1))
            before = now
    x = np.concatenate(samples)
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)), m


FREE = """\
world {{ size 400 x 400; boundary none; damping 0.01; dt 1/60 }}
type A {{ shape circle 0.2; mass {mass}; {motion}; passes A }}
place 2000 A random
"""


@pytest.mark.parametrize("motion,mass", [("diffusion 0.5", 1.0), ("diffusion 0.5", 4.0), ("brownian 3", 2.0)])
def test_msd_of_free_bodies_is_2dDt(motion, mass):
    """2000 bodies that pass through each other, 10 windows of 2 s each: 20 000 squared displacements.

    In 2D |Δr|² is exponential (its sd equals its mean), so the standard error of the mean is about
    1/√20000 = 0.7 %; windows of one body are nearly independent (2 s against a velocity memory of
    1/γ = 0.22 s). The 3 % tolerance is over 4 standard errors; the seed is fixed.
    """
    mean, se, m = _msd_windows(FREE.format(motion=motion, mass=mass), seed=4, window=2.0, windows=10)
    t = m.types[0]
    D, gamma, tau = t.diffusion_coefficient(m.world), m.world.gamma, 2.0
    if "diffusion" in motion:
        assert D == 0.5
    expected = 4 * D * (tau - (1 - math.exp(-gamma * tau)) / gamma)
    assert se < 0.01 * expected  # the test can decide at 3 %
    assert abs(mean / expected - 1) < 0.03, (mean, expected, se)


def test_diffusion_sets_delta_by_the_relation():
    m = load_text("world { damping 0.25 }\ntype A { diffusion 2; mass 3 }\ntype B { brownian 5 }\n")
    a, b = m.types
    assert a.delta(m.world) == pytest.approx(3 * math.log(4) * math.sqrt(4))
    assert a.diffusion_coefficient(m.world) == 2
    assert b.diffusion_coefficient(m.world) == pytest.approx(25 / (2 * math.log(4) ** 2))


def test_brownian_and_diffusion_together_are_refused_at_the_line():
    with pytest.raises(ModelErrors) as err:
        load_text("type A { brownian 2\n diffusion 1 }\n")
    text = err.value.render()
    assert ":2:2:" in text and "twice" in text


def test_other_engines_refuse_diffusion_naming_the_liquid(tmp_path, capsys):
    p = tmp_path / "m.lqa"
    p.write_text("world lattice { }\ntype A { diffusion 1 }\n")
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert ":2:10:" in err and "liquid engine" in err


def test_check_explain_and_run_json_state_D(tmp_path, capsys):
    p = tmp_path / "m.lqa"
    p.write_text("world { brownian 3; damping 0.5 }\ntype A { mass 2 }\ntype B { diffusion 0.125 }\n"
                 "place 5 A random\nplace 5 B random\n")
    assert main(["check", "--explain", str(p)]) == 0
    out = capsys.readouterr().out
    d_a = 9 / (2 * 4 * math.log(2) ** 2)
    assert f"type A: D = {d_a:.6g} length^2/s (from the world's brownian, damping and mass)" in out
    assert "type B: D = 0.125 length^2/s (from diffusion)" in out
    assert main(["run", str(p), "--time", "1", "--out", str(tmp_path / "run")]) == 0
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    got = meta.get("diffusion") or meta.get("meta", {}).get("diffusion")
    assert got["A"]["D"] == pytest.approx(d_a) and got["B"] == {"D": 0.125, "from": "diffusion"}
