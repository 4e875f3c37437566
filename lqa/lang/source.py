"""Source positions and located errors: ``FILE:LINE:COL: message``, the line, a caret.

Every syntax node keeps a :class:`Span`, so any stage of the pipeline can say
where a problem is.

>>> src = Source("m.lqa", "A -> B\\n")
>>> print(LqaError("a spontaneous rule needs a rate", Span(1, 1, 1, 7)).render(src))
m.lqa:1:1: a spontaneous rule needs a rate
    A -> B
    ^~~~~~
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Span:
    """A 1-based line and column range in a source file (end column exclusive)."""

    line: int
    column: int
    end_line: int = 0
    end_column: int = 0


@dataclass(frozen=True)
class Source:
    """A model's text and the name to report it under."""

    path: str
    text: str

    def line(self, number: int) -> str:
        """Line ``number`` (1-based) as lark counts lines: only ``\\n`` ends one.

        ``str.splitlines`` also splits on form feeds, ``\\x0b``, ``\\x1c``-``\\x1e``,
        ``\\x85``, ``\\u2028`` and ``\\u2029``; lark does not, so neither do we.

        >>> Source("m", "a # \\x0c form feed\\nb\\n").line(2)
        'b'
        """
        lines = self.text.split("\n")
        return lines[number - 1].removesuffix("\r") if 0 < number <= len(lines) else ""


class LqaError(Exception):
    """A problem in a model, located in its source."""

    def __init__(self, message: str, span: Span | None = None, hint: str | None = None):
        super().__init__(message)
        self.message = message
        self.span = span
        self.hint = hint

    def render(self, source: Source) -> str:
        """The error as a user reads it: location, message, the line and a caret."""
        if self.span is None:
            return f"{source.path}: {self.message}"
        sp = self.span
        out = [f"{source.path}:{sp.line}:{sp.column}: {self.message}"]
        text = source.line(sp.line)
        if text or sp.line:
            # One column per character: tabs and other control characters show as a space.
            out.append("    " + "".join(c if c.isprintable() else " " for c in text))
            width = 1
            if sp.end_line == sp.line and sp.end_column > sp.column:
                width = sp.end_column - sp.column
            out.append("    " + " " * (sp.column - 1) + "^" + "~" * (width - 1))
        if self.hint:
            out.append(f"    hint: {self.hint}")
        return "\n".join(out)


class ModelErrors(Exception):
    """All the errors found in one model file, in source order."""

    def __init__(self, source: Source, errors: list[LqaError]):
        self.source = source
        self.errors = sorted(errors, key=lambda e: (e.span.line, e.span.column) if e.span else (0, 0))
        super().__init__(self.render())

    def render(self) -> str:
        return "\n".join(e.render(self.source) for e in self.errors)
