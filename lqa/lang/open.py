"""Open systems: sources, sinks and rules marked ``open``, and what the checker says about them.

A closed model conserves mass rule by rule. An open one says where mass may
come and go: a *source* ``0 -> A @ k`` makes new bodies at k per unit area per
second (in the arena, or ``in disc R at (x, y)`` / ``in box W x H at (x, y)``),
a *sink* ``A -> 0 @ k`` takes each body at k per second, and any other rule
that creates or destroys mass carries the mark ``open``
(``birth: X -> 2X @ 0.5 open``). Every other rule must still conserve mass.

This module holds what is engine-neutral: the checks of the new forms, the
hint that a mass error gives, the list ``lqa check`` prints, and the expected
number of source events in a step.

>>> from lqa import load_text
>>> m = load_text("type X\\ntype Y\\nbirth: X -> 2X @ 0.5 open\\neat: X + Y -> 2Y @ 1\\ndeath: Y -> @ 0.1\\n")
>>> open_rules_summary(m)
'open rules: birth (creates mass 1), death (destroys 1)'
"""
from __future__ import annotations

import math

from lqa.lang.model import Model, Region, Rule, Term, World, arena_region
from lqa.lang.source import LqaError, Span

# What an engine must offer to run a form; each engine class lists what it has in ``features``.
SOURCES, SINKS, OPEN_RULES, REGIONS = "sources", "sinks", "open rules", "regions"


def rule_features(rule: Rule) -> set[str]:
    """The optional engine features a rule needs.

    >>> from lqa.lang.model import Term
    >>> sorted(rule_features(Rule("feed", (), (Term(1, "A"),), rate=1.0)))
    ['sources']
    """
    need = set()
    if rule.is_source:
        need.add(SOURCES)
    elif rule.is_sink:
        need.add(SINKS)
    elif rule.is_open:
        need.add(OPEN_RULES)
    if rule.region is not None:
        need.add(REGIONS)
    return need


def mass_change(rule: Rule, masses: dict[str, float]) -> float:
    """Mass one firing adds (positive) or takes away (negative), for rules without chains.

    >>> mass_change(Rule("b", (Term(1, "X"),), (Term(2, "X"),)), {"X": 1.5})
    1.5
    """
    side = lambda terms: sum(masses.get(t.type, 1.0) * t.count for t in terms)  # noqa: E731
    return side(rule.products) - side(rule.reactants)


def source_region(rule: Rule, world: World) -> Region:
    """Where a source makes its bodies: its ``in`` region, or the whole arena."""
    return rule.region if rule.region is not None else arena_region(world)


def expected_source_events(rule: Rule, world: World, time: float) -> float:
    """Mean number of firings of a source in ``time`` seconds: k times the region's area times the time.

    >>> from lqa import load_text
    >>> m = load_text("world { size 10 x 10 }\\ntype A\\n0 -> A @ 0.02\\n")
    >>> expected_source_events(m.rules[0], m.world, 5.0)
    10.0
    """
    return float(rule.rate) * source_region(rule, world).area * time


def _mass_word(dm: float) -> str:
    return f"creates mass {dm:g}" if dm > 0 else f"destroys {-dm:g}"


def open_rules_summary(model: Model) -> str | None:
    """The line ``lqa check`` prints for a model with open rules, or None for a closed model."""
    masses = {t.name: t.mass for t in model.types}
    parts = []
    for r in model.rules:
        if not r.is_open:
            continue
        dm = mass_change(r, masses)
        what = _mass_word(dm) if dm else "mass unchanged"
        if r.is_source:
            where = f" in {r.region}" if r.region is not None else ""
            what = f"source{where}, {what} per event"
        parts.append(f"{r.display_name} ({what})")
    return "open rules: " + ", ".join(parts) if parts else None


# ---- checks -------------------------------------------------------------
def check_open(model: Model) -> list[LqaError]:
    """Problems with sources, sinks, regions and open marks (mass conservation itself is in lqa.lang.check)."""
    errs: list[LqaError] = []
    names = {t.name for t in model.types}
    for r in model.rules:
        if not r.reactants and not r.products:
            errs.append(LqaError(f"{r.label} has nothing on either side", r.span,
                                 "a source reads '0 -> A @ K', a sink 'A -> 0 @ K'"))
            continue
        if r.is_source:
            if r.rate is None:
                errs.append(LqaError(f"{r.label} is a source and needs a rate: new bodies per unit area per second",
                                     r.span, f"e.g. '{r.text()} @ 0.01'"))
        if r.region is not None:
            errs += _check_region(r, model.world)
            if not (r.is_source or r.is_spontaneous):
                errs.append(LqaError("'in REGION' applies to a source (0 -> A) or a rule with one reactant "
                                     "(A -> ... @ K); a contact rule happens wherever its bodies touch",
                                     r.region.span))
        if r.open and r.reactants and r.products and all(t.type in names for t in (*r.reactants, *r.products)):
            if not any(t.chain is not None for t in (*r.reactants, *r.products)):
                masses = {t.name: t.mass for t in model.types}
                if math.isclose(mass_change(r, masses), 0.0, abs_tol=1e-12):
                    errs.append(LqaError(f"{r.label} is marked open but conserves mass", r.open_span or r.span,
                                         "remove 'open': only rules that create or destroy mass need it"))
    errs += _check_engine_support(model)
    return errs


def _check_region(r: Rule, world: World) -> list[LqaError]:
    reg = r.region
    if (reg.kind == "disc" and reg.radius <= 0) or (reg.kind == "box" and min(reg.size) <= 0):
        return [LqaError(f"a region needs a positive size, not '{reg}'", reg.span)]
    w, h = world.size
    x0, y0, x1, y1 = reg.bounds
    eps = 1e-9
    hint = "a source's rate is per unit area of its region: keep the region inside the arena"
    if x0 < -w / 2 - eps or y0 < -h / 2 - eps or x1 > w / 2 + eps or y1 > h / 2 + eps:
        return [LqaError(f"the region '{reg}' reaches outside the arena, which spans "
                         f"{-w / 2:g}..{w / 2:g} x {-h / 2:g}..{h / 2:g}", reg.span, hint)]
    arena = arena_region(world)
    if arena.kind == "disc":
        cx, cy = reg.center
        far = (math.hypot(cx, cy) + reg.radius if reg.kind == "disc"
               else max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1)))
        if far > arena.radius + eps:
            return [LqaError(f"the region '{reg}' reaches outside the circular arena of radius {arena.radius:g}",
                             reg.span, hint)]
    return []


def engine_features(model: Model) -> frozenset[str]:
    """What the engine that runs this model offers (an engine that cannot be loaded offers nothing)."""
    from lqa.engines import engine_class

    try:
        return frozenset(getattr(engine_class(model), "features", frozenset()))
    except ImportError:
        return frozenset()


def _check_engine_support(model: Model) -> list[LqaError]:
    needed = [(r, rule_features(r)) for r in model.rules]
    if not any(f for _, f in needed):
        return []
    from lqa.engines import engines_that

    have = engine_features(model)
    kind = model.world.kind
    errs = []
    for r, need in needed:
        missing = sorted(need - have)
        if missing:
            span = r.region.span if missing == [REGIONS] and r.region is not None else r.span
            takers = engines_that(lambda e: set(missing) <= e.features)
            errs.append(LqaError(f"the {kind} engine does not support {' or '.join(missing)}, which {r.label} needs",
                                 span, f"the engines that do: {', '.join(takers)}" if takers else None))
    return errs


# ---- the hint of a mass error ------------------------------------------
def _coefficients(rule: Rule, type_name: str) -> dict[str, float]:
    """d(reactant mass - product mass) / d(mass of type), per part ('' constant, or an exponent variable)."""
    out: dict[str, float] = {}
    for sign, terms in ((1, rule.reactants), (-1, rule.products)):
        for t in terms:
            if t.type != type_name:
                continue
            if t.chain is None:
                out[""] = out.get("", 0.0) + sign * t.count
            else:
                const, coefs = t.chain.scale(t.count)
                out[""] = out.get("", 0.0) + sign * const
                for v, c in coefs.items():
                    out[v] = out.get(v, 0.0) + sign * c
    return out


def _imbalance(rule: Rule, masses: dict[str, float]) -> dict[str, float]:
    from lqa.lang.mass import mass_of

    (lc, lv), (rc, rv) = mass_of(rule.reactants, masses), mass_of(rule.products, masses)
    out = {"": lc - rc}
    for v in set(lv) | set(rv):
        out[v] = lv.get(v, 0.0) - rv.get(v, 0.0)
    return out


def _balanced(d: dict[str, float]) -> bool:
    return all(math.isclose(x, 0.0, abs_tol=1e-9) for x in d.values())


def balancing_masses(model: Model, rule: Rule) -> list[tuple[str, float]]:
    """Types whose mass alone could be changed to balance ``rule`` without unbalancing another rule.

    Types with no declared mass (so 1 by default) come first: they are the likely unknowns.

    >>> from lqa.lang.parser import parse
    >>> from lqa.lang.source import Source
    >>> m = parse(Source("m", "type A { mass 3 }\\ntype B\\nA -> 2B @ 1\\n"))
    >>> balancing_masses(m, m.rules[0])
    [('B', 1.5), ('A', 2.0)]
    """
    masses = {t.name: t.mass for t in model.types}
    d = _imbalance(rule, masses)
    found = []
    for name in dict.fromkeys(t.type for t in (*rule.reactants, *rule.products)):
        if name not in masses:
            continue
        c = _coefficients(rule, name)
        # d + c * delta = 0 in every part: one delta must do for all of them.
        deltas = {-d.get(k, 0.0) / v for k, v in c.items() if v}
        if len(deltas) != 1 or any(not v and not math.isclose(d.get(k, 0.0), 0.0, abs_tol=1e-9) for k, v in c.items()):
            continue
        if any(k not in c and not math.isclose(x, 0.0, abs_tol=1e-9) for k, x in d.items()):
            continue
        new = masses[name] + deltas.pop()
        if not new > 1e-12:
            continue
        trial = dict(masses, **{name: new})
        others_ok = all(_balanced(_imbalance(r, trial)) for r in model.rules
                        if r is not rule and not r.is_open and _balanced(_imbalance(r, masses)))
        if others_ok:
            found.append((name, new))
    declared = {t.name: "mass" in t.spans for t in model.types}
    found.sort(key=lambda nm: declared.get(nm[0], True))
    return found


def mass_hint(model: Model, rule: Rule) -> str:
    """What would fix a rule that does not conserve mass: masses that balance it, or the mark 'open'."""
    options = [f"'type {n} {{ mass {m:.6g} }}'" for n, m in balancing_masses(model, rule)[:2]]
    text = rule.text()
    mark = f"'{rule.name}: {text} open'" if not rule.name.startswith("rule#") else f"'{text} open'"
    if rule.is_bonding or any(t.chain is not None for t in (*rule.reactants, *rule.products)):
        mark = ""
    parts = []
    if options:
        parts.append("it balances with " + " or ".join(options))
    if mark:
        parts.append(f"if it is meant to create or destroy mass, mark it open: {mark}")
    return "; ".join(parts) if parts else "make both sides weigh the same"
