"""Every form of the language (docs/language.md) parses and means what it says; bad text is located."""
from __future__ import annotations

import math

import pytest

from lqa import load_text
from lqa.lang.source import ModelErrors

SPEC_EXAMPLE = '''
model "Varela autopoiesis"
world {
    size 30 x 30        # width x height of the arena, centred on (0, 0)
    boundary walls      # the default: static walls on all four sides
    brownian 15         # delta; 0 turns Brownian motion off
    damping 0.5         # fraction of velocity a body keeps after one second
    gravity 0 0         # default 0 0
    dt 1/60             # time step in seconds
    seed 1              # default seed; the command line can override it
}
type S "substrate" { shape circle 0.5; mass 5; friction 0.2 }
type L "link"      { shape square 1.8; mass 10; valence 2 }
type K "catalyst"  { shape triangle 1.6; mass 15; tether 8 }
place 1 K at (0, 0)
place 700 S random      # spread at random over the free area
composition:    K + 2S -> K + L
concatenation:  L^n + L -> L^(n+1)
disintegration: L -> 2S @ 0.06
'''


def test_language_spec_example_means_what_it_says():
    m = load_text(SPEC_EXAMPLE)
    assert m.title == "Varela autopoiesis"
    w = m.world
    assert w.size == (30, 30) and w.boundary == "walls" and w.brownian == 15 and w.damping == 0.5
    assert w.gravity == (0, 0) and math.isclose(w.dt, 1 / 60) and w.seed == 1
    s, l, k = m.types
    assert (s.name, s.label, s.shape.kind, s.shape.size, s.mass, s.friction) == ("S", "substrate", "circle", 0.5, 5, 0.2)
    assert (l.shape.kind, l.shape.size, l.mass, l.valence) == ("square", 1.8, 10, 2)
    assert (k.shape.kind, k.shape.size, k.mass, k.tether) == ("triangle", 1.6, 15, 8)
    assert [(p.count, p.type, p.at) for p in m.placements] == [(1, "K", (0, 0)), (700, "S", None)]
    comp, conc, dis = m.rules
    assert comp.name == "composition" and [(t.count, t.type) for t in comp.reactants] == [(1, "K"), (2, "S")]
    assert [(t.count, t.type) for t in comp.products] == [(1, "K"), (1, "L")] and comp.rate is None
    assert conc.is_bonding and str(conc.reactants[0]) == "L^n" and str(conc.products[0]) == "L^(n + 1)"
    assert dis.is_spontaneous and dis.rate == 0.06 and [(t.count, t.type) for t in dis.products] == [(2, "S")]
    assert m.catalysts == ("K",)


def test_defaults_without_world_block_and_type_without_body():
    m = load_text("type A\ntype B\nA -> B @ 0.5\n")
    assert m.world.size == (30, 30) and m.world.boundary == "walls" and m.world.gravity == (0, 0)
    a = m.types[0]
    assert a.mass == 1 and a.valence == 0 and a.label == "" and a.brownian is None
    assert m.rules[0].name == "rule#1" and m.rules[0].display_name == "A -> B @ 0.5"


@pytest.mark.parametrize("text, value", [("30", 30), ("0.5", 0.5), ("1e-3", 1e-3), ("1/60", 1 / 60), ("2.5/5", 0.5)])
def test_numbers_and_fractions(text, value):
    m = load_text(f"world {{ brownian {text} }}\n")
    assert math.isclose(m.world.brownian, value)


def test_semicolons_comments_and_blank_lines():
    m = load_text("# a comment\n\ntype A { mass 2 } ; type B { mass 2 }   # two types\n\n\nA -> B @ 1 ; B -> A @ 2\n")
    assert [t.name for t in m.types] == ["A", "B"] and len(m.rules) == 2


def test_multiline_type_block_and_every_type_key():
    m = load_text('''
        type Link2 "a link" {
            shape square 1.8
            mass 10
            valence 3
            brownian 4
            tether 2
            sensor 3
            bond slide 1 2
            friction 0.1
            elasticity 0.5
            color "#ff0000"
        }
        type P { brownian off; bond pin }
        type Q { bond spring 5 0.7 }
        ''')
    t = m.types[0]
    assert (t.name, t.valence, t.brownian, t.tether, t.sensor, t.friction, t.elasticity, t.color) == \
        ("Link2", 3, 4, 2, 3, 0.1, 0.5, "#ff0000")
    assert (t.bond.kind, t.bond.min, t.bond.max) == ("slide", 1, 2)
    assert m.types[1].brownian == 0 and m.types[1].bond.kind == "pin"
    assert (m.types[2].bond.frequency, m.types[2].bond.damping_ratio) == (5, 0.7)


def test_rules_unnamed_unicode_arrow_guard_and_rate():
    m = load_text("type A { mass 1 }\ntype B { mass 2 }\ntype L { valence 2 }\ntype M { valence 3 }\n"
                  "A + A -> B\nB → 2A @ 0.5\nL^n + L -> L^(n+1) where ring >= 4\nM + M^n -> M^(n+1) @ 3 where ring > 5\n")
    r1, r2, r3, r4 = m.rules
    assert r1.n_reactant_bodies == 2 and not r1.is_spontaneous and r1.rate is None
    assert r2.rate == 0.5 and r2.products[0].count == 2
    assert r3.guards[0].name == "ring" and r3.guards[0].op == ">=" and r3.guards[0].value == 4
    assert r4.is_bonding and r4.rate == 3


def test_placements_forms():
    m = load_text("type A\nplace 3 A at (-2, 1.5)\nplace 10 A random\nplace 4 A random within 3 of (5, -5)\n")
    p1, p2, p3 = m.placements
    assert p1.at == (-2, 1.5) and p1.count == 3
    assert p2.at is None and p2.within is None
    assert p3.within == 3 and p3.center == (5, -5)


def _errors(text: str) -> list[str]:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "bad.lqa")
    return info.value.render().splitlines()


def test_syntax_error_is_located_with_line_and_caret():
    lines = _errors("type A\nA -> -> B\n")
    assert lines[0].startswith("bad.lqa:2:6: unexpected '->'")
    assert lines[1] == "    A -> -> B"
    assert lines[2] == "         ^~"


def test_misspelt_keyword_gets_did_you_mean():
    lines = _errors("world { dampng 0.5 }\n")
    assert lines[0].startswith("bad.lqa:1:9: unexpected 'dampng'")
    assert any("did you mean 'damping'?" in ln for ln in lines)


def test_unexpected_character_and_end_of_file():
    assert _errors("type A $\n")[0].startswith("bad.lqa:1:8: unexpected character '$'")
    assert "unexpected end of line; expected a number" in _errors("type A\nA -> A @\n")[0]
    assert "the end of the file" in _errors("type A {")[0]


def test_all_syntax_errors_of_a_file_in_one_go():
    lines = _errors("type A\nA -> -> B\ntype B {\nA + -> B\nplace 3 A random\n")
    located = [ln for ln in lines if ln.startswith("bad.lqa:")]
    assert len(located) >= 2
    assert located[0].startswith("bad.lqa:2:") and any(ln.startswith("bad.lqa:4:") for ln in located)


def test_keyword_run_into_a_number_is_an_error():
    assert "'mass3' is not a keyword: write a space after 'mass'" in _errors("type A { mass3 }\n")[0]
    assert "'dt1' is not a keyword" in _errors("world { dt1/60 }\n")[0]
