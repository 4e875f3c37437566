"""The colour of each type, the one source for pictures and plots: a snapshot and a plot of the same run
draw a type in the same colour.

Kept apart from :mod:`lqa.drawing.draw` so that a run can record its types' colours in run.json, and a
plot can read them, without importing the painter (PIL is imported only for a colour given by name).

>>> _rgb("#d62728", "I")
(214, 39, 40)
"""
from __future__ import annotations

import re

from lqa.lang.model import Model, ParticleType

__all__ = ["type_colors", "BOND_COLOR", "CATALYST_COLOR", "SUBSTRATE_COLOR", "LINK_COLOR", "PALETTE"]

RGB = tuple[int, int, int]

# The roles of figure 1; the first type of each role gets its colour.
CATALYST_COLOR = "#e0332b"  # red triangle
SUBSTRATE_COLOR = "#b4c6d8"  # light grey-blue circles
LINK_COLOR = "#f28e1c"  # orange squares
# For further types: distinct, and no blue, which bonds own.
PALETTE = ("#59a14f", "#b07aa1", "#edc948", "#9c755f", "#76b7b2", "#ff9da7",
           "#8c8c8c", "#d4a6c8", "#86bcb6", "#e15759", "#b6992d", "#499894")
BOND_COLOR: RGB = (31, 78, 224)

_HEX = re.compile(r"^#([0-9a-fA-F]{6})$")


def _rgb(color: str, who: str) -> RGB:
    """``#rrggbb`` read here; any other spelling (a name, ``#rgb``, ``rgb(...)``) by PIL's ImageColor."""
    m = _HEX.match(color)
    if m:
        v = int(m.group(1), 16)
        return (v >> 16, (v >> 8) & 255, v & 255)
    from PIL import ImageColor

    try:
        r, g, b = ImageColor.getrgb(color)[:3]
    except ValueError:
        raise ValueError(f"type {who}: {color!r} is not a colour (use a name or '#rrggbb')") from None
    return (r, g, b)


def _hex(c: RGB) -> str:
    return "#%02x%02x%02x" % c


def _role(t: ParticleType, catalysts: tuple[str, ...]) -> str:
    """Guess which part of figure 1 a type plays, to colour it as the paper does."""
    if t.name in catalysts or (not catalysts and t.shape.kind == "triangle"):
        return "catalyst"
    if t.valence > 0 or t.shape.kind == "square":
        return "link"
    if t.shape.kind == "circle":
        return "substrate"
    return ""


def type_colors(model: Model) -> dict[str, str]:
    """Colour of each type as '#rrggbb': its own ``color``, else a default by role.

    Snapshots, movies, run.json (each type's ``color``) and the plots all take it from here.

    >>> from lqa.lang.model import Model, World, ParticleType, Shape
    >>> m = Model("m", World(), types=(ParticleType("K", shape=Shape("triangle", 1)),
    ...           ParticleType("S")), placements=(), rules=())
    >>> type_colors(m)
    {'K': '#e0332b', 'S': '#b4c6d8'}
    """
    try:
        catalysts = model.catalysts
    except Exception:  # a half-built model must still be drawable
        catalysts = ()
    given = {t.name: _hex(_rgb(t.color, t.name)) for t in model.types if t.color}
    role_color = {"catalyst": CATALYST_COLOR, "substrate": SUBSTRATE_COLOR, "link": LINK_COLOR}
    used = set(given.values())
    out: dict[str, str] = {}
    spare = iter([c for c in PALETTE if c not in used])
    for t in model.types:
        if t.name in given:
            out[t.name] = given[t.name]
            continue
        c = role_color.pop(_role(t, catalysts), None)
        if c is None or c in used:
            c = next(spare, None) or PALETTE[len(out) % len(PALETTE)]
        used.add(c)
        out[t.name] = c
    return out
