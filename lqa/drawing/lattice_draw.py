"""Pictures of a lattice world in the style of the paper's Figure 2 (Varela's automaton).

Each cell's body is a line drawing at the cell's centre: the catalyst an
asterisk (three strokes 60 degrees apart), substrate a circle, a link a circle
inside a square, and bonds straight lines between the centres of the cells
they join. Types with no such part in the chemistry are filled discs (or
squares, if they never move) in their colour. A faint grid shows the cells.
The strip on top (time in steps, title, legend with counts) is the liquid
painter's, so movies and the live view work unchanged.

>>> import numpy as np
>>> from lqa import load_text
>>> from lqa.engines import make_engine
>>> sim = make_engine(load_text("world lattice { size 6 x 6 }\\ntype S\\nplace 10 S random\\n"))
>>> p = LatticePainter(sim.model, pixels=200)
>>> p.render(sim.frame()).size == p.size
True
"""
from __future__ import annotations

import math
import numpy as np
from PIL import Image, ImageDraw

from lqa.drawing.draw import TEXT_COLOR, Painter
from lqa.runtime.frame import Frame
from lqa.lang.model import Model
from lqa.runtime.record import infer_roles

__all__ = ["LatticePainter", "glyphs"]

PAPER: tuple[int, int, int] = (255, 255, 255)
GRID: tuple[int, int, int] = (228, 230, 234)
INK: tuple[int, int, int] = (24, 26, 30)
CATALYST_INK: tuple[int, int, int] = (200, 34, 30)


def glyphs(model: Model) -> list[str]:
    """How each type is drawn: "asterisk" (catalyst), "circle" (substrate), "boxed" (link),
    else "disc" or, for a type that never moves, "block".

    >>> from lqa import load_text
    >>> glyphs(load_text("type S\\ntype L { valence 2; mass 2 }\\ntype K\\nK + 2S -> K + L\\nL^n + L -> L^(n+1)\\n"))
    ['circle', 'boxed', 'asterisk']
    """
    roles = infer_roles(model)
    by_role = {"catalyst": "asterisk", "substrate": "circle", "link": "boxed"}
    return [by_role.get(roles.get(t.name, ""), "block" if t.moves == "fixed" else "disc") for t in model.types]


class LatticePainter(Painter):
    """A :class:`~lqa.drawing.draw.Painter` for ``world lattice``: the same strip, the paper's lattice glyphs."""

    def __init__(self, model: Model, pixels: int = 600, resample: str = "lanczos") -> None:
        super().__init__(model, pixels=pixels, resample=resample)
        self._glyphs = glyphs(model)
        w, h = (int(v) for v in model.world.size)
        # The empty arena: white paper with a faint line between cells.
        aw, ah = self._arena_bg.size
        self._arena_bg = self._blank((aw, ah), PAPER)
        d = ImageDraw.Draw(self._arena_bg)
        cell = self.scale * self._ss
        if cell >= 6:
            for c in range(1, w):
                d.line((c * cell, 0, c * cell, ah), fill=GRID, width=1)
            for r in range(1, h):
                d.line((0, r * cell, aw, r * cell), fill=GRID, width=1)
        self._stroke = max(1, round(cell * 0.06))

    def palette_colors(self) -> list:
        return list(dict.fromkeys(super().palette_colors() + [PAPER, GRID, INK, CATALYST_INK]))[:256]

    def _time_text(self, t: float) -> str:
        return f"t = {t:g} step" + ("" if t == 1 else "s")

    def _ink(self, k: int) -> tuple[int, int, int]:
        return CATALYST_INK if self._glyphs[k] == "asterisk" else INK

    def _glyph(self, d: ImageDraw.ImageDraw, g: str, k: int, x: float, y: float, cell: float, w: int) -> None:
        ink = self._ink(k)
        if g == "asterisk":
            r = cell * 0.36
            for a in (math.pi / 2, math.pi / 2 + math.pi / 3, math.pi / 2 - math.pi / 3):
                dx, dy = r * math.cos(a), r * math.sin(a)
                d.line((x - dx, y - dy, x + dx, y + dy), fill=ink, width=max(w, round(cell * 0.09)))
        elif g == "circle":
            r = cell * 0.27
            d.ellipse((x - r, y - r, x + r, y + r), outline=ink, width=w)
        elif g == "boxed":
            h = cell * 0.34
            d.rectangle((x - h, y - h, x + h, y + h), fill=PAPER, outline=ink, width=w)
            r = cell * 0.19
            d.ellipse((x - r, y - r, x + r, y + r), outline=ink, width=w)
        elif g == "block":
            h = cell * 0.34
            d.rectangle((x - h, y - h, x + h, y + h), fill=self._fill[k], outline=self._edge[k], width=w)
        else:
            r = cell * 0.3
            d.ellipse((x - r, y - r, x + r, y + r), fill=self._fill[k], outline=self._edge[k], width=w)

    def _draw_bodies(self, frame: Frame) -> Image.Image:
        arena = self._arena_bg.copy()
        d = ImageDraw.Draw(arena)
        xy = self._to_canvas(frame.plane(), self._ss) if frame.n else np.zeros((0, 2))
        cell = self.scale * self._ss
        bonds = np.asarray(frame.bonds, dtype=np.int64).reshape(-1, 2)
        bw = max(2, round(cell * 0.1))
        for a, b in bonds.tolist():  # bonds first: the link glyphs sit on top of their ends
            d.line((*xy[a], *xy[b]), fill=INK, width=bw)
        kinds = np.asarray(frame.kinds, dtype=np.int64)
        for i, (x, y) in enumerate(xy.tolist()):
            k = int(kinds[i])
            self._glyph(d, self._glyphs[k], k, x, y, cell, self._stroke)
        return arena

    def _swatch(self, d: ImageDraw.ImageDraw, cx: float, cy: float, idx: int | None) -> None:
        if idx is None:
            return
        cell = self._line_h * 0.9
        if idx < 0:
            d.line((cx - cell / 2, cy, cx + cell / 2, cy), fill=INK, width=max(2, round(cell / 8)))
            return
        self._glyph(d, self._glyphs[idx], idx, cx, cy, cell, max(1, round(cell / 14)))
