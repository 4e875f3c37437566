"""Findings of benchmarks/fuzz_surfaces.py (issue 17, item 4), one regression test each.

Each input is what the fuzzer wrote to its findings folder (made minimal); on the code before the fix
it ended with an unlocated message, a traceback or lost data.
"""
from __future__ import annotations

import re

import pytest

from lqa.cli import main

LOCATED = re.compile(r"^\S+:(\d+):(\d+): ")


@pytest.fixture
def here(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.lqa").write_text("world { size 10 x 10 }\ntype A\nplace 5 A random\n")
    return tmp_path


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
