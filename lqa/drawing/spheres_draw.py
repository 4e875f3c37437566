"""Pictures of ``world spheres``: the liquid's painter in 2D; in 3D a view from above, back to front.

A 3D frame is drawn as its x–y projection seen from +z: spheres and bonds are sorted by depth
(z, a bond at its midpoint) and drawn from the lowest up, so nearer bodies cover farther ones,
and each is shaded by its depth (the farthest blended 55 % towards the background, the nearest
in its type's own colour), so that a shell's front and back read apart. Obstacles are drawn
the same way: spheres as discs at their depth, planes not at all (seen edge-on or face-on they
would hide the box). The strip on top (time, legend, counts) is the liquid painter's.

>>> import numpy as np
>>> from lqa import load_text
>>> from lqa.runtime.frame import Frame
>>> m = load_text("world spheres { dims 3; size 10 x 10 x 10 }\\ntype A { shape sphere 0.5 }\\n")
>>> f = Frame(0.0, np.array([[0.0, 0.0, -2.0], [0.3, 0.0, 2.0]]), np.zeros(2), np.zeros(2, dtype=np.int64),
...           np.zeros((0, 2), dtype=np.int64))
>>> p = SpheresPainter(m, pixels=200)
>>> p.render(f).size == p.size, p._shades(-5.0), p._shades(5.0)   # the far end faded, the near end not
(True, 0.55, 0.0)
"""
from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from lqa.drawing.colors import BOND_COLOR, RGB
from lqa.drawing.draw import ARENA_BG, WALL_COLOR, Painter, _shade
from lqa.runtime.frame import Frame

__all__ = ["SpheresPainter", "FAR_FADE"]

FAR_FADE = 0.55  # the farthest body's colour is this much of the way to the background


def _fade(c: RGB, k: float, to: RGB = ARENA_BG) -> RGB:
    """``c`` moved a fraction ``k`` of the way towards ``to``."""
    return tuple(int(round(a + (b - a) * k)) for a, b in zip(c, to))  # type: ignore[return-value]


class SpheresPainter(Painter):
    """The liquid's :class:`~lqa.drawing.draw.Painter` for discs; for spheres (a 3D world) a depth-sorted
    projection onto the x–y plane, shaded by depth."""

    def __init__(self, model, pixels: int = 600, resample: str = "lanczos") -> None:
        self.depth = float(model.world.depth) if int(getattr(model.world, "dims", 2)) == 3 else 0.0
        super().__init__(model, pixels=pixels, resample=resample)

    def _draw_geometry(self, arena: Image.Image) -> None:
        if not self.depth:
            return super()._draw_geometry(arena)
        # 3D obstacles are drawn with the bodies, at their depth

    def _swatch(self, d: ImageDraw.ImageDraw, cx: float, cy: float, idx: int | None) -> None:
        if idx is not None and idx >= 0 and self.model.types[idx].shape.kind == "sphere":
            r = self._line_h * 0.36
            d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=self._fill[idx], outline=self._edge[idx])
            return
        super()._swatch(d, cx, cy, idx)

    def _shades(self, z: float) -> float:
        """How far towards the background a body at depth z is drawn (0 nearest, FAR_FADE farthest)."""
        h = self.depth / 2
        return FAR_FADE * min(max((h - z) / (2 * h), 0.0), 1.0) if h > 0 else 0.0

    def _draw_bodies(self, frame: Frame) -> Image.Image:
        if not self.depth or frame.dims != 3:
            return super()._draw_bodies(frame)
        arena = self._arena_bg.copy()
        d = ImageDraw.Draw(arena)
        pos = np.asarray(frame.positions, dtype=float).reshape(-1, 3)
        kinds = np.asarray(frame.kinds, dtype=np.int64)
        xy = self._to_canvas(pos[:, :2], self._ss) if len(pos) else np.zeros((0, 2))
        s2 = self.scale * self._ss
        radius = np.array([t.shape.size for t in self.model.types] or [0.5])
        # items: (depth, order, what, index); bonds a little behind the two bodies they join
        items: list[tuple[float, int, str, int]] = [(float(z), 1, "body", i) for i, z in enumerate(pos[:, 2].tolist())]
        bonds = np.asarray(frame.bonds, dtype=np.int64).reshape(-1, 2)
        seg = np.zeros((len(bonds), 4))
        if len(bonds):
            a, b = pos[bonds[:, 0]], pos[bonds[:, 1]]
            dlt = b - a
            if self._wrap:  # the short way round, drawn from the first end
                box = np.array([*self._world, self.depth])
                dlt -= box * np.round(dlt / box)
            mid = a + dlt / 2
            seg = np.hstack((xy[bonds[:, 0]], xy[bonds[:, 0]] + dlt[:, :2] * np.array([s2, -s2])))
            items += [(float(z) - 1e-6, 0, "bond", m) for m, z in enumerate(mid[:, 2].tolist())]
        for ob_i, ob in enumerate(getattr(self.model, "obstacles", ())):
            if ob.kind == "sphere":
                items.append((float(ob.points[0][2]), 0, "obstacle", ob_i))
        items.sort()
        bw = self._bond_w
        ew = self._edge_w
        for z, _, what, i in items:
            fade = self._shades(z)
            if what == "body":
                k = int(kinds[i])
                r = float(radius[k]) * s2
                x, y = xy[i]
                fill = _fade(self._fill[k], fade)
                d.ellipse((x - r, y - r, x + r, y + r), fill=fill, outline=_shade(fill, 0.6), width=ew)
                hl = r * 0.35  # a highlight up and to the left: a sphere, not a disc
                d.ellipse((x - r * 0.55 - hl, y - r * 0.55 - hl, x - r * 0.55 + hl, y - r * 0.55 + hl),
                          fill=_fade(fill, 0.45, (255, 255, 255)))
            elif what == "bond":
                x0, y0, x1, y1 = seg[i].tolist()
                col = _fade(BOND_COLOR, fade)
                d.line((x0, y0, x1, y1), fill=col, width=bw)
            else:
                ob = self.model.obstacles[i]
                (x, y), = self._to_canvas(np.array([ob.points[0][:2]]), self._ss).tolist()
                r = ob.radius * s2
                d.ellipse((x - r, y - r, x + r, y + r), fill=_fade(WALL_COLOR, 0.25 + fade))
        return arena

    def _time_text(self, t: float) -> str:
        if not self.depth:
            return super()._time_text(t)
        return f"t = {t:.1f} s   (x-y, seen from +z)"
