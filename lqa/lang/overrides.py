"""Overrides: ``NAME=VALUE`` from outside a model file, resolved into a new, re-checked Model.

One vocabulary of names serves ``lqa run --set``, the ``grid``/``zip``/``set``
of an experiment file and the ``NAME = V`` events of a run:

- a declared parameter: ``decay`` (``param decay = 0.0075``), re-parsed so the
  value lands wherever the parameter is used;
- ``world.KEY`` for a numeric world key: ``world.brownian``, ``world.damping``,
  ``world.dt``, ``world.seed``, ``world.iterations``, ``world.substeps``;
- ``RULE.rate`` for a named rule: ``disintegration.rate``;
- ``place.TYPE``: the count of that type's ``place`` statement: ``place.S``;
- ``TYPE.PROPERTY`` for a numeric type property: ``S.mass``, ``L.valence``,
  ``K.tether``, ``S.brownian``, ``S.sensor``, ``S.friction``, ``S.elasticity``,
  ``S.size`` (the shape's size).

The result is checked like a model file: an override that breaks mass
conservation is refused with the file's own located error and a hint naming
the override.

>>> from lqa import load_text
>>> m = load_text("param k = 0.5\\ntype A { mass 2 }\\ntype B { mass 2 }\\nplace 4 A random\\ndecay: A -> B @ k\\n")
>>> m2 = apply_overrides(m, {"k": 2, "world.brownian": 3, "place.A": 9})
>>> m2.rules[0].rate, m2.world.brownian, m2.placements[0].count
(2.0, 3.0, 9)
>>> apply_overrides(m, {"decya.rate": 1})
Traceback (most recent call last):
...
lqa.lang.overrides.OverrideError: unknown name 'decya.rate'; did you mean 'decay.rate'?
"""
from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
from dataclasses import dataclass, replace
from fractions import Fraction

from lqa.lang.keys import key_set_as, settable
from lqa.lang.model import Model, Shape
from lqa.lang.source import LqaError, ModelErrors, Source

# Numeric keys that an override may set, and whether they take whole numbers.
# The names --set and events may set: the settable keys of the one key table (lqa.lang.keys).
WORLD_KEYS: dict[str, type] = settable("world")
TYPE_KEYS: dict[str, type] = settable("type")


class OverrideError(LqaError):
    """An override whose name is unknown or whose value is not allowed."""

    def __init__(self, message: str, name: str = "", hint: str | None = None):
        super().__init__(message, None, hint)
        self.name = name

    def __str__(self) -> str:
        return self.message + (f"; {self.hint}" if self.hint else "")


@dataclass(frozen=True)
class Target:
    """What an override name points at: ``kind`` is param, world, rule, place or type."""

    name: str
    kind: str
    owner: str  # the parameter, rule or type name ("" for the world)
    key: str  # world key, type property, "rate" or "count"
    whole: bool  # takes whole numbers only


def valid_names(model: Model) -> list[str]:
    """Every name an override may set in this model, in a stable order.

    >>> from lqa import load_text
    >>> valid_names(load_text("type A\\ntype B\\nplace 1 A random\\nd: A -> B @ 1\\n"))[:3]
    ['world.brownian', 'world.damping', 'world.dt']
    """
    from lqa.engines import ENGINES

    engine = ENGINES.get(model.world.kind)  # only the keys its engine takes
    world_keys = [k for k in WORLD_KEYS if engine is None or k in engine.world_keys]
    type_keys = [k for k in TYPE_KEYS if engine is None or key_set_as(k) in engine.type_keys]
    names = [p.name for p in model.params]
    names += [f"world.{k}" for k in world_keys]
    names += [f"{r.name}.rate" for r in model.rules if not r.name.startswith("rule#")]
    names += [f"place.{t}" for t in dict.fromkeys(p.type for p in model.placements)]
    names += [f"{t.name}.{k}" for t in model.types for k in type_keys]
    return sorted(set(names), key=names.index)


def _unknown(model: Model, name: str) -> OverrideError:
    names = valid_names(model)
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.5)
    if close:
        return OverrideError(f"unknown name '{name}'", name, f"did you mean '{close[0]}'?")
    head = name.split(".")[0]
    related = [n for n in names if n.split(".")[0] == head] or names
    return OverrideError(f"unknown name '{name}'", name, "names here: " + ", ".join(related[:12])
                         + (", ..." if len(related) > 12 else ""))


def resolve(model: Model, name: str) -> Target:
    """The thing ``name`` sets, or an :class:`OverrideError` naming the closest valid name."""
    params = {p.name for p in model.params}
    if name in params:
        return Target(name, "param", name, "value", False)
    head, dot, key = name.partition(".")
    if dot and head == "world" and key in WORLD_KEYS:
        _engine_takes(model, "world_keys", key, name)
        return Target(name, "world", "", key, WORLD_KEYS[key] is int)
    # Unnamed rules answer to their internal names (rule#2.rate) too: a parameter event may need them.
    rules = {r.name for r in model.rules}
    if dot and head in rules and key == "rate":
        return Target(name, "rule", head, "rate", False)
    if dot and head == "place" and key in {p.type for p in model.placements}:
        places = [p for p in model.placements if p.type == key]
        if len(places) > 1:
            lines = ", ".join(str(p.span.line) for p in places)
            raise OverrideError(f"'{name}' is ambiguous: type {key} is placed by {len(places)} 'place' statements "
                                f"(lines {lines})", name, "declare a parameter and use it as the count you mean")
        return Target(name, "place", key, "count", True)
    types = {t.name for t in model.types}
    if dot and head in types and key in TYPE_KEYS:
        _engine_takes(model, "type_keys", key_set_as(key), name)
        return Target(name, "type", head, key, TYPE_KEYS[key] is int)
    raise _unknown(model, name)


def _engine_takes(model: Model, declared: str, key: str, name: str) -> None:
    """A key that the model's engine does not declare (``world_keys``, ``type_keys``) cannot be set either:
    the same refusal as the key written in the model, naming the engines that take it."""
    from lqa.engines import ENGINES, engines_that
    from lqa.lang.check import not_taken

    engine = ENGINES.get(model.world.kind)
    if engine is None or key in getattr(engine, declared):
        return
    takers = engines_that(lambda e: key in getattr(e, declared))
    raise OverrideError(not_taken(f"'{name}'", engine.kind, takers, None).message, name)


def parse_value(text) -> float:
    """A number from the command line or YAML: ``0.01``, ``1e-3``, ``1/60`` (not ``true``).

    >>> parse_value("1/4"), parse_value(3)
    (0.25, 3.0)
    """
    if isinstance(text, bool) or text is None:
        raise ValueError(f"{text!r} is not a number")
    if isinstance(text, (int, float)):
        value = float(text)
    else:
        s = str(text).strip()
        try:
            value = float(Fraction(s)) if "/" in s else float(s)
        except (ValueError, ZeroDivisionError):
            raise ValueError(f"'{text}' is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"'{text}' is not a finite number")
    return value


def parse_assignment(text: str) -> tuple[str, float]:
    """``NAME=VALUE`` as given to ``--set``.

    >>> parse_assignment("world.brownian=10")
    ('world.brownian', 10.0)
    """
    name, eq, value = text.partition("=")
    name = name.strip()
    if not eq or not name:
        raise OverrideError(f"'{text}' is not of the form NAME=VALUE", name)
    try:
        return name, parse_value(value)
    except ValueError as err:
        raise OverrideError(f"{name}: {err}", name) from None


def get_value(model: Model, name: str) -> float:
    """The current value of an override name in a model.

    >>> from lqa import load_text
    >>> get_value(load_text("type A { mass 3 }\\n"), "A.mass")
    3.0
    """
    t = resolve(model, name)
    if t.kind == "param":
        return next(p.value for p in model.params if p.name == name)
    if t.kind == "world":
        return float(getattr(model.world, t.key))
    if t.kind == "rule":
        rate = next(r.rate for r in model.rules if r.name == t.owner)
        return float(rate) if rate is not None else math.nan
    if t.kind == "place":
        return float(next(p.count for p in model.placements if p.type == t.owner))
    ptype = model.type(t.owner)
    if t.key == "size":
        return float(ptype.shape.size)
    if t.key == "brownian":
        return float(ptype.delta(model.world))
    return float(getattr(ptype, t.key))


def _checked_value(t: Target, value) -> float | int:
    try:
        v = parse_value(value)
    except ValueError as err:
        raise OverrideError(f"{t.name}: {err}", t.name) from None
    if t.whole:
        if v != int(v):
            raise OverrideError(f"{t.name} takes a whole number, not {v:g}", t.name)
        return int(v)
    return v


def _set_one(model: Model, t: Target, v) -> Model:
    if t.kind == "world":
        return replace(model, world=replace(model.world, **{t.key: v}))
    if t.kind == "rule":
        return replace(model, rules=tuple(replace(r, rate=float(v)) if r.name == t.owner else r for r in model.rules))
    if t.kind == "place":
        return replace(model, placements=tuple(replace(p, count=int(v)) if p.type == t.owner else p
                                               for p in model.placements))
    types = []
    for pt in model.types:
        if pt.name == t.owner:
            pt = replace(pt, shape=Shape(pt.shape.kind, float(v))) if t.key == "size" else replace(pt, **{t.key: v})
        types.append(pt)
    return replace(model, types=tuple(types))


def apply_overrides(model: Model, overrides: dict, check_result: bool = True) -> Model:
    """A new Model with ``overrides`` (name -> value) applied, and checked.

    Raises :class:`OverrideError` for an unknown name or a bad value, and
    :class:`~lqa.lang.source.ModelErrors` (located in the model file, with a hint
    naming the override) when the result is not a valid model.
    """
    if not overrides:
        return model
    targets = {name: resolve(model, name) for name in overrides}
    values = {name: _checked_value(t, overrides[name]) for name, t in targets.items()}
    params = {n: v for n, v in values.items() if targets[n].kind == "param"}
    out = model
    if params:
        from lqa.lang.parser import parse_partial

        # Parameters are re-parsed, so the new value lands everywhere the file uses the name.
        merged = {p.name: p.value for p in model.params if p.value != p.default}
        merged.update(params)
        out, errors = parse_partial(Source(model.path, model.text), merged)
        if errors:
            raise ModelErrors(Source(model.path, model.text), errors)
        if not model.events:  # a model stripped of its events (to check one of them) stays without
            out = replace(out, events=())
    for name, v in values.items():
        if targets[name].kind != "param":
            out = _set_one(out, targets[name], v)
    if check_result:
        from lqa.lang.check import blame_parameters, check

        errors = check(out)
        if errors:
            shown = ", ".join(f"{n} = {v:g}" for n, v in values.items() if targets[n].kind != "param")
            blame_parameters(out, errors)
            if shown:
                for e in errors:
                    note = f"the overrides {shown} are applied" if "," in shown else f"{shown} is set by an override"
                    e.hint = f"{e.hint}; {note}" if e.hint else note
            raise ModelErrors(Source(model.path, model.text), errors)
    return out


def _is_default(f: dataclasses.Field, value) -> bool:
    if f.default is not dataclasses.MISSING:
        return value == f.default
    if f.default_factory is not dataclasses.MISSING:
        return value == f.default_factory()
    return False


def _canonical(x):
    """Plain data for hashing: dataclasses as dicts without source positions, and without fields at their
    defaults, so a later version that adds a field (at its default) keeps the hashes of unchanged models."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _canonical(getattr(x, f.name)) for f in dataclasses.fields(x)
                if f.name not in ("span", "spans", "path", "text", "param_uses") and not f.name.endswith("_span")
                and not _is_default(f, getattr(x, f.name))}
    if isinstance(x, (tuple, list)):
        return [_canonical(i) for i in x]
    if isinstance(x, float):
        return repr(x)
    return x


def model_hash(model: Model) -> str:
    """A hash of what the model does, not where its text sits: equal for equal models.

    >>> from lqa import load_text
    >>> model_hash(load_text("type A\\n")) == model_hash(load_text("# a comment\\ntype A\\n"))
    True
    """
    data = _canonical(model)
    # Parameters are substituted already; they matter only if an event sets one during the run.
    if not any(e.name in {p.name for p in model.params} for e in model.events):
        data.pop("params", None)
    data = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(data.encode()).hexdigest()
