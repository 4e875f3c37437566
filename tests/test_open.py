"""Open systems: sources, sinks, rules marked open, regions, and the mass that comes and goes.

Statistical checks use fixed seeds and tolerances of 4 standard deviations of
the exact distribution (Poisson, binomial, Yule), so a correct engine fails one
with a probability below 1e-4 for a new seed, and a wrong rate (a factor 2,
a dt dependence) fails it by many standard deviations.
"""
from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from lqa import load_text
from lqa.lang.check import check
from lqa.cli import main
from lqa.engines import make_engine
from lqa.lang.open import balancing_masses, expected_source_events, open_rules_summary
from lqa.lang.parser import parse
from lqa.runtime.runner import RunOptions, run
from lqa.lang.source import ModelErrors, Source

CALM = "world { size 20 x 20; brownian off; damping 0.5 }\n"


def errors(text: str) -> list[str]:
    """The rendered errors of a model that must fail: 'm.lqa:L:C: message' lines and hints."""
    with pytest.raises(ModelErrors) as info:
        load_text(text, "m.lqa")
    return info.value.render().splitlines()


def located(text: str) -> list[str]:
    return [ln for ln in errors(text) if ln.startswith("m.lqa:")]


# ---- grammar --------------------------------------------------------------
@pytest.mark.parametrize("rule, text, kind", [
    ("0 -> A @ 0.1", "0 -> A @ 0.1", "source"),
    ("-> A @ 0.1", "0 -> A @ 0.1", "source"),
    ("0 -> 2A + B @ 0.1", "0 -> 2A + B @ 0.1", "source"),
    ("A -> 0 @ 2", "A -> 0 @ 2", "sink"),
    ("A -> @ 2", "A -> 0 @ 2", "sink"),
    ("A + B -> 0 @ 1", "A + B -> 0 @ 1", "open"),
    ("A -> 2A @ 0.5 open", "A -> 2A @ 0.5 open", "open"),
    ("A -> B + A @ 0.5 open", "A -> B + A @ 0.5 open", "open"),
    ("0 -> A @ 0.1 in disc 3 at (1, -2)", "0 -> A @ 0.1 in disc 3 at (1, -2)", "source"),
    ("0 -> A @ 0.1 in box 4 x 2", "0 -> A @ 0.1 in box 4 x 2 at (0, 0)", "source"),
    ("A -> 0 @ 1 in disc 5", "A -> 0 @ 1 in disc 5 at (0, 0)", "sink"),
    ("0 -> A @ 1 in box (-5, -5) (0, 5)", "0 -> A @ 1 in box 5 x 10 at (-2.5, 0)", "source"),
])
def test_open_forms_parse(rule, text, kind):
    m = load_text(CALM + "type A\ntype B { mass 2 }\n" + rule + "\n")
    r = m.rules[0]
    assert r.text() == text
    assert r.is_open
    assert r.is_source == (kind == "source") and r.is_sink == (kind == "sink")


def test_issue_forms_are_writable():
    m = load_text("type X\ntype Y\nbirth: X -> 2X @ 0.5 open\npredation: X + Y -> 2Y @ 1\n"
                  "death: Y -> @ 0.1\ndeath0: Y -> 0 @ 0.1\nfeed: -> Y @ 0.01\nfeed0: 0 -> Y @ 0.01\n")
    assert [r.is_open for r in m.rules] == [True, False, True, True, True, True]
    assert not m.rules[1].open  # X + Y -> 2Y conserves mass: no mark needed


def test_open_keyword_does_not_take_a_name_away():
    # 'open' is a keyword only after a rule's sides; a type may still be called so elsewhere.
    m = load_text("type open\ntype B\nopen -> B @ 1\n")
    assert m.rules[0].reactants[0].type == "open"


# ---- located errors -------------------------------------------------------
def test_bare_number_is_not_a_side():
    assert located("type A\n2 -> A @ 1\n") == [
        "m.lqa:2:1: '2' is a count without a type: write '2A' for 2 bodies of A, or '0' for nothing"]


def test_zero_stands_alone():
    assert located("type A\ntype B { mass 2 }\nB -> 0 + A @ 1 open\n") == [
        "m.lqa:3:6: '0' stands for nothing and stands alone on its side of a rule"]


def test_nothing_on_either_side():
    assert located("type A\n0 -> 0 @ 1\n") == ["m.lqa:2:1: the rule '0 -> 0 @ 1' has nothing on either side"]


def test_source_needs_a_rate():
    out = errors("type A\nfeed: 0 -> A\n")
    assert out[0] == "m.lqa:2:1: rule 'feed' is a source and needs a rate: new bodies per unit area per second"
    assert "hint: e.g. '0 -> A @ 0.01'" in out[-1]


def test_sink_needs_a_rate():
    assert located("type A\nA -> 0\n") == [
        "m.lqa:2:1: the rule 'A -> 0' is spontaneous (one reactant, no '+') and needs a rate"]


def test_region_must_lie_in_the_arena_and_have_a_size():
    out = located(CALM + "type A\n0 -> A @ 1 in disc 3 at (9, 0)\n")
    assert out == ["m.lqa:3:15: the region 'disc 3 at (9, 0)' reaches outside the arena, which spans -10..10 x -10..10"]
    assert located(CALM + "type A\n0 -> A @ 1 in box 0 x 2\n") == [
        "m.lqa:3:15: a region needs a positive size, not 'box 0 x 2 at (0, 0)'"]


def test_region_only_on_sources_and_one_body_rules():
    out = located(CALM + "type A\ntype B { mass 2 }\nA + A -> B @ 1 in disc 2\n")
    assert len(out) == 1 and out[0].startswith("m.lqa:4:19: 'in REGION' applies to a source")


def test_two_regions():
    assert located(CALM + "type A\n0 -> A @ 1 in disc 2 in disc 3\n") == [
        "m.lqa:3:25: a rule has at most one region ('in ...')"]


def test_open_on_a_rule_that_conserves_mass():
    out = errors("type A\ntype B\nswap: A -> B @ 1 open\n")
    assert out[0] == "m.lqa:3:18: rule 'swap' is marked open but conserves mass"
    assert out[-1].endswith("hint: remove 'open': only rules that create or destroy mass need it")


def test_mass_error_suggests_the_balancing_mass_and_the_open_mark():
    out = errors("type X { mass 1 }\ntype Y\neat: X -> 2Y @ 1\n")
    assert out[0] == "m.lqa:3:1: rule 'eat' does not conserve mass: the reactants weigh 1 but the products weigh 2"
    assert out[-1] == ("    hint: it balances with 'type Y { mass 0.5 }' or 'type X { mass 2 }'; if it is meant to "
                       "create or destroy mass, mark it open: 'eat: X -> 2Y @ 1 open'")


def test_balancing_mass_keeps_the_other_rules_balanced():
    # C's mass is tied to A + B by the first rule, so only D may change to balance the second.
    m = parse(Source("m", "type A\ntype B\ntype C { mass 2 }\ntype D { mass 5 }\nA + B -> C\nC -> D @ 1\n"))
    assert balancing_masses(m, m.rules[1]) == [("D", 2.0)]
    # Undeclared masses (1 by default) are the likely unknowns: suggested first.
    m = parse(Source("m", "type A { mass 3 }\ntype B\nA -> 2B @ 1\n"))
    assert balancing_masses(m, m.rules[0])[0] == ("B", 1.5)


def test_chain_rule_mass_error_has_no_open_hint():
    out = errors("type L { mass 10; valence 2 }\nL^n + L -> L^(n+2)\n")
    assert "mark it open" not in "\n".join(out)


def test_an_engine_without_sources_refuses_them_at_the_rule(monkeypatch):
    from lqa.engines.lattice import LatticeEngine

    monkeypatch.setattr(LatticeEngine, "features", frozenset())  # the lattice has them: pretend it has not
    m = parse(Source("m.lqa", "type A\nfeed: 0 -> A @ 1\nA -> 0 @ 1 in disc 2\n"))
    lattice = replace(m, world=replace(m.world, kind="lattice"))
    msgs = sorted((e.span.line, e.span.column, e.message) for e in check(lattice))
    assert msgs[0] == (2, 1, "the lattice engine does not support sources, which rule 'feed' needs")
    assert msgs[1][:2] == (3, 1) and "does not support regions or sinks" in msgs[1][2]
    assert not check(m)  # the liquid engine runs both


def test_check_names_the_open_rules(tmp_path, capsys, model_text):
    path = model_text(tmp_path, """
        type X
        type Y
        birth: X -> 2X @ 0.5 open
        eat:   X + Y -> 2Y @ 1
        death: Y -> @ 0.1
        feed:  0 -> X @ 0.01 in disc 2
    """)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1] == (f"{path}: open rules: birth (creates mass 1), death (destroys 1), "
                      "feed (source in disc 2 at (0, 0), creates mass 1 per event)")


def test_closed_model_prints_no_open_line():
    assert open_rules_summary(load_text("type A\ntype B\nA -> B @ 1\n")) is None


# ---- engine semantics -----------------------------------------------------
def _sim(text: str, seed: int = 1, dt: float | None = None):
    return make_engine(load_text(text), seed=seed, dt=dt)


@pytest.mark.parametrize("dt", [1 / 60, 1 / 10])
def test_source_count_is_poisson_with_mean_k_area_time_for_any_dt(dt):
    # 0.01 per unit area per second over 400 for 40 s: 160 expected, sd 12.6.
    sim = _sim(CALM + "type A { shape circle 0.3 }\nfeed: 0 -> A @ 0.01\n", seed=4, dt=dt)
    sim.run_until(40.0)
    mu = expected_source_events(sim.model.rules[0], sim.model.world, 40.0)
    assert mu == pytest.approx(160.0)
    n = sim.counts()["A"]
    assert n == sim.events[0]
    assert abs(n - mu) < 4 * math.sqrt(mu), n


def test_source_counts_per_interval_are_poisson_dispersed():
    # Counts in 200 intervals of 0.5 s at mean 2: a Poisson process has variance = mean.
    sim = _sim(CALM + "type A { shape circle 0.2 }\nfeed: 0 -> A @ 0.01\n", seed=5)
    counts = []
    for i in range(1, 201):
        before = sim.events[0]
        sim.run_until(0.5 * i)
        counts.append(sim.events[0] - before)
    c = np.array(counts, float)
    assert abs(c.mean() - 2.0) < 4 * math.sqrt(2.0 / c.size)
    # The variance of a sample variance of Poisson(2) counts: about (2 + 2 * 2^2) / n.
    assert abs(c.var(ddof=1) - 2.0) < 4 * math.sqrt(10.0 / c.size)


def test_source_in_a_region_places_inside_it_without_overlap():
    sim = _sim(CALM + "type A { shape circle 0.3 }\nfeed: 0 -> A @ 0.2 in disc 3 at (4, 2)\n", seed=2)
    sim.run_until(5.0)
    f = sim.frame()
    n = len(f.positions)
    mu = 0.2 * math.pi * 9 * 5.0  # 28.3
    assert abs(n - mu) < 4 * math.sqrt(mu)
    d = np.hypot(f.positions[:, 0] - 4, f.positions[:, 1] - 2)
    assert (d <= 3 - 0.3 + 1e-9).all()
    gaps = np.hypot(*(f.positions[:, None, :] - f.positions[None, :, :]).transpose(2, 0, 1))
    assert (gaps[np.triu_indices(n, 1)] >= 0.6 - 1e-9).all()


def test_source_with_no_room_refuses_and_reports_it(tmp_path):
    # A box of 1 x 1 holds one disc of radius 0.45; the rest are refused, and run.json says so.
    m = load_text(CALM + "type A { shape circle 0.45 }\nfeed: 0 -> A @ 5 in box 1 x 1\n")
    summary = run(m, RunOptions(time=2.0, out=tmp_path, quiet=True))
    meta = json.loads((tmp_path / "run.json").read_text())
    assert summary["counts"]["A"] == 1
    refused = meta["refused"]["feed"]
    assert refused == meta["events"]["feed"] - 1 > 0 and meta["invariants"]["refused"] == refused
    assert meta["invariants"]["mass_in"] == 1.0


def test_sink_survivors_are_binomial():
    sim = _sim(CALM + "type A { shape circle 0.3 }\nplace 400 A random\nA -> 0 @ 0.5\n", seed=3)
    sim.run_until(1.0)
    p = math.exp(-0.5)
    n = sim.counts()["A"]
    assert abs(n - 400 * p) < 4 * math.sqrt(400 * p * (1 - p)), n


def test_sink_in_a_region_takes_only_bodies_inside():
    # Without Brownian motion the bodies stay where they were placed.
    sim = _sim(CALM + "type A { shape circle 0.3 }\nplace 300 A random\nA -> 0 @ 1 in disc 5\n", seed=6)
    f0 = sim.frame()
    inside0 = int(np.count_nonzero(np.hypot(*f0.positions.T) <= 5))
    sim.run_until(1.0)
    f1 = sim.frame()
    inside = np.hypot(*f1.positions.T) <= 5
    assert int(np.count_nonzero(~inside)) == 300 - inside0  # none outside died
    p = math.exp(-1.0)
    assert abs(np.count_nonzero(inside) - inside0 * p) < 4 * math.sqrt(inside0 * p * (1 - p))


def test_birth_is_a_yule_process():
    # X -> 2X at 0.5: each body, parents included, keeps giving birth. From 40, the mean at t = 2 is
    # 40 e = 108.7 and the variance 40 e (e - 1) = 186.8 (sd 13.7); were a parent's clock lost it could not pass 80.
    sim = _sim("world { size 40 x 40; brownian off; damping 0.5 }\ntype X { shape circle 0.3 }\n"
               "place 40 X random\nbirth: X -> 2X @ 0.5 open\n", seed=7)
    sim.run_until(2.0)
    n = sim.counts()["X"]
    e = math.e
    assert abs(n - 40 * e) < 4 * math.sqrt(40 * e * (e - 1)), n
    assert sim.invariants.mass_in == n - 40


LV = """world { size 20 x 20; brownian 3; damping 0.5 }
type X { shape circle 0.4; sensor 0.6 }
type Y { shape circle 0.4; mass 2 }
place 60 X random
place 30 Y random
birth: X -> 2X @ 0.4 open
eat:   X + Y -> Y + Y @ 1 open
death: Y -> 0 @ 0.3
feed:  0 -> X @ 0.01 in box 10 x 10
"""


def test_mass_accounting_is_exact_on_every_run(tmp_path):
    summary = run(load_text(LV), RunOptions(time=6.0, every=0.5, out=tmp_path, quiet=True))
    inv = summary["invariants"]
    assert summary["status"] == "completed" and inv["first_failure"] is None
    assert inv["mass_in"] > 0 and inv["mass_out"] > 0
    # Integer masses: the books balance exactly.
    assert inv["mass_end"] == inv["mass_start"] + inv["mass_in"] - inv["mass_out"]
    c = summary["counts"]
    assert inv["mass_end"] == c["X"] + 2 * c["Y"]
    ev = summary["events"]
    # eat makes mass 1 (X of mass 1 becomes a Y of mass 2), births and feed 1 each, death takes 2.
    assert inv["mass_in"] == ev["birth"] + ev["eat"] + ev["feed"] - summary["refused"]["feed"]
    assert inv["mass_out"] == 2 * ev["death"]


def test_mass_balance_invariant_catches_unaccounted_mass():
    sim = _sim(CALM + "type A\nplace 5 A random\n")
    assert sim.invariants.check_mass(sim.total_mass(), sim.t)
    sim._destroy(sim.particles[0])  # mass leaving by no rule: the books no longer balance
    assert not sim.invariants.check_mass(sim.total_mass(), sim.t)
    assert sim.invariants.first_failure == "mass_balance"


# ---- the shipped open models ----------------------------------------------
@pytest.mark.parametrize("name, opened", [
    ("lotka-volterra.lqa", "open rules: birth (creates mass 1), death (destroys 1)"),
    ("chemostat.lqa", "open rules: inflow (source, creates mass 1 per event), outflow (destroys 1)"),
    ("michaelis-menten.lqa", None),
])
def test_shipped_models_check_and_name_their_open_rules(name, opened):
    from lqa import load
    from tests.conftest import MODELS

    assert open_rules_summary(load(MODELS / name)) == opened


def test_chemostat_model_fills_towards_its_steady_state(tmp_path):
    # 0 -> A @ 0.02 over 900 and A -> 0 @ 0.1 from empty: the count at t is Poisson with mean
    # N*(1 - exp(-k_out t)), N* = 180; at t = 10 s the mean is 113.8 (sd 10.7).
    from lqa import load
    from tests.conftest import MODELS

    summary = run(load(MODELS / "chemostat.lqa"), RunOptions(time=10.0, seed=3, out=tmp_path, quiet=True))
    mean = 180 * (1 - math.exp(-1.0))
    assert abs(summary["counts"]["A"] - mean) < 4 * math.sqrt(mean)
    inv = summary["invariants"]
    assert inv["mass_end"] == inv["mass_in"] - inv["mass_out"] == summary["counts"]["A"]


def test_sources_in_a_circular_arena_with_an_obstacle():
    # The arena's area is the disc's; spots inside the obstacle are not free, so bodies go round it.
    text = ("world { size 20 x 20; boundary circle; brownian off; damping 0.5 }\ntype A { shape circle 0.3 }\n"
            "obstacle circle 3 at (0, 0)\nfeed: 0 -> A @ 0.02\n")
    sim = _sim(text, seed=8)
    assert sim.plan.sources[0].region.area == pytest.approx(math.pi * 100)
    sim.run_until(10.0)
    r = np.hypot(*sim.frame().positions.T)
    mu = 0.02 * math.pi * 100 * 10  # 62.8
    assert abs(len(r) - mu) < 4 * math.sqrt(mu) and sim.invariants.refused == 0
    assert (r >= 3 + 0.3 - 1e-9).all() and (r <= 10 - 0.3 + 1e-9).all()
    out = located("world { size 20 x 20; boundary circle }\ntype A\n0 -> A @ 1 in box 4 x 4 at (8, 8)\n")
    assert out == ["m.lqa:3:15: the region 'box 4 x 4 at (8, 8)' reaches outside the circular arena of radius 10"]
