"""What to suggest with an error: the closest name (``did you mean 'damping'?``), the declared types.

>>> did_you_mean("dampng", ["damping", "dt"])
"did you mean 'damping'?"
"""
from __future__ import annotations

import difflib

from lqa.lang.source import LqaError, Span


def did_you_mean(name: str, choices) -> str | None:
    """A hint naming the choice closest to ``name``, or None when none is close."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.5)
    return f"did you mean '{close[0]}'?" if close else None


def unknown_type(model, name: str, span: Span) -> LqaError:
    """The error for a type name the model does not declare, with the closest or all declared names."""
    names = [t.name for t in model.types]
    msg = f"unknown particle type '{name}'"
    if not names:
        return LqaError(msg + "; declare it with 'type " + name + "'", span)
    return LqaError(msg, span, did_you_mean(name, names) or "declared types: " + ", ".join(names))
