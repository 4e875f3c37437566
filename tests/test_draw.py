"""Pictures: snapshot size and pixels, GIF frames, movie errors and crash safety."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lqa.drawing import draw
from lqa.drawing.draw import MovieWriter, Painter, save_snapshot, type_colors
from lqa.runtime.frame import Frame
from lqa.lang.model import Model, ParticleType, Shape, World


def small_model(**world) -> Model:
    return Model("test world", World(**world), types=(
        ParticleType("K", shape=Shape("triangle", 1.6)),
        ParticleType("S", shape=Shape("circle", 0.5)),
        ParticleType("L", shape=Shape("square", 1.8), valence=2),
    ), placements=(), rules=())


def small_frame(t: float = 12.3, shift: float = 0.0) -> Frame:
    pos = np.array([[0.0, 0.0], [6.0, 6.0], [-6.0, 5.0], [-4.0, -8.0], [4.0, -8.0], [10.0, -2.0]])
    pos[:, 0] += shift
    return Frame(t=t, positions=pos, angles=np.array([0.3, 0, 0, 0.2, -0.4, 0]),
                 kinds=np.array([0, 1, 1, 2, 2, 1]), bonds=np.array([[3, 4]]))


@pytest.fixture(scope="module")
def painter() -> Painter:
    return Painter(small_model(), pixels=240)


def test_snapshot_is_a_png_of_the_painters_size(painter: Painter, tmp_path: Path) -> None:
    out = save_snapshot(painter, small_frame(), tmp_path / "snap.png")
    with Image.open(out) as im:
        assert im.format == "PNG" and im.mode == "RGB"
        assert im.size == painter.size and im.size[0] == 240
        assert painter.size[0] % 2 == 0 and painter.size[1] % 2 == 0  # H.264 wants even sizes


def test_pixels_bond_is_blue_walls_dark_bodies_coloured(painter: Painter) -> None:
    f = small_frame()
    im = np.asarray(painter.render(f)).astype(int)
    mid = painter.world_to_pixel(f.positions[[3, 4]].mean(axis=0, keepdims=True))[0]
    r, g, b = im[int(round(mid[1])), int(round(mid[0]))]
    assert b > r + 80 and b > g + 60, (r, g, b)  # the bond is drawn over the links
    x0, y0, x1, y1 = painter.arena_box
    for x, y in [(x0 - 2, (y0 + y1) // 2), ((x0 + x1) // 2, y1 + 1), (x1 + 1, y0 + 5)]:
        assert im[y, x].max() < 70, im[y, x]  # dark wall just outside the arena
    kx, ky = painter.world_to_pixel(f.positions[:1])[0].round().astype(int)
    r, g, b = im[ky, kx]
    assert r > 180 and g < 90 and b < 90  # the catalyst is red
    lx, ly = painter.world_to_pixel(np.array([[-4.0, -8.6]]))[0].round().astype(int)
    r, g, b = im[ly, lx]
    assert r > 200 and 100 < g < 180 and b < 80  # a link is orange (off the bond)
    assert im[5, 5].min() > 200  # the strip is light, text is not everywhere


def test_world_y_points_up(painter: Painter) -> None:
    up, down = painter.world_to_pixel(np.array([[0.0, 5.0], [0.0, -5.0]]))
    assert up[1] < down[1]


def test_default_and_given_colours() -> None:
    m = small_model()
    assert type_colors(m) == {"K": draw.CATALYST_COLOR, "S": draw.SUBSTRATE_COLOR, "L": draw.LINK_COLOR}
    m2 = Model("m", World(), types=(ParticleType("A", color="#00ff00"), ParticleType("B"),
                                    ParticleType("C")), placements=(), rules=())
    c = type_colors(m2)
    assert c["A"] == "#00ff00" and len(set(c.values())) == 3
    with pytest.raises(ValueError, match="type X"):
        type_colors(Model("m", World(), (ParticleType("X", color="nope"),), (), ()))


def test_empty_frame_and_wrap_world_render() -> None:
    p = Painter(small_model(size=(40.0, 20.0), boundary="wrap"), pixels=200)
    empty = Frame(0.0, np.zeros((0, 2)), np.zeros(0), np.zeros(0, int), np.zeros((0, 2), int))
    assert p.render(empty).size == p.size
    assert p.size[1] < p.size[0]  # follows the arena's aspect
    across = Frame(1.0, np.array([[-19.5, 0.0], [19.5, 0.0]]), np.zeros(2), np.array([2, 2]),
                   np.array([[0, 1]]))
    im = np.asarray(p.render(across)).astype(int)
    cy = int(round(p.world_to_pixel(np.zeros((1, 2)))[0, 1]))
    middle = im[cy, p.size[0] // 2]
    assert not (middle[2] > middle[0] + 80)  # the short way round: no blue line through the middle


def test_gif_has_all_frames(painter: Painter, tmp_path: Path) -> None:
    path = tmp_path / "movie.gif"
    with MovieWriter(path, painter, fps=10) as movie:
        for k in range(12):
            movie.add(small_frame(t=k * 0.5, shift=k * 0.3))
    assert movie.frames == 12
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == 12 and im.size == painter.size
        assert im.info.get("loop") == 0 and im.info.get("duration") == 100
        im.seek(11)
        last = np.asarray(im.convert("RGB")).astype(int)
    expect = np.asarray(painter.render(small_frame(t=5.5, shift=3.3))).astype(int)
    assert np.abs(last - expect).mean() < 4  # the fixed palette keeps colours close


def test_gif_survives_an_exception(painter: Painter, tmp_path: Path) -> None:
    path = tmp_path / "crash.gif"
    with pytest.raises(KeyboardInterrupt):
        with MovieWriter(path, painter) as movie:
            for k in range(3):
                movie.add(small_frame(t=k))
            raise KeyboardInterrupt
    with Image.open(path) as im:
        assert im.n_frames == 3


def test_bad_suffix_and_no_ffmpeg(painter: Painter, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ValueError, match=".gif or .mp4"):
        MovieWriter(tmp_path / "x.avi", painter)
    monkeypatch.setattr(draw, "ffmpeg_exe", lambda: None)
    with pytest.raises(RuntimeError, match="mp4 needs ffmpeg.*use .gif"):
        MovieWriter(tmp_path / "x.mp4", painter)
    assert not (tmp_path / "x.mp4").exists()


def test_mp4_pipes_raw_frames_to_ffmpeg(painter: Painter, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A stand-in ffmpeg: writes the byte count it read to the output file (the last argument).
    fake = tmp_path / "ffmpeg"
    fake.write_text(f"#!{sys.executable}\nimport sys\nn = len(sys.stdin.buffer.read())\n"
                    "open(sys.argv[-1], 'w').write(str(n))\n")
    fake.chmod(0o755)
    monkeypatch.setattr(draw, "ffmpeg_exe", lambda: str(fake))
    out = tmp_path / "m.mp4"
    with MovieWriter(out, painter, fps=25) as movie:
        for k in range(3):
            movie.add(small_frame(t=k))
    w, h = painter.size
    assert int(out.read_text()) == 3 * w * h * 3


def test_box_resample_and_tall_world(tmp_path: Path) -> None:
    f = small_frame()
    lanczos = np.asarray(Painter(small_model(), pixels=240).render(f)).astype(int)
    box = np.asarray(Painter(small_model(), pixels=240, resample="box").render(f)).astype(int)
    assert box.shape == lanczos.shape and np.abs(box - lanczos).mean() < 3
    tall = Painter(small_model(size=(15.0, 30.0)), pixels=240)
    assert tall.size[0] == 240 and tall.size[1] < 300  # the arena fits the square, not taller
    x0, y0, x1, y1 = tall.arena_box
    assert abs((y1 - y0) - 2 * (x1 - x0)) <= 2


def test_flat_painter_draws_in_its_own_palette_and_the_gif_keeps_it_exactly(tmp_path: Path) -> None:
    flat = Painter(small_model(), pixels=240, resample="none")
    im = flat.render(small_frame())
    colors = flat.palette_colors()
    assert im.mode == "P" and im.size == flat.size
    assert im.getpalette() == [v for c in colors for v in c]
    assert int(np.asarray(im).max()) < len(colors)  # nothing drawn outside the palette
    # It is the same picture as the smooth one, but for antialiased edges.
    smooth = np.asarray(Painter(small_model(), pixels=240).render(small_frame())).astype(int)
    assert np.abs(np.asarray(im.convert("RGB")).astype(int) - smooth).mean() < 6
    path = tmp_path / "flat.gif"
    with MovieWriter(path, flat) as movie:
        for k in range(5):
            movie.add(small_frame(t=k * 0.5, shift=k * 0.7))
    with Image.open(path) as gif:
        assert gif.n_frames == 5
        gif.seek(4)
        got = np.asarray(gif.convert("RGB"))
    want = np.asarray(flat.render(small_frame(t=2.0, shift=2.8)).convert("RGB"))
    assert (got == want).all()  # no quantising: the movie is exactly the frames


def test_flat_lattice_painter_has_its_glyph_colours_in_the_palette() -> None:
    import lqa

    sim = lqa.Simulation(Path(__file__).resolve().parent.parent / "models" / "varela-ca.lqa", seed=1)
    sim.step(3)
    from lqa.drawing.draw import make_painter

    p = make_painter(sim.model, pixels=200, resample="none")
    im = p.render(sim.engine.frame())
    assert im.mode == "P" and len(im.getpalette()) == 3 * len(p.palette_colors())
