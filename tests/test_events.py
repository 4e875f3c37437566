"""Perturbations during a run: 'at T [every P]: ...', applied through the engine, with exact mass books."""
from __future__ import annotations

import csv
import json

import pytest

import lqa
from lqa import load_text
from lqa.cli import main
from lqa.engines import make_engine
from lqa.runtime.events import EventRunner, occurrences
from lqa.lang.source import ModelErrors
from tests.conftest import small_varela

BASE = small_varela(size=14, n_s=40, n_l=12)

ISSUE_FORMS = """\
at 1: place 20 S random
at 1: place 5 S random within 3 of (0, 0)
at 1.5: remove 50% L
at 1.5: remove 3 L nearest K
at 0.5 every 1: world.brownian += 0.25
at 2: disintegration.rate = 0.06
"""


def _events_csv(folder) -> list[dict]:
    with open(folder / "events.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_every_form_of_the_issue_runs_and_the_mass_books_close(tmp_path):
    out = tmp_path / "r"
    assert main(["run", str(_file(tmp_path, BASE + ISSUE_FORMS)), "--time", "3", "--quiet", "--out", str(out)]) == 0
    info = json.loads((out / "run.json").read_text())
    inv = info["invariants"]
    assert info["status"] == "completed" and inv["first_failure"] is None
    assert inv["mass_end"] == pytest.approx(inv["mass_start"] + inv["mass_added"] - inv["mass_removed"], abs=1e-9)
    assert inv["mass_expected"] == pytest.approx(inv["mass_end"], abs=1e-9)
    rows = _events_csv(out)
    assert [r["event"] for r in rows] == [
        "at 0.5 every 1: world.brownian += 0.25", "at 1: place 20 S random",
        "at 1: place 5 S random within 3 of (0, 0)", "at 1.5: remove 50% L", "at 1.5: remove 3 L nearest K",
        "at 0.5 every 1: world.brownian += 0.25", "at 2: disintegration.rate = 0.06",
        "at 0.5 every 1: world.brownian += 0.25"]
    added = sum(int(r["added"]) for r in rows)
    removed = {r["event"]: int(r["removed"]) for r in rows}
    assert added + sum(int(r["refused"]) for r in rows) == 25
    assert inv["mass_added"] == pytest.approx(5 * added)
    assert removed["at 1.5: remove 3 L nearest K"] == 3
    assert inv["mass_removed"] == pytest.approx(10 * sum(removed.values()))
    # the counts rows agree: S + 2 L + ... = what the books say
    counts = list(csv.DictReader(open(out / "counts.csv")))
    last = counts[-1]
    assert 5 * int(last["S"]) + 10 * int(last["L"]) + 15 * int(last["K"]) == pytest.approx(inv["mass_end"])
    assert [r["t"] for r in rows][:2] == ["0.5", "1"]


def _file(tmp_path, text):
    p = tmp_path / "m.lqa"
    p.write_text(text)
    return p


def test_remove_nearest_takes_the_bodies_closest_to_the_catalyst():
    m = load_text("world { size 20 x 20; brownian off }\ntype L { shape circle 0.5 }\ntype K { shape circle 0.5 }\n"
                  "place 1 K at (0, 0)\nplace 1 L at (2, 0)\nplace 1 L at (-3, 0)\nplace 1 L at (6, 6)\n"
                  "place 1 L at (0, 1.5)\n")
    sim = make_engine(m, seed=1)
    assert sim.remove_bodies("L", 2, nearest="K") == pytest.approx(2.0)
    left = sorted(tuple(round(c, 6) for c in p.body.position) for p in sim.particles if p.kind == 0)
    assert left == [(-3.0, 0.0), (6.0, 6.0)]


def test_a_rate_set_during_the_run_takes_effect_at_once():
    # Before t = 1 the rate is 1e-6 per second (20 bodies: P(any decay) = 2e-5); at 1 s it becomes 100 per
    # second, so by 1.5 s a body survives with probability exp(-50).
    m = load_text("world { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\ndecay: A -> B @ 0.000001\n"
                  "at 1: decay.rate = 100\n")
    sim = lqa.Simulation(m, seed=3)
    books = EventRunner(m, sim.engine, time=2)
    while sim.t < 0.99:
        books.apply_due()
        sim.step()
    assert sim.counts()["A"] == 20
    while sim.t < 1.5:
        books.apply_due()
        sim.step()
    assert sim.counts()["B"] == 20


def test_a_parameter_set_during_the_run_changes_every_value_it_stands_for():
    m = load_text("param k = 0.000001\nworld { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\n"
                  "A -> B @ k\nat 1: k = 100\n")
    r = lqa.run(m, time=2, seed=3)
    assert r.counts.set_index("t").loc[1.0, "A"] <= 20 and r.counts["B"].iloc[-1] == 20
    assert r.counts.set_index("t").loc[0.0, "A"] == 20


def test_a_step_every_period_and_place_counts(tmp_path):
    m = load_text(BASE + "at 0 every 1: world.brownian += 0.25\nat 1: place.S = 60\nat 2: place.S += -10\n")
    sim = make_engine(m, seed=2)
    books = EventRunner(m, sim, time=3)
    s_after: dict[str, int] = {}
    while True:
        n = len(books.rows)
        books.apply_due()
        for r in books.rows[n:]:
            s_after[r["event"]] = sim.counts()["S"]
        if sim.t >= 3 - 1e-9:
            break
        sim.step()
    assert sim.model.world.brownian == pytest.approx(11.0)  # 10 + 4 x 0.25 (t = 0, 1, 2, 3)
    rows = {r["event"]: r for r in books.rows}
    assert [r["event"] for r in books.rows].count("at 0 every 1: world.brownian += 0.25") == 4
    assert s_after["at 1: place.S = 60"] + rows["at 1: place.S = 60"]["refused"] == 60
    assert rows["at 2: place.S += -10"]["removed"] == 10


def test_events_that_would_break_the_model_are_errors_before_the_run(tmp_path):
    with pytest.raises(ModelErrors) as info:
        load_text(BASE + "at 1: S.mass = 6\nat 2: world.dt = 0.1\nat 3: remove 3 Q nearest K\nat 4: decy = 1\n",
                  "e.lqa")
    out = info.value.render()
    assert "e.lqa:12:1: after this event the model is not valid: rule 'composition' does not conserve mass" in out
    assert "e.lqa:13:7: 'world.dt' is fixed once a run has started" in out
    assert "e.lqa:14:16: unknown particle type 'Q'" in out
    assert "e.lqa:15:7: unknown name 'decy'" in out and "did you mean 'decay'?" in out


def test_a_count_stepped_by_a_fraction_is_refused_at_its_line():
    """The seed-8 fuzz run's finding: 'place.Y += 41/4' was accepted and failed the run at t = 0."""
    with pytest.raises(ModelErrors) as info:
        load_text(BASE + "at 0: place.S += 41/4\nat 1: place.S += -3\n", "e.lqa")
    out = info.value.render()
    assert "e.lqa:12:1: place.S counts bodies: step it by a whole number, not 10.25" in out
    assert "place.S += 10" in out  # the hint
    assert ":13:" not in out  # a whole step (down, too) is a count


def test_a_step_that_breaks_the_model_mid_run_fails_the_run_and_says_which_event(tmp_path):
    r = lqa.run(BASE + "at 0.5 every 0.5: world.damping += 0.3\n", time=3, seed=1)
    assert r.info["status"] == "failed"
    assert "event 'at 0.5 every 0.5: world.damping += 0.3' at t = 1" in r.info["error"]
    assert "damping is the fraction of velocity" in r.info["error"]


def test_recovery_after_damage_is_in_run_json():
    # recovery is written for models that can enclose a catalyst (rings and a catalyst: issue 15), so the
    # model has Varela's rules, with no substrate to fire them
    m = load_text("world { size 10 x 10 }\ntype S\ntype L { valence 2; mass 2 }\ntype K\nplace 1 K at (0, 0)\n"
                  "place 3 L random\nK + 2S -> K + L\nL^n + L -> L^(n+1)\nat 1: remove 1 L nearest K\n")
    r = lqa.run(m, time=2, seed=1)
    assert r.info["recovery"] == [{"t": 1.0, "event": "at 1: remove 1 L nearest K", "enclosed_before": False,
                                   "broken": False, "recovery_time": None}]
    assert list(r.events.columns) == ["t", "event", "added", "removed", "refused", "mass_added", "mass_removed",
                                      "mass"]


def test_occurrences_lie_on_the_step_grid():
    from lqa.lang.model import Event

    occ = occurrences((Event(0.1, "set", every=0.25), Event(0.3, "set")), 0.1, 0.6)
    assert [(o.step, o.order) for o in occ] == [(1, 0), (3, 1), (4, 0), (6, 0)]


@pytest.mark.slow  # 25 s; tests/test_analysis_shape.py checks event markers
def test_event_marks_on_plots(tmp_path):
    out = tmp_path / "r"
    assert main(["run", str(_file(tmp_path, BASE + ISSUE_FORMS)), "--time", "3", "--quiet", "--out", str(out)]) == 0
    from lqa.analysis.plot import mark_events, _figure

    fig = _figure()
    ax = fig.add_subplot()
    ax.set_xlabel("time (s)")
    mark_events(fig, out)
    assert len(ax.lines) == 5  # distinct event times: 0.5, 1, 1.5, 2, 2.5
    assert main(["plot", str(out)]) == 0
