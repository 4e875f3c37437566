"""Rules to plans: which bodies a rule needs, and what becomes of each.

A plan says, for every reactant body, whether it is kept unchanged, converted
in place into a product (keeping its position and carrying momentum), or
destroyed, and which products are created at the reaction site. The engine
turns plans into contact and rate handlers; plans know nothing of pymunk.

>>> from lqa import load_text
>>> m = load_text("type K { mass 3 }\\ntype S { mass 1 }\\ntype L { mass 2 }\\nK + 2S -> K + L\\n")
>>> p = compile_rules(m).contact[0].transform
>>> p.keep, p.convert, p.destroy, p.create
((0,), ((1, 2),), (2,), ())
"""
from __future__ import annotations

from dataclasses import dataclass, field

from lqa.model import Model, Region, Rule, arena_region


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


@dataclass(frozen=True)
class SourcePlan:
    """``0 -> A @ k [in REGION]``: zero-order, k per unit area per second; each firing makes ``create``."""

    rule: Rule
    index: int
    rate: float  # per unit area per second
    create: tuple[int, ...]  # kinds of the bodies one firing makes, each at its own random free spot
    region: Region  # where (the whole arena unless the rule says 'in ...')


@dataclass(frozen=True)
class Plan:
    contact: tuple[ContactPlan, ...] = ()
    bonds: tuple[BondPlan, ...] = ()
    spontaneous: tuple[SpontaneousPlan, ...] = ()
    hub_rules: dict[int, tuple[ContactPlan, ...]] = field(default_factory=dict)
    bond_rules: dict[int, BondPlan] = field(default_factory=dict)
    spontaneous_by_kind: dict[int, tuple[SpontaneousPlan, ...]] = field(default_factory=dict)
    sources: tuple[SourcePlan, ...] = ()

    @property
    def watched_pairs(self) -> set[tuple[int, int]]:
        """Kind pairs whose contacts some rule needs (both orders): only these get handlers."""
        pairs = set()
        for p in self.contact:
            for kind, _ in p.partners:
                pairs |= {(p.hub, kind), (kind, p.hub)}
        for b in self.bonds:
            pairs.add((b.kind, b.kind))
        return pairs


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


def compile_rules(model: Model) -> Plan:
    """Plans for every rule of a checked model."""
    kinds = {t.name: i for i, t in enumerate(model.types)}
    contact, bonds, spont, sources = [], [], [], []
    for i, r in enumerate(model.rules):
        if r.is_bonding:
            min_ring, min_angle = 0, 0.0
            for g in r.guards:
                if g.name == "ring":
                    min_ring = max(min_ring, int(g.value) + (1 if g.op == ">" else 0))
                elif g.name == "angle":
                    min_angle = max(min_angle, g.value)
            bonds.append(BondPlan(r, i, kinds[r.products[0].type], min_ring, r.rate, min_angle))
        elif r.is_spontaneous:
            spont.append(SpontaneousPlan(r, i, kinds[r.reactants[0].type], float(r.rate), transform_for(r, kinds)))
        elif r.is_source:
            create = tuple(kinds[t.type] for t in r.products for _ in range(t.count))
            sources.append(SourcePlan(r, i, float(r.rate), create, r.region or arena_region(model.world)))
        else:
            tr = transform_for(r, kinds)
            need: dict[int, int] = {}
            for k in tr.slots[1:]:
                need[k] = need.get(k, 0) + 1
            contact.append(ContactPlan(r, i, tr.slots[0], tuple(need.items()), tr, r.rate))
    hub_rules: dict[int, tuple[ContactPlan, ...]] = {}
    for p in contact:
        hub_rules[p.hub] = hub_rules.get(p.hub, ()) + (p,)
    by_kind: dict[int, tuple[SpontaneousPlan, ...]] = {}
    for s in spont:
        by_kind[s.kind] = by_kind.get(s.kind, ()) + (s,)
    bond_rules = {}
    for b in bonds:
        bond_rules.setdefault(b.kind, b)  # the first bonding rule of a kind governs it
    return Plan(tuple(contact), tuple(bonds), tuple(spont), hub_rules, bond_rules, by_kind, tuple(sources))
