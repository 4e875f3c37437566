"""The columns a run writes after its counts: observables as a registry, each computed only when needed.

An :class:`Observable` has a name (its counts.csv column), a line that says
what it is, and ``needed(model)``: whether a model can make it other than
zero. A run's columns are the observables its model needs and its engine
offers (``Engine.observables``), in registry order (:func:`run_columns`);
run.json lists them under ``columns``, and every reader (stats, plot, the
sweep summary, the API) reads them through :func:`lqa.runtime.counts.read_counts`.

>>> from lqa import load_text
>>> from lqa.engines import ENGINES
>>> decay = load_text("type A\\ntype B\\nA -> B @ 1\\n")
>>> run_columns(decay, ENGINES["liquid"])
('ke',)
>>> varela = load_text("type S\\ntype K\\ntype L { mass 2; valence 2 }\\nK + 2S -> K + L\\nL^n + L -> L^(n+1)\\n")
>>> run_columns(varela, ENGINES["liquid"]), run_columns(varela, ENGINES["lattice"])
(('ke', 'rings', 'enclosed'), ('rings', 'enclosed'))
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from lqa.lang.model import Model


def forms_bonds(model: Model) -> bool:
    """Some rule makes a bond: a bonding rule (L^n + L -> L^(n+1)) or one that writes bonds (A + B -> A.B)."""
    return any(r.is_bonding or (r.writes_bonds and r.products) for r in model.rules)


@dataclass(frozen=True)
class Observable:
    """One column of counts.csv after the type counts and ``bonds``."""

    name: str
    described: str
    needed: Callable[[Model], bool]


OBSERVABLES: dict[str, Observable] = {o.name: o for o in (
    Observable("ke", "mean kinetic energy per body", lambda m: True),
    Observable("rings", "closed rings of bonds (cycles of the bond graph)", forms_bonds),
    Observable("enclosed", "catalysts inside a closed ring", lambda m: forms_bonds(m) and bool(m.catalysts)),
)}

# Columns of counts.csv that are not a type's count: every reader tells types from the rest by this.
NON_TYPE_COLUMNS: tuple[str, ...] = ("bonds", *OBSERVABLES)


def run_columns(model: Model, engine) -> tuple[str, ...]:
    """The observables a run of ``model`` on ``engine`` (a class) writes: needed by the model, offered by it."""
    return tuple(name for name, o in OBSERVABLES.items() if name in engine.observables and o.needed(model))
