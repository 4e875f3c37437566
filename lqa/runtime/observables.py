"""The columns and tables a run writes after its counts: observables as a registry, each computed only when needed.

An :class:`Observable` has a name, a line that says what it is, and
``needed(model)``: whether a model can make it other than zero. Two sorts:

- the engine's own (``ke``, ``rings``, ``enclosed``): written whenever the model
  needs them and the engine offers them (``Engine.observables``);
- the asked ones (``clusters``, ``bonds(A-B)``, ``bound(A)``, ``free(A)``, ``msd(A)``,
  ``D(A)``, ``rdf(A,B)``, ``density(A)``, ``rate(RULE)``): written only when the model's
  ``observe { ... }`` block or ``lqa run --observe`` names them, computed by the run
  from the engine's frames and firings (:mod:`lqa.runtime.observers`). An engine
  that cannot make one (the well-mixed reactor has no positions) does not list it,
  and :func:`check_observe` refuses it at its line, naming the engines that take it.

A run's columns are :func:`run_columns`, in registry order; run.json lists them
under ``columns``, and every reader (stats, plot, the sweep summary, the API)
reads them through :func:`lqa.runtime.counts.read_counts`.

>>> from lqa import load_text
>>> from lqa.engines import ENGINES
>>> decay = load_text("type A\\ntype B\\nA -> B @ 1\\n")
>>> run_columns(decay, ENGINES["liquid"])
('ke',)
>>> varela = load_text("type S\\ntype K\\ntype L { mass 2; valence 2 }\\nK + 2S -> K + L\\nL^n + L -> L^(n+1)\\n")
>>> run_columns(varela, ENGINES["liquid"]), run_columns(varela, ENGINES["lattice"])
(('ke', 'rings', 'enclosed'), ('rings', 'enclosed'))
>>> asked = load_text("type A { valence 1 }\\nA + A -> A.A\\nobserve { clusters; bonds(A-A); msd(A) }\\n")
>>> run_columns(asked, ENGINES["liquid"])  # dimers close no ring: no rings column
('ke', 'clusters', 'cluster_mean', 'cluster_max', 'bonds(A-A)', 'msd(A)')
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from lqa.lang.model import Model, ObserveItem


def forms_bonds(model: Model) -> bool:
    """Some rule makes a bond: a bonding rule (L^n + L -> L^(n+1)) or one that writes bonds (A + B -> A.B)."""
    return any(r.is_bonding or (r.writes_bonds and r.products) for r in model.rules)


def forms_rings(model: Model) -> bool:
    """Some rule makes a bond that a ring can hold: between two types that each take two bonds or more.

    A ring needs every member to hold two bonds, so dimers (valence 1) or chains capped by a
    type of valence 1 never close one, and a model of them writes no ``rings``.

    >>> from lqa import load_text
    >>> forms_rings(load_text("type A { valence 1 }\\ntype B { valence 2 }\\nA + B -> A.B\\n"))
    False
    >>> forms_rings(load_text("type L { valence 2 }\\nL^n + L -> L^(n+1)\\n"))
    True
    """
    from lqa.lang.model import complexes

    valence = {t.name: t.valence for t in model.types}
    for r in model.rules:
        if r.is_bonding and r.products and valence.get(r.products[0].type, 0) >= 2:
            return True
        if r.writes_bonds and r.products:
            for group in complexes(r.products):
                names = [r.products[i].type for i in group]
                if any(valence.get(a, 0) >= 2 and valence.get(b, 0) >= 2 for a, b in zip(names, names[1:])):
                    return True
    return False


def encloses(model: Model) -> bool:
    """Varela's closure applies: rings can form and some type (a catalyst) can be held inside one."""
    return forms_rings(model) and bool(model.catalysts)


def _never(model: Model) -> bool:
    return False


@dataclass(frozen=True)
class Observable:
    """One observable: a column of counts.csv after the type counts and ``bonds``, or a table of its own.

    ``args`` says what goes in its parentheses: "" nothing, "type" one type,
    "pair" a bond's two types (``A-B``), "types" one or two types (``A,B``),
    "type?" an optional type, "rule" a rule's name. ``asked``: computed by the
    run from frames and firings when the model or ``--observe`` names it (else
    the engine's own, written when ``needed``). ``files`` are the tables it
    writes in the run folder; ``units`` what its numbers are in.
    """

    name: str
    described: str
    needed: Callable[[Model], bool] = _never
    args: str = ""
    units: str = ""
    asked: bool = False
    files: tuple[str, ...] = ()


OBSERVABLES: dict[str, Observable] = {o.name: o for o in (
    Observable("ke", "mean kinetic energy per body", lambda m: True, units="mass length^2 / time^2"),
    Observable("rings", "closed rings of bonds (cycles of the bond graph)", forms_rings, units="count"),
    Observable("enclosed", "catalysts inside a closed ring", encloses, units="count"),
    Observable("clusters", "bonded complexes: the number of two or more bodies, their mean and largest size; "
               "the size histogram and the compositions per sample", asked=True, units="count, bodies",
               files=("clusters.csv", "compositions.csv")),
    Observable("bonds", "bonds between bodies of the two types", args="pair", asked=True, units="count"),
    Observable("bound", "bodies of the type that hold a bond", args="type", asked=True, units="count"),
    Observable("free", "bodies of the type that hold no bond", args="type", asked=True, units="count"),
    Observable("msd", "mean-square displacement since t = 0 of the bodies of the type then", args="type",
               asked=True, units="length^2"),
    Observable("D", "diffusion coefficient: the MSD's slope over the later half of the run so far, over 2 d",
               args="type", asked=True, units="length^2 / time"),
    Observable("rdf", "pair correlation g(r), averaged over the samples of the run's later half", args="types",
               asked=True, units="1 (r in length)", files=("rdf.csv",)),
    Observable("density", "bodies per unit area on a coarse grid, a map per sample", args="type?", asked=True,
               units="bodies / length^2", files=("density.npz",)),
    Observable("rate", "effective macroscopic rate constant: firings per time over the mass-action product "
               "of the reactants' counts per area", args="rule", asked=True,
               units="area^(m-1) / time, m the reactant bodies"),
)}

# Columns of counts.csv that are not a type's count: every reader tells types from the rest by this
# (the columns of asked observables come after 'bonds', where a reader has stopped taking types).
# A column with parentheses (bonds(H-T), msd(A)) can never be a type's name, so only the bare names are here.
NON_TYPE_COLUMNS: tuple[str, ...] = ("bonds", *(n for n, o in OBSERVABLES.items() if not o.asked),
                                     "clusters", "cluster_mean", "cluster_max")

# What a name in parentheses must be, for messages.
_ARGS = {"": "no arguments", "type": "one type", "pair": "a pair of types written A-B",
         "types": "one or two types (A or A,B)", "type?": "nothing or one type", "rule": "a rule's name"}
_COUNTS = {"": (0, 0), "type": (1, 1), "pair": (2, 2), "types": (1, 2), "type?": (0, 1), "rule": (1, 1)}


def item_columns(item: ObserveItem) -> tuple[str, ...]:
    """The counts.csv columns of one asked observable (a table-only one, rdf or density, has none)."""
    if item.name == "clusters":
        return ("clusters", "cluster_mean", "cluster_max")
    if item.name in ("rdf", "density"):
        return ()
    return (item.column,)


def asked_items(model: Model, extra: tuple[ObserveItem, ...] = ()) -> tuple[ObserveItem, ...]:
    """The model's observe block and ``extra`` (from --observe), each once, the block's first."""
    out: list[ObserveItem] = []
    for item in (*model.observe, *extra):
        if item.column not in (o.column for o in out):
            out.append(item)
    return tuple(out)


def run_columns(model: Model, engine, extra: tuple[ObserveItem, ...] = ()) -> tuple[str, ...]:
    """The columns a run of ``model`` on ``engine`` (a class) writes after the counts.

    The engine's own observables that the model needs (or asks for by name),
    then every asked observable's columns, in the order asked.
    """
    items = asked_items(model, extra)
    named = {i.name for i in items}
    own = tuple(name for name, o in OBSERVABLES.items() if not o.asked and name in engine.observables
                and (o.needed(model) or name in named))
    cols = [c for i in items if OBSERVABLES.get(i.name) is not None and OBSERVABLES[i.name].asked
            for c in item_columns(i)]
    return own + tuple(dict.fromkeys(cols))


def check_observe(model: Model, items: tuple[ObserveItem, ...] | None = None) -> list:
    """Located errors of an observe block (or of ``items``): unknown names, arities, types, rules, engines."""
    from lqa.engines import ENGINES, engines_that
    from lqa.lang.check import world_header
    from lqa.lang.source import LqaError
    from lqa.lang.suggest import did_you_mean, unknown_type

    engine = ENGINES.get(model.world.kind)
    errs: list = []
    types = {t.name for t in model.types}
    rules = {r.display_name: r for r in model.rules}
    for item in model.observe if items is None else items:
        o = OBSERVABLES.get(item.name)
        if o is None:
            errs.append(LqaError(f"unknown observable '{item.name}'; the observables are {', '.join(OBSERVABLES)}",
                                 item.span, did_you_mean(item.name, list(OBSERVABLES))))
            continue
        lo, hi = _COUNTS[o.args]
        if not lo <= len(item.args) <= hi or (o.args == "pair") != item.pair:
            form = {"": o.name, "type": f"{o.name}(A)", "pair": f"{o.name}(A-B)", "types": f"{o.name}(A,B)",
                    "type?": f"{o.name} or {o.name}(A)", "rule": f"{o.name}(RULE)"}[o.args]
            errs.append(LqaError(f"'{item.column}': {o.name} takes {_ARGS[o.args]}", item.span, f"write {form}"))
            continue
        if o.args == "rule":
            r = rules.get(item.args[0])
            if r is None:
                errs.append(LqaError(f"unknown rule '{item.args[0]}'", item.arg_spans[0],
                                     did_you_mean(item.args[0], list(rules)) or
                                     ("the rules: " + ", ".join(rules) if rules else "the model has no rules")))
                continue
            problem = rate_problem(r)
            if problem:
                errs.append(LqaError(f"'{item.column}': {problem}", item.span))
                continue
        else:
            bad = [(n, sp) for n, sp in zip(item.args, item.arg_spans) if n not in types]
            if bad:
                errs += [unknown_type(model, n, sp) for n, sp in bad]
                continue
        if engine is not None and o.name not in engine.observables:
            takers = engines_that(lambda e, name=o.name: name in e.observables)
            errs.append(LqaError(f"the {engine.kind} engine cannot make the observable '{item.column}' "
                                 f"({o.described}); the engines that make it: {', '.join(takers)}", item.span,
                                 f"remove it, or run the model with '{world_header(takers[0])}'" if takers
                                 else "remove it"))
    return errs


def rate_problem(rule) -> str | None:
    """Why ``rate(RULE)`` has no mass-action product for this rule, or None when it has one."""
    if rule.is_bonding or any(t.chain is not None for t in (*rule.reactants, *rule.products)):
        return f"rule '{rule.display_name}' joins chains: its reactants are chain ends, not counts of a type"
    if getattr(rule, "writes_bonds", False) and any(_in_complex(rule.reactants)):
        return f"rule '{rule.display_name}' takes bonded bodies: its reactants are complexes, not counts of a type"
    return None


def _in_complex(side) -> list[bool]:
    from lqa.lang.model import complexes

    return [len(g) > 1 for g in complexes(side)]


def parse_observe(texts: list[str], model: Model) -> tuple[ObserveItem, ...]:
    """``lqa run --observe NAME[,NAME]`` (each given text) as checked items; ModelErrors located in the option.

    The option is read as the line ``observe TEXT`` (the model's own syntax), so an
    error points at its column there, under the source name ``--observe``.

    >>> from lqa import load_text
    >>> m = load_text("type A\\ntype B\\nab: A + B -> A + A\\n")
    >>> [i.column for i in parse_observe(["msd(A),rate(ab)", "free(B)"], m)]
    ['msd(A)', 'rate(ab)', 'free(B)']
    """
    from dataclasses import replace

    from lqa.lang.parser import parse_partial
    from lqa.lang.source import LqaError, ModelErrors, Source

    source = Source("--observe", "observe " + ", ".join(t.strip() for t in texts if t.strip()))
    parsed, errors = parse_partial(source)
    if not errors and not parsed.observe:
        errors = [LqaError("name at least one observable: --observe clusters,msd(A)", None)]
    if not errors:
        errors = check_observe(replace(model, observe=()), parsed.observe)
    if errors:
        raise ModelErrors(source, errors)
    return parsed.observe
