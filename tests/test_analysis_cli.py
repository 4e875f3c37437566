"""Issue 3 end to end: a run with pictures, then plot and stats on its folder, as a user does it."""
from __future__ import annotations

import json
import os
import pty
import subprocess
import sys

import pytest
from PIL import Image

from tests.conftest import MODELS
from tests.test_cli import lqa


@pytest.mark.slow  # 140 s under load; lqa plot and lqa stats have faster tests of their own
def test_run_with_pictures_then_plot_and_stats(tmp_path):
    out = lqa("run", str(MODELS / "varela.lqa"), "--time", "100", "--out", "D", "--snapshot", "s.png",
              "--movie", "m.gif", "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    with Image.open(tmp_path / "D" / "s.png") as im:  # a bare file name goes into the run folder
        im.verify()
    with Image.open(tmp_path / "D" / "s.png") as im:
        assert im.format == "PNG" and im.size[0] >= 300
    with Image.open(tmp_path / "D" / "m.gif") as gif:
        assert gif.n_frames > 10
    plotted = lqa("plot", "D", cwd=tmp_path)
    assert plotted.returncode == 0, plotted.stderr
    for name in ("counts", "rates", "phase", "closure"):
        with Image.open(tmp_path / "D" / f"{name}.png") as im:
            assert im.size[0] > 400
    svg = lqa("plot", "D", "--format", "svg", "--window", "10", cwd=tmp_path)
    assert svg.returncode == 0 and (tmp_path / "D" / "rates.svg").read_text().lstrip().startswith("<?xml")
    stats = lqa("stats", "D", "--json", cwd=tmp_path)
    assert stats.returncode == 0, stats.stderr
    run = json.loads(stats.stdout)["runs"][0]
    r, p = run["pearson"]["S~L"]["r"], run["pearson"]["S~L"]["p"]
    assert abs(r + 1) < 1e-9 and p < 1e-10  # S + 2L is constant: r = -1 exactly
    assert "L~bonds" in run["pearson"]
    text = lqa("stats", "D", cwd=tmp_path).stdout
    assert "r(S, L) = -1.000" in text


def test_pixels_sets_the_width_of_snapshot_and_movie(tmp_path):
    out = lqa("run", str(MODELS / "decay.lqa"), "--time", "2", "--out", "D", "--snapshot", "s.png",
              "--movie", "m.gif", "--pixels", "300", "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    with Image.open(tmp_path / "D" / "s.png") as snap, Image.open(tmp_path / "D" / "m.gif") as gif:
        assert snap.size[0] == 300 and gif.size == snap.size and gif.n_frames == 5
    bad = lqa("run", str(MODELS / "decay.lqa"), "--pixels", "20000", "--out", "E", cwd=tmp_path)
    assert bad.returncode == 2 and "--pixels: must be from 100 to 4000" in bad.stderr


def test_plot_and_stats_refuse_a_folder_without_counts(tmp_path):
    for cmd in ("plot", "stats"):
        out = lqa(cmd, str(tmp_path), cwd=tmp_path)
        assert out.returncode == 1 and "no counts.csv here" in out.stderr and "Traceback" not in out.stderr


def test_only_snapshot_or_movie_make_a_run_draw(tmp_path):
    code = ("import sys, lqa.cli; rc = lqa.cli.main(sys.argv[1:]); "
            "print(sorted(m for m in ('lqa.drawing.draw', 'PIL', 'matplotlib') if m in sys.modules))")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    plain = subprocess.run([sys.executable, "-c", code, "run", str(MODELS / "decay.lqa"), "--time", "2", "--quiet",
                            "--out", "a"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert plain.stdout.strip().splitlines()[-1] == "[]"
    drawn = subprocess.run([sys.executable, "-c", code, "run", str(MODELS / "decay.lqa"), "--time", "2", "--quiet",
                            "--out", "b", "--snapshot", "s.png"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert "lqa.drawing.draw" in drawn.stdout


def test_progress_bar_on_a_terminal_and_quiet_otherwise(tmp_path):
    args = [sys.executable, "-m", "lqa", "run", str(MODELS / "decay.lqa"), "--time", "3", "--out", "p", "--force"]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    piped = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True)
    assert piped.returncode == 0 and "real" not in piped.stderr and "[" not in piped.stderr
    main, child = pty.openpty()
    proc = subprocess.Popen(args, cwd=tmp_path, env=env, stdin=child, stdout=child, stderr=child)
    os.close(child)
    seen = b""
    while True:
        try:
            chunk = os.read(main, 4096)
        except OSError:
            break
        if not chunk:
            break
        seen += chunk
    proc.wait(timeout=60)
    os.close(main)
    text = seen.decode(errors="replace")
    assert proc.returncode == 0
    assert "x real" in text and "s left" in text and "t=" in text
