"""One model, many engines: what each engine takes is declared once (lqa.engines.ENGINES), and the six
ways in which two parts of lqa used to disagree (issue 14) stay fixed."""
from __future__ import annotations

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import lqa
from lqa import load_text
from lqa.engines import ENGINES
from lqa.chem.rulekinds import RULE_KINDS
from lqa.lang.source import ModelErrors

ROOT = Path(__file__).resolve().parent.parent


def _errors(text: str) -> list[str]:
    with pytest.raises(ModelErrors) as err:
        load_text(text, "m.lqa")
    return [f"{e.span.line}:{e.span.column}: {e.message}" for e in err.value.errors]


# ---- 1. a rate change of a rule that writes bonds ------------------------------------------------
BIND = """world { size 20 x 20; seed 1 }
type A { shape circle 0.5; mass 1; valence 1 }
type B { shape circle 0.5; mass 1; valence 1 }
place 40 A random
place 40 B random
bind: A + B -> A.B @ 5
at 1: bind.rate = 20
"""


def test_a_bond_rule_keeps_firing_after_its_rate_changes(tmp_path):
    result = lqa.run(BIND, time=6, seed=1, out=tmp_path / "run")
    assert result.status == "completed", result.info.get("error")
    bonds = result.counts.set_index("t")["bonds"]
    # Before the fix the re-plan dropped the rule: no bond formed after t = 1 (or the run failed).
    assert bonds.loc[6] > bonds.loc[1] + 3
    assert result.info["events"]["bind"] == bonds.loc[6]  # a bond only comes from the rule, and never breaks


# ---- 2. open rules on a lattice: one set of mass books ---------------------------------------------
OPEN_LATTICE = """world lattice { size 10 x 10; seed 1 }
type A
type B
place 20 A random
0 -> B @ 0.01
A -> 0 @ 0.05
"""


def test_an_open_lattice_model_runs_and_its_books_close(tmp_path):
    result = lqa.run(OPEN_LATTICE, time=50, seed=1, out=tmp_path / "run")
    assert result.status == "completed", result.info.get("error")
    inv = result.info["invariants"]
    assert inv["mass_in"] > 0 and inv["mass_out"] > 0  # the lattice reports to the shared books
    assert inv["mass_end"] == pytest.approx(inv["mass_start"] + inv["mass_in"] - inv["mass_out"])
    assert inv["first_failure"] is None


def test_a_failure_on_a_lattice_gives_the_lattices_advice_not_the_liquids():
    from lqa.runtime.frame import Frame
    from lqa.runtime.runner import explain_unstable
    import numpy as np

    m = load_text(OPEN_LATTICE)
    f = Frame(3.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64))
    msg = explain_unstable(m, f, "mass_balance", 3.0)
    assert "t = 3 steps" in msg and "--dt" not in msg and "--iterations" not in msg


# ---- 3. a rule kind an engine does not fire is refused at its line -------------------------------
def test_a_guarded_rule_on_a_lattice_is_refused_at_its_line_naming_the_engines_that_fire_it():
    errs = _errors("world lattice { size 10 x 10 }\ntype K\ntype S\ntype P\nplace 2 K random\n"
                   "K + S -> K + P where bonds < 1\n")
    assert len(errs) == 1 and errs[0].startswith("6:1: the rule 'K + S -> K + P where bonds < 1' is one of the "
                                                 "rules that name bonds")
    assert "the lattice engine does not fire" in errs[0]
    with pytest.raises(ModelErrors) as err:
        load_text("world lattice { size 10 x 10 }\ntype K\ntype S\ntype P\nK + S -> K + P where bonds < 1\n")
    assert "liquid" in err.value.errors[0].hint


# ---- 4. events and limits are checked for every engine -------------------------------------------
def test_an_event_naming_an_unknown_type_on_a_lattice_is_refused_before_the_run():
    errs = _errors("world lattice { size 10 x 10; seed 1 }\ntype A\ntype B\nplace 20 A random\n"
                   "A -> B @ 0.1\nat 5: remove 3 Z\n")
    assert errs == ["6:16: unknown particle type 'Z'"]


# ---- 5. lqa bench from a plain install finds its models and its floor -----------------------------
def test_a_plain_install_ships_the_benchmarks_models_and_floor(tmp_path):
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                            "-w", str(tmp_path / "wheel"), str(ROOT)], capture_output=True, text=True)
    if built.returncode != 0 and "No module named" in built.stderr:
        pytest.skip(f"no wheel builder here: {built.stderr.strip()[-200:]}")
    assert built.returncode == 0, built.stderr
    wheel = next((tmp_path / "wheel").glob("lqa-*.whl"))
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    # From the installed files alone (not the checkout): the paths lqa bench uses exist.
    probe = ("import lqa, lqa.benchmarks.bench as b; print(lqa.__file__); print(b.VARELA.is_file(), b.BARE.is_file())")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    where, found = out.stdout.splitlines()
    assert where.startswith(str(site)) and found == "True True"


# ---- 6. the live view applies the model's events ---------------------------------------------------
def test_the_live_view_applies_the_models_events(tmp_path, monkeypatch):
    import lqa.drawing.view
    from lqa.cli import main

    path = tmp_path / "m.lqa"
    path.write_text("world { size 20 x 20; seed 1 }\ntype A\ntype B\nplace 10 A random\nat 0.5: place 7 B random\n")
    seen = {}

    def fake_view(sim, painter, **kw):  # the window, without a display: step the sim it was given
        sim.step(60)
        seen["B"] = sim.counts()["B"]

    monkeypatch.setattr(lqa.drawing.view, "view", fake_view)
    assert main(["view", str(path)]) == 0
    assert seen["B"] == 7


# ---- the registry itself -------------------------------------------------------------------------
def test_every_engine_declares_what_it_takes():
    names = {k.name for k in RULE_KINDS}
    for kind, engine in ENGINES.items():
        assert engine.kind == kind
        assert engine.rule_kinds and engine.rule_kinds <= names, kind
        assert engine.time_unit in ("s", "steps")
        assert engine.default_time > 0


def test_no_module_outside_the_engines_asks_which_engine_runs():
    asks = re.compile(r"""world\.kind\s*[!=]=|kind["']?\s*[!=]=\s*["'](liquid|lattice|well-mixed)["']|"""
                      r"""getattr\(\s*model\.world,\s*["']kind["']|LiquidEngine|LatticeEngine|WellMixedEngine""")
    found = []
    for path in sorted((ROOT / "lqa").rglob("*.py")):
        if "engines" in path.relative_to(ROOT / "lqa").parts:
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            if asks.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, "\n".join(found)


def test_a_world_key_of_another_engine_is_refused_naming_the_engines_that_take_it():
    errs = _errors("world lattice { size 5 x 5; brownian 2 }\ntype A\n")
    assert errs == ["1:29: the world key 'brownian' belongs to the liquid engine and the spheres engine; the lattice "
                    "engine has no use for it"]


# ---- frames in d dimensions ------------------------------------------------------------------------
def test_a_frame_in_three_dimensions_is_written_as_one_and_drawn_from_above(tmp_path):
    import gsd.hoomd
    import numpy as np
    from lqa.drawing.draw import make_painter
    from lqa.runtime.frame import Frame
    from lqa.runtime.trajectory import TrajectoryWriter

    m = load_text("world { size 10 x 10 }\ntype A\ntype B\n")
    pos = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, -2.0]])
    q = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    f = Frame(1.0, pos, np.zeros(2), np.array([0, 1]), np.array([[0, 1]]), orientations=q, box=(10.0, 10.0, 8.0))
    with TrajectoryWriter(tmp_path / "t.gsd", m) as w:
        w.write(f, step=3)
    with gsd.hoomd.open(str(tmp_path / "t.gsd")) as traj:
        g = traj[0]
        assert g.configuration.dimensions == 3
        assert g.configuration.box[:3].tolist() == [10.0, 10.0, 8.0]
        assert np.allclose(g.particles.position, pos) and np.allclose(g.particles.orientation, q)
    picture = make_painter(m).render(f)  # a flat picture draws the view from above
    assert picture.size[0] > 0
    flat = Frame(1.0, pos[:, :2], np.zeros(2), np.array([0, 1]), np.array([[0, 1]]))
    assert np.array_equal(np.asarray(picture), np.asarray(make_painter(m).render(flat)))


# ---- the one key table ---------------------------------------------------------------------------
def test_the_language_reference_holds_the_tables_the_registry_makes():
    from lqa.lang.keys import reference_tables

    text = (ROOT / "docs" / "language.md").read_text(encoding="utf-8")
    start = text.index("<!-- generated: python -m lqa.lang.keys -->\n") + len("<!-- generated: python -m lqa.lang.keys -->\n")
    assert text[start:text.index("<!-- end generated -->")] == reference_tables()


def test_every_key_an_engine_declares_is_in_the_key_table_and_every_table_key_has_an_engine():
    from lqa.lang.keys import KEYS, engines_taking

    for kind, engine in ENGINES.items():
        for owner, declared in (("world", engine.world_keys), ("type", engine.type_keys)):
            missing = set(declared) - {k.name for k in KEYS if k.owner == owner}
            assert not missing, f"{kind} declares {owner} keys {missing} that lqa/lang/keys.py does not list"
    assert all(engines_taking(k) for k in KEYS)


def test_the_settable_names_come_from_the_key_table():
    from lqa.lang.overrides import TYPE_KEYS, WORLD_KEYS

    assert WORLD_KEYS == {"brownian": float, "damping": float, "dt": float, "seed": int, "iterations": int,
                          "substeps": int}
    assert set(TYPE_KEYS) == {"mass", "valence", "brownian", "tether", "sensor", "friction", "elasticity", "size"}


# ---- events that no engine may drop --------------------------------------------------------------
def test_a_parameter_event_keeps_the_values_events_set_by_name_before_it(tmp_path):
    text = ("param m = 1\nworld well-mixed { seed 5 }\ntype A { mass m }\ntype B { mass m }\nplace 100 A random\n"
            "decay: A -> B @ 0.5\nat 2: decay.rate = 1e-12\nat 3: m = 3\n")
    c = lqa.run(text, time=6, seed=5, out=tmp_path / "run").counts.set_index("t")
    # decay.rate stays 1e-12 after 'm = 3', which does not set it: nothing decays after t = 2.
    assert c.loc[6, "B"] == c.loc[2, "B"]


def test_a_parameter_event_sets_what_it_feeds_even_if_an_event_set_it_by_name():
    from lqa.runtime.events import EventRunner
    from lqa.lang.overrides import get_value

    m = load_text("param k = 1\nworld well-mixed { seed 5 }\ntype A\ntype B\nplace 10 A random\n"
                  "decay: A -> B @ k\nat 1: decay.rate = 5\nat 2: k = 2\n")
    sim = lqa.Simulation(m)
    sim.run_until(3)
    assert get_value(sim._events.model, "decay.rate") == 2


def test_an_event_placing_bodies_in_a_region_is_refused_not_dropped():
    errs = _errors("world { size 20 x 20 }\ntype A\nat 1: place 5 A random in disc 3 at (1, 1)\n")
    assert len(errs) == 1 and errs[0].startswith("3:27: an event places its bodies at random in the arena")
