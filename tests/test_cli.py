"""The command line end to end, as a user runs it: in a fresh folder, through the installed package."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import MODELS


def lqa(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([sys.executable, "-m", "lqa", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_help_says_what_each_command_does(tmp_path):
    out = lqa("--help", cwd=tmp_path)
    assert out.returncode == 0
    for cmd in ("check", "run", "plot", "stats", "view", "bench"):
        assert cmd in out.stdout
    run_help = lqa("run", "--help", cwd=tmp_path).stdout
    for flag in ("--time", "--seed", "--dt", "--every", "--out", "--snapshot", "--movie", "--quiet"):
        assert flag in run_help


def test_check_accepts_every_shipped_model(tmp_path):
    out = lqa("check", *[str(p) for p in sorted(MODELS.glob("*.lqa"))], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count(": ok (") == len(list(MODELS.glob("*.lqa")))


BAD = {
    "syntax.lqa": ("type A\nA -> -> A\n", "syntax.lqa:2:6: unexpected '->'"),
    "unknown.lqa": ("type A { mass 1 }\nA -> B @ 1\n", "unknown.lqa:2:6: unknown particle type 'B'"),
    "mass.lqa": ("type A { mass 1 }\ntype B { mass 2 }\nflip: A -> B @ 1\n",
                 "mass.lqa:3:1: rule 'flip' does not conserve mass: the reactants weigh 1 but the products weigh 2"),
    "norate.lqa": ("type A\ntype B\nA -> B\n", "norate.lqa:3:1: the rule 'A -> B' is spontaneous"),
}


@pytest.mark.parametrize("name", sorted(BAD))
@pytest.mark.parametrize("command", ["check", "run"])
def test_wrong_models_are_rejected_with_located_errors(tmp_path, name, command):
    text, first = BAD[name]
    (tmp_path / name).write_text(text)
    out = lqa(command, name, "--time", "1", cwd=tmp_path) if command == "run" else lqa(command, name, cwd=tmp_path)
    assert out.returncode == 1
    assert first in out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    lines = out.stderr.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(first[:12]))
    assert lines[i + 2].strip().startswith("^")  # the line, then a caret under it
    assert not (tmp_path / "runs").exists() or command == "check"


def test_run_writes_counts_and_run_json_as_the_language_says(tmp_path):
    out = lqa("run", str(MODELS / "bimolecular.lqa"), "--time", "5", "--every", "0.5", "--out", "r", "--seed", "3",
              cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "completed" in out.stdout and "-> r" in out.stdout  # the one-line summary
    table = rows(tmp_path / "r" / "counts.csv")
    header = (tmp_path / "r" / "counts.csv").read_text().splitlines()[0]
    assert header.startswith("t,A,B,C,bonds,ke")
    assert [float(r["t"]) for r in table] == [i * 0.5 for i in range(11)]
    for r in table:
        assert int(r["A"]) == int(r["B"]) and int(r["A"]) + int(r["C"]) == 300
    meta = json.loads((tmp_path / "r" / "run.json").read_text())
    assert meta["seed"] == 3 and meta["time"] == 5 and len(meta["model_sha256"]) == 64
    assert meta["status"] == "completed" and meta["wall_seconds"] > 0 and meta["version"]
    inv = meta["invariants"]
    assert inv["mass_start"] == inv["mass_end"] == 300 * 1 + 300 * 2
    assert inv["escaped"] == 0 and inv["nonfinite"] == 0


def test_same_seed_same_bytes_other_seed_other_counts(tmp_path):
    args = [str(MODELS / "varela.lqa"), "--time", "10", "--quiet"]
    for name, seed in (("a", "5"), ("b", "5"), ("c", "6")):
        assert lqa("run", *args, "--seed", seed, "--out", name, cwd=tmp_path).returncode == 0
    a, b, c = ((tmp_path / n / "counts.csv").read_bytes() for n in "abc")
    assert a == b
    assert a != c


@pytest.mark.slow  # a 100 s run: 26 s; test_same_seed_same_bytes_other_seed_other_counts runs varela through the CLI
def test_varela_consumes_substrate_into_links_and_bonds(tmp_path):
    out = lqa("run", str(MODELS / "varela.lqa"), "--time", "100", "--out", "v", "--quiet", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    table = rows(tmp_path / "v" / "counts.csv")
    assert len(table) == 101
    s = [int(r["S"]) for r in table]
    links = [int(r["L"]) for r in table]
    bonds = [int(r["bonds"]) for r in table]
    assert s[0] == 700 and links[0] == 0 and bonds[0] == 0
    assert all(si + 2 * li == 700 for si, li in zip(s, links))
    assert min(s) < 700 and max(links) >= 5 and max(bonds) >= 3
    assert all(b <= li for b, li in zip(bonds, links))  # no more bonds than links, as the paper says
    meta = json.loads((tmp_path / "v" / "run.json").read_text())
    assert meta["events"]["composition"] > 0 and meta["events"]["disintegration"] > 0
    assert meta["invariants"]["mass_start"] == meta["invariants"]["mass_end"]


def test_interrupted_run_keeps_its_rows_and_says_so(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.Popen([sys.executable, "-m", "lqa", "run", str(MODELS / "varela.lqa"), "--time", "100000",
                             "--out", "i", "--quiet"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    counts = tmp_path / "i" / "counts.csv"
    try:
        deadline = time.time() + 60
        while time.time() < deadline and (not counts.exists() or len(counts.read_text().splitlines()) < 4):
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:  # a failed or slow test must not leave a run going for 100 000 s
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130
    assert "Traceback" not in stderr
    meta = json.loads((tmp_path / "i" / "run.json").read_text())
    assert meta["status"] == "interrupted"
    table = rows(counts)
    assert len(table) >= 3 and meta["t_end"] >= float(table[-1]["t"])


def test_bad_arguments_and_missing_files_fail_cleanly(tmp_path):
    out = lqa("run", "nowhere.lqa", cwd=tmp_path)
    assert out.returncode == 1 and "nowhere.lqa: cannot read the model" in out.stderr
    out = lqa("run", str(MODELS / "decay.lqa"), "--time", "-3", cwd=tmp_path)
    assert out.returncode == 2 and "must be positive" in out.stderr
    assert "Traceback" not in out.stderr


def test_numbers_on_the_command_line_take_fractions_and_nothing_else(tmp_path):
    ok = lqa("run", str(MODELS / "decay.lqa"), "--time", "0.5", "--dt", "1/50", "--quiet", "--out", "f", cwd=tmp_path)
    assert ok.returncode == 0 and json.loads((tmp_path / "f" / "run.json").read_text())["dt"] == 0.02
    for bad in ("1/0", "__import__('os')", "x"):
        out = lqa("run", str(MODELS / "decay.lqa"), "--dt", bad, cwd=tmp_path)
        assert out.returncode == 2 and "is not a number" in out.stderr
