"""Bad numbers and awkward models from issue 10: each is refused with a located error, or runs.

Every case here crashed, hung or aborted lqa before (docs/reliability.md has the table).
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import make_engine
from lqa.lang.limits import LIMITS, MAX_BODIES
from lqa.lang.loader import load
from lqa.lang.source import ModelErrors, Source

BASE = "world { size 10 x 10 }\ntype A\ntype B\nplace 5 A random\n"

# (case, model text, a piece of the expected message, the line the error must point at)
REFUSED = [
    ("ring >= 1e400", "type L { valence 2 }\nplace 5 L random\nL^n + L -> L^(n+1) where ring >= 1e400\n",
     "too large", 3),
    ("shape circle 1e400", "type A { shape circle 1e400 }\n", "too large", 1),
    ("shape circle 1e308", "type A { shape circle 1e308 }\nplace 1 A random\n", "too large", 1),
    ("size 1e400 x 1e400", "world { size 1e400 x 1e400 }\ntype A\nplace 3 A random\n", "too large", 1),
    ("400-digit count", "type A\nplace " + "9" * 400 + " A random\n", "whole number is too large", 2),
    ("400-digit exponent", "type L { valence 2 }\nL^(" + "9" * 400 + "n) + L -> L^(n+1)\n", "too large", 2),
    ("tiny body placed at a point", "type A { shape circle 1e-9 }\nplace 2 A at (0,0)\n", "circle of type A", 1),
    ("mass 1e400", BASE.replace("type A", "type A { mass 1e400 }"), "too large", 2),
    ("mass 1e300", BASE.replace("type A", "type A { mass 1e300 }"), "too large", 2),
    ("NaN friction", BASE.replace("type A", "type A { friction 1e400/1e400 }"), "too large", 2),
    ("inf / inf size", "world { size 1e400/1e400 x 10 }\n", "too large", 1),
    ("overflowing fraction", "world { size 1e12/1e-12 x 10 }\n", "too large", 1),
    ("dt 1e-320", "world { dt 1e-320 }\ntype A\nplace 3 A random\n", "dt must be", 1),
    ("20-digit iterations", "world { iterations 99999999999999999999 }\n", "whole number is too large", 1),
    ("iterations 5000", "world { iterations 5000 }\n", "iterations must be a whole number from 1 to 1000", 1),
    ("bond spring 1e30", "type L { valence 2; bond spring 1e30 0.5 }\n", "too large", 1),
    ("bond spring 1e5", "type L { valence 2; bond spring 1e5 0.5 }\n", "bond frequency", 1),
    ("brownian 1e308", "world { brownian 1e308 }\n", "too large", 1),
    ("brownian 1e7", "world { brownian 1e7 }\n", "brownian must be from 0 to 1000000", 1),
    ("rate 1e400", BASE + "A -> B @ 1e400\nB -> A @ 1e400\n", "too large", 5),
    ("rate 1e9", BASE + "A -> B @ 1e9\n", "a rate must be", 5),
    ("10**20 count in a rule", BASE + "A + 100000000000000000000 B -> A + 100000000000000000000 A\n",
     "whole number is too large", 5),
    ("5000 in a rule", BASE + "A + 5000 B -> A + 5000 A\n", "a count in a rule must be", 5),
    ("substeps 10**30", "world { substeps 1" + "0" * 30 + " }\n", "too large", 1),
    ("substeps 5000", "world { substeps 5000 }\n", "substeps must be", 1),
    ("two million bodies", "world { size 1e4 x 1e4 }\ntype A { shape circle 0.1 }\nplace 2000000 A random\n",
     "count must be", 3),
    ("bodies add up", "world { size 1e4 x 1e4 }\ntype A { shape circle 0.1 }\n"
     "place 600000 A random\nplace 600000 A random\n", "at most 1000000", 4),
    ("mass 1e-9", "type A { mass 1e-9 }\n", "mass of type A must be", 1),
    ("seed beyond 64 bits", "world { seed 99999999999999999999 }\n", "too large", 1),
    ("gravity 1e9", "world { gravity 1e9 0 }\n", "gravity must be", 1),
]


@pytest.mark.parametrize("case,text,message,line", REFUSED, ids=[c[0] for c in REFUSED])
def test_bad_numbers_are_refused_at_their_line(case, text, message, line):
    with pytest.raises(ModelErrors) as info:
        load_text(text, "m.lqa")
    errors = info.value.errors
    assert any(message in e.message for e in errors), [e.message for e in errors]
    hit = next(e for e in errors if message in e.message)
    assert hit.span is not None and hit.span.line == line and hit.span.column >= 1
    rendered = info.value.render()
    assert re.search(rf"^m\.lqa:{line}:\d+: ", rendered, re.M)
    assert "^" in rendered  # the caret line


def test_every_limit_is_stated_in_the_language_docs():
    from tests.conftest import ROOT

    text = (ROOT / "docs" / "language.md").read_text()
    section = text[text.index("## Limits"):]
    for key, rng in LIMITS.items():
        assert f"`{key}`" in section, key
        assert rng.describe() in section, (key, rng.describe())
    assert f"{MAX_BODIES}" in section


def run_briefly(text: str, seconds: float = 1.0, seed: int = 1):
    sim = make_engine(load_text(text), seed=seed)
    sim.run_until(seconds)
    sim.observe()
    return sim


def test_an_empty_model_runs():
    sim = run_briefly("")
    assert sim.counts() == {"bonds": 0} and sim.t == pytest.approx(1.0)


def test_a_sensor_and_a_bond_on_one_type_run():
    # Pairs that meet through their sensors do not touch: pymunk asserted on their empty contact set.
    text = "world { size 10 x 10 }\ntype L { valence 2; sensor 1.5 }\nplace 30 L random\nL^n + L -> L^(n+1)\n"
    for seed in (1, 2, 3):
        sim = run_briefly(text, 1.0, seed)
        assert sim.counts()["bonds"] > 0
        assert sim.invariants.first_failure is None


def test_huge_rates_in_range_still_let_time_advance():
    sim = run_briefly(BASE + "A -> B @ 1e6\nB -> A @ 1e6\n", 0.2)
    assert sim.t == pytest.approx(0.2) and sim.counts()["A"] + sim.counts()["B"] == 5


def test_stiffest_spring_allowed_ends_as_unstable_or_runs():
    from lqa.runtime.runner import explain_unstable

    text = "world { size 10 x 10 }\ntype L { valence 2; bond spring 1e4 0.5 }\nplace 30 L random\nL^n + L -> L^(n+1)\n"
    sim = run_briefly(text, 1.0)
    inv = sim.invariants
    if inv.first_failure is not None:  # allowed, but then the message says what and what to try
        msg = explain_unstable(sim.model, sim.frame(), inv.first_failure, inv.first_failure_t)
        assert inv.first_failure in msg and "try" in msg


def test_brownian_at_its_limit_gives_no_nan_in_sub_stepping():
    sim = run_briefly("world { size 10 x 10; brownian 1e6 }\ntype A\nplace 5 A random\n", 0.1)
    assert sim.steps == 6


def test_a_single_triangle_that_fits_upright_is_placed():
    m = load_text("world { size 2.8 x 2.8 }\ntype A { shape triangle 1.5 }\nplace 1 A random\n")
    sim = make_engine(m)
    sim.run_until(1.0)
    sim.observe()
    assert sim.invariants.escaped == 0
    # and one that does not fit even upright is refused as before
    with pytest.raises(ModelErrors, match="at most 0 fit"):
        load_text("world { size 2 x 2 }\ntype A { shape triangle 1.5 }\nplace 1 A random\n")


def _cells_laid(monkeypatch) -> list[int]:
    """The lattice cells placement lays out, one entry per call: the work it does, counted."""
    import lqa.chem.placement as placement

    laid: list[int] = []
    real = placement._lattice_cells

    def counting(*args, **kwargs):
        cells, s = real(*args, **kwargs)
        laid.append(len(cells))
        return cells, s

    monkeypatch.setattr(placement, "_lattice_cells", counting)
    return laid


def test_tiny_bodies_in_a_big_arena_are_placed_without_laying_out_the_whole_arena(monkeypatch):
    # The whole arena would be some 10^13 cells of this pitch; the window around (0, 0) and the disc
    # of radius 0.1 hold a few thousand. (How long it takes: benchmarks/refusal_times.py.)
    laid = _cells_laid(monkeypatch)
    m = load_text("world { size 10000 x 10000 }\ntype A { shape circle 0.001 }\nplace 500 A at (0, 0)\n"
                  "place 50 A random within 0.1 of (5, 5)\n")
    assert laid and sum(laid) < 100_000, laid
    from lqa.chem.placement import place_all

    kinds, xy, _ = place_all(m, np.random.default_rng(1))
    assert len(xy) == 550 and np.abs(xy[:500]).max() < 0.1


def test_a_few_tiny_bodies_in_a_covered_region_are_not_laid_on_a_vast_lattice(monkeypatch):
    """Found by benchmarks/fuzz.py (a hang): big bodies already cover most of the disc, which sent
    11 bodies of radius 0.0007 to a lattice of 14 million cells (20 s). Random addition places them."""
    import lqa.chem.placement as placement

    m = load_text("world { size 8.13 x 24.8 }\ntype T2 { shape circle 0.546 }\ntype M { shape square 0.001 }\n"
                  "place 12 T2 at (1.6, 1.9)\nplace 11 M random within 2.4 of (0, 0)\n")

    def no_lattice(*args, **kwargs):
        raise AssertionError("the lattice was laid out")

    monkeypatch.setattr(placement, "_lattice", no_lattice)
    for seed in (1, 2, 3):
        kinds, xy, _ = placement.place_all(m, np.random.default_rng(seed))
        tiny = xy[kinds == 1]
        assert len(tiny) == 11 and (np.hypot(tiny[:, 0], tiny[:, 1]) <= 2.4).all()


GROW = ("world {{ size 10 x 10; brownian 1 }}\ntype A {{ shape circle 0.2 }}\ntype T {{ shape {shape} }}\n"
        "place 100 A random\nA -> T @ 20\n")


@pytest.mark.parametrize("shape", ["circle 0.5", "square 0.85", "triangle 0.8"])
def test_bodies_that_grow_in_place_stay_inside_the_walls(shape):
    # 100 bodies that grow to cover about 70 % of the arena: crowded, but they fit.
    sim = make_engine(load_text(GROW.format(shape=shape)), seed=2)
    for k in range(10):
        sim.run_until(0.2 * (k + 1))
        sim.observe()
    assert sim.counts()["T"] > 90
    assert sim.invariants.escaped == 0 and sim.invariants.first_failure is None


def test_a_grown_body_is_clamped_inside_and_pushes_out_what_it_covers():
    text = ("world { size 10 x 10; brownian off }\ntype A { shape circle 0.2 }\ntype T { shape circle 2 }\n"
            "type S { shape circle 0.2 }\nplace 1 A at (4.7, 0)\nplace 1 S at (4.3, 0.1)\nA -> T @ 1000\n")
    sim = make_engine(load_text(text), seed=1)
    sim.step()
    f = sim.frame()
    t_at = f.positions[f.kinds == sim.model.type_index("T")][0]
    s_at = f.positions[f.kinds == sim.model.type_index("S")][0]
    assert abs(t_at[0]) <= 5 - 2 + 1e-9  # inside the wall
    assert np.hypot(*(s_at - t_at)) >= 2.2 - 1e-6 - 0.5  # out of the big disc (give the solver's step)
    assert abs(s_at[0]) <= 5 - 0.2 + 1e-9


def test_unstable_names_the_invariant_the_bodies_and_a_hint():
    from lqa.runtime.frame import Frame
    from lqa.runtime.runner import explain_unstable

    m = load_text("world { size 10 x 10 }\ntype A\ntype L { valence 2 }\n")
    pos = np.array([[0.0, 0.0], [np.nan, 1.0], [1.0, 1.0], [9.0, 0.0]])
    f = Frame(1.0, pos, np.zeros(4), np.array([0, 1, 1, 1]), np.array([[2, 3]]))
    nonfinite = explain_unstable(m, f, "nonfinite", 1.0)
    assert "'nonfinite'" in nonfinite and "1 body not finite (1 L)" in nonfinite and "smaller --dt" in nonfinite
    stretch = explain_unstable(m, f, "bond_stretch", 2.0)
    assert "t = 2 s" in stretch and "2 L" in stretch and "frequency" in stretch


def test_caret_lines_follow_lark_for_every_python_line_break():
    # Python's str.splitlines splits on these; lark counts only \n. The caret must show the right line.
    for brk in ("\x0c", "\x0b", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\r"):
        text = f"type A # a comment with {brk} in it\ntype B {{ mass -1 }}\n"
        with pytest.raises(ModelErrors) as info:
            load_text(text, "m.lqa")
        out = info.value.render().splitlines()
        assert out[0].startswith("m.lqa:2:10: "), (repr(brk), out)
        assert out[1] == "    type B { mass -1 }"
        assert out[2] == "    " + " " * 9 + "^~~~~~~"


def test_a_control_character_keeps_the_caret_under_its_column():
    with pytest.raises(ModelErrors) as info:
        load_text("type A {\x0cmass -1 }\n", "m.lqa")
    lines = info.value.render().splitlines()
    assert lines[0].startswith("m.lqa:1:10:")
    assert lines[1].index("m") == lines[2].index("^")


def test_invalid_utf8_gets_a_line_and_column(tmp_path):
    p = tmp_path / "bad.lqa"
    p.write_bytes(b"type A\ntype B \xc3\x28 { mass 1 }\n")
    with pytest.raises(ModelErrors) as info:
        load(p)
    [err] = info.value.errors
    assert (err.span.line, err.span.column) == (2, 8)
    assert "not UTF-8" in err.message and "0xc3" in err.message
    assert info.value.render().splitlines()[0].startswith(f"{p}:2:8: ")


def test_source_line_counts_only_newlines():
    src = Source("m", "a\x0cb\u2028c\nd\r\ne")
    assert [src.line(i) for i in (1, 2, 3, 4)] == ["a\x0cb\u2028c", "d", "e", ""]


def test_engine_refuses_zero_iterations_instead_of_aborting():
    m = load_text("type A\nplace 3 A random\n")
    with pytest.raises(ValueError, match="iterations"):
        make_engine(m, iterations=0)


def test_numbers_inside_the_limits_stay_finite_through_the_physics():
    # Extremes of every range at once: the run may be unstable, but its numbers stay finite or it says so.
    text = ("world { size 100000 x 100000; brownian 1000000; damping 1e-12; gravity 1000000 -1000000; dt 1e-5 }\n"
            "type A { shape circle 10000; mass 1e-6; tether 1e9; friction 1000 }\n"
            "type B { shape circle 0.001; mass 1000000; sensor 10000 }\nplace 2 A random\nplace 2 B random\n")
    sim = make_engine(load_text(text), seed=1)
    for _ in range(20):
        sim.step()
    sim.observe()
    inv = sim.invariants
    assert inv.first_failure in (None, "nonfinite", "escaped")
    assert math.isfinite(sim.total_mass())


def test_an_impossible_crowd_in_a_disc_is_refused_at_once(monkeypatch):
    # Found by benchmarks/fuzz.py: 100 000 bodies in a disc that holds 390 took minutes to refuse.
    # Refused from the disc's lattice alone (its cells counted here), not by trying 100 000 bodies
    # one at a time. (How long it takes: benchmarks/refusal_times.py.)
    laid = _cells_laid(monkeypatch)
    with pytest.raises(ModelErrors, match="cannot place 100000 M here: at most 3[0-9][0-9] fit"):
        load_text("world { size 20 x 14 }\ntype M { shape triangle 0.154 }\n"
                  "place 100000 M random within 3.4 of (0, 0)\n")
    assert laid and max(laid) < 1000, laid
