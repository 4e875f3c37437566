"""Pictures of the world: snapshots, GIF/MP4 movies, drawn with PIL alone.

A :class:`Painter` turns a :class:`~lqa.runtime.frame.Frame` into an RGB image the way
figure 1 of Battle's paper shows the world: a red triangle catalyst, light
circles of substrate, orange square links and bonds as blue lines, inside a
dark wall, with the time, a legend and the counts in a strip on top.
PIL.ImageDraw is used directly (not matplotlib) so a movie of hundreds of
frames stays cheap: about 10-30 ms a frame at 600 pixels.

>>> import numpy as np
>>> from lqa.lang.model import Model, World, ParticleType, Shape
>>> m = Model("demo", World(), types=(ParticleType("S", shape=Shape("circle", 0.5)),),
...           placements=(), rules=())
>>> f = Frame(t=1.5, positions=np.zeros((1, 2)), angles=np.zeros(1),
...           kinds=np.zeros(1, dtype=np.int64), bonds=np.zeros((0, 2), dtype=np.int64))
>>> p = Painter(m, pixels=200)
>>> p.render(f).size == p.size
True
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
from pathlib import Path
from types import TracebackType
from typing import IO, Mapping

import numpy as np
from PIL import GifImagePlugin, Image, ImageChops, ImageColor, ImageDraw, ImageFont

from lqa.drawing.colors import (BOND_COLOR, CATALYST_COLOR, LINK_COLOR, PALETTE, SUBSTRATE_COLOR,  # noqa: F401
                                RGB, _hex, _rgb, _role, type_colors)
from lqa.runtime.frame import Frame
from lqa.lang.model import Model, ParticleType

__all__ = [
    "Painter",
    "make_painter",
    "MovieWriter",
    "save_snapshot",
    "type_colors",
    "ffmpeg_exe",
    "MOVIE_SUFFIXES",
]

# ---- colours -------------------------------------------------------------
# Each type's colour comes from lqa.drawing.colors (type_colors), the one source that plots use too.
WALL_COLOR: RGB = (34, 38, 44)
ARENA_BG: RGB = (252, 252, 249)
STRIP_BG: RGB = (236, 237, 240)
TEXT_COLOR: RGB = (20, 22, 26)
TITLE_COLOR: RGB = (90, 94, 102)
STRIP_LINE: RGB = (200, 202, 208)

SS = 2  # supersampling: draw bodies at 2x, downsample for smooth edges


def _shade(c: RGB, k: float) -> RGB:
    """Darker (k < 1) version of a colour, for outlines that separate touching bodies."""
    return (int(c[0] * k), int(c[1] * k), int(c[2] * k))


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    # DejaVu is on most Linux systems; PIL's own scalable default otherwise.
    for name in ("DejaVuSans.ttf", "Arial.ttf", "Helvetica.ttc"):
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            pass
    try:
        return ImageFont.load_default(size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


def _disc_drawer(d: ImageDraw.ImageDraw, fill: RGB, edge: RGB, width: int):
    """``d.ellipse(box, fill, edge, width)`` for many discs of one colour: the inks are looked up once.

    ImageDraw.ellipse maps both colours to inks on every call (a palette lookup each
    in a "P" image), which is most of the cost of a frame of 700 discs; the drawing
    itself is the same two calls of PIL's C core.
    """
    core = getattr(d, "draw", None)
    try:
        ink, fill_ink = d._getink(edge, fill)
        core.draw_ellipse  # noqa: B018 - present in every Pillow since 2.x
    except AttributeError:  # a Pillow without these internals: the public call
        return lambda box: d.ellipse(box, fill=fill, outline=edge, width=width)

    def disc(box) -> None:
        core.draw_ellipse(box, fill_ink, 1)
        if width and ink != fill_ink:
            core.draw_ellipse(box, ink, 0, width)
    return disc


# ---- the painter ---------------------------------------------------------
class Painter:
    """Renders frames of one model to RGB images ``pixels`` wide.

    The height follows the arena's aspect plus the top strip; both are even so
    the images also suit H.264. ``resample="box"`` trades LANCZOS for a plain
    2x2 average, about 20 ms a frame less at 600 pixels. ``resample="none"``
    draws once at full size without antialiasing, into a palette ("P") image
    of the painter's own colours: the flat style of movies, a fifth of the
    drawing time and a GIF a third the size (docs/performance.md, "Pictures").
    ``world_to_pixel`` maps world points (y up,
    origin at the arena's centre) to image pixels (y down).

    >>> from lqa.lang.model import Model, World, ParticleType
    >>> p = Painter(Model("m", World(size=(30, 30)), (ParticleType("S"),), (), ()), pixels=300)
    >>> x0, y0, x1, y1 = p.arena_box
    >>> p.size[0], p.world_to_pixel(np.array([[0.0, 0.0]])).tolist() == [[(x0 + x1) / 2, (y0 + y1) / 2]]
    (300, True)
    """

    def __init__(self, model: Model, pixels: int = 600, resample: str = "lanczos") -> None:
        if pixels < 100:
            raise ValueError(f"pixels must be at least 100, got {pixels}")
        if resample not in ("lanczos", "box", "none"):
            raise ValueError(f"resample must be 'lanczos', 'box' or 'none', got {resample!r}")
        # "box" (a 2x2 average) looks alike and is ~8x quicker to downsample:
        # for a live view of many bodies. "none" is flat: drawn at 1x into palette indices.
        self.resample = resample
        self.flat = resample == "none"
        self._ss = 1 if self.flat else SS
        self.model = model
        self.colors = type_colors(model)
        self._fill: list[RGB] = [_rgb(self.colors[t.name], t.name) for t in model.types]
        self._edge: list[RGB] = [_shade(c, 0.55) for c in self._fill]
        w_world, h_world = (float(v) for v in model.world.size)
        self._world = (w_world, h_world)
        self._wrap = model.world.boundary in ("wrap", "periodic", "torus")

        width = pixels + pixels % 2
        self.font = _font(max(10, round(width / 46)))
        self._line_h = round(self.font.size * 1.55) if hasattr(self.font, "size") else 18
        self._wall = max(3, round(width / 150))
        margin = self._wall + max(4, round(width / 100))
        # pixels per world unit: the arena fits a pixels x pixels square, so a
        # tall world does not make a tall image
        self.scale = (width - 2 * margin) / max(w_world, h_world)
        arena_w = round(w_world * self.scale)
        arena_h = round(h_world * self.scale)
        self._pad = max(4, round(width / 120))
        rows = self._layout_rows(width)
        strip_h = rows * self._line_h + 2 * self._pad
        height = strip_h + arena_h + 2 * margin - self._pad
        height += height % 2
        self.size = (width, height)
        x0 = (width - arena_w) // 2
        y0 = strip_h + margin - self._pad
        self.arena_box = (x0, y0, x0 + arena_w, y0 + arena_h)  # left, top, right, bottom
        self._strip_h = strip_h

        # The static parts, drawn once: strip, walls, and an empty 2x arena.
        self._base = self._blank(self.size, ARENA_BG)
        d = ImageDraw.Draw(self._base)
        d.rectangle((0, 0, width, strip_h - 1), fill=STRIP_BG)
        d.line((0, strip_h - 1, width, strip_h - 1), fill=STRIP_LINE)
        w = self._wall
        d.rectangle((x0 - w, y0 - w, x0 + arena_w + w - 1, y0 + arena_h + w - 1), fill=WALL_COLOR)
        self._arena_bg = self._blank((arena_w * self._ss, arena_h * self._ss), ARENA_BG)
        self._draw_geometry(self._arena_bg)
        # Unit-size polygon corners per type, rotated per body at draw time.
        self._verts = [np.asarray(t.shape.vertices(), dtype=float).reshape(-1, 2) for t in model.types]
        s2 = self.scale * self._ss
        self._bond_w = max(2, round(min(6.0, max(1.5, 0.14 * self.scale)) * self._ss))
        self._edge_w = max(1, round(0.06 * s2)) if s2 > 12 else 1

    # -- images
    def palette_colors(self) -> list[RGB]:
        """Every colour this painter draws with when flat: the palette of its "P" images."""
        keys: list[RGB] = [ARENA_BG, STRIP_BG, WALL_COLOR, TEXT_COLOR, BOND_COLOR, TITLE_COLOR, STRIP_LINE]
        for f, e in zip(self._fill, self._edge):
            keys += [f, e]
        return list(dict.fromkeys(keys))[:256]

    def _blank(self, size: tuple[int, int], color: RGB) -> Image.Image:
        """A new image of one colour: RGB, or a "P" image of :meth:`palette_colors` when flat.

        ImageDraw maps RGB inks to palette indices itself, so every drawing
        method serves both kinds of image.
        """
        if not self.flat:
            return Image.new("RGB", size, color)
        colors = self.palette_colors()
        im = Image.new("P", size, colors.index(color) if color in colors else 0)
        im.putpalette([v for c in colors for v in c])
        return im

    # -- geometry
    def _draw_geometry(self, arena: Image.Image) -> None:
        """The static scene, once: outside a circular arena in the wall's colour, then the obstacles."""
        d = ImageDraw.Draw(arena)
        ss = self._ss
        s2 = self.scale * ss
        region = self.model.world.arena
        if region.kind == "disc":
            d.rectangle((0, 0, arena.size[0], arena.size[1]), fill=WALL_COLOR)
            (cx, cy), = self._to_canvas(np.array([region.center]), ss).tolist()
            r = region.radius * s2
            d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=ARENA_BG)
        for ob in getattr(self.model, "obstacles", ()):
            pts = self._to_canvas(np.array(ob.points, dtype=float), ss)
            if ob.kind == "circle":
                (x, y), r = pts[0].tolist(), ob.radius * s2
                d.ellipse((x - r, y - r, x + r, y + r), fill=WALL_COLOR)
            elif ob.kind == "segment":
                (x0, y0), (x1, y1) = pts.tolist()
                r = ob.radius * s2
                d.line((x0, y0, x1, y1), fill=WALL_COLOR, width=max(1, round(2 * r)))
                for x, y in ((x0, y0), (x1, y1)):  # round caps, as the engine's segments have
                    d.ellipse((x - r, y - r, x + r, y + r), fill=WALL_COLOR)
            else:
                d.polygon([tuple(q) for q in pts.tolist()], fill=WALL_COLOR)

    def world_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) world points to (N, 2) pixels of the rendered image (y down)."""
        return self._to_canvas(points, 1) + np.array(self.arena_box[:2], dtype=float)

    def _to_canvas(self, points: np.ndarray, ss: int) -> np.ndarray:
        """World points to pixels of the arena alone, drawn ``ss`` times larger."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        w, h = self._world
        s = self.scale * ss
        return np.column_stack(((p[:, 0] + w / 2) * s, (h / 2 - p[:, 1]) * s))

    # -- the strip
    def _entries(self, counts: Mapping[str, int], labels: bool = True) -> list[tuple[str, int | None]]:
        """Legend entries (text, type index or -1 for bonds or None) in order."""
        out: list[tuple[str, int | None]] = []
        for i, t in enumerate(self.model.types):
            name = t.name if not labels or not t.label or t.label == t.name else f"{t.name} {t.label}"
            out.append((f"{name}: {counts.get(t.name, 0)}", i))
        if counts.get("bonds", 0) or any(t.valence > 0 for t in self.model.types):  # else noise
            out.append((f"bonds: {counts.get('bonds', 0)}", -1))
        known = {t.name for t in self.model.types} | {"bonds"}
        out += [(f"{k}: {v}", None) for k, v in counts.items() if k not in known]
        return out

    def _entry_w(self, text: str) -> float:
        # swatch, text, then a gap before the next entry
        return self._line_h + ImageDraw.Draw(self._probe()).textlength(text, font=self.font) + self._line_h * 0.7

    def _probe(self) -> Image.Image:
        if not hasattr(self, "_probe_im"):
            self._probe_im = Image.new("RGB", (1, 1))
        return self._probe_im

    def _layout_rows(self, width: int) -> int:
        """Rows the strip needs: time and title, then the legend with room for
        four-digit counts, so every frame of a movie has one size."""
        big = {t.name: 9999 for t in self.model.types} | {"bonds": 9999}
        return 1 + len(self._flow(self._entries(big), width))

    def _flow(self, entries: list[tuple[str, int | None]], width: int) -> list[list]:
        """Legend entries placed left to right, wrapped into rows: [[(x, text, idx)]]."""
        rows: list[list] = [[]]
        x = float(self._pad)
        for text, idx in entries:
            w = self._entry_w(text)
            if x + w - self._line_h * 0.7 > width - self._pad and rows[-1]:
                rows.append([])
                x = float(self._pad)
            rows[-1].append((x, text, idx))
            x += w
        return rows

    def _title(self, width: float) -> str:
        """The model's title, cut with an ellipsis to fit ``width`` pixels."""
        if not hasattr(self, "_title_cache"):
            d = ImageDraw.Draw(self._probe())
            title = self.model.title or ""
            while title and d.textlength(title, font=self.font) > width:
                title = title[:-2] + "\u2026" if len(title) > 2 else ""
            self._title_cache = title
        return self._title_cache

    def _swatch(self, d: ImageDraw.ImageDraw, cx: float, cy: float, idx: int | None) -> None:
        r = self._line_h * 0.36
        if idx is None:
            return
        if idx < 0:  # a bond: two small links joined by a blue line
            d.line((cx - r, cy, cx + r, cy), fill=BOND_COLOR, width=max(2, round(r / 3)))
            return
        kind = self.model.types[idx].shape.kind
        fill, edge = self._fill[idx], self._edge[idx]
        if kind == "circle":
            d.ellipse((cx - r, cy - r, cx + r, cy + r), fill=fill, outline=edge)
        elif kind == "square":
            d.rectangle((cx - r * 0.85, cy - r * 0.85, cx + r * 0.85, cy + r * 0.85), fill=fill, outline=edge)
        else:
            pts = [(cx + r * math.cos(a), cy - r * math.sin(a)) for a in (math.pi / 2, math.pi * 7 / 6, math.pi * 11 / 6)]
            d.polygon(pts, fill=fill, outline=edge)

    def _time_text(self, t: float) -> str:
        return f"t = {t:.1f} s"

    def _draw_time(self, im: Image.Image, t: float) -> None:
        d = ImageDraw.Draw(im)
        d.text((self._pad, self._pad + self._line_h / 2), self._time_text(t), font=self.font, fill=TEXT_COLOR,
               anchor="lm")

    def _with_legend(self, counts: Mapping[str, int]) -> Image.Image:
        """The static picture with the title and legend for these counts drawn in: kept while the
        counts stay the same, as they do over most frames of a movie, so text is drawn once."""
        key = tuple(counts.items())
        if getattr(self, "_legend_key", None) != key:
            self._legend_im = self._base.copy()
            self._draw_legend(self._legend_im, counts)
            self._legend_key = key
        return self._legend_im

    def _draw_legend(self, im: Image.Image, counts: Mapping[str, int]) -> None:
        d = ImageDraw.Draw(im)
        width = self.size[0]
        cy0 = self._pad + self._line_h / 2
        title = self._title(width * 0.62)
        if title:
            d.text((width - self._pad, cy0), title, font=self.font, fill=TITLE_COLOR, anchor="rm")
        max_rows = (self._strip_h - 2 * self._pad) // self._line_h - 1
        rows = self._flow(self._entries(counts), width)
        if len(rows) > max_rows:  # big counts: the labels go first, to keep the counts
            rows = self._flow(self._entries(counts, labels=False), width)
        for r, row in enumerate(rows[:max_rows]):  # extra rows are dropped: the size is fixed
            cy = cy0 + (r + 1) * self._line_h
            for x, text, idx in row:
                self._swatch(d, x + self._line_h / 2, cy, idx)
                d.text((x + self._line_h * 1.05, cy), text, font=self.font, fill=TEXT_COLOR, anchor="lm")

    # -- bodies
    def _draw_bodies(self, frame: Frame) -> Image.Image:
        arena = self._arena_bg.copy()
        d = ImageDraw.Draw(arena)
        kinds = np.asarray(frame.kinds, dtype=np.int64)
        xy = self._to_canvas(frame.plane(), self._ss) if frame.n else np.zeros((0, 2))
        s2 = self.scale * self._ss
        ew = self._edge_w
        for k, t in enumerate(self.model.types):
            sel = np.flatnonzero(kinds == k)
            if not sel.size:
                continue
            fill, edge = self._fill[k], self._edge[k]
            if t.shape.kind == "circle" or not len(self._verts[k]):  # unknown shapes: their disc
                r = t.shape.radius * s2
                disc = _disc_drawer(d, fill, edge, ew)
                for x, y in xy[sel].tolist():
                    disc((x - r, y - r, x + r, y + r))
                continue
            v = self._verts[k] * s2  # (V, 2)
            a = np.asarray(frame.angles, dtype=float)[sel]
            c, s = np.cos(a)[:, None], np.sin(a)[:, None]
            # Rotate counter-clockwise in the world, then flip y for the image.
            px = xy[sel, 0:1] + v[None, :, 0] * c - v[None, :, 1] * s
            py = xy[sel, 1:2] - (v[None, :, 0] * s + v[None, :, 1] * c)
            pts = np.stack((px, py), axis=2).reshape(len(sel), -1)
            for row in pts.tolist():
                d.polygon(row, fill=fill, outline=edge, width=ew)
        bonds = np.asarray(frame.bonds, dtype=np.int64).reshape(-1, 2)
        if bonds.size:
            a, b = xy[bonds[:, 0]], xy[bonds[:, 1]]
            segs = [np.hstack((a, b))]
            if self._wrap:  # draw the short way round, from each end, across the seam
                size = np.array(self._world) * s2
                dlt = b - a
                dlt -= size * np.round(dlt / size)
                segs = [np.hstack((a, a + dlt)), np.hstack((b - dlt, b))]
            r = self._bond_w / 2
            for seg in segs:
                for x0, y0, x1, y1 in seg.tolist():
                    d.line((x0, y0, x1, y1), fill=BOND_COLOR, width=self._bond_w)
                    # round ends, so a chain of bonds reads as one smooth line
                    d.ellipse((x0 - r, y0 - r, x0 + r, y0 + r), fill=BOND_COLOR)
                    d.ellipse((x1 - r, y1 - r, x1 + r, y1 + r), fill=BOND_COLOR)
        return arena

    def render(self, frame: Frame, counts: Mapping[str, int] | None = None) -> Image.Image:
        """The picture of one frame; ``counts`` (as ``sim.counts()``) defaults to the frame's own.

        >>> from lqa.lang.model import Model, World, ParticleType
        >>> p = Painter(Model("m", World(), (ParticleType("S"),), (), ()), pixels=120)
        >>> f = Frame(0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, int), np.zeros((0, 2), int))
        >>> p.render(f).mode
        'RGB'
        """
        if counts is None:
            counts = self.counts(frame)
        im = self._with_legend(counts).copy()
        x0, y0, x1, y1 = self.arena_box
        arena = self._draw_bodies(frame)
        if self.resample == "box":
            arena = arena.reduce(SS)
        elif self.resample == "lanczos":
            arena = arena.resize((x1 - x0, y1 - y0), Image.Resampling.LANCZOS)  # flat: drawn at its own size
        im.paste(arena, (x0, y0))
        self._draw_time(im, frame.t)
        return im

    def counts(self, frame: Frame) -> dict[str, int]:
        """Bodies of each type and bonds in a frame, as ``sim.counts()`` gives them."""
        n = np.bincount(np.asarray(frame.kinds, dtype=np.int64), minlength=len(self.model.types))
        out = {t.name: int(n[i]) for i, t in enumerate(self.model.types)}
        out["bonds"] = int(np.asarray(frame.bonds).reshape(-1, 2).shape[0])
        return out

    def palette_image(self) -> Image.Image:
        """A 256-colour "P" image whose palette holds this painter's colours and their blends.

        One fixed palette for a whole GIF: no flicker between frames and a
        cheap nearest-colour mapping per frame instead of a fresh quantisation.
        A flat painter's palette is just its own colours: its frames need no mapping.
        """
        if self.flat:
            p = Image.new("P", (1, 1))
            p.putpalette([v for c in self.palette_colors() for v in c])
            return p
        keys = self.palette_colors()[:128]
        # Blends that antialiasing makes: every key with every other, at a few steps.
        blends = []
        steps = np.linspace(0, 1, 9)[1:-1]
        k = np.array(keys, dtype=float)
        for i in range(len(k)):
            for j in range(i + 1, len(k)):
                blends.append(k[i] + (k[j] - k[i]) * steps[:, None])
        spare = 256 - len(keys)
        colors = list(keys)
        if blends and spare > 0:
            b = np.clip(np.vstack(blends).round(), 0, 255).astype(np.uint8)
            sample = Image.fromarray(b.reshape(1, -1, 3), "RGB")
            q = sample.quantize(min(spare, 256), method=Image.Quantize.MEDIANCUT)
            pal = q.getpalette()[: 3 * spare]
            colors += [tuple(pal[i : i + 3]) for i in range(0, len(pal), 3)]
        colors = colors[:256]
        flat = [v for c in colors for v in c]
        flat += flat[-3:] * (256 - len(colors))
        p = Image.new("P", (1, 1))
        p.putpalette(flat)
        return p


def make_painter(model: Model, **options) -> Painter:
    """The painter that the model's engine declares: :class:`Painter`, or the lattice's Figure 2 style."""
    from importlib import import_module

    from lqa.engines import engine_class

    module, name = engine_class(model).painter.split(":")
    return getattr(import_module(module), name)(model, **options)


def save_snapshot(painter: Painter, frame: Frame, path: str | os.PathLike,
                  counts: Mapping[str, int] | None = None) -> Path:
    """Write one picture; the format follows the extension (.png, .jpg, .webp, ...).

    >>> # save_snapshot(Painter(model), sim.frame(), "world.png")
    """
    path = Path(path)
    im = painter.render(frame, counts)
    try:
        im.save(path)
    except ValueError as e:  # PIL's "unknown file extension"
        raise ValueError(f"cannot save a picture as {path.name!r}: {e}; use .png") from None
    return path


# ---- movies --------------------------------------------------------------
MOVIE_SUFFIXES = (".gif", ".mp4")


def ffmpeg_exe() -> str | None:
    """Path of an ffmpeg binary: imageio-ffmpeg's bundled one, else one on PATH, else None."""
    try:
        import imageio_ffmpeg  # type: ignore[import-not-found]

        return imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:  # not installed, or its binary missing
        return shutil.which("ffmpeg")


class MovieWriter:
    """Write frames to a ``.gif`` (PIL) or ``.mp4`` (ffmpeg) as they come.

    Frames go to the file as they are added, so memory stays flat however long
    the run, and what was written survives a crash: ``close()`` (run by the
    ``with`` block even on an exception or Ctrl-C) finishes the file. An
    ``.mp4`` without ffmpeg raises RuntimeError here, before any run starts.

    >>> # with MovieWriter("run.gif", Painter(model), fps=10) as movie:
    >>> #     for _ in range(100):
    >>> #         sim.step(); movie.add(sim.frame())
    """

    def __init__(self, path: str | os.PathLike, painter: Painter, fps: float = 10) -> None:
        self.path = Path(path)
        self.painter = painter
        self.fps = float(fps)
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.frames = 0
        self._closed = False
        self._fp: IO[bytes] | None = None
        self._proc: subprocess.Popen | None = None
        self._prev: Image.Image | None = None
        suffix = self.path.suffix.lower()
        if suffix == ".gif":
            self._open_gif()
        elif suffix == ".mp4":
            self._open_mp4()
        else:
            raise ValueError(f"cannot write a movie as {self.path.name!r}: use .gif or .mp4")

    # -- GIF: a global palette and one image block per frame, streamed
    def _open_gif(self) -> None:
        self._palette = self.painter.palette_image()
        self._palette_list = self._palette.getpalette()
        # GIF counts in 1/100 s and viewers slow anything under 2/100 s down to 1/10 s.
        self._delay_cs = max(2, round(100 / self.fps))
        self._fp = open(self.path, "wb")
        w, h = self.painter.size
        pal = bytes(self._palette.getpalette()[:768])
        self._fp.write(b"GIF89a" + w.to_bytes(2, "little") + h.to_bytes(2, "little")
                       + bytes((0xF7, 0, 0)) + pal.ljust(768, b"\0"))
        # NETSCAPE2.0 application block: loop forever.
        self._fp.write(b"!\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")

    def _add_gif(self, im: Image.Image) -> None:
        if im.mode == "P" and im.getpalette() == self._palette_list:
            q = im  # a flat painter's frame is already in the movie's palette
        else:
            q = im.convert("RGB").quantize(palette=self._palette, dither=Image.Dither.NONE)
        offset = (0, 0)
        part = q
        if self._prev is not None:
            # Only the changed rectangle: the strip and walls rarely change.
            bbox = ImageChops.difference(self._prev, q).getbbox() or (0, 0, 1, 1)
            part = q.crop(bbox)
            offset = bbox[:2]
        self._prev = q
        # disposal 1: leave the frame in place so the next, cropped, one overlays it.
        chunks = GifImagePlugin.getdata(part, offset, duration=self._delay_cs * 10, disposal=1)
        assert self._fp is not None
        self._fp.write(b"".join(chunks))  # one write: a Ctrl-C cannot leave half a frame

    # -- MP4: raw RGB frames piped to ffmpeg
    def _open_mp4(self) -> None:
        exe = ffmpeg_exe()
        if exe is None:
            raise RuntimeError(
                "mp4 needs ffmpeg: none found (pip install imageio-ffmpeg, or put ffmpeg on PATH); use .gif"
            )
        w, h = self.painter.size
        cmd = [exe, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{w}x{h}", "-r", f"{self.fps:g}", "-i", "-",
               "-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(self.path)]
        # A session of its own: Ctrl-C must reach only us, so close() can still
        # let ffmpeg finish the file rather than leave it without its index.
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE,
                                      start_new_session=True)

    def _add_mp4(self, im: Image.Image) -> None:
        assert self._proc is not None and self._proc.stdin is not None
        try:
            self._proc.stdin.write(im.tobytes())
        except BrokenPipeError:
            err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
            raise RuntimeError(f"ffmpeg stopped: {err.strip() or 'no message'}") from None

    # -- public
    def add(self, frame: Frame, counts: Mapping[str, int] | None = None) -> None:
        """Render one frame and append it to the movie."""
        self.add_image(self.painter.render(frame, counts))

    def add_image(self, im: Image.Image) -> None:
        """Append an already rendered picture (of the painter's size)."""
        if self._closed:
            raise ValueError("the movie is closed")
        if im.size != self.painter.size:
            raise ValueError(f"image is {im.size}, the movie is {self.painter.size}")
        if self._fp is not None:
            self._add_gif(im)
        else:
            self._add_mp4(im.convert("RGB"))
        self.frames += 1

    def close(self) -> None:
        """Finish the file with what it has; a movie with no frames leaves no file."""
        if self._closed:
            return
        self._closed = True
        if self._fp is not None:
            self._fp.write(b";")  # GIF trailer
            self._fp.close()
            if self.frames == 0:
                self.path.unlink(missing_ok=True)
        if self._proc is not None:
            assert self._proc.stdin is not None
            try:
                self._proc.stdin.close()
            except BrokenPipeError:
                pass
            rc = self._proc.wait()
            err = self._proc.stderr.read().decode(errors="replace") if self._proc.stderr else ""
            if self.frames == 0:
                self.path.unlink(missing_ok=True)
            elif rc != 0:
                raise RuntimeError(f"ffmpeg failed ({rc}): {err.strip()}")

    def __enter__(self) -> "MovieWriter":
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
