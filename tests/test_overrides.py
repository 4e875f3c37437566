"""Overrides: --set NAME=VALUE for parameters, world keys, rule rates, placements and type properties."""
from __future__ import annotations

import json

import pytest

from lqa import load_text
from lqa.cli import main
from lqa.lang.overrides import OverrideError, apply_overrides, get_value, model_hash, parse_assignment, valid_names
from lqa.lang.source import ModelErrors
from tests.conftest import small_varela

MODEL = small_varela(decay=0.0075, brownian=15, n_s=20)


@pytest.fixture
def model():
    return load_text(MODEL, "v.lqa")


def test_every_kind_of_name_from_the_issue(model):
    m = apply_overrides(model, {"decay": 0.01, "world.brownian": 10, "world.damping": 0.25, "world.dt": 0.02,
                                "place.S": 30, "S.mass": 5, "L.valence": 3, "K.tether": 4})
    assert m.rules[2].rate == 0.01 and m.params[0].value == 0.01 and m.params[0].default == 0.0075
    assert (m.world.brownian, m.world.damping, m.world.dt) == (10, 0.25, 0.02)
    assert m.placements[1].count == 30 and m.type("L").valence == 3 and m.type("K").tether == 4
    assert apply_overrides(model, {"disintegration.rate": 0.06}).rules[2].rate == 0.06
    assert get_value(m, "decay") == 0.01 and get_value(m, "place.S") == 30
    # the original is untouched (Models are immutable)
    assert model.rules[2].rate == 0.0075 and model.world.brownian == 15


def test_unknown_names_suggest_the_closest_valid_one(model):
    for wrong, right in (("decy", "decay"), ("world.brownain", "world.brownian"),
                         ("disintegraton.rate", "disintegration.rate"), ("place.SS", "place.S"),
                         ("S.mas", "S.mass")):
        with pytest.raises(OverrideError) as info:
            apply_overrides(model, {wrong: 1})
        assert f"did you mean '{right}'?" in str(info.value)
    assert "world.brownian" in valid_names(model) and "composition.rate" in valid_names(model)


def test_bad_values_are_refused(model):
    with pytest.raises(OverrideError, match="L.valence takes a whole number, not 2.5"):
        apply_overrides(model, {"L.valence": 2.5})
    with pytest.raises(OverrideError, match="not a number"):
        apply_overrides(model, {"world.brownian": "lots"})
    with pytest.raises(OverrideError, match="not a number"):
        apply_overrides(model, {"world.brownian": True})
    with pytest.raises(OverrideError, match="NAME=VALUE"):
        parse_assignment("world.brownian")
    with pytest.raises(ModelErrors, match="damping is the fraction"):
        apply_overrides(model, {"world.damping": 2})


def test_an_override_that_breaks_mass_conservation_is_refused_like_a_bad_model(model):
    with pytest.raises(ModelErrors) as info:
        apply_overrides(model, {"S.mass": 6})
    out = info.value.render()
    assert "v.lqa:8:1: rule 'composition' does not conserve mass" in out
    assert "S.mass = 6 is set by an override" in out


def test_a_parameter_override_that_breaks_the_model_names_the_parameter():
    m = load_text("param ms = 5\ntype S { mass ms }\ntype L { mass 10 }\nplace 3 S random\n2S -> L\n", "p.lqa")
    with pytest.raises(ModelErrors) as info:
        apply_overrides(m, {"ms": 6})
    assert "ms = 6 is set by an override (the file sets 5 at line 1)" in info.value.render()


def test_the_model_hash_sees_values_not_layout(model):
    assert model_hash(model) == model_hash(load_text("# comment\n" + MODEL, "elsewhere.lqa"))
    assert model_hash(model) != model_hash(apply_overrides(model, {"decay": 0.01}))
    assert model_hash(apply_overrides(model, {"decay": 0.01})) == model_hash(
        apply_overrides(model, {"disintegration.rate": 0.01}))


def test_lqa_run_set_is_repeatable_and_recorded(tmp_path, capsys):
    p = tmp_path / "v.lqa"
    p.write_text(MODEL)
    out = tmp_path / "run"
    assert main(["run", str(p), "--time", "1", "--quiet", "--out", str(out), "--set", "decay=0.5",
                 "--set", "world.brownian=1/2"]) == 0
    info = json.loads((out / "run.json").read_text())
    assert info["overrides"] == {"decay": 0.5, "world.brownian": 0.5} and len(info["key"]) == 32
    assert main(["run", str(p), "--time", "1", "--quiet", "--set", "decy=1"]) == 2
    assert "unknown name 'decy'; did you mean 'decay'?" in capsys.readouterr().err
    assert main(["run", str(p), "--time", "1", "--quiet", "--out", str(out), "--set", "S.mass=6"]) == 1
    assert "does not conserve mass" in capsys.readouterr().err


def test_fields_at_their_defaults_do_not_enter_the_hash():
    # so a later version of lqa that adds a field (at its default) keeps the keys of unchanged runs
    from lqa.lang.model import World
    from lqa.lang.overrides import _canonical

    assert _canonical(World()) == {}
    assert _canonical(World(brownian=3.0)) == {"brownian": "3.0"}
