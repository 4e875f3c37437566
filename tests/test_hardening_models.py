"""Issue 17, "Model files": each way in that a fuzzer found ends cleanly.

A located error before anything runs, or a run that completes or stops ``unstable`` with its reason in
run.json, in bounded time. Every test here failed (or hung, or ran out of memory) on d4d8365.
"""
from __future__ import annotations

import json
import re

import pytest

from lqa import load_text
from lqa.lang.limits import LIMITS, MAX_EVENT_FIRINGS, MAX_EVENTS, MAX_GRID_CELLS
from lqa.lang.source import ModelErrors

LINE = "world { size 10 x 10 }\ntype A\ntype B\nplace 5 A random\n"


def refused(text: str) -> list:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "m.lqa")
    rendered = info.value.render()
    assert re.search(r"^m\.lqa:\d+:\d+: ", rendered, re.M) and "^" in rendered  # located, with a caret
    return info.value.errors


def at(errors: list, piece: str) -> tuple[int, int]:
    hit = [e for e in errors if piece in e.message]
    assert hit, [e.message for e in errors]
    return hit[0].span.line, hit[0].span.column


# ---- sizes and radii: refused before placement or any table is laid out ---------------------------
@pytest.mark.parametrize("size", ["60000 x 60000", "2001 x 2000"])
def test_a_lattice_too_large_is_refused_at_its_size_before_placement(size):
    # d4d8365 laid out all W x H cells in placement first: 27 GiB for 60000 x 60000.
    errors = refused(f"world lattice {{ size {size} }}\ntype A\nplace 10 A random\n")
    assert at(errors, f"at most {MAX_GRID_CELLS} cells") == (1, 17)


def test_a_lattice_at_the_cell_limit_is_accepted():
    load_text("world lattice { size 2000 x 2000 }\ntype A\nplace 10 A random\n")


def test_a_size_beyond_the_number_limit_is_refused_at_its_column():
    errors = refused("world lattice { size 1e12 x 10 }\ntype A\nplace 1 A random\n")
    assert any(e.span.line == 1 and e.span.column == 17 for e in errors)


LATTICE = ("world lattice { size 20 x 20 }\ntype A\ntype B\ntype L { mass 2; valence 2 }\nplace 10 A random\n"
           "place 5 L random\nL^n + L -> L^(n+1) in moore\n")


@pytest.mark.parametrize("rule,hood", [
    ("A + A -> A + B in moore 3000", "moore 3000"),
    ("A + A -> A + B in vonneumann 11", "vonneumann 11"),
    ("B -> A @ 1 put in moore 3000", "moore 3000"),
    ("L -> A + A @ 1 put in moore rebond moore 2", "moore 2"),
    ("L -> A + A @ 1 put in moore rebond moore pairs vonneumann 3000", "vonneumann 3000"),
])
def test_neighbourhood_radii_are_bounded(rule, hood):
    # radius 3000 hung d4d8365 (36 million offsets per cell); 'rebond moore 2' matches 24 cells exactly
    # (exponential: 17 s for one decay in a full block), a huge rebond ended in a MemoryError.
    text = LATTICE.replace("type B\n", "type B { mass 2 }\n") if "B -> A" in rule else LATTICE
    errors = refused(text + rule + "\n")
    assert at(errors, "radius") == (8, rule.rindex(hood) + 1)


def test_the_radii_shipped_models_use_are_accepted():
    text = LATTICE.replace("type B", "type B { mass 2 }")
    load_text(text + "A + A -> B in vonneumann 2\nL -> A + A @ 1 put in moore, vonneumann 2 rebond moore pairs vonneumann\n")


def test_a_neighbour_table_beyond_memory_is_refused():
    errors = refused("world lattice { size 2000 x 2000 }\ntype A\ntype B\nplace 10 A random\nA + A -> A + B in moore 3\n")
    assert at(errors, "neighbours") == (5, 19)


def test_angle_stiffness_is_bounded():
    errors = refused("world { size 10 x 10 }\ntype L { valence 2; angle stiffness 1e9 }\n")
    assert at(errors, "angle stiffness of type L must be") == (2, 21)
    load_text("world { size 10 x 10 }\ntype L { valence 2; angle stiffness 1600 }\n")


# ---- events --------------------------------------------------------------------------------------
def test_a_tiny_event_period_is_refused_at_its_column():
    errors = refused(LINE + "at 0 every 1e-12: place 1 A random\n")
    assert at(errors, "period of 'every' must be") == (5, 12)
    assert LIMITS["every"].lo == LIMITS["dt"].lo  # at most once a step of the smallest dt


def test_too_many_events_are_refused_at_the_first_beyond_the_limit(monkeypatch):
    # The check reads the limit from lqa.lang.limits when it runs: a limit of 20 tests the same code
    # as 10 000 in a 50th of the parse.
    import lqa.lang.limits as limits

    assert MAX_EVENTS == 10_000
    monkeypatch.setattr(limits, "MAX_EVENTS", 20)
    errors = refused(LINE + "".join(f"at {i}: place 1 A random\n" for i in range(21)))
    assert at(errors, "at most 20 events") == (5 + 20, 1)
    load_text(LINE + "".join(f"at {i}: place 1 A random\n" for i in range(20)))


def test_a_run_whose_events_fire_too_often_is_refused_before_it_starts(tmp_path, capsys):
    from lqa.cli import main

    path = tmp_path / "m.lqa"
    path.write_text(LINE + "at 0 every 1e-5: world.brownian = 2\n")
    code = main(["run", str(path), "--time", "100", "--quiet", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and f"more than the {MAX_EVENT_FIRINGS}" in err and "m.lqa:5:" in err
    assert "Traceback" not in err and not (tmp_path / "r" / "run.json").exists()


def test_the_check_of_n_parameter_events_is_linear(monkeypatch):
    # d4d8365 re-parsed the whole text, every event included, for each parameter event: 500 events
    # took 26 s, 2000 took 93 s. Now each event's check reads the text without the events; counted
    # here as the characters the parser is given, which must grow linearly with the events.
    import lqa.lang.parser as parser

    read: list[int] = []
    real = parser.parse_partial

    def counting(source, params=None):
        read.append(len(source.text.strip()))
        return real(source, params)

    monkeypatch.setattr(parser, "parse_partial", counting)

    def cost(n: int) -> int:
        text = "world { size 10 x 10 }\nparam k = 0.1\ntype A\ntype B\nplace 5 A random\ndecay: A -> B @ k\n"
        text += "".join(f"at {i * 0.01:g}: k = {0.1 + i * 1e-4:.6g}\n" for i in range(n))
        read.clear()
        load_text(text, "m.lqa")
        return sum(read)

    small, large = cost(100), cost(400)
    assert large <= 4 * small * 1.2, (small, large)  # quadratic would be 16 times


def test_the_same_event_value_is_checked_once(monkeypatch):
    import lqa.runtime.events as events

    calls = []
    real = events.set_value_problem
    monkeypatch.setattr(events, "set_value_problem", lambda *a, **k: calls.append(a[1:3]) or real(*a, **k))
    load_text(LINE + "".join(f"at {i}: world.brownian = 2\n" for i in range(50)), "m.lqa")
    assert calls == [("world.brownian", 2.0)]


def test_an_event_setting_a_count_to_a_fraction_is_refused_as_set_is():
    from lqa.lang.overrides import OverrideError, apply_overrides

    errors = refused(LINE + "at 0.5: place.A = 3.5\n")
    hit = [e for e in errors if "whole number" in e.message]
    assert hit and hit[0].span.line == 5
    with pytest.raises(OverrideError) as info:  # the same words as --set place.A=3.5
        apply_overrides(load_text(LINE), {"place.A": 3.5})
    assert str(info.value) == hit[0].message
    load_text(LINE + "at 0.5: place.A = 3\n")


def test_a_set_event_firing_often_checks_its_model_once(monkeypatch):
    import lqa.lang.check as check_module
    from lqa.runtime.simulation import Simulation

    m = load_text(LINE + "at 0 every 0.01: world.brownian = 2\n")
    calls = []
    real = check_module.check
    monkeypatch.setattr(check_module, "check", lambda model: calls.append(1) or real(model))
    sim = Simulation(m, seed=1, horizon=1.0)
    sim.step(100)
    # at most once from the model as it started and once with the value in place: then never again
    assert len(sim.event_rows) == 101 and 1 <= len(calls) <= 2


def test_a_set_event_that_changes_nothing_does_not_replan_the_engine(monkeypatch):
    # the fuzzer's third 20-minute run: 'at 0 every 1e-5: r.rate = 2' re-planned the engine at each of
    # its 500 001 firings (over 60 s); only the first changes the rate
    from lqa.engines import liquid
    from lqa.runtime.simulation import Simulation

    told = []
    real = liquid.LiquidEngine.set_value
    monkeypatch.setattr(liquid.LiquidEngine, "set_value", lambda self, n, v: told.append((n, v)) or real(self, n, v))
    m = load_text(LINE + "r: A -> B @ 1\nat 0 every 0.01: r.rate = 2\nat 0.5: r.rate += 0\nat 0.7: r.rate = 3\n")
    sim = Simulation(m, seed=1, horizon=1.0)
    sim.step(60)
    assert told == [("r.rate", 2.0), ("r.rate", 3.0), ("r.rate", 2.0)]  # 3 at 0.7, then 2 again at the next 0.01


def test_a_parameter_event_still_changes_what_it_sets():
    from lqa.runtime.simulation import Simulation

    m = load_text("world { size 10 x 10 }\nparam k = 0.1\ntype A\ntype B\nplace 5 A random\ndecay: A -> B @ k\n"
                  "at 0.5: k = 3\n")
    sim = Simulation(m, seed=1, horizon=1.0)
    sim.step(60)
    assert sim._events.model.rules[0].rate == 3.0 and sim._events.model.placements  # and keeps its placements


# ---- runaways: stopped at the step where they overfill the arena ---------------------------------
def test_a_runaway_birth_stops_unstable_with_its_reason(tmp_path):
    from lqa.runtime.runner import RunOptions, run

    m = load_text("world { size 10 x 10 }\ntype A\nplace 10 A random\nA + A -> A + A + A open\n")
    summary = run(m, RunOptions(time=20, out=tmp_path, quiet=True, seed=1))
    # d4d8365 piled 3713 discs into the arena and never reached its next sample.
    assert summary["status"] == "unstable"
    assert "crowding" in summary["error"] and "cover" in summary["error"]
    assert summary["counts"]["A"] < 400 and summary["steps"] < 200
    recorded = json.loads((tmp_path / "run.json").read_text())
    assert recorded["status"] == "unstable" and recorded["invariants"]["first_failure"] == "crowding"


@pytest.mark.parametrize("world,module", [("world { size 1000 x 1000 }", "lqa.engines.liquid"),
                                          ("world well-mixed { size 1000 x 1000 }", "lqa.engines.well_mixed"),
                                          ("world spheres { size 1000 x 1000 }", "lqa.engines.spheres")])
def test_an_engine_past_its_body_cap_stops_unstable_not_failed(tmp_path, monkeypatch, world, module):
    # d4d8365 (and this first fix) ended such a run 'failed: BodyLimit', each engine with its own error.
    import importlib

    from lqa.runtime.runner import RunOptions, run

    monkeypatch.setattr(importlib.import_module(module), "MAX_BODIES", 60)  # the engine's cap, not the guard's
    m = load_text(f"{world}\ntype A\nplace 10 A random\n0 -> A @ 200\n")
    summary = run(m, RunOptions(time=5, out=tmp_path, quiet=True, seed=1))
    assert summary["status"] == "unstable", summary["error"]
    assert "invariant 'bodies'" in summary["error"] and "60 bodies" in summary["error"]
    recorded = json.loads((tmp_path / "run.json").read_text())
    assert recorded["status"] == "unstable" and recorded["invariants"]["first_failure"] == "bodies"
    assert recorded["counts"]["A"] <= 61  # what the run made up to the cap is kept


def test_a_source_far_faster_than_its_full_region_takes_ends_in_bounded_work(tmp_path, monkeypatch):
    # d4d8365 (and the fuzzer's 20-minute run) searched ~1.7 million placements a step: 142 s for two steps.
    from lqa.engines import liquid
    from lqa.runtime.runner import RunOptions, run

    searched = []
    real = liquid.LiquidEngine._random_free_spot
    monkeypatch.setattr(liquid.LiquidEngine, "_random_free_spot",
                        lambda self, *a, **k: searched.append(1) or real(self, *a, **k))
    m = load_text("world { size 10 x 10 }\ntype A\n0 -> A @ 1e6\n")
    summary = run(m, RunOptions(time=0.5, out=tmp_path, quiet=True, seed=1))
    assert summary["status"] == "completed" and summary["steps"] == 30
    fired = summary["events"]["0 -> A @ 1e+06"]
    assert fired > 1_000_000  # every firing is counted ...
    assert summary["refused"]["0 -> A @ 1e+06"] == fired - summary["counts"]["A"]  # ... refused or placed
    assert len(searched) < 30 * (liquid.SOURCE_FULL + 200)  # but a full region is searched a few times a step


def test_a_place_event_into_a_full_arena_searches_it_once_a_step(monkeypatch):
    # the fourth 20-minute fuzz run: 'at 0 every 1e-5: place 1 A random' in a full 10 x 10 arena searched
    # 400 spots at each of its 500 001 firings (no end in 60 s)
    from lqa.engines import liquid
    from lqa.runtime.simulation import Simulation

    searched = []
    real = liquid.LiquidEngine._random_free_spot
    monkeypatch.setattr(liquid.LiquidEngine, "_random_free_spot",
                        lambda self, *a, **k: searched.append(1) or real(self, *a, **k))
    m = load_text("world { size 3 x 3 }\ntype A\nplace 4 A random\nat 0 every 1e-4: place 1 A random\n")
    sim = Simulation(m, seed=1, horizon=0.5)
    sim.step(30)
    assert len(sim.event_rows) > 4000 and 4 <= sim.counts()["A"] <= 12  # every firing happened; few fit
    assert len(searched) < 30 * 3 + 20  # a search or two a step once full, not one a firing


def test_the_guard_is_off_for_models_that_cannot_grow_or_have_no_room():
    from lqa.engines import engine_class
    from lqa.runtime.runner import runaway_guard

    closed = load_text(LINE + "A -> B @ 1\n")
    assert runaway_guard(closed, engine_class(closed)) is None
    wm = load_text("world well-mixed { size 10 x 10 }\ntype A\nplace 10 A random\nA -> A + A @ 1 open\n")
    check = runaway_guard(wm, engine_class(wm))
    assert check({"A": 100_000, "bonds": 0}) is None  # no shapes: only the body count binds
    assert "more than the 1000000" in check({"A": 1_000_001, "bonds": 0})


# ---- odd but valid models -------------------------------------------------------------------------
def test_a_model_without_types_writes_its_trajectory(tmp_path):
    import gsd.hoomd

    from lqa.runtime.runner import RunOptions, run

    m = load_text("world { size 10 x 10 }\n")
    summary = run(m, RunOptions(time=1, out=tmp_path / "r", quiet=True, trajectory=str(tmp_path / "t.gsd")))
    assert summary["status"] == "completed", summary["error"]
    with gsd.hoomd.open(str(tmp_path / "t.gsd")) as f:
        assert len(f) == 2 and f[0].particles.N == 0


# ---- errors that do not cascade -------------------------------------------------------------------
@pytest.mark.parametrize("block", ["{ mass ; }", "{ mass 1; colour 3 }", "{\n  mass\n}"])
def test_a_syntax_error_in_a_type_block_still_declares_the_type(block):
    text = f"world {{ size 10 x 10 }}\ntype A {block}\ntype B\nplace 3 A random\nA -> B @ 1\n"
    errors = refused(text)
    assert len(errors) == 1, [e.message for e in errors]
    assert "unknown particle type" not in errors[0].message and errors[0].span.line in (2, 3)


def test_the_items_of_a_broken_block_that_parse_are_kept():
    # 'mass 2' survives the broken item after it, so the rule A -> B (B of mass 2) conserves mass.
    errors = refused("world { size 10 x 10 }\ntype A { mass 2; valence ; }\ntype B { mass 2 }\nA -> B @ 1\n")
    assert [e.span.line for e in errors] == [2]
