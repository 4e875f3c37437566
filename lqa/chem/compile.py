"""Rules to the Program: each rule's kind makes its plan, and the plans are indexed once.

A plan says, for every reactant body, whether it is kept unchanged, converted
in place into a product (keeping its position and carrying momentum), or
destroyed, and which products are created at the reaction site. The engines
turn plans into contact and rate handlers; plans know nothing of pymunk. A rate
change during a run is ``plan.with_rates({index: rate})``, not a new compile.

>>> from lqa import load_text
>>> m = load_text("type K { mass 3 }\\ntype S { mass 1 }\\ntype L { mass 2 }\\nK + 2S -> K + L\\n")
>>> p = compile_rules(m).contact[0].transform
>>> p.keep, p.convert, p.destroy, p.create
((0,), ((1, 2),), (2,), ())
"""
from __future__ import annotations

from lqa.chem.plans import (BodyGuard, BondPlan, ContactPlan, GraphPlan, Program, SourcePlan,  # noqa: F401
                            SpontaneousPlan, Transform, bond_limits, graph_plan, positional_transform, program,
                            transform_for)
from lqa.chem.rulekinds import GraphRule, kind_of
from lqa.lang.model import Model, Rule


def is_graph_rule(rule: Rule) -> bool:
    """Rules that need the bond graph beyond the classic bonding rule: '.', chain members, body guards
    (what :class:`lqa.chem.rulekinds.GraphRule` claims: the one place that says so)."""
    return GraphRule.claims(rule)


def compile_rules(model: Model) -> Program:
    """The Program of a checked model: each rule's plan, made by the kind that claims the rule."""
    kinds = {t.name: i for i, t in enumerate(model.types)}
    return program([kind_of(r).compile(r, i, kinds, model) for i, r in enumerate(model.rules)])
