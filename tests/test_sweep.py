"""lqa sweep: the schema and its located errors, runs on local workers, resume, failures, Ctrl-C, Dask, stats, plots."""
from __future__ import annotations

import csv
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from lqa.cli import main
from lqa.experiments import ExperimentErrors, read_experiment, run_sweep
from lqa.experiments import sweep as sweep_module
from lqa.experiments.sweep import plan
from tests.conftest import ROOT, small_varela

TINY = small_varela()

MINIMAL = """\
model: models/varela.lqa
time: 300
seeds: [1, 2, 3, 4]
window: [100, 300]
grid:
  disintegration.rate: [0.005, 0.01, 0.06]
  world.brownian: [10, 15]
out: runs/sweep-decay
"""


def _write(tmp_path: Path, text: str, name: str = "exp.yaml") -> Path:
    (tmp_path / "tiny.lqa").write_text(TINY)
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def _summary(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _errors(tmp_path: Path, text: str) -> str:
    p = _write(tmp_path, text)
    with pytest.raises(ExperimentErrors) as info:
        plan(read_experiment(p))
    return info.value.render()


def test_the_minimal_file_of_the_issue_works_as_written(monkeypatch, tmp_path):
    monkeypatch.chdir(ROOT)
    p = tmp_path / "minimal.yaml"
    p.write_text(MINIMAL)
    e = read_experiment(p)
    runs, model = plan(e)
    assert len(runs) == 3 * 2 * 4 and e.window == (100, 300) and e.out == "runs/sweep-decay"
    assert runs[0].folder == "disintegration.rate=0.005,world.brownian=10/seed-1"
    assert runs[0].spec.overrides == {"disintegration.rate": 0.005, "world.brownian": 10}
    assert runs[0].spec.time == 300 and len({r.spec.key for r in runs}) == 24


def test_schema_errors_are_located_in_the_yaml(tmp_path):
    out = _errors(tmp_path, """\
        model: tiny.lqa
        tme: 5
        seeds: [1, x]
        grid:
          decay: [0.1, oops]
        zip:
          world.brownian: [1, 2]
          S.mass: [5]
        """)
    lines = out.splitlines()
    assert f"{tmp_path}/exp.yaml:2:1: unknown key 'tme'" in lines[0]
    assert lines[1] == "    tme: 5" and lines[2] == "    ^~~"
    assert "did you mean 'time'?" in lines[3]
    assert f"{tmp_path}/exp.yaml:3:12: 'seeds' needs a number, not 'x'" in out
    assert f"{tmp_path}/exp.yaml:5:16: 'decay' needs a number, not 'oops'" in out
    assert "exp.yaml:6:1: the lists of 'zip' are taken together and must be of one length" in out


def test_values_may_be_written_as_the_language_writes_them(tmp_path):
    # world.dt: [1/60, 1/480] is how a user writes time steps; YAML reads them as strings.
    e = read_experiment(_write(tmp_path, "model: tiny.lqa\ngrid:\n  world.dt: [1/60, '1/480', 1e-3]\n"))
    runs, _ = plan(e)
    assert sorted({r.spec.overrides["world.dt"] for r in runs}) == [1e-3, 1 / 480, 1 / 60]
    assert "'world.dt' needs a number, not '1/0'" in _errors(tmp_path, "model: tiny.lqa\ngrid:\n  world.dt: [1/0]\n")


def test_an_unknown_name_is_located_at_its_key(tmp_path):
    out = _errors(tmp_path, "model: tiny.lqa\ngrid:\n  disintegraton.rate: [0.1]\n")
    assert "exp.yaml:3:3: unknown name 'disintegraton.rate' in model tiny.lqa" in out
    assert "did you mean 'disintegration.rate'?" in out


def test_a_bad_event_is_located_in_the_yaml(tmp_path):
    out = _errors(tmp_path, "model: tiny.lqa\nevents:\n  - 'at 1: remove 3 Q'\n")
    assert "exp.yaml:3:21: unknown particle type 'Q'" in out
    assert "    ^" not in out.splitlines()[2][:5] and out.splitlines()[2].endswith("^")


def test_not_yaml_and_not_a_mapping(tmp_path):
    assert "not valid YAML" in _errors(tmp_path, "model: [tiny.lqa\n")
    assert "an experiment file is a YAML mapping" in _errors(tmp_path, "- a\n- b\n")


def test_sweep_runs_every_point_and_seed_and_resumes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, """\
        model: tiny.lqa
        time: 3
        seeds: [1, 2]
        window: [1, 3]
        grid:
          decay: [0.05, 0.5]
        out: out
        """)
    o = run_sweep(p, workers=2)
    assert (o.total, o.completed, o.failed, o.skipped) == (4, 4, 0, 0)
    rows = _summary(tmp_path / "out" / "summary.csv")
    assert list(rows[0]) == ["run", "decay", "seed", "status", "wall_seconds", "S_mean", "S_sd", "L_mean", "L_sd",
                             "K_mean", "K_sd", "bonds_mean", "bonds_sd", "enclosed_fraction", "first_closure",
                             "mean_repair_time", "mean_recovery_time", "error"]
    assert [r["run"] for r in rows] == ["decay=0.05/seed-1", "decay=0.05/seed-2", "decay=0.5/seed-1",
                                        "decay=0.5/seed-2"]
    for r in rows:  # an ordinary run folder; mass: S + 2 L stays 30 at every sample, so in the means too
        d = tmp_path / "out" / r["run"]
        assert (d / "counts.csv").is_file() and (d / "run.json").is_file()
        assert float(r["S_mean"]) + 2 * float(r["L_mean"]) == pytest.approx(30)
    first = (tmp_path / "out" / rows[0]["run"] / "counts.csv").read_bytes()
    # a sweep's run is the run 'lqa run' makes with the same model, seed and overrides
    assert main(["run", "tiny.lqa", "--time", "3", "--seed", "1", "--set", "decay=0.05", "--quiet", "--out", "one"]) == 0
    assert (tmp_path / "one" / "counts.csv").read_bytes() == first
    # Again: nothing left to do. With a third seed: only the two new runs.
    again = run_sweep(p, workers=2)
    assert (again.completed, again.skipped) == (4, 4)
    p.write_text(p.read_text().replace("seeds: [1, 2]", "seeds: [1, 2, 3]"))
    more = run_sweep(p, workers=2)
    assert (more.total, more.completed, more.skipped) == (6, 6, 4)
    assert (tmp_path / "out" / rows[0]["run"] / "counts.csv").read_bytes() == first
    # A changed model is a different run: the key in run.json no longer matches.
    (tmp_path / "tiny.lqa").write_text(TINY.replace("place 30 S", "place 32 S"))
    changed = run_sweep(p, workers=2)
    assert changed.skipped == 0 and changed.completed == 6


def test_a_failing_run_is_recorded_and_the_others_go_on(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, """\
        model: tiny.lqa
        time: 2
        seeds: 1
        zip:
          world.damping: [0.5, 2]
        out: out
        """)
    assert main(["sweep", str(p), "--workers", "2", "--quiet"]) == 1
    err = capsys.readouterr()
    assert "1 of 2 runs completed" in err.out and "damping is the fraction" in err.err
    rows = _summary(tmp_path / "out" / "summary.csv")
    assert [r["status"] for r in rows] == ["completed", "failed"]
    assert "tiny.lqa:2:" in rows[1]["error"] and "world.damping = 2 is set by an override" in rows[1]["error"]


def test_ctrl_c_keeps_completed_runs_and_says_how_many_remain(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, "model: tiny.lqa\ntime: 1\nseeds: 4\nout: out\n")
    real = sweep_module.LocalBackend.run

    def one_then_interrupt(self, specs):
        for item in real(self, specs):
            yield item
            raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module.LocalBackend, "run", one_then_interrupt)
    assert main(["sweep", str(p), "--workers", "1", "--quiet"]) == 130
    assert "interrupted: 1 runs completed and kept, 3 remain" in capsys.readouterr().err
    rows = _summary(tmp_path / "out" / "summary.csv")
    assert sorted(r["status"] for r in rows) == ["completed", "pending", "pending", "pending"]
    monkeypatch.setattr(sweep_module.LocalBackend, "run", real)
    o = run_sweep(p, workers=2)
    assert (o.completed, o.skipped) == (4, 1)


def test_stats_and_plot_of_a_sweep_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, """\
        model: tiny.lqa
        time: 1
        seeds: [1, 2]
        grid:
          decay: [0.05, 0.5]
          world.brownian: [5, 10]
        out: out
        events:
          - 'at 0.5: remove 1 S nearest K'
        """)
    assert main(["sweep", str(p), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["stats", "out"]) == 0
    text = capsys.readouterr().out
    assert "4 points, 8 of 8 runs completed" in text and "homeostasis: RMSD and NRMSD" in text
    assert "S RMSD" in text and "bonds" not in text  # the model makes no bond: no column of zeros
    assert main(["stats", "out", "--json"]) == 0
    import json

    assert len(json.loads(capsys.readouterr().out)["points"]) == 4
    from lqa.experiments.summary import point_stats

    s = point_stats(tmp_path / "out")
    rows = _summary(tmp_path / "out" / "summary.csv")
    first = [float(r["S_mean"]) for r in rows[:2]]
    assert s["points"][0]["stats"]["S_mean"]["mean"] == pytest.approx(sum(first) / 2)
    ref = sum(first) / 2
    assert s["points"][0]["homeostasis"]["S"]["rmsd"] == pytest.approx(((first[0] - ref) ** 2 / 2
                                                                         + (first[1] - ref) ** 2 / 2) ** 0.5)
    assert main(["plot", "out"]) == 0
    names = {Path(x).name for x in capsys.readouterr().out.split()}
    assert {"sweep-decay.png", "sweep-world.brownian.png", "heatmap-enclosed_fraction.png", "timeseries.png",
            "recovery.png"} <= names


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A real 'dask scheduler' and two 'dask worker' processes on 127.0.0.1, always torn down."""
    pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    dask = [sys.executable, "-m", "dask"]  # the 'dask' command of this environment
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--dashboard-address", ":0"],
                              cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen([*dask, "worker", address,
                                           "--nworkers", "1", "--nthreads", "1", "--dashboard-address", ":0"],
                                          cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.DEVNULL))
        from distributed import Client

        deadline = time.monotonic() + 60
        while True:
            try:
                with Client(address, timeout="5s") as c:
                    c.wait_for_workers(2, timeout=max(1, deadline - time.monotonic()))
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        yield address
    finally:
        for p in reversed(procs):  # workers first, then the scheduler: nothing of them is kept
            p.kill()
            p.wait(timeout=30)


def test_a_dask_cluster_gives_byte_identical_results(tmp_path, monkeypatch, dask_cluster):
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, """\
        model: tiny.lqa
        time: 2
        seeds: [1, 2]
        grid:
          decay: [0.05, 0.5]
        out: local
        events:
          - 'at 1: place 3 S random'
          - 'at 1.5: remove 2 S nearest K'
        """)
    local = run_sweep(p, workers=2)
    remote = run_sweep(p, scheduler=dask_cluster, out="remote")
    assert local.completed == remote.completed == 4 and remote.skipped == 0
    for r in _summary(tmp_path / "local" / "summary.csv"):
        for name in ("counts.csv", "events.csv", "reactions.csv"):
            a, b = tmp_path / "local" / r["run"] / name, tmp_path / "remote" / r["run"] / name
            assert a.read_bytes() == b.read_bytes(), (r["run"], name)

    def without_wall_time(path):
        return [{k: v for k, v in row.items() if k != "wall_seconds"} for row in _summary(path)]

    assert without_wall_time(tmp_path / "local" / "summary.csv") == without_wall_time(tmp_path / "remote" / "summary.csv")


def test_scheduler_that_is_not_there_is_a_clear_error(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, "model: tiny.lqa\ntime: 1\nout: out\n")
    monkeypatch.setattr(sweep_module, "DASK_CONNECT_TIMEOUT", "1s")
    port = _free_port()
    assert main(["sweep", str(p), "--scheduler", f"tcp://127.0.0.1:{port}", "--quiet"]) == 1
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in capsys.readouterr().err


def test_the_sweep_accepts_a_dict_through_the_api(tmp_path, monkeypatch):
    import lqa

    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.lqa").write_text(TINY)
    df = lqa.sweep({"model": "tiny.lqa", "time": 1, "seeds": [1, 2], "zip": {"place.S": [10, 20]}, "out": "o"},
                   workers=1)
    assert list(df["place.S"]) == [10, 10, 20, 20] and (df["status"] == "completed").all()
    assert (df["S_mean"] + 2 * df["L_mean"]).round(6).tolist() == [10, 10, 20, 20]
    assert yaml  # pyyaml is what reads experiment files


def test_a_worker_that_dies_fails_its_own_run_only(tmp_path, monkeypatch):
    """A run whose worker process dies (here: os._exit in the worker) is failed; the others complete."""
    import multiprocessing

    if multiprocessing.get_start_method() != "fork":
        pytest.skip("the stand-in for execute reaches the workers only when they are forked")
    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, "model: tiny.lqa\ntime: 1\nseeds: 4\nout: out\n")
    real = sweep_module.execute

    def dies_on_seed_3(spec):
        if spec.seed == 3:
            os._exit(1)
        return real(spec)

    monkeypatch.setattr(sweep_module, "execute", dies_on_seed_3)  # forked workers see it
    o = run_sweep(p, workers=2)
    rows = {r["run"]: r for r in _summary(tmp_path / "out" / "summary.csv")}
    assert (o.completed, o.failed) == (3, 1)
    assert rows["seed-3"]["status"] == "failed" and "worker process" in rows["seed-3"]["error"]


def test_every_experiment_file_and_the_docs_yaml_blocks_plan(tmp_path, monkeypatch):
    import re

    monkeypatch.chdir(ROOT)
    files = sorted((ROOT / "models" / "experiments").glob("*.yaml"))
    blocks = re.findall(r"```yaml\n(.*?)```", (ROOT / "docs" / "experiments.md").read_text(), re.S)
    assert len(files) >= 5 and blocks
    assert MINIMAL in blocks and (ROOT / "models" / "experiments" / "minimal.yaml").read_text().endswith(MINIMAL)
    for i, text in enumerate(blocks):
        p = tmp_path / f"block{i}.yaml"
        p.write_text(text)
        files.append(p)
    for f in files:
        e = read_experiment(f)
        if f.name == "phase-diagram.yaml":  # the issue's grid; planning all 24 points is slow, so check its shape
            assert len(e.points()) * len(e.seeds) == 96 and e.time == 300
            e.grid = {k: v[:1] for k, v in e.grid.items()}
        runs, _ = plan(e)
        assert runs and all(r.spec is not None for r in runs), f
