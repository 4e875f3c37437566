"""Plans: which bodies a rule needs and what becomes of each, and the Program that indexes them.

A plan says, for every reactant body, whether it is kept unchanged, converted
in place into a product (keeping its position and carrying momentum), or
destroyed, and which products are created at the reaction site. The engine
turns plans into contact and rate handlers; plans know nothing of pymunk.

Plans are data: :mod:`lqa.chem.rulekinds` makes one per rule (each kind its own), and
:func:`program` indexes them the way the engines look rules up (by hub kind, by bonded pair, ...).

>>> from lqa import load_text
>>> m = load_text("type K { mass 3 }\\ntype S { mass 1 }\\ntype L { mass 2 }\\nK + 2S -> K + L\\n")
>>> p = transform_for(m.rules[0], {"K": 0, "S": 1, "L": 2})
>>> p.keep, p.convert, p.destroy, p.create
((0,), ((1, 2),), (2,), ())
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import operator

from lqa.lang.model import Region, Rule, complexes


@dataclass(frozen=True)
class Transform:
    """What a reaction does to its reactant bodies (slots, in rule order)."""

    slots: tuple[int, ...]  # the kind of each reactant body; slot 0 is the hub
    keep: tuple[int, ...]  # slots left as they are
    convert: tuple[tuple[int, int], ...]  # (slot, new kind): the body stays and changes type
    destroy: tuple[int, ...]
    create: tuple[int, ...]  # kinds of new bodies made at the reaction site


@dataclass(frozen=True)
class ContactPlan:
    """``K + 2S -> K + L``: a hub body touching all its partners at once."""

    rule: Rule
    index: int
    hub: int
    partners: tuple[tuple[int, int], ...]  # (kind, how many) besides the hub
    transform: Transform
    rate: float | None  # None: fires on contact


@dataclass(frozen=True)
class BondPlan:
    """``X^n + X -> X^(n+1)``: two touching bodies of one kind with free valence bond."""

    rule: Rule
    index: int
    kind: int
    min_ring: int  # smallest ring the bond may close (0: no limit beyond no double bonds)
    rate: float | None
    min_angle: float = 0.0  # degrees: smallest angle a new bond may make with an existing one at either end


@dataclass(frozen=True)
class SpontaneousPlan:
    """``L -> 2S @ k``: each body of a kind undergoes it after an Exp(k) waiting time."""

    rule: Rule
    index: int
    kind: int
    rate: float
    transform: Transform


COMPARE = {">=": operator.ge, "<=": operator.le, "==": operator.eq, "!=": operator.ne,
           ">": operator.gt, "<": operator.lt}


@dataclass(frozen=True)
class BodyGuard:
    """A guard on one reactant body: its bond count (``bonds(A) < 2``) or the number of
    bodies in the chain it belongs to (``chain >= 3``, ``n >= 3`` for ``M^n``).

    >>> BodyGuard(0, "chain", ">=", 3).holds(4), BodyGuard(0, "bonds", "==", 0).holds(1)
    (True, False)
    """

    slot: int
    what: str  # "bonds" or "chain"
    op: str
    value: float

    def holds(self, x: float) -> bool:
        return COMPARE[self.op](x, self.value)


@dataclass(frozen=True)
class GraphPlan:
    """A rule that names bonds (``A + B -> A.B``, ``A.B -> A + B @ k``, ``a7.b3 -> a4.b3``,
    ``A.B + C -> A + B.C``) or chain members and body guards (``M^n + F -> M^n + P where n >= 3``).

    Reactant bodies are slots in rule order. Complexes are the slots joined by
    '.': slot 0 is the hub, the first body of every other complex touches the
    hub, and the other bodies of a complex are bonded to the one before. A body
    ref in ``make`` is a reactant slot, or ``len(slots) + j`` for the j-th
    created product.
    """

    rule: Rule
    index: int
    slots: tuple[int, ...]  # the kind of each reactant body
    complexes: tuple[tuple[int, ...], ...]  # reactant slots grouped by '.'; complexes[0][0] == 0 is the hub
    bonded: tuple[tuple[int, int], ...]  # reactant slot pairs that must be bonded
    transform: Transform
    make: tuple[tuple[int, int, int], ...]  # (ref, ref, kind whose bond spec the new bond takes)
    breaks: tuple[tuple[int, int], ...]  # reactant slot pairs whose bond the rule breaks
    guards: tuple[BodyGuard, ...]
    rate: float | None  # None: at once (on contact, or as soon as a bonded pair exists)
    keep_bonds: bool  # converted bodies keep their other bonds (rules that write '.')

    @property
    def hub(self) -> int:
        return self.slots[0]

    @property
    def on_bond(self) -> bool:
        """One bonded pair and nothing else: it fires on its own, per bond, not on contact."""
        return self.complexes == ((0, 1),)

    @property
    def heads(self) -> tuple[int, ...]:
        """Kinds of the bodies that must touch the hub: the first of every other complex."""
        return tuple(self.slots[c[0]] for c in self.complexes[1:])

    def after_kind(self, slot: int) -> int:
        """The kind a reactant slot has after the reaction (itself if kept or destroyed)."""
        for s, k in self.transform.convert:
            if s == slot:
                return k
        return self.slots[slot]


@dataclass(frozen=True)
class SourcePlan:
    """``0 -> A @ k [in REGION]``: zero-order, k per unit area per second; each firing makes ``create``."""

    rule: Rule
    index: int
    rate: float  # per unit area per second
    create: tuple[int, ...]  # kinds of the bodies one firing makes, each at its own random free spot
    region: Region  # where (the whole arena unless the rule says 'in ...')


@dataclass(frozen=True)
class Program:
    """Every rule's plan, and the indexes the engines look rules up by (made by :func:`program`)."""

    contact: tuple[ContactPlan, ...] = ()
    bonds: tuple[BondPlan, ...] = ()
    spontaneous: tuple[SpontaneousPlan, ...] = ()
    hub_rules: dict[int, tuple[ContactPlan, ...]] = field(default_factory=dict)
    bond_rules: dict[int, BondPlan] = field(default_factory=dict)
    spontaneous_by_kind: dict[int, tuple[SpontaneousPlan, ...]] = field(default_factory=dict)
    sources: tuple[SourcePlan, ...] = ()
    graph: tuple[GraphPlan, ...] = ()  # rules that name bonds, chain members or body guards
    graph_hub_rules: dict[int, tuple[GraphPlan, ...]] = field(default_factory=dict)  # contact graph rules by hub kind
    pair_rules: dict[tuple[int, int], tuple[GraphPlan, ...]] = field(default_factory=dict)  # A.B rules by kind pair

    def plans(self) -> list:
        """Every rule's plan, in rule order."""
        return sorted((*self.contact, *self.bonds, *self.spontaneous, *self.sources, *self.graph),
                      key=lambda p: p.index)

    def rates(self) -> dict[int, float | None]:
        """Rule index -> its rate now (None: a contact rule that fires at once)."""
        return {p.index: p.rate for p in self.plans()}

    def with_rates(self, rates: dict[int, float]) -> "Program":
        """The same Program with new rates for some rules (by rule index): for rate changes during a
        run, without compiling the model again.

        >>> from lqa import load_text
        >>> from lqa.chem.compile import compile_rules
        >>> p = compile_rules(load_text("type A\\ntype B\\nA -> B @ 1\\n")).with_rates({0: 3.0})
        >>> p.spontaneous_by_kind[0][0].rate
        3.0
        """
        return program([replace(p, rate=rates[p.index]) if p.index in rates else p for p in self.plans()])

    @property
    def watched_pairs(self) -> set[tuple[int, int]]:
        """Kind pairs whose contacts some rule needs (both orders): only these get handlers."""
        pairs = set()
        for p in self.contact:
            for kind, _ in p.partners:
                pairs |= {(p.hub, kind), (kind, p.hub)}
        for b in self.bonds:
            pairs.add((b.kind, b.kind))
        for g in self.graph:
            for kind in g.heads:
                pairs |= {(g.hub, kind), (kind, g.hub)}
        return pairs


def positional_transform(rule: Rule, kinds: dict[str, int]) -> Transform:
    """Rules that write bonds match bodies by position (as Kappa does): the k-th reactant body becomes
    the k-th product body; extra reactants are destroyed, extra products created.

    >>> from lqa import load_text
    >>> m = load_text("type a3 { valence 2 }\\ntype a6 { valence 2 }\\ntype a2 { valence 2 }\\na3 + a6 -> a2.a3\\n")
    >>> positional_transform(m.rules[0], {"a3": 0, "a6": 1, "a2": 2}).convert
    ((0, 2), (1, 0))
    """
    slots = [kinds[t.type] for t in rule.reactants for _ in range(t.count)]
    products = [kinds[t.type] for t in rule.products for _ in range(t.count)]
    n = min(len(slots), len(products))
    keep = tuple(i for i in range(n) if slots[i] == products[i])
    convert = tuple((i, products[i]) for i in range(n) if slots[i] != products[i])
    return Transform(tuple(slots), keep, convert, tuple(range(n, len(slots))), tuple(products[n:]))


def _bodies(side) -> tuple[list[int], list[tuple[int, int]]]:
    """Body index of each term's first body, and the bonded body pairs of a side."""
    first, bonds, i = [], [], 0
    for t in side:
        first.append(i)
        i += t.count
    for group in complexes(side):
        for a, b in zip(group, group[1:]):
            bonds.append((first[a], first[b]))
    return first, bonds


def graph_plan(rule: Rule, index: int, kinds: dict[str, int]) -> GraphPlan:
    """The plan of a rule for which :func:`is_graph_rule` holds (a checked model)."""
    tr = positional_transform(rule, kinds) if rule.writes_bonds else transform_for(rule, kinds)
    first, bonded = _bodies(rule.reactants)
    pfirst, pbonds = _bodies(rule.products)
    groups: list[tuple[int, ...]] = []
    for g in complexes(rule.reactants):
        t0 = rule.reactants[g[0]]
        if len(g) == 1:  # '2S' is two complexes of one body each
            groups += [(first[g[0]] + j,) for j in range(t0.count)]
        else:
            groups.append(tuple(first[i] for i in g))
    product_kinds = [kinds[t.type] for t in rule.products for _ in range(t.count)]
    make = tuple((a, b, product_kinds[a]) for a, b in pbonds if (a, b) not in bonded)
    breaks = tuple((a, b) for a, b in bonded if (a, b) not in pbonds)
    guards = []
    var_slot = {v: first[i] for i, t in enumerate(rule.reactants) if t.chain is not None for v, _ in t.chain.terms}
    for g in rule.guards:
        if g.name in ("bonds", "chain"):
            slot = 0 if g.of is None else tr.slots.index(kinds[g.of])
            guards.append(BodyGuard(slot, g.name, g.op, g.value))
        elif g.name in var_slot:
            guards.append(BodyGuard(var_slot[g.name], "chain", g.op, g.value))
    return GraphPlan(rule, index, tr.slots, tuple(groups), tuple(bonded), tr, make, breaks, tuple(guards),
                     rule.rate, rule.writes_bonds)


def transform_for(rule: Rule, kinds: dict[str, int]) -> Transform:
    """Match products to reactants: same kind is kept, the rest convert in order, then destroy or create."""
    slots = [kinds[t.type] for t in rule.reactants for _ in range(t.count)]
    products = [kinds[t.type] for t in rule.products for _ in range(t.count)]
    free = list(range(len(slots)))
    keep, rest = [], []
    for k in products:
        match = next((s for s in free if slots[s] == k), None)
        if match is None:
            rest.append(k)
        else:
            free.remove(match)
            keep.append(match)
    convert = tuple(zip(free, rest))
    destroy = tuple(free[len(rest):])
    create = tuple(rest[len(free):])
    return Transform(tuple(slots), tuple(sorted(keep)), convert, destroy, create)


def bond_limits(guards) -> tuple[int, float]:
    """(smallest ring, smallest angle) that ``ring`` and ``angle`` guards allow a new bond; (0, 0.0)
    without them: any ring but a double bond, any angle. A bonding rule's guards, or a ``rebond``'s.

    >>> from lqa.lang.model import Guard
    >>> bond_limits((Guard("ring", ">=", 4), Guard("angle", ">=", 90)))
    (4, 90)
    >>> bond_limits((Guard("ring", ">", 3),)), bond_limits(())
    ((4, 0.0), (0, 0.0))
    """
    min_ring, min_angle = 0, 0.0
    for g in guards:
        if g.name == "ring":
            min_ring = max(min_ring, int(g.value) + (1 if g.op == ">" else 0))
        elif g.name == "angle":
            min_angle = max(min_angle, g.value)
    return min_ring, min_angle


def program(plans) -> Program:
    """The Program: every rule's plan (in rule order), with the indexes the engines look rules up by."""
    contact = [p for p in plans if isinstance(p, ContactPlan)]
    bonds = [p for p in plans if isinstance(p, BondPlan)]
    spont = [p for p in plans if isinstance(p, SpontaneousPlan)]
    sources = [p for p in plans if isinstance(p, SourcePlan)]
    graph = [p for p in plans if isinstance(p, GraphPlan)]
    hub_rules: dict[int, tuple[ContactPlan, ...]] = {}
    for p in contact:
        hub_rules[p.hub] = hub_rules.get(p.hub, ()) + (p,)
    by_kind: dict[int, tuple[SpontaneousPlan, ...]] = {}
    for s in spont:
        by_kind[s.kind] = by_kind.get(s.kind, ()) + (s,)
    bond_rules = {}
    for b in bonds:
        bond_rules.setdefault(b.kind, b)  # the first bonding rule of a kind governs it
    graph_hubs: dict[int, tuple[GraphPlan, ...]] = {}
    pairs: dict[tuple[int, int], tuple[GraphPlan, ...]] = {}
    for g in graph:
        if g.on_bond:
            key = (min(g.slots), max(g.slots))
            pairs[key] = pairs.get(key, ()) + (g,)
        else:
            graph_hubs[g.hub] = graph_hubs.get(g.hub, ()) + (g,)
    return Program(tuple(contact), tuple(bonds), tuple(spont), hub_rules, bond_rules, by_kind, tuple(sources),
                graph=tuple(graph), graph_hub_rules=graph_hubs, pair_rules=pairs)
