"""What a run writes: ``counts.csv`` row by row and ``run.json``, kept on interruption.

Rows are flushed as they are written and run.json is rewritten atomically, so
a run that is interrupted or fails leaves a readable record of what it did.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
from pathlib import Path

from lqa import __version__
from lqa.model import Model

OBSERVABLES = ("ke", "rings", "enclosed")


def roles(model: Model) -> list[dict]:
    """Each type's part in the chemistry, for analysis: catalyst, substrate, link or other.

    A catalyst is unchanged on both sides of a contact rule; a link is a type
    that bonds; a substrate is what a catalyst's rule consumes.
    """
    catalysts = set(model.catalysts)
    links = {r.products[0].type for r in model.rules if r.is_bonding}
    substrates = set()
    for r in model.rules:
        names = {t.type for t in r.reactants}
        if names & catalysts:
            substrates |= {t.type for t in r.reactants if t.type not in catalysts and t.type not in links}
    out = []
    for t in model.types:
        role = ("catalyst" if t.name in catalysts else "link" if t.name in links
                else "substrate" if t.name in substrates else "other")
        out.append({"name": t.name, "label": t.label, "role": role})
    return out


def _fmt(x: float) -> str:
    if isinstance(x, int):
        return str(x)
    return f"{x:.6g}"


class RunRecorder:
    """Writes one run folder: counts.csv (a row per sample) and run.json (what ran, how it went)."""

    def __init__(self, out: Path, model: Model, meta: dict):
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.model = model
        self.meta = dict(meta)
        text = Path(model.path).read_bytes() if Path(model.path).is_file() else b""
        self.meta.update({
            "model": model.path, "model_sha256": hashlib.sha256(text).hexdigest(), "title": model.title,
            "version": __version__, "python": platform.python_version(), "types": roles(model),
            "status": "running",
        })
        self.columns = ["t"] + [t.name for t in model.types] + ["bonds", *OBSERVABLES]
        self._csv = open(self.out / "counts.csv", "w", newline="", encoding="utf-8")
        self._csv.write(",".join(self.columns) + "\n")
        self._csv.flush()
        self.write_json()

    def row(self, t: float, counts: dict[str, int], observed: dict[str, float]) -> None:
        values = [f"{round(t, 9):.12g}"] + [str(counts[n]) for n in self.columns[1:-len(OBSERVABLES)]]
        values += [_fmt(observed[k]) for k in OBSERVABLES]
        self._csv.write(",".join(values) + "\n")
        self._csv.flush()

    def write_json(self, **extra) -> None:
        self.meta.update(extra)
        tmp = self.out / "run.json.tmp"
        tmp.write_text(json.dumps(self.meta, indent=2, default=float) + "\n", encoding="utf-8")
        os.replace(tmp, self.out / "run.json")

    def close(self, **extra) -> None:
        self._csv.close()
        self.write_json(**extra)
