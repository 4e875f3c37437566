"""Checks on a parsed model, before anything runs: names, mass, rates, sizes.

``check`` returns every problem it finds, each located in the source, so a
user fixes a file in one go.

>>> from lqa.lang.parser import parse
>>> from lqa.lang.source import Source
>>> m = parse(Source("m.lqa", "type A { mass 2 }\\ntype B { mass 3 }\\nA -> B @ 1\\n"))
>>> [e.message for e in check(m)]
["the rule 'A -> B @ 1' does not conserve mass: the reactants weigh 2 but the products weigh 3"]
"""
from __future__ import annotations

import re

from lqa.chem.rulekinds import kind_of
from lqa.lang.keys import KEYS, RULE_OPTION_WORDS
from lqa.lang.limits import LIMITS, MAX_BODIES, MAX_RULE_COUNT
from lqa.lang.mass import format_mass, mass_of, same_mass
from lqa.lang.model import Model, Rule, complexes
from lqa.lang.source import LqaError, Span
from lqa.lang.suggest import did_you_mean as _did_you_mean
from lqa.lang.suggest import unknown_type as _unknown_type

KNOWN_GUARDS = {"ring": "no bond that would close a ring of fewer bodies",
                "angle": "no bond at an angle (degrees) below this to a bond either body already has",
                "bonds": "the number of bonds a reactant body holds: 'bonds(A) < 2' (bare: the first reactant's)",
                "chain": "the number of bodies in the chain a reactant belongs to: 'chain(A) >= 3' "
                         "(bare: the first reactant's)"}
BODY_GUARDS = ("bonds", "chain")
SHAPES = ("circle", "square", "triangle")


def check(model: Model) -> list[LqaError]:
    """Every problem of a parsed model, in no particular order (callers sort by line).

    The checks every model gets, plus what its engine declares it takes (keys, rule kinds,
    rule options) and the engine's own checks (:meth:`lqa.engines.base.Engine.check_model`).
    """
    from lqa.engines import ENGINES
    from lqa.lang.open import check_open

    kind = model.world.kind
    if kind not in ENGINES:
        return [LqaError(f"unknown world kind '{kind}'; the kinds are {', '.join(ENGINES)}",
                         model.world.spans.get("kind"), _did_you_mean(kind, list(ENGINES)))]
    engine = ENGINES[kind]
    errors: list[LqaError] = []
    errors += _check_engine_takes(model, engine)
    errors += engine.check_model(model)
    errors += _check_types(model)
    errors += _check_rules(model)
    errors += check_open(model)
    limits = _check_limits(model)
    # Placement is tried only on numbers in range: a body of 1e-9 in a big arena is refused, not laid out.
    errors += _check_placements(model, engine, place=not limits and not errors)
    # An item already refused by a specific check above needs no second, generic message.
    flagged = {e.span for e in errors}
    return errors + [e for e in limits if e.span not in flagged]


def world_header(kind: str) -> str:
    """How a model asks for an engine (``world lattice { ... }``), as the engine itself says it."""
    from lqa.engines import ENGINES

    return ENGINES[kind].header()


def _takers(attribute: str, item: str) -> list[str]:
    """The engines whose declared ``attribute`` (world_keys, type_keys, ...) holds ``item``."""
    from lqa.engines import engines_that

    return engines_that(lambda e: item in getattr(e, attribute))


def not_taken(what: str, kind: str, takers: list[str], span: Span | None) -> LqaError:
    """'X is taken by the ... engine(s), not by this one', with a hint naming where it runs."""
    if takers:
        names = " and ".join(f"the {k} engine" for k in takers)
        return LqaError(f"{what} belongs to {names}; the {kind} engine has no use for it", span,
                        f"remove it, or run the model with '{world_header(takers[0])}'")
    return LqaError(f"{what} is taken by no engine", span, "remove it")


def _check_engine_takes(model: Model, engine) -> list[LqaError]:
    """World and type keys, rule kinds and rule options that the model's engine does not declare."""
    errs: list[LqaError] = []
    kind = engine.kind
    for key, span in model.world.spans.items():
        if key != "kind" and key not in engine.world_keys:
            errs.append(not_taken(f"the world key '{key}'", kind, _takers("world_keys", key), span))
    for t in model.types:
        for key, span in t.spans.items():
            if not key.endswith("_names") and key not in engine.type_keys:
                errs.append(not_taken(f"the type key '{key}'", kind, _takers("type_keys", key), span))
        if "shape" in t.spans and "shape" in engine.type_keys and t.shape.kind not in engine.shapes:
            from lqa.engines import engines_that

            takers = engines_that(lambda e: t.shape.kind in e.shapes and "shape" in e.type_keys)
            errs.append(not_taken(f"the shape '{t.shape.kind}'", kind, takers, t.spans["shape"]))
    if model.obstacles and "obstacles" not in engine.features:
        takers = _takers("features", "obstacles")
        errs += [not_taken("an obstacle", kind, takers, ob.span) for ob in model.obstacles]
    elif "3d obstacles" not in engine.features:  # a sphere or a plane is an obstacle of 3D space
        takers = _takers("features", "3d obstacles")
        errs += [not_taken(f"the 3D obstacle '{ob.kind}'", kind, takers, ob.span) for ob in model.obstacles if ob.solid]
    for r in model.rules:
        if not r.reactants and not r.products:  # '0 -> 0': an error of its own, and of no kind
            continue
        rk = kind_of(r)
        if rk.name not in engine.rule_kinds:
            takers = _takers("rule_kinds", rk.name)
            errs.append(LqaError(f"{r.label} is one of the {rk.described}, which the {kind} engine does not fire",
                                 r.span, f"the engines that fire them: {', '.join(takers)}" if takers else None))
        for key, span in r.option_spans.items():
            if key not in engine.rule_options:
                word = RULE_OPTION_WORDS.get(key, key)
                errs.append(not_taken(f"the rule option '{word}'", kind, _takers("rule_options", key), span))
    return errs


def _check_limits(model: Model) -> list[LqaError]:
    """Every number against its range in :data:`lqa.lang.limits.LIMITS`, located at its item."""
    errs: list[LqaError] = []

    def need(key: str, value: float, span, what: str) -> None:
        problem = LIMITS[key].problem(value)
        if problem is not None:
            errs.append(LqaError(f"{what} {problem}", span))

    w = model.world
    ws = w.spans.get
    for side, value in zip(("width", "height"), w.size):
        need("size", value, ws("size"), f"the arena's {side}")
    for k in KEYS:  # the one key table says which keys are numbers, and their ranges
        if k.owner == "world" and k.limit and k.value in ("number", "whole number"):
            need(k.limit, getattr(w, k.name), ws(k.name), k.name)
    for g in w.gravity:
        need("gravity", g, ws("gravity"), "gravity")
    if len(w.gravity) == 3 and w.dims != 3:
        errs.append(LqaError("'gravity GX GY GZ' is a 3D world's ('world spheres { dims 3 }'); "
                             "a 2D world's gravity is 'gravity GX GY'", ws("gravity")))
    for t in model.types:
        ts = lambda key: t.spans.get(key, t.span)  # noqa: E731
        need("shape", t.shape.size, ts("shape"), f"the size of the {t.shape.kind} of type {t.name}")
        for k in KEYS:
            if k.owner == "type" and k.limit and k.value in ("number", "whole number"):
                value = getattr(t, k.name)
                if value is not None:  # a type's own brownian is None until it sets one
                    need(k.limit, value, ts(k.name), f"{k.name} of type {t.name}")
        if t.angle is not None and t.angle.stiffness > 0:  # 0 or less has its own message
            need("angle_stiffness", t.angle.stiffness, ts("angle"), f"the angle stiffness of type {t.name}")
        b = t.bond
        if b.kind == "spring":
            need("bond_frequency", b.frequency, ts("bond"), f"the bond frequency of type {t.name}")
            need("bond_damping", b.damping_ratio, ts("bond"), f"the bond damping ratio of type {t.name}")
        elif b.kind == "slide":
            need("bond_length", b.min, ts("bond"), f"the bond MIN of type {t.name}")
            need("bond_length", b.max, ts("bond"), f"the bond MAX of type {t.name}")
    total = 0
    for p in model.placements:
        need("count", p.count, p.span, "a placement's count")
        if p.within is not None:
            need("within", p.within, p.span, "the radius of 'random within'")
        total += max(p.count, 0)
        if total > MAX_BODIES and 0 <= p.count <= MAX_BODIES:
            errs.append(LqaError(f"the placements add up to {total} bodies; a model holds at most {MAX_BODIES}",
                                 p.span))
            total = -10**30  # said once
    for r in model.rules:
        for t in (*r.reactants, *r.products):
            if t.count > MAX_RULE_COUNT:  # counts below 1 have their own message
                need("rule_count", t.count, t.span, "a count in a rule")
            if t.chain is not None:
                coefs = [t.chain.const] + [c for _, c in t.chain.terms]
                if any(abs(c) > MAX_RULE_COUNT for c in coefs):
                    errs.append(LqaError(f"the numbers in a chain's exponent must lie within ±{MAX_RULE_COUNT}",
                                         t.span))
        if r.rate is not None and r.rate > 0:
            need("rate", r.rate, r.rate_span, "a rate")
        if r.within is not None:
            need("reaction_radius", r.within, r.option_spans.get("within"), "the reaction radius of 'within'")
        for g in r.guards:
            if g.name in ("ring", "angle"):
                need(g.name, g.value, g.span, f"the {g.name} guard's value")
        # A neighbourhood of radius R is (2R + 1)^2 cells, looked at for every cell: bounded before any
        # engine lays out its offsets. Rebonding matches pairs exactly, exponential in the cells it sees.
        hoods = [("radius", n, "the radius of a neighbourhood") for n in (r.near, *r.put) if n is not None]
        hoods += [("rebond_radius", n, "the radius of 'rebond'") for n in (r.rebond,) if n is not None]
        hoods += [("radius", n, "the radius of rebond's pairs") for n in (r.rebond_pairs,) if n is not None]
        for key, n, what in hoods:
            if n.kind != "anywhere" and n.radius >= 1:  # below 1 has its own message
                need(key, n.radius, n.span, what)
    return errs


def _inside(inner: Span, outer: Span) -> bool:
    start, end = (inner.line, inner.column), (inner.end_line or inner.line, inner.end_column or inner.column)
    return (outer.line, outer.column) <= start and end <= (outer.end_line or outer.line, outer.end_column or 10**9)


def blame_parameters(model: Model, errors: list[LqaError]) -> list[LqaError]:
    """Add to each error caused by a parameter's value a hint with the parameter's line.

    An error is a parameter's when the parameter is used inside the error's span,
    or, for a rule, in the mass of one of its types (mass conservation). The
    errors are changed in place and returned.
    """
    if not model.param_uses:
        return errors
    from lqa.lang.parser import param_hint

    params = {p.name: p for p in model.params}
    rules = {r.span: r for r in model.rules}
    for e in errors:
        if e.span is None:
            continue
        places = [e.span]
        rule = rules.get(e.span)
        if rule is not None:
            for term in (*rule.reactants, *rule.products):
                if term.type in {t.name for t in model.types}:
                    t = model.type(term.type)
                    places.append(t.spans.get("mass", Span(0, 0)))
        names = [n for n, use in model.param_uses if any(_inside(use, sp) for sp in places if sp.line)]
        hints = [param_hint(params[n]) for n in dict.fromkeys(names) if n in params]
        if hints and not (e.hint and all(h in e.hint for h in hints)):
            e.hint = "; ".join(([e.hint] if e.hint else []) + [h for h in hints if not (e.hint and h in e.hint)])
    return errors


_COLOR = re.compile(r"^#([0-9a-fA-F]{6}|[0-9a-fA-F]{3})$")


def _check_types(model: Model) -> list[LqaError]:
    errs: list[LqaError] = []
    seen: dict[str, Span] = {}
    for t in model.types:
        sp = lambda key: t.spans.get(key, t.span)  # noqa: E731
        if t.name in seen:
            errs.append(LqaError(f"type '{t.name}' is declared twice", t.span, f"the first is at line {seen[t.name].line}"))
        seen.setdefault(t.name, t.span)
        if t.shape.size <= 0:
            errs.append(LqaError(f"the {t.shape.kind} of type {t.name} must have a positive size", sp("shape")))
        if t.mass <= 0:
            errs.append(LqaError(f"the mass of type {t.name} must be positive, not {t.mass:g}", sp("mass")))
        if t.valence < 0:
            errs.append(LqaError("a valence cannot be negative", sp("valence")))
        for key in ("tether", "sensor", "friction", "brownian"):
            value = getattr(t, key)
            if value is not None and value < 0:
                errs.append(LqaError(f"{key} of type {t.name} cannot be negative", sp(key)))
        if t.sensor and t.sensor <= t.shape.inradius:
            errs.append(LqaError(f"a sensor of radius {t.sensor:g} lies inside the body of {t.name}: "
                                 f"it must reach beyond the shape (at least {t.shape.inradius:.3g})", sp("sensor")))
        if not 0 <= t.elasticity <= 1:
            errs.append(LqaError("elasticity must lie between 0 and 1", sp("elasticity")))
        b = t.bond
        if b.kind == "spring" and (b.frequency <= 0 or b.damping_ratio < 0):
            errs.append(LqaError("a bond spring needs a positive frequency (Hz) and a damping ratio of 0 or more", sp("bond")))
        if b.kind == "slide" and not 0 <= b.min <= b.max:
            errs.append(LqaError("a sliding bond needs 0 <= MIN <= MAX", sp("bond")))
        a = t.angle
        if a is not None and (a.stiffness <= 0 or not 0 <= a.degrees <= 180):
            errs.append(LqaError("angle stiffness needs a positive stiffness K and an angle between 0 and 180 degrees",
                                 sp("angle")))
        elif a is not None and t.valence < 2:
            errs.append(LqaError(f"angle stiffness acts between two bonds of a body, but type {t.name} has "
                                 f"valence {t.valence}", sp("angle"), "give it 'valence 2' or more"))
        if t.color is not None and not _COLOR.match(t.color):
            errs.append(LqaError(f"colour '{t.color}' is not of the form \"#rrggbb\"", sp("color")))
    names = {t.name for t in model.types}
    for t in model.types:
        for name, span in zip(t.passes, t.spans.get("passes_names", ())):
            if name not in names:
                errs.append(_unknown_type(model, name, span))
    return errs


def _check_placements(model: Model, engine=None, place: bool = True) -> list[LqaError]:
    errs: list[LqaError] = []
    names = {t.name for t in model.types}
    w, h = model.world.size
    for p in model.placements:
        if p.type not in names:
            errs.append(_unknown_type(model, p.type, p.type_span))
            continue
        if p.count < 0:
            errs.append(LqaError("a placement needs a count of 0 or more", p.span))
        if p.at is not None and not (abs(p.at[0]) < w / 2 and abs(p.at[1]) < h / 2):
            errs.append(LqaError(f"({p.at[0]:g}, {p.at[1]:g}) is outside the arena, which spans "
                                 f"{-w / 2:g}..{w / 2:g} x {-h / 2:g}..{h / 2:g}", p.span))
        if p.within is not None and p.within <= 0:
            errs.append(LqaError("'random within R' needs a positive radius", p.span))
    if place and not errs and engine is not None:
        problem = engine.placement_problem(model)  # can the engine lay these bodies out?
        if problem is not None:
            errs.append(problem)
    return errs


def _check_reaction_options(r: Rule) -> list[LqaError]:
    """``within R`` needs a rule of two bodies that meet; ``mass-action`` a rate and the form
    ``A + B -> ...`` or its reverse ``C -> A + B`` (the engines that take them say what they mean)."""
    errs: list[LqaError] = []
    if r.within is not None and (r.n_reactant_bodies != 2 or r.is_pair_rule):
        errs.append(LqaError(f"'within {r.within:g}' is the reaction radius of a rule of two bodies that meet "
                             f"('A + B -> ...'); {r.label} has {'a bonded pair' if r.is_pair_rule else ''}"
                             f"{'' if r.is_pair_rule else f'{r.n_reactant_bodies} reactant bodies'}",
                             r.option_spans.get("within"), "remove 'within ...'"))
    if r.mass_action:
        span = r.option_spans.get("mass-action")
        if r.rate is None:
            errs.append(LqaError(f"{r.label} is marked mass-action but has no rate: 'mass-action' says what its "
                                 "'@ k' means", span, f"write '{r.text().replace(' mass-action', '')} @ k mass-action'"))
        if r.mass_action_form is None:
            errs.append(LqaError(
                f"a mass-action constant is for a rule of two bodies, 'A + B -> ...' (dC/dt = k[A][B]) or "
                f"'2A -> ...' (dC/dt = k[A]²/2), or its reverse 'C -> A + B'; {r.label} is neither", span,
                "drop 'mass-action': '@ k' is then per contact (or per body) per second"))
    return errs


def _check_rules(model: Model) -> list[LqaError]:
    errs: list[LqaError] = []
    types = {t.name: t for t in model.types}
    masses = {n: t.mass for n, t in types.items()}
    names: dict[str, Span] = {}
    bonding: dict[str, Span] = {}
    for r in model.rules:
        if r.is_bonding:
            kind = r.products[0].type
            if kind in bonding:
                errs.append(LqaError(f"type {kind} already has a bonding rule; one per type", r.span,
                                     f"the first is at line {bonding[kind].line}"))
            bonding.setdefault(kind, r.span)
        if r.name in names and not r.name.startswith("rule#"):
            errs.append(LqaError(f"two rules are named '{r.name}'", r.span, f"the first is at line {names[r.name].line}"))
        names.setdefault(r.name, r.span)
        unknown = False
        for t in (*r.reactants, *r.products):
            if t.type not in types:
                errs.append(_unknown_type(model, t.type, t.type_span))
                unknown = True
            if t.count < 1:
                errs.append(LqaError("a count in a rule must be at least 1", t.span))
        if r.rate is not None and not r.rate > 0:
            errs.append(LqaError(f"a rate is in events per second and must be positive, not {r.rate:g}", r.rate_span))
        errs += _check_reaction_options(r)
        if r.reactants or r.products:  # the checks of its own kind (lqa.chem.rulekinds)
            errs += kind_of(r).check(r, model)
        errs += _check_chains(r, types)
        errs += _check_bond_notation(r, types)
        if not unknown and not r.is_open:  # open rules (lqa.lang.open) may create or destroy mass
            left, right = mass_of(r.reactants, masses), mass_of(r.products, masses)
            if not same_mass(left, right):
                from lqa.lang.open import mass_hint

                sym = " for every n" if left[1] or right[1] else ""
                errs.append(LqaError(f"{r.label} does not conserve mass{sym}: the reactants weigh "
                                     f"{format_mass(*left)} but the products weigh {format_mass(*right)}", r.span,
                                     mass_hint(model, r)))
    return errs


def _check_chains(r: Rule, types: dict) -> list[LqaError]:
    """Chains (X^n) may appear only in a bonding rule, on types that can bond."""
    errs: list[LqaError] = []
    has_chain = any(t.chain is not None for t in (*r.reactants, *r.products))
    if has_chain and not r.is_bonding:
        errs += _check_chain_members(r)
    if r.is_bonding:
        exps = [t.chain for t in (*r.reactants, *r.products) if t.chain is not None]
        if any(e.is_constant for e in exps):
            first = next(t for t in (*r.reactants, *r.products) if t.chain is not None and t.chain.is_constant)
            errs.append(LqaError("a chain of fixed length (X^2) is not supported: a bonding rule joins chains of "
                                 "any length, written X^n + X -> X^(n+1)", first.span))
        name = r.products[0].type
        t = types.get(name)
        if t is not None and t.valence < 1:
            errs.append(LqaError(f"{r.label} bonds {name}, but type {name} has no valence",
                                 r.span, f"give it one: 'type {name} {{ valence 2 }}'"))
    variables = sorted({v for t in r.reactants if t.chain is not None for v, _ in t.chain.terms})
    for g in r.guards:
        if g.name in BODY_GUARDS or (g.name in variables and g.of is None) or g.of is not None:
            errs += _check_body_guard(r, g, variables)
        elif g.name not in KNOWN_GUARDS:
            known = [*KNOWN_GUARDS, *variables]
            errs.append(LqaError(f"unknown guard '{g.name}'", g.span,
                                 _did_you_mean(g.name, known) or "known guards: " + ", ".join(known)))
        elif not r.is_bonding:
            errs.append(LqaError(f"the guard '{g.name}' applies only to a bonding rule (X^n + X -> X^(n+1))", g.span))
        elif g.name == "ring" and (g.op not in (">=", ">") or g.value != int(g.value) or g.value < 0):
            errs.append(LqaError("a ring guard reads 'ring >= N' (or 'ring > N') with a whole number N", g.span))
        elif g.name == "angle" and (g.op != ">=" or not 0 <= g.value <= 180):
            errs.append(LqaError("an angle guard reads 'angle >= DEGREES' with 0 <= DEGREES <= 180", g.span))
    return errs


def _whole(g) -> bool:
    return g.value == int(g.value) and g.value >= 0


def _check_body_guard(r: Rule, g, variables: list[str]) -> list[LqaError]:
    """``bonds(A) < 2``, ``chain >= 3``, ``n >= 3`` (for a reactant ``M^n``): guards on reactant bodies."""
    if g.of is not None and g.name not in BODY_GUARDS:
        return [LqaError(f"unknown guard '{g.name}({g.of})'", g.span,
                         _did_you_mean(g.name, BODY_GUARDS) or "guards on a type: bonds(A), chain(A)")]
    if r.is_bonding:
        return [LqaError(f"the guard '{g.subject}' is not supported on the bonding rule X^n + X -> X^(n+1); "
                         "it applies to contact rules (M^n + F -> M^n + P, A + B -> A.B)", g.span,
                         "the bonding rule takes 'ring' and 'angle' guards")]
    if r.is_spontaneous:
        return [LqaError(f"the guard '{g.subject}' applies to contact rules, not to a spontaneous rule", g.span)]
    if r.is_pair_rule:
        return [LqaError(f"the guard '{g.subject}' is not supported on a bonded-pair rule (A.B -> ...)", g.span,
                         "guard the rule that makes the bond instead")]
    if g.of is not None and g.of not in {t.type for t in r.reactants}:
        return [LqaError(f"'{g.subject}' names type {g.of}, which is not a reactant of {r.label}", g.of_span,
                         "reactants: " + ", ".join(dict.fromkeys(t.type for t in r.reactants)))]
    if not _whole(g):
        return [LqaError(f"'{g.subject}' counts bodies or bonds: compare it with a whole number, not {g.value:g}",
                         g.span)]
    return []


def _check_chain_members(r: Rule) -> list[LqaError]:
    """A chain in a contact rule is one reactant body that belongs to a chain: ``M^n + F -> M^n + P``."""
    errs: list[LqaError] = []
    left = [t for t in r.reactants if t.chain is not None]
    right = [t for t in r.products if t.chain is not None]
    form = "a chain in a contact rule is a reactant that belongs to a chain of n bodies, kept as it is: " \
           "M^n + F -> M^n + P"
    for t in (*left, *right):
        c = t.chain
        if not (c.const == 0 and len(c.terms) == 1 and c.terms[0][1] == 1):
            errs.append(LqaError(f"'{t}' is not supported here: {form}", t.span,
                                 "write the exponent as one variable, e.g. M^n"))
        elif t.count != 1:
            errs.append(LqaError(f"'{t}': one chain member per term; {form}", t.span))
        elif r.writes_bonds:
            errs.append(LqaError("a chain (X^n) and bonds (A.B) in one rule are not supported", t.span))
    if errs:
        return errs
    key = lambda t: (t.type, t.chain.terms[0][0])  # noqa: E731
    if sorted(map(key, left)) != sorted(map(key, right)) or r.n_reactant_bodies < 2:
        errs.append(LqaError("a chain (X^n) may appear only in a bonding rule of the form X^n + X -> X^(n+1), "
                             "or kept on both sides of a contact rule (M^n + F -> M^n + P)", (left or right)[0].span,
                             "a chain member reacts on contact with another body, "
                             "e.g. M^n + F -> M^n + P where n >= 3"))
    elif len({key(t)[1] for t in left}) != len(left):
        errs.append(LqaError("each chain in a rule needs its own variable (M^n + M^m)", left[-1].span))
    return errs


def _check_bond_notation(r: Rule, types: dict) -> list[LqaError]:
    """'A.B' joins two bonded bodies: pairs only, one body per term, types that can bond."""
    if not r.writes_bonds:
        return []
    errs: list[LqaError] = []
    for side in (r.reactants, r.products):
        for group in complexes(side):
            if len(group) > 2:
                t = side[group[2]]
                errs.append(LqaError("a bonded complex joins two bodies (A.B); longer ones are not supported",
                                     t.span, "write the pairs that react, e.g. A.B + C"))
            if len(group) > 1:
                for i in group:
                    t = side[i]
                    if t.count != 1:
                        errs.append(LqaError(f"'{t}' in a bonded pair: a count cannot be bonded; "
                                             f"write each bonded body once ({t.type}.X + {t.type}.X)", t.span))
    if r.n_reactant_bodies == 1:
        errs.append(LqaError(f"{r.label} makes a bond from one reactant body; bonds form between bodies that "
                             "touch (A + B -> A.B) or exist (A.B -> C.D)", r.span))
    for i in {j for g in complexes(r.products) if len(g) > 1 for j in g}:
        t = r.products[i]
        pt = types.get(t.type)
        if pt is not None and pt.valence < 1:
            errs.append(LqaError(f"{r.label} bonds {t.type}, but type {t.type} has no valence", t.span,
                                 f"give it one: 'type {t.type} {{ valence 1 }}'"))
    return errs


