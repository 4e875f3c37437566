"""Load a model: read, parse and check, raising every error of the file at once.

>>> m = load_text("type A { mass 1 }\\ntype B { mass 1 }\\ndecay: A -> B @ 2\\n")
>>> [r.name for r in m.rules]
['decay']
"""
from __future__ import annotations

from pathlib import Path

from lqa.check import blame_parameters, check
from lqa.model import Model
from lqa.parser import parse_partial
from lqa.source import LqaError, ModelErrors, Source


def load_text(text: str, path: str = "<model>") -> Model:
    """Parse and check model text; raise :class:`~lqa.source.ModelErrors` if it is wrong."""
    source = Source(path, text)
    # Check what parsed even after a syntax error, so one pass reports everything.
    model, errors = parse_partial(source)
    errors = blame_parameters(model, errors + check(model))
    if errors:
        raise ModelErrors(source, errors)
    return model


def load(path: str | Path) -> Model:
    """Read a ``.lqa`` file and return its checked Model."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ModelErrors(Source(str(path), ""), [LqaError(f"cannot read the model: {err.strerror if isinstance(err, OSError) else err}")]) from None
    return load_text(text, str(path))
