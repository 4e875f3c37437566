"""Findings of benchmarks/fuzz_surfaces.py (issue 17, item 4), one regression test each.

Each input is what the fuzzer wrote to its findings folder (made minimal); on the code before the fix
it ended with an unlocated message, a traceback or lost data.
"""
from __future__ import annotations

import re
import sys

import pytest

from lqa.cli import main

LOCATED = re.compile(r"^\S+:(\d+):(\d+): ")


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.lqa").write_text("world { size 10 x 10 }\ntype A\nplace 5 A random\n")
    return tmp_path


@pytest.fixture
def lqa_handlers():
    """Give the test SIGINT's, SIGTERM's and SIGHUP's handlers, sys.unraisablehook and lqa.cli's start-up
    state to change as lqa.cli does (SIGINT set to Python's own first), and put them all back after."""
    import signal

    import lqa.cli as cli

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    hook, holding = sys.unraisablehook, cli._HOLDING_AT_START
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield cli
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        sys.unraisablehook, cli._HOLDING_AT_START = hook, holding


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return err


def test_an_experiment_file_that_is_not_utf8_is_refused_at_the_byte(here, capsys):
    # before: "exp.yaml: cannot read the experiment: 'utf-8' codec can't decode byte 0xff in position 22"
    (here / "exp.yaml").write_bytes(b"model: m.lqa\ntime: 1\n  \xff\xfejunk\n")
    assert main(["sweep", "exp.yaml", "--quiet"]) == 1
    err = _err(capsys)
    m = LOCATED.match(err)
    assert m and (m.group(1), m.group(2)) == ("3", "3"), err
    assert "not UTF-8" in err and "0xff" in err


def test_a_control_character_in_an_experiment_file_is_located(here, capsys):
    # before: "exp.yaml: not valid YAML: unacceptable character #x0000" with no line or column
    (here / "exp.yaml").write_bytes(b"model: m.lqa\ntime: 1\nout: s\x00w\n")
    assert main(["sweep", "exp.yaml", "--quiet"]) == 1
    err = _err(capsys)
    m = LOCATED.match(err)
    assert m and (m.group(1), m.group(2)) == ("3", "7"), err
    assert "#x0000" in err


@pytest.mark.parametrize("argv", [["check", ""], ["run", "", "--time", "1"], ["stats", "", "x"], ["plot", ""],
                                  ["sweep", ""]])
def test_an_empty_path_is_refused_by_name(here, capsys, argv):
    # before: ": cannot read the model: Is a directory" (the system reads '' as '.'; the message named nothing)
    assert main(argv) == 2
    err = _err(capsys)
    assert err.startswith(f"lqa {argv[0]}: an empty path"), err
    assert not (here / "runs").exists()


@pytest.mark.parametrize("argv", [["run", "m.lqa", "--out", "", "--time", "1"],
                                  ["run", "m.lqa", "--observe", "clusters", "--out", "", "--time", "1"],
                                  ["run", "m.lqa", "--snapshot", "", "--time", "1"], ["sweep", "exp.yaml", "--out", ""]])
def test_an_empty_path_option_is_refused_not_taken_as_its_default(here, capsys, argv):
    # before (the seed-9 fuzz run): 'lqa run m.lqa --out ""' wrote the run to runs/m, its default, and
    # exited 0: a run not where it was asked for
    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nseeds: 1\n")
    assert main(argv) == 2
    err = _err(capsys)
    assert "'': an empty path names no file or folder" in err, err
    assert not (here / "runs").exists() and not (here / "sw").exists()


def test_a_sweep_imports_its_modules_with_signals_held(here, monkeypatch):
    # before: a Ctrl-C that landed in the sweep's imports printed 'interrupted' and then the process killed
    # itself with SIGINT at exit (exit -2, not 130; strace shows Python's own kill(self, SIGINT)), 5 in 30
    # times with the signal 0.5-0.9 s after start. The sweep's modules are now imported as run's are.
    import lqa.cli as cli

    seen: list = []
    monkeypatch.setattr(cli, "_import_deferring_signals", lambda modules: seen.extend(modules))
    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nout: sw\n")
    cli.main(["sweep", "exp.yaml", "--quiet", "--workers", "1"])
    assert {"lqa.experiments", "lqa.runtime.runner", "lqa.lang.loader"} <= set(seen)


def test_ctrl_c_early_in_a_sweep_exits_130(here):
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    from benchmarks.fuzz_surfaces import _catches

    (here / "exp.yaml").write_text("model: m.lqa\ntime: 5000\nseeds: 2\nout: sw\n")
    codes = []
    # The behaviour at the moments where it was seen: before the fix, 0.15 s after lqa.cli's first lines
    # gave -2 in 2 of 2 tries once and in none another time (the window moves with the machine); the test
    # above is the one that fails on that code every time.
    for delay in (0.1, 0.125, 0.15, 0.175, 0.2, 0.3):
        p = subprocess.Popen([sys.executable, "-m", "lqa", "sweep", "exp.yaml", "--workers", "1", "--quiet"],
                             cwd=here, stderr=subprocess.PIPE, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})
        for _ in range(6000):  # measured from lqa's first lines, not from the launch: load does not move it
            if _catches(p.pid, signal.SIGHUP):
                break
            time.sleep(0.005)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        err = p.communicate(timeout=60)[1].decode()
        assert "Traceback" not in err, err
        codes.append(p.returncode)
    assert codes == [130] * 6, codes


@pytest.mark.parametrize("option,line", [("dt: '1/2'", "dt"), ("iterations: 5", "iterations")])
def test_a_sweep_refuses_a_setting_its_engine_does_not_take_before_any_run(here, capsys, option, line):
    # before: 'dt:' on a lattice model ran every point into "failed: ValueError: a lattice advances in whole
    # steps", and 'iterations:' was silently ignored; lqa run refuses --dt and --iterations on a lattice
    (here / "lat.lqa").write_text("world lattice { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\nA -> B @ 0.5\n")
    (here / "exp.yaml").write_text(f"model: lat.lqa\ntime: 2\n{option}\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 1
    err = _err(capsys)
    assert err.startswith("exp.yaml:3:") and f"takes no '{line}'" in err, err
    assert not (here / "sw").exists() or not list((here / "sw").glob("seed-*"))


def test_a_sweep_of_a_lattice_model_takes_max_move_auto_as_lqa_run_does(here, capsys):
    (here / "lat.lqa").write_text("world lattice { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\nA -> B @ 0.5\n")
    (here / "exp.yaml").write_text("model: lat.lqa\ntime: 2\nmax_move: auto\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 0, capsys.readouterr().err


def test_a_sweep_point_whose_value_a_setting_cannot_take_is_located_in_the_file(here, capsys):
    # before: "lqa sweep: place.A=0.25/seed-1: failed: place.A takes a whole number, not 0.25" (no file, no line)
    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nseeds: 1\nzip:\n  place.A: [0.25]\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 1
    err = _err(capsys)
    assert "failed: exp.yaml:5:3: place.A takes a whole number, not 0.25" in err, err


def test_a_sweep_point_the_model_refuses_is_located_at_the_setting_that_gave_it(here, capsys):
    # before (the third 20-minute run, seed 2): "failed: /tmp/.../m.lqa: iterations must be a whole number
    # from 1 to 1000, not 1001 (...)": the model file named, not the experiment's line
    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nseeds: 1\nzip:\n  world.substeps: [2, 1]\n"
                                   "  world.iterations: [10, 1001]\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 1
    err = _err(capsys)
    assert "failed: exp.yaml:6:3: iterations must be a whole number from 1 to 1000, not 1001" in err, err
    rows = (here / "sw" / "summary.csv").read_text().splitlines()[1:]
    assert sorted(",completed," in r for r in rows) == [False, True]  # the other point still ran


def test_a_sweep_resumed_over_a_damaged_run_json_keeps_a_summary_its_readers_take(here, capsys):
    # before (the third 20-minute run): a run.json whose wall_seconds was "x" went into summary.csv as it
    # was, and the sweep ended in a SweepFolderError traceback reading it back for points.csv
    import json

    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nseeds: 1\ngrid:\n  world.brownian: [1, 2]\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 0
    run_json = here / "sw" / "world.brownian=2" / "seed-1" / "run.json"
    info = json.loads(run_json.read_text())
    run_json.write_text(json.dumps({**info, "wall_seconds": "x", "status": "completed"}))
    capsys.readouterr()
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 0
    _err(capsys)
    assert (here / "sw" / "points.csv").is_file()
    assert main(["stats", "sw"]) == 0
    _err(capsys)


def test_plot_of_a_run_with_garbled_cells_draws_it(here, capsys):
    # before: a numpy "RuntimeWarning: invalid value encountered in accumulate" on stderr, then
    # "d: cannot plot: cannot convert float NaN to integer" (a count cell of 1e400, reactions.csv cut mid-row)
    (here / "m.lqa").write_text("world { size 10 x 10; seed 1 }\ntype A\ntype B\nplace 20 A random\n"
                                "ab: A -> B @ 0.5\nba: B -> A @ 0.2\n")
    assert main(["run", "m.lqa", "--time", "3", "--every", "0.5", "--quiet", "--out", "d"]) == 0
    rows = (here / "d" / "counts.csv").read_text().splitlines()
    cells = rows[4].split(",")
    cells[2] = "1e400"
    rows[4] = ",".join(cells)
    (here / "d" / "counts.csv").write_text("\n".join(rows) + "\n")
    (here / "d" / "reactions.csv").write_text("t,ab,ba\n0,0,0\n0.5,3,")  # cut short after a comma: ba unread
    capsys.readouterr()
    assert main(["plot", "d"]) == 0
    err = _err(capsys)
    assert "Warning" not in err and "cannot plot" not in err, err
    assert (here / "d" / "reactions.png").is_file() and (here / "d" / "rates.png").is_file()


@pytest.mark.parametrize("argv,what", [(["run", " ", "--time", "1"], "model"), (["check", " x"], "model"),
                                       (["sweep", " "], "experiment")])
def test_a_file_name_with_blanks_at_its_ends_is_shown_quoted(here, capsys, argv, what):
    # before: " : cannot read the model: No such file or directory" (the name ' ' was invisible)
    assert main(argv) == 1
    err = _err(capsys)
    assert err.startswith(f"{argv[1]!r}: cannot read the {what}"), err


def test_signals_ignored_from_the_start_stay_ignored(monkeypatch):
    # before: 'nohup lqa run ...' ended 'interrupted' (129) on SIGHUP: lqa set its own handler over nohup's
    # SIG_IGN. Found when the fuzzer ran under nohup: a SIGHUP before lqa.cli's first lines was ignored (the
    # sweep ran on: a "hang"), one after them interrupted it.
    import signal

    import lqa.cli as cli
    from lqa.runtime.runner import StopOnSignal

    old = {s: signal.getsignal(s) for s in (signal.SIGHUP, signal.SIGTERM)}
    try:
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        cli._terminate_like_ctrl_c()
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_IGN, signal.SIG_DFL)  # TERM is still lqa's
        with StopOnSignal():
            assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        cli._import_deferring_signals(("json",))
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def test_nohup_lqa_run_outlives_a_hangup_and_still_ends_on_sigterm(here):
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.conftest import ROOT

    def nohup():
        signal.signal(signal.SIGHUP, signal.SIG_IGN)

    p = subprocess.Popen([sys.executable, "-m", "lqa", "run", "m.lqa", "--time", "100000", "--quiet", "--out", "r"],
                         cwd=here, stderr=subprocess.PIPE, preexec_fn=nohup,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        for _ in range(600):  # until the run is under way: its first rows are written
            if (here / "r" / "counts.csv").is_file() and len((here / "r" / "counts.csv").read_text().splitlines()) > 2:
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGHUP)
        time.sleep(1.0)
        assert p.poll() is None, p.stderr.read().decode()  # nohup's SIGHUP is ignored
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=60) == 143
    finally:
        p.kill()


def test_a_sweep_worker_ends_quietly_on_sigterm():
    # before: a sweep stopped by SIGHUP ended its forked workers with SIGTERM, and each printed a traceback
    # ending 'lqa.cli._Terminated: 15' (they had inherited lqa.cli's handler that raises it)
    import signal

    from lqa.experiments.sweep import _quiet_worker

    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        signal.signal(signal.SIGTERM, lambda signum, frame: None)  # as lqa.cli's raise_it
        signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
        _quiet_worker(None)
        assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
        assert signal.getsignal(signal.SIGHUP) == signal.SIG_IGN
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def test_plot_of_a_sweep_with_cells_no_seed_or_one_seed_has_warns_nothing(here, capsys):
    # before (the fourth fuzz run): numpy's "Degrees of freedom <= 0" and "Mean of empty slice" warnings on
    # stderr from the sweep's time-course figure, at the times where only one seed (or none) had a number
    import warnings

    (here / "exp.yaml").write_text("model: m.lqa\ntime: 4\nevery: 0.5\nseeds: 2\nout: sw\n")
    (here / "m.lqa").write_text("world { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\nab: A -> B @ 0.5\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 0
    for seed, row in ((1, 3), (2, 3), (2, 5)):  # row 3: no seed's A is a number; row 5: only seed 1's is
        counts = here / "sw" / f"seed-{seed}" / "counts.csv"
        rows = counts.read_text().splitlines()
        cells = rows[row].split(",")
        cells[rows[0].split(",").index("A")] = "nan"
        rows[row] = ",".join(cells)
        counts.write_text("\n".join(rows) + "\n")
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert main(["plot", "sw"]) == 0
    _err(capsys)
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    assert list((here / "sw").glob("*.png"))


@pytest.mark.parametrize("name", ["run.json", "reactions.csv"])
def test_a_run_file_that_is_not_utf8_is_named_with_its_byte(here, capsys, name):
    # before (the fifth fuzz run, seed 4): "lqa stats: 'utf-8' codec can't decode byte 0xc3 in position 5:
    # invalid continuation byte" for reactions.csv (no file named), and Python's codec message for run.json
    (here / "m.lqa").write_text("world { size 10 x 10; seed 1 }\ntype A\ntype B\nplace 20 A random\nab: A -> B @ 0.5\n")
    assert main(["run", "m.lqa", "--time", "2", "--quiet", "--out", "d"]) == 0
    f = here / "d" / name
    data = f.read_bytes()
    f.write_bytes(data[:5] + b"\xc3\x28" + data[5:])
    for command in ("stats", "plot"):
        capsys.readouterr()
        assert main([command, "d"]) in (1, 2)
        err = _err(capsys)
        assert name in err and "binary data at byte 5" in err and "codec" not in err, err


@pytest.mark.parametrize("first", ["spheres_obstacles", "spheres_bonds", "spheres_kernels"])
def test_the_spheres_modules_import_in_any_order(first):
    # before (the seed-5 fuzz run): checking a spheres model whose first spheres import was the obstacles'
    # ended in "ImportError: cannot import name 'obstacle_forces' from partially initialized module"
    import subprocess
    import sys

    from tests.conftest import ROOT

    done = subprocess.run([sys.executable, "-c", f"import lqa.engines.{first}"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_a_langevin_spheres_type_of_mass_zero_is_located(here, capsys):
    # before (the seed-5 fuzz run): 'mass -0' in a Langevin spheres model: ZeroDivisionError in substeps()
    (here / "m.lqa").write_text("world spheres { size 10 x 10; dynamics langevin }\n"
                                "type A { shape circle 0.5; mass -0 }\nplace 3 A random\n")
    assert main(["check", "m.lqa"]) == 1
    err = _err(capsys)
    assert LOCATED.search(err.splitlines()[0]) and "mass" in err, err


def test_a_sigterm_whose_exception_python_dropped_still_stops_the_run(here, capsys):
    # before (the seed-7 fuzz run): SIGTERM 0.36 s into 'lqa run m.lqa --time 100000' landed in pymunk's
    # ffi.gc callback; Python printed "Exception ignored from callback" and dropped lqa's _Terminated, and
    # the run went on. The handler now notes the signal first, and the run's own handler takes it up.
    import json

    from lqa.runtime import pending

    (here / "m.lqa").write_text("world { size 20 x 20; seed 1 }\ntype A\ntype B\nplace 150 A random\nab: A -> B @ 0.5\n")
    pending.note(15)  # as raise_it does before raising, when the raise is then lost
    code = main(["run", "m.lqa", "--time", "100000", "--quiet", "--out", "r"])
    assert code == 143, code
    info = json.loads((here / "r" / "run.json").read_text())
    assert info["status"] == "interrupted" and info.get("signal") == "SIGTERM", info
    assert pending.taken() == []


def test_a_signal_python_dropped_in_a_finalizer_is_not_printed_as_a_traceback():
    # before (the seed-8 fuzz run): SIGHUP 0.5 s into 'lqa run' landed in pymunk's ffi.gc callback; the run
    # stopped as it should (exit 129), but Python printed "Exception ignored from callback ... Traceback ...
    # lqa.cli._Terminated: 1" on stderr. The dropped KeyboardInterrupt was noted, so it goes unprinted;
    # any other exception a finalizer drops is printed as before.
    import gc

    import lqa.cli as cli
    from lqa.runtime import pending

    class Dropping:
        def __init__(self, exc):
            self.exc = exc

        def __del__(self):
            raise self.exc

    old = sys.unraisablehook
    printed = []  # what the hook before lqa's (Python's: it prints "Exception ignored ...") was given
    try:
        sys.unraisablehook = lambda u: printed.append(u.exc_value)
        pending.quiet_lost_signals()
        pending.note(1)  # as raise_it does before raising
        Dropping(cli._Terminated(1))
        gc.collect()
        assert printed == []
        Dropping(ValueError("a real one"))
        gc.collect()
        assert [str(e) for e in printed] == ["a real one"]
    finally:
        sys.unraisablehook = old
        pending.taken()


def test_ctrl_c_before_the_run_is_noted_so_a_dropped_one_still_stops_it(lqa_handlers):
    # Python's own KeyboardInterrupt is dropped in a callback as lqa's SIGTERM was: lqa's early SIGINT
    # handler notes it first (then raises as Python's does), and a delivered one is forgotten.
    import os
    import signal

    from lqa.runtime import pending

    lqa_handlers._terminate_like_ctrl_c()
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10 ** 6):  # Python runs the handler between bytecodes: at once, in practice
            pass
    assert pending.taken() == [signal.SIGINT]


# ---- the seed-9 fuzz run (docs/reliability.md) ----------------------------------------------------
def test_a_signal_dropped_while_a_sweep_waits_for_its_runs_still_stops_it():
    # before: SIGHUP (or Ctrl-C) 0.4 s into 'lqa sweep' landed in pymunk's ffi.gc callback in the sweep's
    # own process; Python dropped it, and the sweep waited for its runs (5000 s each): a hang. It now
    # waits in slices and raises a noted signal between them.
    import threading
    from concurrent.futures import Future

    from lqa.experiments.sweep import _completed_or_signalled
    from lqa.runtime import pending

    done, never = Future(), Future()
    done.set_result(1)
    timer = threading.Timer(0.3, pending.note, args=(1,))  # as raise_it does, its raise then lost
    timer.start()
    got = []
    try:
        with pytest.raises(KeyboardInterrupt) as err:
            for fut in _completed_or_signalled([never, done]):
                got.append(fut)
        assert err.value.signum == 1 and got == [done]
    finally:
        timer.join()
        assert pending.taken() == [1]


def test_ctrl_c_held_at_start_is_then_noted(lqa_handlers):
    # before: while 'lqa' held signals during start-up, SIGINT's handler was the holding one, so the noting
    # handler was not installed and Python's own took its place: a Ctrl-C lost in a finalizer was not
    # noted (the sweep hung, or ended with exit -2).
    import os
    import signal

    from lqa.runtime import pending

    cli = lqa_handlers
    signal.signal(signal.SIGINT, cli._hold)  # as at start-up, when lqa is the program
    cli._HOLDING_AT_START = True
    cli._terminate_like_ctrl_c()
    cli._end_if_signalled_at_start()
    assert signal.getsignal(signal.SIGINT) not in (cli._hold, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10 ** 6):
            pass
    assert pending.taken() == [signal.SIGINT]


def test_a_worker_forked_before_it_set_its_handlers_ends_silently_on_sigterm(lqa_handlers):
    # before: a sweep stopped just as its pool forked a worker sent it SIGTERM while the worker still had
    # lqa.cli's handler (before _quiet_worker ran): 'Exception in initializer: ... lqa.cli._Terminated: 15'
    import multiprocessing
    import signal

    lqa_handlers._terminate_like_ctrl_c()
    child = multiprocessing.get_context("fork").Process(target=_kill_myself)
    child.start()
    child.join(20)
    assert child.exitcode == -signal.SIGTERM, child.exitcode  # killed by it, as by default; not exit 1


def _kill_myself() -> None:
    import os
    import signal
    import time

    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(5)


def test_an_engine_module_is_imported_with_signals_held(monkeypatch):
    # before (the seed-10 fuzz run): Ctrl-C 0.4 s into 'lqa sweep' landed inside pymunk's import (in
    # namedtuple's eval, as the check first asked for the liquid engine): the sweep ended with exit -2.
    # The registry imports an engine's module with signals held, and delivers them once it is made.
    import os
    import signal

    import lqa.engines as engines

    seen, during = [], []

    def importing(name):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10 ** 5):  # time for a handler to run, if one would
            pass
        during.extend(seen)
        import importlib
        return importlib.import_module(name)

    old = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    try:
        monkeypatch.setattr(engines, "import_module", importing)
        registry = engines._Engines({"liquid": "lqa.engines.liquid:LiquidEngine"})
        assert registry["liquid"].__name__ == "LiquidEngine"
        assert during == [] and seen == [signal.SIGTERM]  # held through the import, then delivered
    finally:
        signal.signal(signal.SIGTERM, old)


@pytest.mark.parametrize("ending", ["returned", "raised"])
def test_a_command_a_signal_ended_leaves_without_the_interpreters_exit(here, monkeypatch, ending):
    # before (the seed-10 fuzz run): a sweep stopped by Ctrl-C 2.6 s in exited 130, but Python's exit then
    # ran concurrent.futures' atexit hook on the stopped pool, which printed 'Exception ignored in:
    # <module threading> ... OSError: [Errno 9] Bad file descriptor'. The command now leaves by os._exit
    # (lqa.cli._leave) once its outputs are closed, as lqa run does, whether it returned 128 + the
    # signal or the signal's KeyboardInterrupt reached main.
    import lqa.cli as cli

    left = []

    def handler(args):
        if ending == "raised":
            raise KeyboardInterrupt
        return 130

    monkeypatch.setattr(cli, "cmd_check", handler)
    monkeypatch.setattr(cli, "_leave", left.append)
    monkeypatch.setattr(sys, "argv", ["lqa", "check", "m.lqa"])
    assert cli.main() == 130 and left == [130]
    monkeypatch.setattr(cli, "cmd_check", lambda args: 0)  # an ordinary end: Python's own exit
    assert cli.main() == 0 and left == [130]


@pytest.mark.parametrize("column,cell", [("world.brownian", "nan"), ("world.brownian", ""), ("seed", "inf")])
def test_a_summary_whose_swept_value_is_not_a_number_is_located(here, capsys, column, cell):
    # before (the fuzz run on the final code of 22 Dec, seed 14): a summary.csv whose swept value read 'nan'
    # made a point named None, and lqa plot's time-course legend raised a TypeError formatting it
    (here / "exp.yaml").write_text("model: m.lqa\ntime: 1\nseeds: 2\ngrid:\n  world.brownian: [1, 2]\nout: sw\n")
    assert main(["sweep", "exp.yaml", "--workers", "1", "--quiet"]) == 0
    summary = here / "sw" / "summary.csv"
    rows = summary.read_text().splitlines()
    cells = rows[3].split(",")
    cells[rows[0].split(",").index(column)] = cell
    rows[3] = ",".join(cells)
    summary.write_text("\n".join(rows) + "\n")
    capsys.readouterr()
    for argv in (["plot", "sw"], ["stats", "sw"]):
        assert main(argv) == 1
        err = _err(capsys)
        assert f"sw/summary.csv:4: column '{column}' holds {cell!r}, not a finite number" in err, err
