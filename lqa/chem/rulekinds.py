"""What kind of rule a rule is: the one place that says so; check, compile and every engine ask it.

Each kind is a class with one interface: ``claims(rule)`` (is this rule mine?),
``check(rule, model)`` (located errors of its own), ``compile(rule, index,
kinds, model)`` (its plan, :mod:`lqa.chem.plans`) and a ``name`` that engines
list in their ``rule_kinds``. :func:`kind_of` tries the kinds in order; the first
that claims a rule owns it, so the order goes from the most specific form to
the most general.

>>> from lqa import load_text
>>> m = load_text("type S\\ntype K\\ntype L { mass 2; valence 2 }\\nK + 2S -> K + L\\n"
...               "L^n + L -> L^(n+1)\\nL -> 2S @ 0.1\\n0 -> S @ 1\\nK + S -> K + S where bonds < 1\\n")
>>> [kind_of(r).name for r in m.rules]
['contact', 'bonding', 'spontaneous', 'source', 'graph']
"""
from __future__ import annotations

from typing import ClassVar

from lqa.chem.plans import (BondPlan, ContactPlan, SourcePlan, SpontaneousPlan, bond_limits, graph_plan,
                             transform_for)
from lqa.lang.model import Model, Rule, arena_region
from lqa.lang.source import LqaError


def _exponent_vars(rule: Rule) -> set[str]:
    return {v for t in (*rule.reactants, *rule.products) if t.chain is not None for v, _ in t.chain.terms}


class RuleKind:
    """A kind of rule: what it claims, and a line for messages."""

    name: ClassVar[str] = ""
    described: ClassVar[str] = ""  # for messages: "rules that name bonds (A.B), chain members or body guards"

    @staticmethod
    def claims(rule: Rule) -> bool:
        raise NotImplementedError

    @staticmethod
    def check(rule: Rule, model: Model) -> list:
        """Errors of this kind of rule beyond what every rule is checked for."""
        return []

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        """The plan of a checked rule of this kind (``kinds``: type name -> index)."""
        raise NotImplementedError


class GraphRule(RuleKind):
    """Rules that need the bond graph beyond the classic bonding rule: '.', chain members, body guards."""

    name = "graph"
    described = "rules that name bonds (A.B), chain members (L^n) or body guards (where bonds < 1)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        if rule.is_bonding or not rule.reactants:
            return False
        return (rule.writes_bonds or any(t.chain is not None for t in rule.reactants)
                or any(g.name in ("bonds", "chain") or g.of is not None for g in rule.guards)
                or any(g.name in _exponent_vars(rule) for g in rule.guards))

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        return graph_plan(rule, index, kinds)


class BondingRule(RuleKind):
    """``L^n + L -> L^(n+1)``: a chain grows by one bond when its end touches a free body."""

    name = "bonding"
    described = "bonding rules (L^n + L -> L^(n+1))"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_bonding

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        min_ring, min_angle = bond_limits(rule.guards)
        return BondPlan(rule, index, kinds[rule.products[0].type], min_ring, rule.rate, min_angle)


class SpontaneousRule(RuleKind):
    """``A -> B @ k``: one body changes at a rate per time unit, with no partner."""

    name = "spontaneous"
    described = "spontaneous rules (A -> B @ k)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_spontaneous

    @staticmethod
    def check(rule: Rule, model: Model) -> list:
        if rule.rate is None:
            return [LqaError(f"{rule.label} is spontaneous (one reactant, no '+') and needs a rate", rule.span,
                             f"add '@ RATE' in events per second, e.g. '{rule.text()} @ 0.1'")]
        return []

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        return SpontaneousPlan(rule, index, kinds[rule.reactants[0].type], float(rule.rate), transform_for(rule, kinds))


class SourceRule(RuleKind):
    """``0 -> A @ k``: bodies made from nothing at a rate per time unit."""

    name = "source"
    described = "sources (0 -> A @ k)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_source

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        create = tuple(kinds[t.type] for t in rule.products for _ in range(t.count))
        return SourcePlan(rule, index, float(rule.rate), create, rule.region or arena_region(model.world))


class ContactRule(RuleKind):
    """``K + 2S -> K + L``: bodies that touch react (at once, or at a rate while they touch)."""

    name = "contact"
    described = "contact rules (K + 2S -> K + L)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return bool(rule.reactants)

    @staticmethod
    def compile(rule: Rule, index: int, kinds: dict[str, int], model: Model):
        tr = transform_for(rule, kinds)
        need: dict[int, int] = {}
        for k in tr.slots[1:]:
            need[k] = need.get(k, 0) + 1
        return ContactPlan(rule, index, tr.slots[0], tuple(need.items()), tr, rule.rate)


RULE_KINDS: tuple[type[RuleKind], ...] = (GraphRule, BondingRule, SpontaneousRule, SourceRule, ContactRule)


def kind_of(rule: Rule) -> type[RuleKind]:
    """The kind that owns a rule: the first in :data:`RULE_KINDS` that claims it."""
    for kind in RULE_KINDS:
        if kind.claims(rule):
            return kind
    raise ValueError(f"{rule.label} is of no known kind")


def rule_kind(name: str) -> type[RuleKind]:
    """A kind by its name."""
    return next(k for k in RULE_KINDS if k.name == name)
