"""Semantic checks: each has its message, located at the right place."""
from __future__ import annotations

import pytest

from lqa import load_text
from lqa.lang.source import ModelErrors


def errors(text: str) -> list[str]:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "m.lqa")
    return [ln for ln in info.value.render().splitlines() if ln.startswith("m.lqa")]


def test_unknown_type_in_rule_with_did_you_mean():
    out = errors("type Sub\ntype L\nSub -> Sbu @ 1\n")
    assert out == ["m.lqa:3:8: unknown particle type 'Sbu'"]
    with pytest.raises(ModelErrors) as info:
        load_text("type Sub\ntype L\nSub -> Sbu @ 1\n", "m.lqa")
    assert "did you mean 'Sub'?" in info.value.render()


def test_unknown_type_in_placement():
    assert errors("type A\nplace 3 B random\n") == ["m.lqa:2:9: unknown particle type 'B'"]


def test_mass_not_conserved_names_rule_line_and_totals():
    out = errors("type S { mass 5 }\ntype L { mass 12 }\ntype K { mass 15 }\ncomposition: K + 2S -> K + L\n")
    assert out == ["m.lqa:4:1: rule 'composition' does not conserve mass: "
                   "the reactants weigh 25 but the products weigh 27"]


def test_mass_checked_symbolically_for_chains():
    out = errors("type L { mass 10; valence 2 }\nL^n + L -> L^(n+2)\n")
    assert "does not conserve mass for every n: the reactants weigh 10n + 10 but the products weigh 10n + 20" in out[0]
    load_text("type L { mass 10; valence 2 }\nL^n + L -> L^(n+1)\n")
    load_text("type L { mass 10; valence 2 }\nL + L^m -> L^(m+1)\n")


def test_spontaneous_rule_needs_rate():
    out = errors("type A\ntype B\nA -> B\n")
    assert out == ["m.lqa:3:1: the rule 'A -> B' is spontaneous (one reactant, no '+') and needs a rate"]


def test_bonding_needs_valence_and_chains_only_in_bonding_rules():
    assert "type L has no valence" in errors("type L\nL^n + L -> L^(n+1)\n")[0]
    assert "a chain (X^n) may appear only in a bonding rule" in errors("type L { valence 2 }\ntype S\nL^n -> S @ 1\n")[0]


def test_guards():
    assert "unknown guard 'rng'" in errors("type L { valence 2 }\nL^n + L -> L^(n+1) where rng >= 4\n")[0]
    assert "applies only to a bonding rule" in errors("type A\ntype B\nA + A -> A + A where ring >= 4\n")[0]


def test_rates_and_counts_must_be_positive():
    assert "must be positive" in errors("type A\ntype B\nA -> B @ 0\n")[0]
    assert "at least 1" in errors("type A\ntype B\n0A + B -> B\n")[0]


def test_world_values():
    assert "damping" in errors("world { damping 1.5 }\n")[0]
    assert "dt must be" in errors("world { dt 0 }\n")[0]
    assert "unknown boundary 'wals'" in errors("world { boundary wals }\n")[0]
    assert "positive size" in errors("world { size 0 x 10 }\n")[0]
    assert "needs damping below 1" in errors("world { damping 1; brownian 2 }\ntype A\n")[0]


def test_type_values():
    out = errors('type A { mass 0 }\ntype B { shape circle 0 }\ntype C { color "red" }\ntype A\n')
    assert any("mass of type A must be positive" in e for e in out)
    assert any("positive size" in e for e in out)
    assert any("colour 'red'" in e for e in out)
    assert any("type 'A' is declared twice" in e for e in out)


def test_repeated_keys_and_two_rules_with_one_name():
    assert "'mass' is given twice" in errors("type A { mass 1; mass 2 }\n")[0]
    assert "two rules are named 'r'" in errors("type A\ntype B\nr: A -> B @ 1\nr: B -> A @ 1\n")[0]


def test_placements_must_fit_and_say_how_many_would():
    out = errors("world { size 5 x 5 }\ntype A { shape circle 1 }\nplace 100 A random\n")
    assert out[0].startswith("m.lqa:3:1: cannot place 100 A here: at most ")
    assert "outside the arena" in errors("type A\nplace 1 A at (40, 0)\n")[0]


def test_every_error_at_once_in_line_order():
    out = errors("type A { mass 2 }\ntype B { mass 3 }\nA -> B @ 1\nA -> C\nplace 5 Aa random\nworld { dampng 0.5 }\n")
    lines = [int(e.split(":")[1]) for e in out]
    assert lines == sorted(lines) and set(lines) == {3, 4, 5, 6}


def test_more_checks_fixed_chains_two_bonding_rules_sensor_title():
    assert "fixed length" in errors("type L { valence 2 }\nL^2 + L -> L^3\n")[0]
    assert "already has a bonding rule" in errors(
        "type L { valence 2 }\nL^n + L -> L^(n+1)\nL + L^n -> L^(n+1) @ 2\n")[0]
    assert "lies inside the body" in errors("type E { shape circle 0.8; sensor 0.6 }\n")[0]
    assert "one title" in errors('model "a"\nmodel "b"\n')[0]
    assert "angle >= DEGREES" in errors("type L { valence 2 }\nL^n + L -> L^(n+1) where angle > 90\n")[0]
