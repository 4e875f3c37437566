"""The command line misused as a new user would: every value checked, outputs checked first, signals.

Each case used to give a traceback, lose a finished run, or succeed silently (issue 10).
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import MODELS

DECAY = str(MODELS / "decay.lqa")


def lqa(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-m", "lqa", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def cli(*args: str, capsys) -> tuple[int, str]:
    """In-process, for speed: argparse errors raise SystemExit(2)."""
    from lqa.cli import main

    try:
        code = main(list(args))
    except SystemExit as exit:
        code = exit.code
    err = capsys.readouterr().err
    return code, err


VALUES = [
    (("--time", "nan"), "finite"), (("--time", "inf"), "finite"), (("--time", "1e400"), "finite"),
    (("--time", "-1"), "positive"), (("--time", "1e12"), "at most"), (("--time", "x"), "not a number"),
    (("--dt", "nan"), "finite"), (("--dt", "2"), "from 1e-05 to 1"), (("--dt", "inf"), "finite"),
    (("--dt", "1e-320"), "from 1e-05 to 1"), (("--dt", "1/0"), "not a number"),
    (("--every", "nan"), "finite"), (("--every", "inf"), "finite"), (("--frame-every", "nan"), "finite"),
    (("--seed", "-5"), "whole number from 0"), (("--seed", "1.5"), "not a whole number"),
    (("--seed", "99999999999999999999"), "whole number from 0"),
    (("--iterations", "0"), "from 1 to 1000"), (("--iterations", "99999999999999999999"), "from 1 to 1000"),
    (("--threads", "0"), "from 1 to 64"), (("--threads", "3"), "at most 2 threads"),
    (("--threads", "-1"), "from 1 to 64"), (("--threads", "65"), "from 1 to 64"),
    (("--max-move", "nan"), "finite"), (("--max-move", "inf"), "finite"),
]


@pytest.mark.parametrize("args,message", VALUES, ids=[" ".join(a) for a, _ in VALUES])
def test_every_run_value_is_checked(tmp_path, capsys, args, message):
    code, err = cli("run", DECAY, "--out", str(tmp_path / "r"), "--quiet", *args, capsys=capsys)
    assert code == 2 and message in err, err
    assert "Traceback" not in err and not (tmp_path / "r").exists()


@pytest.mark.parametrize("args,message", [
    (("--time", "1e-300"), "shorter than one step"),
    (("--time", "0.01"), "shorter than one step"),  # the model's dt is 1/60
    (("--time", "1", "--dt", "1"), None),  # one step of 1 s: fine
    (("--time", "0.5", "--dt", "1"), "shorter than one step"),
    (("--time", "1e9", "--dt", "1e-5"), "steps; a run takes at most"),
])
def test_times_that_would_run_nothing_or_for_ever_are_refused(tmp_path, capsys, args, message):
    code, err = cli("run", DECAY, "--out", str(tmp_path / "r"), "--quiet", *args, capsys=capsys)
    if message is None:
        assert code == 0, err
        assert json.loads((tmp_path / "r" / "run.json").read_text())["t_end"] == 1
    else:
        assert code == 2 and message in err, err


def test_output_paths_are_checked_before_the_run(tmp_path, capsys, monkeypatch):
    import lqa.runtime.runner as runner

    def no_run(*args, **kwargs):  # refused at once: the run never starts (its time: benchmarks/refusal_times.py)
        raise AssertionError("the run started")

    monkeypatch.setattr(runner, "run", no_run)
    (tmp_path / "afile").write_text("x")
    cases = [
        (("--out", str(tmp_path / "afile")), "is a file, not a folder"),
        (("--out", str(tmp_path / "afile" / "sub")), "is a file, not a folder"),
        (("--out", "/proc/lqa-cannot-be-here"), "cannot make the folder"),
        (("--snapshot", "/proc/lqa.png"), "cannot write in /proc"),
        (("--snapshot", "/proc/lqa-missing/s.png"), "cannot write in /proc"),  # a missing folder is made if it can be
        (("--snapshot", str(tmp_path / "afile" / "s.png")), "is a file, not a folder"),
        (("--snapshot", str(tmp_path)), "expected a file ending in"),
        (("--movie", str(tmp_path / "afile" / "sub" / "m.gif")), "is a file, not a folder"),
        (("--movie", "/proc/lqa.gif"), "cannot write in /proc"),
    ]
    for args, message in cases:
        code, err = cli("run", DECAY, "--time", "50", "--quiet", "--out", str(tmp_path / "r"), *args,
                        capsys=capsys) if args[0] != "--out" else cli("run", DECAY, "--time", "50", "--quiet",
                                                                          *args, capsys=capsys)
        assert code == 2 and message in err, (args, err)
    assert not (tmp_path / "r").exists()


def test_an_earlier_run_is_refused_then_replaced_cleanly_with_force(tmp_path, capsys):
    out = tmp_path / "r"
    assert cli("run", DECAY, "--time", "1", "--quiet", "--out", str(out), capsys=capsys)[0] == 0
    (out / "stale.png").write_text("old")
    code, err = cli("run", DECAY, "--time", "1", "--quiet", "--out", str(out), capsys=capsys)
    assert code == 2 and "holds an earlier run; give --force" in err
    assert (out / "stale.png").exists()
    code, err = cli("run", DECAY, "--time", "2", "--quiet", "--out", str(out), "--force", capsys=capsys)
    assert code == 0 and f"replacing the earlier run in {out}" in err
    assert not (out / "stale.png").exists()
    assert json.loads((out / "run.json").read_text())["t_end"] == 2


def test_a_folder_that_is_not_a_run_is_never_written_into(tmp_path, capsys):
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    for extra in ((), ("--force",)):
        code, err = cli("run", DECAY, "--time", "1", "--quiet", "--out", str(d), *extra, capsys=capsys)
        assert code == 2 and "does not hold a run" in err
    assert (d / "thesis.tex").read_text() == "precious" and len(list(d.iterdir())) == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    assert cli("run", DECAY, "--time", "1", "--quiet", "--out", str(empty), capsys=capsys)[0] == 0


@pytest.fixture
def a_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli("run", DECAY, "--time", "3", "--quiet", "--out", str(out), capsys=capsys)[0] == 0
    return out


@pytest.mark.parametrize("command", ["plot", "stats"])
def test_plot_and_stats_say_what_is_wrong_with_a_damaged_run(a_run, capsys, command):
    js = a_run / "run.json"
    good = js.read_text()
    js.write_text(good[: len(good) // 2])  # cut short
    code, err = cli(command, str(a_run), capsys=capsys)
    assert code == 1 and "run.json is not valid JSON (line" in err and "cut short" in err
    js.write_text(good)
    (a_run / "counts.csv").write_bytes(b"t,A,B\n0,\x00\xff\xfe,1\n")
    code, err = cli(command, str(a_run), capsys=capsys)
    assert code == 1 and "counts.csv is not a text table: binary data at byte" in err
    (a_run / "counts.csv").write_bytes(b"\x89PNG\r\n\x1a\n")
    code, err = cli(command, str(a_run), capsys=capsys)
    assert code == 1 and "binary data" in err
    (a_run / "counts.csv").write_text("time,A\n0,1\n")
    code, err = cli(command, str(a_run), capsys=capsys)
    assert code == 1 and "does not start with the header" in err


def test_stats_refuses_to_average_different_models_unless_mixed(tmp_path, capsys):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for out, model, seed in ((a, DECAY, "1"), (b, DECAY, "2"), (c, str(MODELS / "bimolecular.lqa"), "1")):
        assert cli("run", model, "--time", "3", "--quiet", "--out", str(out), "--seed", seed, capsys=capsys)[0] == 0
    assert cli("stats", str(a), str(b), capsys=capsys)[0] == 0  # two seeds of one model
    code, err = cli("stats", str(a), str(c), capsys=capsys)
    assert code == 1 and "2 different models" in err and "--mixed" in err
    assert cli("stats", str(a), str(c), "--mixed", capsys=capsys)[0] == 0


def test_a_snapshot_that_fails_after_the_run_still_closes_run_json(tmp_path, monkeypatch):
    import lqa.drawing.draw
    from lqa import load
    from lqa.runtime.runner import RunOptions, run

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(lqa.drawing.draw, "save_snapshot", broken)
    summary = run(load(DECAY), RunOptions(time=1, out=tmp_path / "r", snapshot=str(tmp_path / "s.png"), quiet=True))
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["status"] == "completed" and "snapshot was not written: disk full" in meta["error"]
    assert summary["status"] == "completed"


def _start(tmp_path: Path, *extra: str) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.Popen([sys.executable, "-m", "lqa", "run", str(MODELS / "varela.lqa"), "--time", "300",
                             "--out", "r", "--quiet", *extra], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(tmp_path: Path, n: int, timeout: float = 60) -> None:
    csv = tmp_path / "r" / "counts.csv"
    t0 = time.time()
    while time.time() - t0 < timeout:
        if csv.exists() and len(csv.read_text().splitlines()) > n:
            return
        time.sleep(0.1)
    raise AssertionError("the run did not start")


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP"])
def test_sigterm_and_sighup_end_a_run_like_ctrl_c(tmp_path, sig):
    proc = _start(tmp_path)
    _wait_for_rows(tmp_path, 2)
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert "Traceback" not in err
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["status"] == "interrupted" and meta["signal"] == sig
    rows = (tmp_path / "r" / "counts.csv").read_text().splitlines()
    assert len(rows) >= 3 and float(rows[-1].split(",")[0]) <= meta["t_end"]


def test_ctrl_c_during_start_up_prints_no_traceback(tmp_path):
    # From when lqa has begun loading the model (numpy mapped in: Python's own start-up is over; a Ctrl-C
    # inside Python's site import is Python's) through the set-up of 700 bodies.
    for delay in (0.0, 0.2, 0.5):
        proc = _start(tmp_path, "--force")
        maps = Path(f"/proc/{proc.pid}/maps")
        t0 = time.time()
        while time.time() - t0 < 30 and proc.poll() is None and "numpy" not in maps.read_text():
            time.sleep(0.005)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        assert "Traceback" not in err, (delay, err)
        # (Before Python itself has started, SIGINT's default action ends the process: -2.)
        assert proc.returncode in (130, -signal.SIGINT), (delay, err)
        js = tmp_path / "r" / "run.json"
        if js.exists():  # the folder was made: then its record says what happened
            assert json.loads(js.read_text())["status"] == "interrupted"


def test_threads_help_says_two_threads_are_not_reproducible(tmp_path, capsys):
    from lqa.cli import _parser

    text = _parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "NOT reproducible" in " ".join(text.split())


def test_spheres_takes_more_threads_than_the_liquid_engine(tmp_path, capsys):
    # pymunk's solver runs on 1 or 2 threads; world spheres' kernels on any number, with the same counts
    model = tmp_path / "s.lqa"
    model.write_text("world spheres { size 10 x 10; seed 1 }\ntype A { shape circle 0.5; diffusion 0.1 }\n"
                     "place 20 A random\nA -> 0 @ 0.1\n")
    code, err = cli("run", str(model), "--time", "0.5", "--threads", "3", "--quiet", "--out", str(tmp_path / "r"),
                    capsys=capsys)
    assert code == 0, err
