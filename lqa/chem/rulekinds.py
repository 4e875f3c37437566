"""What kind of rule a rule is: the one place that says so; check, compile and every engine ask it.

Each kind is a class with one interface: ``claims(rule)`` (is this rule mine?),
``check(rule, model)`` (located errors of its own) and a ``name`` that engines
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

from lqa.lang.model import Model, Rule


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


class BondingRule(RuleKind):
    """``L^n + L -> L^(n+1)``: a chain grows by one bond when its end touches a free body."""

    name = "bonding"
    described = "bonding rules (L^n + L -> L^(n+1))"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_bonding


class SpontaneousRule(RuleKind):
    """``A -> B @ k``: one body changes at a rate per time unit, with no partner."""

    name = "spontaneous"
    described = "spontaneous rules (A -> B @ k)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_spontaneous


class SourceRule(RuleKind):
    """``0 -> A @ k``: bodies made from nothing at a rate per time unit."""

    name = "source"
    described = "sources (0 -> A @ k)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return rule.is_source


class ContactRule(RuleKind):
    """``K + 2S -> K + L``: bodies that touch react (at once, or at a rate while they touch)."""

    name = "contact"
    described = "contact rules (K + 2S -> K + L)"

    @staticmethod
    def claims(rule: Rule) -> bool:
        return bool(rule.reactants)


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
