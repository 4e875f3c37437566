"""The live viewer: NoDisplay without a screen, keys, and a short run under Xvfb if present."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from typing import Iterator

import numpy as np
import pytest

from lqa.drawing.draw import Painter
from lqa.runtime.frame import Frame
from lqa.lang.model import Model, ParticleType, Shape, World
from lqa.drawing.view import Controls, NoDisplay, Viewer, view

MODEL = Model("fake", World(), types=(
    ParticleType("K", shape=Shape("triangle", 1.6)),
    ParticleType("S", shape=Shape("circle", 0.5)),
    ParticleType("L", shape=Shape("square", 1.8), valence=2),
), placements=(), rules=())


class FakeSim:
    """The interface view() uses: t, step(), frame(), counts(), model."""

    def __init__(self) -> None:
        self.model = MODEL
        self.t = 0.0
        self.steps = 0
        self.pos = np.array([[0.0, 0.0], [5.0, 5.0], [-3.0, -4.0], [3.0, -4.0]])

    def step(self) -> None:
        self.steps += 1
        self.t += self.model.world.dt
        self.pos[1:] += 0.05

    def frame(self) -> Frame:
        return Frame(self.t, self.pos.copy(), np.zeros(4), np.array([0, 1, 2, 2]), np.array([[2, 3]]))

    def counts(self) -> dict[str, int]:
        return {"K": 1, "S": 1, "L": 2, "bonds": 1}


@pytest.fixture(scope="module")
def painter() -> Painter:
    return Painter(MODEL, pixels=200)


def test_no_display_raises(monkeypatch: pytest.MonkeyPatch, painter: Painter) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    with pytest.raises(NoDisplay, match="no DISPLAY is set; use lqa run --movie FILE.gif instead"):
        view(FakeSim(), painter)


def test_keys() -> None:
    c = Controls(steps_per_frame=1)
    c.key("minus")
    assert c.steps_per_frame == 1  # never below one
    for _ in range(20):
        c.key("plus")
    assert c.steps_per_frame == 4096  # capped
    c.key("KP_Subtract")
    assert c.steps_per_frame == 2048
    assert c.key("Right") == "step" and c.paused
    c.key("space")
    assert not c.paused
    c.key("Escape")
    assert c.quit


@pytest.fixture
def xvfb() -> Iterator[str]:
    """A private X server; its display number, as ":N"."""
    exe = shutil.which("Xvfb")
    if exe is None:
        pytest.skip("Xvfb is not installed")
    r, w = os.pipe()  # Xvfb writes the display number it picked to this pipe when ready
    # -noreset, and the pipe kept open: on a reset Xvfb writes the number again
    # and dies if it cannot.
    proc = subprocess.Popen([exe, "-displayfd", str(w), "-screen", "0", "800x700x24",
                             "-nolisten", "tcp", "-noreset"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        number = os.read(r, 16).decode().strip()
        if not number:
            pytest.skip("Xvfb did not start")
        yield f":{number}"
    finally:
        proc.terminate()
        proc.wait(5)
        os.close(r)


# Run in a child process: Tk keeps its X connection until the process ends,
# so stopping Xvfb under a live pytest would kill pytest with an XIO error.
CHILD = """
import sys
sys.path[:0] = [TESTS, ROOT]
from test_view import FakeSim, MODEL
from lqa.drawing.draw import Painter
from lqa.drawing.view import Viewer, view
painter = Painter(MODEL, pixels=200)

sim = FakeSim()
v = Viewer(sim, painter, fps=100, steps_per_frame=2)
v.run(frames=5)
assert v.frames_shown == 5 and sim.steps == 10, (v.frames_shown, sim.steps)

sim = FakeSim()
v = Viewer(sim, painter, fps=100, steps_per_frame=1)
def key(k):  # as typed into the focused window
    v.root.focus_force()
    v.root.event_generate("<KeyPress>", keysym=k, when="tail")
at_pause = []
v.root.after(80, lambda: key("space"))
v.root.after(120, lambda: at_pause.append(sim.steps))
v.root.after(150, lambda: key("s"))
v.root.after(170, lambda: key("plus"))
v.root.after(250, lambda: key("q"))
v.run()
assert v.controls.paused and v.controls.quit and v.controls.steps_per_frame == 2
assert sim.steps == at_pause[0] + 1, (sim.steps, at_pause)  # paused: only the single step

sim = FakeSim()
def boom():
    raise ZeroDivisionError("in step")
sim.step = boom
try:
    view(sim, painter, frames=3)
except ZeroDivisionError:
    print("OK")
"""


def test_runs_under_xvfb(xvfb: str) -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    code = f"TESTS, ROOT = {here!r}, {os.path.dirname(here)!r}\n" + CHILD
    env = dict(os.environ, DISPLAY=xvfb)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0 and out.stdout.strip() == "OK", out.stderr[-2000:]
