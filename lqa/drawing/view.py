"""Watch a simulation live in a window (tkinter, fed with :class:`~lqa.drawing.draw.Painter` images).

Keys: space pause/resume, ``s`` or Right single step (pauses), ``+``/``-``
doubles/halves the steps per frame, ``q``/Escape quits. Without a display
:func:`view` raises :class:`NoDisplay`, whose message the CLI can print.

>>> # from lqa.drawing.draw import Painter
>>> # view(sim, Painter(sim.model), fps=30)
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Protocol

from lqa.drawing.draw import Painter
from lqa.runtime.frame import Frame

__all__ = ["view", "Viewer", "Controls", "NoDisplay", "Sim"]

NO_DISPLAY_HINT = "use lqa run --movie FILE.gif instead"
MAX_STEPS_PER_FRAME = 4096


class NoDisplay(RuntimeError):
    """There is no screen to open a window on (no DISPLAY, or Tk could not start)."""


class Sim(Protocol):
    """What :func:`view` needs of a simulation."""

    t: float
    model: Any

    def step(self) -> None: ...
    def frame(self) -> Frame: ...
    def counts(self) -> dict[str, int]: ...


@dataclass
class Controls:
    """The viewer's state and what each key does to it, apart from any window.

    >>> c = Controls(steps_per_frame=2)
    >>> c.key("plus"); c.steps_per_frame
    4
    >>> c.key("space"); c.paused
    True
    >>> c.key("s"), c.key("q"), c.quit
    ('step', None, True)
    """

    steps_per_frame: int = 1
    paused: bool = False
    quit: bool = False

    def key(self, keysym: str) -> str | None:
        """Apply one key (a Tk keysym); returns "step" when one single step is due."""
        if keysym == "space":
            self.paused = not self.paused
        elif keysym in ("s", "S", "Right"):
            self.paused = True  # a step is only meaningful with the clock stopped
            return "step"
        elif keysym in ("plus", "KP_Add", "equal"):  # '=' is '+' without shift
            self.steps_per_frame = min(MAX_STEPS_PER_FRAME, self.steps_per_frame * 2)
        elif keysym in ("minus", "KP_Subtract", "underscore"):
            self.steps_per_frame = max(1, self.steps_per_frame // 2)
        elif keysym in ("q", "Q", "Escape"):
            self.quit = True
        return None


def _check_display() -> None:
    # Tk on Linux/BSD talks to X; without DISPLAY it would fail with a raw TclError.
    if sys.platform not in ("win32", "darwin") and not os.environ.get("DISPLAY"):
        raise NoDisplay(f"lqa view needs a display: no DISPLAY is set; {NO_DISPLAY_HINT}")


def _default_steps(sim: Sim, fps: float) -> int:
    """Steps per frame that run the model at about real time."""
    try:
        dt = float(sim.model.world.dt)
    except AttributeError:
        return 1
    return max(1, round(1.0 / (fps * dt))) if dt > 0 else 1


class Viewer:
    """A Tk window that steps ``sim`` and shows ``painter``'s picture of it.

    >>> # Viewer(sim, Painter(sim.model)).run()   # what view() does
    """

    def __init__(self, sim: Sim, painter: Painter, fps: float = 30,
                 steps_per_frame: int | None = None) -> None:
        _check_display()
        try:
            import tkinter as tk

            from PIL import ImageTk
        except ImportError as e:
            raise NoDisplay(f"lqa view needs a display: tkinter is missing ({e}); {NO_DISPLAY_HINT}") from None
        try:
            self.root = tk.Tk()
        except tk.TclError as e:
            raise NoDisplay(f"lqa view needs a display: {e}; {NO_DISPLAY_HINT}") from None
        self.sim, self.painter = sim, painter
        self.fps = float(fps)
        self.controls = Controls(steps_per_frame or _default_steps(sim, self.fps))
        self.frames_shown = 0
        self.error: BaseException | None = None
        self._limit: int | None = None
        self._dirty = True

        title = getattr(sim.model, "title", "") or "lqa"
        self.root.title(f"lqa view: {title}")
        self.root.configure(background="#eceef0")
        self._photo = ImageTk.PhotoImage("RGB", painter.size)
        self._image = tk.Label(self.root, image=self._photo, borderwidth=0)
        self._image.pack()
        self._status = tk.Label(self.root, anchor="w", font=("TkDefaultFont", 10),
                                background="#eceef0", foreground="#202428")
        self._status.pack(fill="x", padx=6, pady=3)
        self.root.bind("<Key>", self._on_key)
        self.root.protocol("WM_DELETE_WINDOW", self.close)
        # Errors in callbacks (and Ctrl-C, which Python raises in one) would
        # otherwise be printed by Tk and the loop would go on: keep and re-raise.
        self.root.report_callback_exception = self._on_error  # type: ignore[method-assign]

    # -- Tk callbacks
    def _on_key(self, event: Any) -> None:
        self.key(event.keysym)

    def _on_error(self, et: type[BaseException], e: BaseException, tb: Any) -> None:
        self.error = e
        self.close()

    def key(self, keysym: str) -> None:
        """Act on a key as if pressed in the window."""
        if self.controls.key(keysym) == "step":
            self.sim.step()
        self._dirty = True
        if self.controls.quit:
            self.close()

    def close(self) -> None:
        """Leave the main loop; :meth:`run` then destroys the window."""
        self.controls.quit = True
        self.root.quit()

    def _show(self) -> None:
        self._photo.paste(self.painter.render(self.sim.frame(), self.sim.counts()))
        c = self.controls
        state = "paused" if c.paused else "running"
        self._status.configure(
            text=f"{state} \u00b7 t = {self.sim.t:.2f} s \u00b7 {c.steps_per_frame} step{'s' * (c.steps_per_frame > 1)}/frame"
            "   \u2014 space pause \u00b7 s/\u2192 step \u00b7 +/\u2212 speed \u00b7 q quit")
        self._dirty = False

    def _tick(self) -> None:
        if self.controls.quit:
            return
        start = time.perf_counter()
        if not self.controls.paused:
            for _ in range(self.controls.steps_per_frame):
                self.sim.step()
            self._dirty = True
        if self._dirty:  # paused and untouched: nothing new to draw
            self._show()
        if self.frames_shown == 0:
            # Keys should work at once, without a click into the window first.
            self.root.focus_force()
        self.frames_shown += 1
        if self._limit is not None and self.frames_shown >= self._limit:
            self.close()
            return
        spent = (time.perf_counter() - start) * 1000
        self.root.after(max(1, round(1000 / self.fps - spent)), self._tick)

    def run(self, frames: int | None = None) -> None:
        """Show the window until quit (or for ``frames`` frames), then close it."""
        self._limit = frames
        try:
            self.root.after(0, self._tick)
            self.root.mainloop()
        finally:
            try:
                self.root.destroy()
            except Exception:  # already gone with the window manager's close
                pass
        if self.error is not None:
            raise self.error


def view(sim: Sim, painter: Painter, fps: float = 30, *, frames: int | None = None,
         steps_per_frame: int | None = None) -> None:
    """Open a window and run ``sim`` in it until the user quits.

    ``steps_per_frame`` defaults to about real time (1 / (fps * dt)); ``frames``
    stops after that many frames (for demos and tests). Raises
    :class:`NoDisplay` when there is no screen.

    >>> # view(sim, Painter(sim.model, pixels=700))
    """
    Viewer(sim, painter, fps=fps, steps_per_frame=steps_per_frame).run(frames)
