"""Load a model: read, parse and check, raising every error of the file at once.

>>> m = load_text("type A { mass 1 }\\ntype B { mass 1 }\\ndecay: A -> B @ 2\\n")
>>> [r.name for r in m.rules]
['decay']
"""
from __future__ import annotations

from pathlib import Path

from lqa.lang.check import blame_parameters, check
from lqa.runtime.events import check_events
from lqa.runtime.observables import check_observe
from lqa.lang.model import Model
from lqa.lang.parser import parse_partial
from lqa.lang.source import LqaError, ModelErrors, Source, Span


def load_text(text: str, path: str = "<model>") -> Model:
    """Parse and check model text; raise :class:`~lqa.lang.source.ModelErrors` if it is wrong."""
    source = Source(path, text)
    # Check what parsed even after a syntax error, so one pass reports everything.
    model, errors = parse_partial(source)
    errors = blame_parameters(model, errors + check(model) + check_events(model) + check_observe(model))
    if errors:
        raise ModelErrors(source, errors)
    return model


def load(path: str | Path) -> Model:
    """Read a ``.lqa`` file and return its checked Model."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as err:
        shown = str(path) if str(path) == str(path).strip() else repr(str(path))  # ' ' must show as a name
        raise ModelErrors(Source(shown, ""), [LqaError(f"cannot read the model: {err.strerror}")]) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ModelErrors(*_not_utf8(str(path), data, err.start)) from None
    return load_text(text, str(path))


def _not_utf8(path: str, data: bytes, start: int) -> tuple[Source, list[LqaError]]:
    """A located error for the byte at ``start`` that is not UTF-8, shown on its line.

    >>> src, [e] = _not_utf8("m.lqa", b"type A\\ntype \\xff\\n", 12)
    >>> print(e.render(src).replace(chr(0xfffd), "?"))
    m.lqa:2:6: the model is not UTF-8 text: byte 0xff cannot be read
        type ?
             ^
        hint: save the file as UTF-8
    """
    line = data.count(b"\n", 0, start) + 1
    line_start = data.rfind(b"\n", 0, start) + 1
    column = len(data[line_start:start].decode("utf-8", errors="replace")) + 1
    text = data.decode("utf-8", errors="replace")
    msg = f"the model is not UTF-8 text: byte 0x{data[start]:02x} cannot be read"
    return Source(path, text), [LqaError(msg, Span(line, column, line, column + 1), "save the file as UTF-8")]
