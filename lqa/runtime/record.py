"""What a run writes: ``counts.csv`` and ``reactions.csv`` row by row and ``run.json``, kept on interruption.

Rows are flushed as they are written and run.json is rewritten atomically, so
a run that is interrupted or fails leaves a readable record of what it did.
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import platform
from pathlib import Path

from lqa import __version__
from lqa.lang.model import Model

REACTIONS_CSV = "reactions.csv"  # cumulative firings per rule at each sample


ROLE_NAMES = ("substrate", "link", "catalyst")


def infer_roles(model: Model) -> dict[str, str]:
    """Roles the model's structure implies unambiguously: ``{type: role}``, possibly empty.

    A catalyst appears with the same count on both sides of a contact rule; a
    link is the product of a bonding rule (``L^n + L -> L^(n+1)``); a substrate
    is a type that a catalyst's rule consumes. A role is given only when exactly
    one type fits it (two candidate links, or a type fitting two roles, leave
    it unassigned), so Lotka-Volterra's ``X + Y -> 2Y`` names no catalyst, and
    a model without a catalyst names no link either (polymers' ``L^n + L`` makes chains, not a membrane).

    >>> from lqa import load_text
    >>> m = load_text("type S\\ntype L { valence 2; mass 2 }\\ntype K\\n"
    ...               "K + 2S -> K + L\\nL^n + L -> L^(n+1)\\n")
    >>> infer_roles(m)
    {'S': 'substrate', 'L': 'link', 'K': 'catalyst'}
    >>> infer_roles(load_text("type X\\ntype Y\\nX + Y -> 2Y\\nY -> X @ 1\\n"))
    {}
    >>> infer_roles(load_text("type L { valence 2 }\\nL^n + L -> L^(n+1)\\n"))
    {}
    """
    def tally(terms) -> dict[str, int]:
        out: dict[str, int] = {}
        for t in terms:
            if t.chain is None:
                out[t.type] = out.get(t.type, 0) + t.count
        return out

    links = {r.products[0].type for r in model.rules if r.is_bonding}
    catalysts: set[str] = set()
    for r in model.rules:
        if r.is_bonding or r.n_reactant_bodies < 2 or getattr(r, "writes_bonds", False):
            continue  # a body that bonds or unbonds (A + B -> A.B) is changed, not a catalyst
        left, right = tally(r.reactants), tally(r.products)
        catalysts |= {n for n, c in left.items() if right.get(n) == c}
    catalysts -= links
    if not catalysts:  # a chain's member is Varela's link only beside a catalyst (polymers have no roles)
        links = set()
    substrates: set[str] = set()
    for r in model.rules:
        left, right = tally(r.reactants), tally(r.products)
        if set(left) & catalysts:
            substrates |= {n for n, c in left.items() if right.get(n, 0) < c}
    substrates -= catalysts | links
    found = {}
    for role, names in (("substrate", substrates), ("link", links), ("catalyst", catalysts)):
        if len(names) == 1:
            found[next(iter(names))] = role
    order = [t.name for t in model.types]
    return {n: found[n] for n in order if n in found}


def roles(model: Model) -> list[dict]:
    """Each type with its label, role (:func:`infer_roles`, else "other") and colour, for run.json.

    The colour is the one its snapshots are drawn in (:func:`lqa.drawing.colors.type_colors`), so that
    plots of the run draw the type in it too."""
    from lqa.drawing.colors import type_colors  # no painter, no PIL for '#rrggbb' colours

    found = infer_roles(model)
    colors = type_colors(model)
    return [{"name": t.name, "label": t.label, "role": found.get(t.name, "other"), "color": colors[t.name]}
            for t in model.types]


def rule_table(model: Model) -> list[dict]:
    """Each rule's name, text and net change per type of free bodies, for run.json and analysis.

    >>> from lqa import load_text
    >>> rule_table(load_text("type X\\ntype Y\\npred: X + Y -> 2Y\\n"))
    [{'name': 'pred', 'text': 'X + Y -> 2Y', 'change': {'X': -1, 'Y': 1}}]
    """
    out = []
    for r in model.rules:
        change: dict[str, int] = {}
        for sign, terms in ((-1, r.reactants), (1, r.products)):
            for t in terms:
                if t.chain is None:
                    change[t.type] = change.get(t.type, 0) + sign * t.count
        out.append({"name": r.display_name, "text": r.text(),
                    "change": {k: v for k, v in change.items() if v}})
    return out


def _fmt(x: float) -> str:
    if isinstance(x, int):
        return str(x)
    return f"{x:.6g}"


class RunRecorder:
    """Writes one run folder: counts.csv (a row per sample) and run.json (what ran, how it went)."""

    def __init__(self, out: Path, model: Model, meta: dict, observables: tuple[str, ...] | None = None):
        """``observables``: the columns after the counts (:func:`lqa.runtime.observables.run_columns` by default)."""
        if observables is None:
            from lqa.engines import engine_class
            from lqa.runtime.observables import run_columns

            observables = run_columns(model, engine_class(model))
        self.observables = tuple(observables)
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.model = model
        self.meta = dict(meta)
        text = Path(model.path).read_bytes() if Path(model.path).is_file() else b""
        self.meta.update({
            "model": model.path, "model_sha256": hashlib.sha256(text).hexdigest(), "title": model.title,
            "version": __version__, "python": platform.python_version(), "types": roles(model),
            "rules": rule_table(model), "status": "running",
        })
        self._counted = [t.name for t in model.types] + ["bonds"]  # the columns that counts() gives
        self.columns = ["t", *self._counted, *self.observables]
        self.meta["columns"] = list(self.columns)  # what every reader of counts.csv goes by
        self._csv = open(self.out / "counts.csv", "w", newline="", encoding="utf-8")
        self._csv.write(",".join(self.columns) + "\n")
        self._csv.flush()
        # reactions.csv: cumulative firings of each rule at each sample (rule names may hold
        # spaces or commas, so it goes through the csv module).
        self._reactions = None
        if model.rules:
            self._reactions = open(self.out / REACTIONS_CSV, "w", newline="", encoding="utf-8")
            self._reactions_writer = csv.writer(self._reactions, lineterminator="\n")
            self._reactions_writer.writerow(["t"] + [r.display_name for r in model.rules])
            self._reactions.flush()
        self.write_json()

    def row(self, t: float, counts: dict[str, int], observed: dict[str, float], events=None) -> None:
        """One sample: a counts.csv row, and a reactions.csv row if ``events`` (firings per rule) is given."""
        if events is not None and self._reactions is not None:
            self._reactions_writer.writerow([f"{round(t, 9):.12g}"] + [str(int(n)) for n in events])
            self._reactions.flush()
        values = [f"{round(t, 9):.12g}"] + [str(counts[n]) for n in self._counted]
        values += [_fmt(observed[k]) for k in self.observables]
        self._csv.write(",".join(values) + "\n")
        self._csv.flush()

    def write_json(self, **extra) -> None:
        self.meta.update(extra)
        tmp = self.out / "run.json.tmp"
        tmp.write_text(json.dumps(self.meta, indent=2, default=float) + "\n", encoding="utf-8")
        os.replace(tmp, self.out / "run.json")

    def close(self, **extra) -> None:
        self._csv.close()
        if self._reactions is not None:
            self._reactions.close()
        self.write_json(**extra)
