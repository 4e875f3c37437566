"""Parameters in the language: 'param NAME = NUMBER', used wherever a number goes, checked after substitution."""
from __future__ import annotations

import pytest

from lqa import load_text
from lqa.cli import main
from lqa.lang.source import ModelErrors

MODEL = """\
param decay = 0.0075
param n = 12
param delta = 15
param v = 2
world { size 10 x 10; brownian delta; seed n; iterations n; substeps 1 }
type S { shape circle 0.5; mass 5 }
type L { shape square 1.2; mass 10; valence v }
type K { shape triangle 1; mass 15; tether delta; brownian off }
place 1 K at (0, 0)
place n S random within delta of (0, 0)
composition: K + 2S -> K + L
concatenation: L^n + L -> L^(n+1) where ring >= 4
disintegration: L -> 2S @ decay
"""


def _errors(text: str) -> str:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "p.lqa")
    return info.value.render()


def test_a_parameter_goes_wherever_a_number_goes():
    m = load_text(MODEL)
    assert {p.name: p.value for p in m.params} == {"decay": 0.0075, "n": 12, "delta": 15, "v": 2}
    assert m.rules[2].rate == 0.0075
    assert m.world.brownian == 15 and m.world.seed == 12 and m.world.iterations == 12
    assert m.type("L").valence == 2 and isinstance(m.type("L").valence, int)
    assert m.type("K").tether == 15
    assert m.placements[1].count == 12 and m.placements[1].within == 15
    # the chain variable n in L^n is not the parameter n
    assert m.rules[1].is_bonding


def test_a_fraction_and_a_parameter_of_a_parameter():
    m = load_text("param dt = 1/50\nparam step = dt\nworld { dt step }\n")
    assert m.world.dt == pytest.approx(0.02)


def test_a_whole_number_place_refuses_a_fractional_parameter_and_names_its_line():
    out = _errors("param v = 2.5\ntype L { valence v }\n")
    assert "p.lqa:2:18: 'v' is 2.5 here, but a whole number goes here" in out
    assert "hint: v = 2.5 is set at line 1" in out


def test_an_error_caused_by_a_parameter_reports_the_parameter_line():
    out = _errors("type A\nparam damp = 2\nworld { damping damp }\n")
    assert out.startswith("p.lqa:3:9: damping is the fraction")
    assert "hint: damp = 2 is set at line 2" in out


def test_mass_conservation_is_checked_after_substitution():
    out = _errors("param ms = 6\ntype S { mass ms }\ntype L { mass 10 }\n2S -> L\n")
    assert "p.lqa:4:1: the rule '2S -> L' does not conserve mass: the reactants weigh 12" in out
    assert "ms = 6 is set at line 1" in out
    load_text("param ms = 5\ntype S { mass ms }\ntype L { mass 10 }\n2S -> L\n")


def test_unknown_repeated_and_late_parameters_are_errors():
    assert "unknown parameter 'decy'" in _errors("param decay = 1\ntype A\ntype B\nA -> B @ decy\n")
    assert "did you mean 'decay'?" in _errors("param decay = 1\ntype A\ntype B\nA -> B @ decy\n")
    assert "parameter 'k' is declared twice" in _errors("param k = 1\nparam k = 2\n")
    assert "'a' is used before its 'param' line" in _errors("param b = a\nparam a = 1\n")


def test_syntax_error_where_a_number_goes_mentions_parameters():
    assert "expected a number (or a parameter)" in _errors("type A\nA -> A @\n")


def test_lqa_check_reports_the_parameter(tmp_path, capsys):
    p = tmp_path / "m.lqa"
    p.write_text("param ms = 6\ntype S { mass ms }\ntype L { mass 10 }\n2S -> L\n")
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert "m.lqa:4:1:" in err and "ms = 6 is set at line 1" in err
