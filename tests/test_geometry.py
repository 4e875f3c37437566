"""Issue 9 item 4: obstacles and inner walls, a circular arena, placement regions, and their errors."""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import make_engine
from lqa.lang.geometry import Obstacle, clearance, inner_area
from lqa.lang.model import Region
from lqa.lang.source import ModelErrors
from tests.conftest import MODELS


def errors_of(text: str) -> list:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "g.lqa")
    return info.value.errors


def one_error(text: str, needle: str, line: int) -> None:
    errs = errors_of(text)
    hits = [e for e in errs if needle in e.message]
    assert hits, [e.message for e in errs]
    assert hits[0].span.line == line, (hits[0].span, hits[0].message)


# ---- the language --------------------------------------------------------------
def test_obstacle_and_region_forms_parse():
    m = load_text("""
world { size 20 x 20; boundary circle }
type A { shape circle 0.3 }
wall (-5, 0) (5, 0) (5, -3) thickness 0.3 friction 0.1
wall (-6, 6) (-4, 6)
obstacle circle 0.4 at (0, 5) (1, 4) elasticity 0.5
obstacle polygon (0, -6) (2, -6) (1, -4)
obstacle box (-8, -1) (-7, 1)
place 5 A random in box (-3, 2) (3, 4)
place 5 A random in disc 2 at (-4, -5)
place 3 A random within 2 of (4, 6)
place 4 A random in box 6 x 2 at (0, -8)
""")
    kinds = [o.kind for o in m.obstacles]
    assert kinds == ["segment", "segment", "segment", "circle", "circle", "polygon", "polygon"]
    wall = m.obstacles[0]
    assert wall.points == ((-5, 0), (5, 0)) and wall.radius == pytest.approx(0.15) and wall.friction == 0.1
    assert m.obstacles[2].radius == pytest.approx(0.1)  # the default thickness is 0.2
    assert m.obstacles[3].points == ((0, 5),) and m.obstacles[4].elasticity == 0.5
    assert m.obstacles[6].points == ((-8, -1), (-7, -1), (-7, 1), (-8, 1))
    assert m.world.arena == Region("disc", (0, 0), radius=10)
    r0, r1, r2, r3 = (p.region for p in m.placements)
    # Corners or width x height at a centre: the same box region (the one sources use too).
    assert (r0.kind, r0.center, r0.size) == ("box", (0, 3), (6, 2)) and (r3.center, r3.size) == ((0, -8), (6, 2))
    assert r1.kind == "disc" and r1.radius == 2 and r1.center == (-4, -5)
    assert r2.kind == "disc" and r2.center == (4, 6)  # 'within' is a disc region too


def test_geometry_errors_are_located():
    base = "world { size 20 x 20 }\ntype A\n"
    one_error(base + "obstacle polygon (0, 0) (4, 0) (1, 1) (0, 4)\n", "must be convex", 3)
    one_error(base + "obstacle polygon (0, 0) (1, 1) (2, 2)\n", "no area", 3)
    one_error(base + "wall (1, 1) (1, 1)\n", "has no length", 3)
    one_error(base + "wall (0, 0) (1, 1) thickness 0\n", "thickness must be positive", 3)
    one_error(base + "obstacle circle 0 at (0, 0)\n", "positive radius", 3)
    one_error(base + "obstacle circle 1 at (0, 0) thickness 2\n", "for walls only", 3)
    one_error(base + "obstacle circle 1 at (40, 0)\n", "wholly outside the arena", 3)
    one_error(base + "obstacle box (0, 0) (2, 2) elasticity 3\n", "elasticity", 3)
    one_error(base + "obstacle circle 2 at (1, 1)\nplace 1 A at (1.5, 1)\n", "is inside the obstacle circle 2", 4)
    one_error(base + "place 3 A random in box (2, 2) (0, 0)\n", "lower-left first", 3)
    one_error(base + "place 3 A random in box (30, 30) (40, 40)\n", "lies inside the arena", 3)
    one_error(base + "place 3 A random in disc 0 at (0, 0)\n", "positive radius", 3)
    one_error(base + "place 400 A random in box (0, 0) (5, 5)\n", "cannot place 400 A", 3)
    one_error("world {\n  size 30 x 20\n  boundary circle\n}\n", "circular arena needs a square size", 2)
    one_error("world { size 20 x 20; boundary circle }\nplace 1 A at (9, 9)\ntype A\n", "outside the circular arena", 2)
    # Placing around obstacles: a box filled by an obstacle leaves no room.
    one_error(base + "obstacle box (-10, -10) (10, 10)\nplace 1 A random\n", "cannot place 1 A", 4)


def test_periodic_boundary_is_a_located_error_that_says_why():
    errs = errors_of("world {\n  size 20 x 20\n  boundary periodic\n}\n")
    assert len(errs) == 1 and errs[0].span.line == 3
    assert "pymunk has no periodic space" in errs[0].message
    assert "docs/chemistries.md" in errs[0].hint


def test_lqa_check_prints_geometry_errors_with_a_caret(tmp_path):
    bad = tmp_path / "bad.lqa"
    bad.write_text("type A\nobstacle polygon (0, 0) (4, 0) (1, 1) (0, 4)\n")
    out = subprocess.run([sys.executable, "-m", "lqa", "check", str(bad)], capture_output=True, text=True)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert f"{bad}:2:1: an obstacle polygon must be convex" in out.stderr and "^~~" in out.stderr


# ---- regions and obstacles as objects --------------------------------------------
def test_region_area_containment_and_uniform_sampling():
    rng = np.random.default_rng(3)
    box = Region("box", (2, 1), size=(4, 2))
    assert box.area == 8 and inner_area(box, 0.5) == 3 * 1
    xs, ys = box.sample(rng, 20000, margin=0.5)
    assert box.contains(xs, ys, 0.5).all()
    # Uniform: a quarter of the allowed x range holds a quarter of the points (binomial sd 0.003).
    assert abs(np.mean(xs < 0.5 + 0.75) - 0.25) < 0.015
    disc = Region("disc", (1, -1), radius=3)
    assert disc.area == pytest.approx(9 * math.pi) and inner_area(disc, 1) == pytest.approx(4 * math.pi)
    xs, ys = disc.sample(rng, 20000, margin=1)
    d = np.hypot(xs - 1, ys + 1)
    assert d.max() <= 2 + 1e-12
    assert abs(np.mean(d < 2 / math.sqrt(2)) - 0.5) < 0.015  # half the area lies within r / sqrt 2


def test_obstacle_signed_distance():
    square = Obstacle("polygon", ((0, 0), (0, 2), (2, 2), (2, 0)))  # clockwise: normalised
    d = square.distance(np.array([1.0, 3.0, 3.0]), np.array([1.0, 1.0, 3.0]))
    assert d.tolist() == pytest.approx([-1.0, 1.0, math.sqrt(2)])
    obs = (square, Obstacle("circle", ((5.0, 0.0),), radius=1.0))
    assert clearance(obs, np.array([4.0]), np.array([0.0])).tolist() == [0.0]


# ---- the engine -----------------------------------------------------------------
HOT = """
world { size 16 x 16; brownian 12; damping 0.5; seed 3 }
type A { shape circle 0.3 }
type Q { shape square 0.5; mass 2 }
wall (0, -8) (0, 8) thickness 0.3
obstacle circle 1.5 at (-4, 3)
obstacle polygon (3, -5) (6, -5) (4.5, -2)
obstacle box (2, 2) (5, 5)
place 60 A random in box (-8, -8) (0, 8)
place 40 Q random in box (0, -8) (8, 8)
"""


def test_obstacles_block_bodies_and_a_wall_divides_the_arena():
    m = load_text(HOT)
    sim = make_engine(m, seed=3)
    radius = np.array([t.shape.radius for t in m.types])
    f = sim.frame()
    # Placed clear of every obstacle, on the side of the wall its region asked for.
    assert (clearance(m.obstacles, f.positions[:, 0], f.positions[:, 1]) >= radius[f.kinds] - 1e-9).all()
    for t in np.arange(1.0, 16.0, 1.0):
        sim.run_until(t)
        f = sim.frame()
        sim.observe()
        x = f.positions[:, 0]
        assert (x[f.kinds == 0] < 0).all() and (x[f.kinds == 1] > 0).all(), f"a body crossed the wall by t={t}"
        assert (clearance(m.obstacles, x, f.positions[:, 1]) > 0).all(), f"a centre inside an obstacle at t={t}"
    assert sim.invariants.escaped == 0 and sim.invariants.first_failure is None


def test_a_circular_arena_keeps_every_body_inside():
    m = load_text("""
world { size 20 x 20; boundary circle; brownian 15; damping 0.5 }
type A { shape circle 0.3 }
type T { shape triangle 0.5 }
place 250 A random
place 20 T random
""")
    sim = make_engine(m, seed=1)
    radius = np.array([t.shape.radius for t in m.types])
    f = sim.frame()
    assert (np.hypot(*f.positions.T) <= 10 - radius[f.kinds] + 1e-9).all()
    far = 0.0
    for t in np.arange(1.0, 13.0, 1.0):
        sim.run_until(t)
        f = sim.frame()
        sim.observe()
        far = max(far, float(np.hypot(*f.positions.T).max()))
    assert far < 10  # no centre ever beyond the rim (bodies pressed into it keep their centres inside)
    assert sim.invariants.escaped == 0
    # The invariant does see a body outside: move one past the rim by hand.
    sim.particles[0].body.position = (10.5, 0.0)
    sim.observe()
    assert sim.invariants.escaped == 1 and sim.invariants.first_failure == "escaped"


def test_dense_placement_keeps_to_a_circle_arena_and_regions():
    m = load_text("""
world { size 12 x 12; boundary circle }
type S { shape circle 0.3 }
type K { shape circle 0.5 }
obstacle circle 1 at (0, 0)
place 5 K random in disc 2 at (3, 3)
place 240 S random
""")
    kinds = make_engine(m, seed=2).frame()
    xy, k = kinds.positions, kinds.kinds
    assert len(xy) == 245
    # A lattice fill, still inside the circle (up to the lattice's jitter, under 1% of a radius here).
    assert (np.hypot(*xy[k == 0].T) <= 6 - 0.3 + 3e-3).all()
    assert (np.hypot(xy[k == 1, 0] - 3, xy[k == 1, 1] - 3) <= 1.5 + 1e-9).all()
    assert (np.hypot(*xy.T) >= 1 + 0.3 - 1e-9).all()  # clear of the central obstacle


# ---- drawing and the Galton board ---------------------------------------------------
def test_drawing_shows_obstacles_and_the_circular_rim():
    from lqa.drawing.draw import ARENA_BG, WALL_COLOR, Painter
    from lqa.runtime.frame import Frame

    m = load_text("world { size 20 x 20; boundary circle }\ntype A\nobstacle circle 2 at (4, 4)\n"
                  "wall (-6, -3) (-2, -3) thickness 0.6\n")
    p = Painter(m, pixels=300)
    im = p.render(Frame(0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, int), np.zeros((0, 2), int)))
    px = lambda x, y: im.getpixel(tuple(int(v) for v in p.world_to_pixel(np.array([[x, y]]))[0]))  # noqa: E731
    assert px(4, 4) == WALL_COLOR and px(-4, -3) == WALL_COLOR
    assert px(0, 0) == ARENA_BG and px(-4, 3) == ARENA_BG
    assert px(9.5, 9.5) == WALL_COLOR  # outside the circle, inside the square frame


def test_galton_board_fills_its_bins_like_a_binomial():
    m = load_text((MODELS / "galton.lqa").read_text(), "galton.lqa")
    sim = make_engine(m, seed=2)
    sim.run_until(60)
    f = sim.frame()
    sim.observe()
    x, y = f.positions.T
    assert sim.invariants.escaped == 0
    assert (clearance(m.obstacles, x, y) > 0).all()
    assert (y < -7).all() and (np.abs(x) < 7.5).all()  # every ball has come down into a bin
    bins = np.floor((x + 7.5) / 1.5).astype(int)
    # Nine even left-right choices: bin ~ Binomial(9, 1/2), mean 4.5, sd 1.5. Fixed seed, so
    # the bounds only have to allow for how far the physics is from a fair coin.
    assert abs(bins.mean() - 4.5) < 0.4 and 1.1 < bins.std() < 1.9
