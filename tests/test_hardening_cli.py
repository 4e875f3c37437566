"""Issue 17, third round of hardening: the command line, experiment files, damaged sweep folders, sweep signals.

Each test is a finding of the issue's fuzzer: on the code before the fix it ended in a traceback, a hang,
a silent loss of data or a worker left behind. Every one must now end in a one-line or located error and
a non-zero exit, or in the documented exit code. A few inputs hung before the fix; ``_bounded`` turns
such a hang into a failure (it measures nothing: it only stops a test that would never end).
"""
from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lqa.cli import main
from lqa.experiments import run_sweep
from lqa.experiments.sweep import point_folder
from tests.conftest import ROOT, small_varela

LONG = "a" * 300  # a name longer than any file system takes (255 bytes)


@contextlib.contextmanager
def _bounded(seconds: int = 60):
    """Fail, rather than hang, if the block does not end (the inputs that hung before the fix)."""
    def stop(signum, frame):
        raise AssertionError(f"did not end within {seconds} s: it hangs")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _one_line_error(capsys, code: int, expected: int | tuple = (1, 2)) -> str:
    err = capsys.readouterr().err
    assert code in ((expected,) if isinstance(expected, int) else expected), err
    assert "Traceback" not in err and err.strip(), err
    return err


@pytest.fixture
def model(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.lqa").write_text(small_varela(size=8, n_s=10))
    return tmp_path / "m.lqa"


# ---- the command line -------------------------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["run", "m.lqa", "--time", "1", "--out", LONG],
    ["run", "m.lqa", "--time", "1", "--snapshot", LONG + ".png"],
    ["run", "m.lqa", "--time", "1", "--movie", LONG + ".gif"],
    ["run", "m.lqa", "--time", "1", "--trajectory", LONG + ".gsd"],
    ["stats", LONG], ["plot", LONG], ["stats", "ok", LONG + "/run"],
    ["sweep", "exp.yaml", "--out", LONG],
    ["bench", "--quick", "--out", "x/" + LONG],
], ids=["run-out", "snapshot", "movie", "trajectory", "stats", "plot", "stats-second", "sweep-out", "bench-out"])
def test_a_name_too_long_for_the_system_is_refused_in_one_line(model, capsys, args):
    (model.parent / "exp.yaml").write_text("model: m.lqa\ntime: 1\n")
    err = _one_line_error(capsys, main(args), 2)
    assert "bytes long" in err and "at most 255" in err
    assert not list(model.parent.glob("runs")), "nothing ran"


def test_a_model_path_too_long_in_an_experiment_is_located(model, capsys):
    (model.parent / "exp.yaml").write_text(f"model: {LONG}.lqa\ntime: 1\n")
    err = _one_line_error(capsys, main(["sweep", "exp.yaml"]), 1)
    assert err.startswith("exp.yaml:1:8:") and "bytes long" in err


@pytest.mark.parametrize("where", ["/proc/x", "afile", "afile/sub"])
def test_sweep_and_bench_out_that_cannot_be_a_folder(model, capsys, where):
    (model.parent / "afile").write_text("not a folder")
    (model.parent / "exp.yaml").write_text("model: m.lqa\ntime: 1\n")
    err = _one_line_error(capsys, main(["sweep", "exp.yaml", "--out", where, "--quiet"]), 1)
    assert where in err and ("is a file" in err or "cannot" in err)
    err = _one_line_error(capsys, main(["bench", "--quick", "--out", where]), 2)
    assert where in err and ("is a file" in err or "cannot" in err)


@pytest.mark.parametrize("only", [",", "", " , "])
def test_bench_only_naming_nothing_is_refused(monkeypatch, capsys, tmp_path, only):
    from lqa.shipped import bench_module

    def ran(**kwargs):
        raise AssertionError(f"the benchmarks ran with {kwargs}")

    monkeypatch.setattr(bench_module(), "main", ran)
    err = _one_line_error(capsys, main(["bench", "--only", only, "--out", str(tmp_path / "b")]), 2)
    assert "names no benchmark" in err


@pytest.mark.parametrize("args", [["--workers", "65"], []])
def test_a_sweep_starts_a_bounded_number_of_workers(model, capsys, args):
    # Before the limit, a forking pool started every worker at once: --workers 100000 stalled the machine.
    # (65, one more than the limit, keeps a run of this test on old code from doing the same.)
    (model.parent / "exp.yaml").write_text("model: m.lqa\ntime: 0.5\n" + ("" if args else "workers: 65\n"))
    err = _one_line_error(capsys, main(["sweep", "exp.yaml", "--quiet", *args]), (1, 2))
    assert "at most 64" in err, err
    assert not (model.parent / "runs").exists()


@pytest.mark.parametrize("address", ["garbage", "tcp://[::1", "tcp://host-without-port", "nonsense://x:1"])
def test_a_scheduler_address_that_is_not_one(model, capsys, address):
    (model.parent / "exp.yaml").write_text("model: m.lqa\ntime: 1\n")
    with _bounded(30):
        err = _one_line_error(capsys, main(["sweep", "exp.yaml", "--scheduler", address, "--quiet"]), 1)
    assert "tcp://127.0.0.1:8786" in err
    assert not (model.parent / "runs").exists(), "refused before anything was written"


STARTER = """\
import importlib.abc, os, sys

class SignalDuringImport(importlib.abc.MetaPathFinder):
    # the signal arrives while 'lqa.cli' imports its modules, as a Ctrl-C does in the first 0.2 s
    def find_spec(self, name, path, target=None):
        if name == "lqa.lang.source":
            sys.meta_path.remove(self)
            os.kill(os.getpid(), int(os.environ["SIGNAL_AT_START"]))
        return None

sys.meta_path.insert(0, SignalDuringImport())
from lqa.cli import main
sys.exit(main())
"""


@pytest.mark.parametrize("signame, code", [("SIGINT", 130), ("SIGHUP", 129), ("SIGTERM", 143)])
def test_a_signal_while_the_command_starts_ends_it_cleanly(model, signame, code):
    script = model.parent / "lqa"  # named as the installed script, which the CLI knows itself by
    script.write_text(STARTER)
    env = {**os.environ, "SIGNAL_AT_START": str(int(getattr(signal, signame))),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    p = subprocess.run([sys.executable, str(script), "check", "m.lqa"], capture_output=True, text=True,
                       env=env, cwd=model.parent, timeout=120)
    assert p.returncode == code, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and "interrupted" in p.stderr, p.stderr


# ---- experiment files -------------------------------------------------------------------------
BAD_EXPERIMENTS = {
    "recursive alias": ("set: &a [*a]\n", "2:10", "recursive alias"),
    "1000 deep": ("set: " + "[" * 1000 + "]" * 1000 + "\n", "2:", "nested more than"),
    "billion laughs": ('a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]\n'
                       + "".join(f"a{i}: &a{i} [" + ",".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 10))
                       + "set: *a9\n", "7:10", "aliases are expanded"),
    "1000 x 1000 grid": ("grid:\n  decay: [" + ", ".join(str(0.001 * (i + 1)) for i in range(1000)) + "]\n"
                         "  world.brownian: [" + ", ".join(str(i + 1) for i in range(1000)) + "]\n",
                         "2:1", "1000000 points"),
    "10**12 seeds": ("seeds: 1000000000000\n", "2:8", "at most 10000 seeds"),
    "time 1e9": ("time: 1e9\n", "2:7", "steps; a run takes at most"),
    "dt 1e-9": ("dt: 1e-9\n", "2:5", "'dt' must be from 1e-05 to 1 s"),
    "dt 5": ("dt: 5\n", "2:5", "'dt' must be from 1e-05 to 1 s"),
    "time 0.001": ("time: 0.001\n", "2:7", "shorter than one step"),
    "iterations 1e9": ("iterations: 1e9\n", "2:13", "'iterations' must be a whole number from 1 to 1000"),
    "swept dt beyond time": ("time: 0.5\ngrid:\n  world.dt: [0.1, 1]\n", "2:7", "shorter than one step"),
    "grid 0.5, 0.5, 1/2": ("grid:\n  decay: [0.5, 0.5, '1/2']\n", "3:16", "lists 0.5 twice"),
    "zip rows twice": ("zip:\n  decay: [0.5, 0.5]\n  world.brownian: [1, 1]\n", "3:", "are the same point"),
    "NUL in model": ('model: "m\\0.lqa"\n', "1:8", "NUL byte"),
    "NUL in out": ('out: "o\\0x"\n', "2:6", "NUL byte"),
    "an event holding a rule": ("events:\n  - 'at 1: remove 1 S'\n  - 'S + S -> S + S'\n", "4:5", "this is a rule"),
    "an event holding a type": ("events:\n  - 'type Z { mass 1 }'\n", "3:5", "this is a type"),
    "an event holding a place": ("events:\n  - 'place 3 S random'\n", "3:5", "this is a place statement"),
    "an event with a newline": ('events:\n  - "at 1: remove 1 S\\nat 2: remove 1 S"\n', "3:5", "line break"),
}


@pytest.mark.parametrize("name", list(BAD_EXPERIMENTS))
def test_an_experiment_that_cannot_run_as_lqa_run_would_is_refused_before_any_run(model, capsys, name):
    body, where, message = BAD_EXPERIMENTS[name]
    text = body if body.startswith("model:") else "model: m.lqa\n" + body
    if "NUL in model" in name:
        text = body + "time: 1\n"
    (model.parent / "exp.yaml").write_text(text)
    with _bounded(60):
        code = main(["sweep", "exp.yaml", "--quiet", "--workers", "1"])
    err = _one_line_error(capsys, code, 1)
    assert f"exp.yaml:{where}" in err and message in err, err
    assert not (model.parent / "runs").exists(), "refused before the first run"


def test_a_model_file_that_is_not_utf8_is_located(model, capsys):
    (model.parent / "bad.lqa").write_bytes(b"type A { mass 1 }\n# \xff\n")
    (model.parent / "exp.yaml").write_text("model: bad.lqa\ntime: 1\n")
    err = _one_line_error(capsys, main(["sweep", "exp.yaml", "--quiet"]), 1)
    assert "bad.lqa:2:3: the model is not UTF-8 text" in err


def test_distinct_values_get_distinct_folders_and_equal_ones_one_point(model):
    assert point_folder({"decay": 0.1}) != point_folder({"decay": 0.10000000000001})
    for v in (0.1, 0.10000000000001, 1 / 60, 1e-300, 123456789.123, 10.0):
        assert float(point_folder({"x": v})[2:]) == v  # the name says the value exactly
    assert point_folder({"rate": 0.005, "world.brownian": 10.0}) == "rate=0.005,world.brownian=10"  # as before
    (model.parent / "exp.yaml").write_text("model: m.lqa\ntime: 0.5\nseeds: [1]\ngrid:\n  decay: [0.1, 0.10000000000001]\n")
    o = run_sweep(model.parent / "exp.yaml", workers=1)
    assert o.completed == 2
    with open(o.summary_path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert len({r["run"] for r in rows}) == 2, rows
    for r, v in zip(rows, (0.1, 0.10000000000001)):
        info = json.loads((o.out / r["run"] / "run.json").read_text())
        assert info["overrides"] == {"decay": v}, (r["run"], info["overrides"])
        assert float(r["decay"]) == v  # summary.csv keeps the point apart too
    from lqa.experiments.summary import point_stats

    assert [p["values"]["decay"] for p in point_stats(o.out)["points"]] == [0.1, 0.10000000000001]


# ---- damaged sweep folders --------------------------------------------------------------------
@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "m.lqa").write_text(small_varela(size=8, n_s=10))
    (d / "exp.yaml").write_text(f"model: {d / 'm.lqa'}\ntime: 2\nseeds: [1, 2]\ngrid:\n  decay: [0.1, 0.2]\n"
                                f"out: {d / 'out'}\n")
    o = run_sweep(d / "exp.yaml", workers=1)
    assert o.completed == 4
    return o.out


def _meta(**change):
    def edit(data: bytes) -> bytes:
        return json.dumps({**json.loads(data), **change}).encode()
    return edit


DAMAGES = {
    "truncated experiment.json": ("experiment.json", lambda b: b[: len(b) // 2], "experiment.json: not valid JSON"),
    "binary summary.csv": ("summary.csv", lambda b: b[:20] + b"\x00\xff\xfe" + b[20:], "summary.csv: not a text table"),
    "truncated summary.csv": ("summary.csv", lambda b: b[: len(b) - 40], "the file may have been cut short"),
    "null window": ("experiment.json", _meta(window=None), "'window' should be [START, END]"),
    "string window": ("experiment.json", _meta(window="0-2"), "'window' should be [START, END]"),
    "boolean swept": ("experiment.json", _meta(swept=True), "'swept' should be a list of names"),
    "non-number cell": ("summary.csv", lambda b: b.replace(b",completed,", b",completed,abc", 1), "not a number"),
    "experiment.json not an object": ("experiment.json", lambda b: b"[1, 2]", "does not hold a JSON object"),
}


@pytest.mark.parametrize("command", ["stats", "plot"])
@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_sweep_folder_is_a_one_line_error_naming_the_file(sweep_folder, tmp_path, capsys, damage, command):
    d = tmp_path / "copy"
    shutil.copytree(sweep_folder, d)
    name, edit, message = DAMAGES[damage]
    (d / name).write_bytes(edit((d / name).read_bytes()))
    err = _one_line_error(capsys, main([command, str(d)]), 1)
    assert message in err and str(d / name) in err, err
    assert len(err.strip().splitlines()) == 1, err


def test_a_deeply_nested_run_json_is_a_one_line_error(sweep_folder, tmp_path, capsys):
    d = tmp_path / "copy"
    shutil.copytree(sweep_folder, d)
    run = next(p.parent for p in sorted(d.glob("*/seed-1/run.json")))
    (run / "run.json").write_text("[" * 100_000 + "]" * 100_000)
    for args in (["stats", str(run)], ["plot", str(run)], ["plot", str(d)]):
        err = _one_line_error(capsys, main(args), 1)
        assert "nested too deeply" in err and "run.json" in err, (args, err)


RUN_DAMAGES = {
    "binary counts.csv": ("counts.csv", b"\x00\xffjunk", "counts.csv: not UTF-8 text"),
    "recovery not a list": ("run.json", b'{"status": "completed", "recovery": "x"}', "'recovery' holds"),
    "recovery of the wrong kind": ("run.json", b'{"status": "completed", "recovery": [{"t": "a"}]}',
                                   "'recovery' holds"),
}


@pytest.mark.parametrize("damage", list(RUN_DAMAGES))
def test_plot_of_a_sweep_with_a_damaged_run_names_the_file(sweep_folder, tmp_path, capsys, damage):
    d = tmp_path / "copy"
    shutil.copytree(sweep_folder, d)
    name, data, message = RUN_DAMAGES[damage]
    run = next(p.parent for p in sorted(d.glob("*/seed-1/run.json")))
    (run / name).write_bytes(data)
    err = _one_line_error(capsys, main(["plot", str(d)]), 1)
    assert message in err and str(run / name) in err, err


def test_the_event_marks_skip_damaged_rows_of_events_csv(sweep_folder, tmp_path):
    from matplotlib.figure import Figure

    from lqa.analysis.plot import mark_events

    run = tmp_path / "run"
    shutil.copytree(next(p.parent for p in sorted(sweep_folder.glob("*/seed-1/run.json"))), run)
    (run / "events.csv").write_bytes(b"t,event\n1,\x00\xff\n2\n3,at 3: remove 1 S\n")
    fig = Figure()
    fig.add_subplot().set_xlabel("time (s)")
    mark_events(fig, run)  # binary bytes and a row cut short do not stop the marks
    assert 3 in [line.get_xdata()[0] for line in fig.axes[0].lines]


# ---- sweep signals ----------------------------------------------------------------------------
def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _sweep_with_a_worker(tmp_path: Path):
    """A sweep of one long run on one worker; returns the sweep's process and its worker's pid."""
    (tmp_path / "m.lqa").write_text(small_varela(size=8, n_s=10))
    (tmp_path / "exp.yaml").write_text("model: m.lqa\ntime: 100000\nseeds: [1]\n")
    (tmp_path / "tmp").mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "TMPDIR": str(tmp_path / "tmp")}  # where the sweep notes each worker's pid as its run starts
    p = subprocess.Popen([sys.executable, "-m", "lqa", "sweep", "exp.yaml", "--workers", "1", "--quiet"],
                         cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    deadline = time.monotonic() + 120  # a bound on start-up under load, not a measurement
    while time.monotonic() < deadline and p.poll() is None:
        for marker in (tmp_path / "tmp").glob("lqa-sweep-*/0.started"):
            text = marker.read_text()
            if text.isdigit():
                return p, int(text)
        time.sleep(0.05)
    p.kill()
    raise AssertionError(f"the sweep's worker did not start: {p.communicate()}")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_sweep_leaves_no_worker_behind(tmp_path):
    p, worker = _sweep_with_a_worker(tmp_path)
    try:
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=60)
        deadline = time.monotonic() + 30  # a bound, not a measurement: the worker ends at once when it works
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(worker), "the worker outlived its sweep"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(worker, signal.SIGKILL)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("signame, code", [("SIGTERM", 143), ("SIGHUP", 129)])
def test_a_signalled_sweep_exits_as_lqa_run_does(tmp_path, signame, code):
    p, worker = _sweep_with_a_worker(tmp_path)
    try:
        os.kill(p.pid, getattr(signal, signame))
        out, err = p.communicate(timeout=120)
        assert p.returncode == code, (p.returncode, err)
        assert "Traceback" not in err and "interrupted" in err, err
    finally:
        p.kill()
        with contextlib.suppress(ProcessLookupError):
            os.kill(worker, signal.SIGKILL)


def test_the_exit_codes_and_limits_are_documented():
    text = (ROOT / "docs" / "experiments.md").read_text()
    for figure in ("130", "143", "129"):
        assert figure in text
    from lqa.lang import limits

    for name in ("MAX_YAML_BYTES", "MAX_YAML_DEPTH", "MAX_YAML_NODES", "MAX_SWEEP_POINTS", "MAX_SWEEP_SEEDS",
                 "MAX_SWEEP_RUNS"):
        assert f"{getattr(limits, name):_}".replace("_", " ") in text or str(getattr(limits, name)) in text, name
