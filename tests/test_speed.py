"""The speed work of issue 10 keeps behaviour: in-place conversion, row patching, one placement, fast exit."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lqa import load_text
from lqa.engines.liquid import LiquidEngine
from lqa.chem.placement import place_all

REACTIVE = """
world {{ size 20 x 20; boundary walls; brownian {delta}; damping 0.5; seed 3 }}
type A {{ shape circle 0.5; mass 5; friction 0.2 }}
type B {{ shape circle 0.5; mass 5; friction 0.5; elasticity 0.3 }}
type C {{ shape circle 0.5; mass 5; friction 0.2 }}
place 200 A random
place 20 C random
decay: A -> B @ {rate}
recycle: B + C -> A + C
"""


def touching_from_arbiters(sim: LiquidEngine) -> dict[tuple[int, int], int]:
    """Watched shape pairs in contact now, read from pymunk itself: what ``touching`` must say."""
    out: dict[tuple[int, int], int] = {}
    for p in sim.particles:
        def note(arb, p=p):
            sa, sb = arb.shapes
            if (sa.collision_type, sb.collision_type) in sim._handled:
                q = sim._by_body.get(sb.body if sa.body is p.body else sa.body)
                if q is not None and q is not p:
                    out[(p.uid, q.uid)] = out.get((p.uid, q.uid), 0) + 1
        p.body.each_arbiter(note)
    return out


def touching_recorded(sim: LiquidEngine) -> dict[tuple[int, int], int]:
    return {(p.uid, q.uid): n for p in sim.particles for q, n in p.touching.items()}


def settled(pairs: dict, sim: LiquidEngine) -> dict:
    """Leave out bodies retyped after the last step: their contacts are read after the next one."""
    pending = {p.uid for p, _ in sim._retyped}
    return {k: v for k, v in pairs.items() if not pending & set(k)}


def test_in_place_conversion_keeps_shapes_counts_mass_and_momentum():
    m = load_text(REACTIVE.format(delta=0, rate=50))
    sim = LiquidEngine(m, seed=1)
    shapes = {p.uid: p.shapes[0] for p in sim.particles}
    mass0 = sim.total_mass()
    p0 = sum(p.body.mass * np.array(p.body.velocity) for p in sim.particles)
    sim.run_until(0.5)
    assert sim.events[0] > 150  # most A became B
    assert sum(sim.counts()[k] for k in "ABC") == 220
    assert sim.total_mass() == mass0
    assert sim.total_mass() == pytest.approx(sum(p.body.mass for p in sim.particles), rel=1e-15)
    for p in sim.particles:  # the same shape objects, retyped
        assert p.shapes[0] is shapes[p.uid]
        assert p.shapes[0].collision_type == p.kind + 1
        assert p.shapes[0].friction == m.types[p.kind].friction
    # No Brownian force: only walls (static) change the momentum; a conversion must not.
    sim2 = LiquidEngine(load_text(REACTIVE.format(delta=0, rate=50).replace("boundary walls", "boundary none")),
                        seed=1)
    before = sum(p.body.mass * np.array(p.body.velocity) for p in sim2.particles)
    sim2.run_until(0.2)
    after = sum(p.body.mass * np.array(p.body.velocity) for p in sim2.particles)
    assert np.allclose(before, after, atol=1e-9)
    assert np.allclose(p0, before)


def test_contact_lasting_through_an_in_place_conversion_fires_the_new_kinds_rule():
    # A touches C from the start; A -> B is almost immediate; B + C must then fire although the
    # contact began before B existed (chipmunk raises no begin for it).
    m = load_text("""
world { size 10 x 10; brownian 0; seed 1 }
type A { shape circle 0.5; mass 1 }
type B { shape circle 0.5; mass 1 }
type C { shape circle 0.5; mass 1 }
type D { shape circle 0.5; mass 1 }
place 1 A at (0, 0)
place 1 C at (0.99, 0)
A -> B @ 1000
B + C -> D + C
""")
    sim = LiquidEngine(m, seed=1)
    sim.run_until(0.5)
    assert sim.counts()["D"] == 1


def test_touching_matches_pymunk_after_many_in_place_conversions():
    sim = LiquidEngine(load_text(REACTIVE.format(delta=15, rate=2)), seed=2)
    for _ in range(120):
        sim.step()
        assert settled(touching_recorded(sim), sim) == settled(touching_from_arbiters(sim), sim)
    assert sim.events[1] > 20  # the contact rule fired on retyped bodies many times


def test_patched_rows_equal_rows_built_from_scratch():
    sim = LiquidEngine(load_text(REACTIVE.format(delta=15, rate=2)), seed=4)
    sim.run_until(1.0)
    assert sim.events.sum() > 50
    sim._rows_current()
    kind, scale = sim._row_kind.copy(), sim._row_scale.copy()
    sim._rebuild_rows(np.frombuffer(sim._ids_buffer(), dtype=np.int64))
    assert np.array_equal(kind, sim._row_kind)
    assert np.array_equal(scale, sim._row_scale)
    # sub-step scales are the force of a dt/n step, per row
    for n in (2, 3):
        force = sim._kick_forces(sim.dt / n)
        expect = np.repeat(np.where(sim._row_real, force[sim._row_kind], 0.0), 2)
        assert np.array_equal(sim._scale_for(n), expect)


def test_in_place_and_remove_readd_conversions_agree_statistically(monkeypatch):
    """The same chemistry through both paths: the mean number of B over seeds agrees within 4 s.e."""
    text = REACTIVE.format(delta=15, rate=1)

    def mean_b(in_place: bool) -> np.ndarray:
        out = []
        for seed in range(1, 7):
            sim = LiquidEngine(load_text(text), seed=seed)
            if not in_place:
                monkeypatch.setattr(sim, "_same_geometry", lambda a, b: False)
            samples = []
            for t in np.arange(1.0, 4.01, 0.5):
                sim.run_until(t)
                samples.append(sim.counts()["B"])
            out.append(np.mean(samples))
        return np.array(out)

    a, b = mean_b(True), mean_b(False)
    se = np.hypot(a.std(ddof=1), b.std(ddof=1)) / np.sqrt(len(a))
    assert abs(a.mean() - b.mean()) < 4 * se + 1.0


def test_a_checked_model_is_placed_once(monkeypatch):
    import lqa.chem.placement as placement

    text = "world { size 10 x 10; seed 5; brownian 1 }\ntype A\nplace 40 A random\n"
    calls = []
    real = placement.place_all
    monkeypatch.setattr(placement, "place_all", lambda *a: calls.append(1) or real(*a))
    m = load_text(text)  # the check places the bodies
    assert calls == [1]
    calls.clear()
    sim = LiquidEngine(m)  # the model's own seed: reuses the check's bodies
    assert calls == []
    fresh = place_all(m, np.random.default_rng(5))
    pos = np.array([tuple(p.body.position) for p in sim.particles])
    assert np.array_equal(pos, fresh[1])
    calls.clear()
    other = LiquidEngine(m, seed=6)  # another seed: placed anew
    assert calls == [1]
    # the same start and random stream as without the cache
    monkeypatch.setattr(placement, "_checked", None)
    again = LiquidEngine(m)
    sim.run_until(1.0)
    again.run_until(1.0)
    assert np.array_equal(np.array([tuple(p.body.position) for p in sim.particles]),
                          np.array([tuple(p.body.position) for p in again.particles]))
    assert other.seed == 6


def test_lqa_run_process_leaves_complete_outputs(tmp_path):
    model = tmp_path / "m.lqa"
    model.write_text("world { size 10 x 10 }\ntype A\ntype B\nplace 30 A random\nA -> B @ 1\n")
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "lqa", "run", str(model), "--time", "3", "--out", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "completed t=3 s" in done.stdout  # printed before the process left with os._exit
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "completed"
    rows = (out / "counts.csv").read_text().splitlines()
    assert len(rows) == 5  # header and t = 0, 1, 2, 3


@pytest.mark.parametrize("dt", [1 / 60])
def test_same_scene_floor_is_lqa_without_rules(dt):
    """benchmarks/bare_pymunk.py builds lqa's scene: bit for bit the trajectory of lqa without rules."""
    root = Path(__file__).resolve().parent.parent
    sys.path.insert(0, str(root / "benchmarks"))
    try:
        import bare_pymunk
    finally:
        sys.path.pop(0)
    from dataclasses import replace

    m = load_text((root / "models" / "varela.lqa").read_text().replace("place 700 S", "place 200 S"))
    space, rng, scale, kicked = bare_pymunk.build(m, 1, dt)
    bare_pymunk.run(space, rng, scale, kicked, dt, 30)
    sim = LiquidEngine(replace(m, rules=()), seed=1, dt=dt)
    for _ in range(30):
        sim.step()
    assert np.array_equal(bare_pymunk.positions(space), bare_pymunk.positions(sim.space))


@pytest.mark.parametrize("kick", ["force", "velocity"])
def test_both_kick_schemes_hold_a_free_body_at_the_thermostat(kick):
    """Free bodies (they pass through each other): mean KE = delta²/(2 gamma m) = 2.885 at dt 0.1.

    500 bodies, a sample a second for 80 s after 5 s: the standard error of the mean is about
    1/sqrt(500 * 80 / 1.4) = 0.6 %, so 3 % is five standard errors."""
    m = load_text("world { size 200 x 200; brownian 2; damping 0.5; dt 0.1; boundary none }\n"
                  "type A { shape circle 0.3; mass 1; passes A }\nplace 500 A random\n")
    sim = LiquidEngine(m, seed=2, kick=kick)
    assert sim.meta()["kick"] == kick
    ke = []
    for t in range(5, 86):
        sim.run_until(float(t))
        ke.append(sim.observe()["ke"])
    assert np.mean(ke) == pytest.approx(4 / (2 * np.log(2)), rel=0.03)


def test_the_kick_scheme_is_a_world_key_of_the_language():
    from lqa.lang.source import ModelErrors

    text = "world {{ kick {} }}\ntype A\nplace 3 A random\n"
    assert LiquidEngine(load_text(text.format("velocity"))).kick == "velocity"
    assert LiquidEngine(load_text("type A\nplace 3 A random\n")).kick == "force"
    with pytest.raises(ModelErrors) as info:
        load_text(text.format("velocty"))
    assert "1:9: unknown kick 'velocty'; the kicks are force, velocity" in info.value.render()
    assert "did you mean 'velocity'?" in info.value.render()


def test_unknown_kick_scheme_is_refused():
    with pytest.raises(ValueError, match="kick must be one of force, velocity"):
        LiquidEngine(load_text("type A\nplace 1 A random\n"), kick="impulse")
