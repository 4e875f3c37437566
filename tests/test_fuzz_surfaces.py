"""A small seeded slice of benchmarks/fuzz_surfaces.py (issue 17, item 4): 40 inputs over every surface.

Model text, command lines, experiment files and damaged folders run in this process through
``lqa.cli.main`` (an alarm turns a hang into a finding); signals need a process of their own, so those
few inputs are fresh ``python -m lqa`` processes. Every input must end as the fuzzer's oracle wants:
exit 0 with its outputs whole, or a message (located, for a file's content) and no traceback, or a
run stopped ``unstable``/``limit`` with its reason, or the signal's exit code with nothing left behind.
The long run is ``python benchmarks/fuzz_surfaces.py --minutes 20``; its figures are in docs/reliability.md.
"""
from __future__ import annotations

import random
import shutil
import signal
from pathlib import Path

import pytest

from benchmarks import fuzz_surfaces as fz

SEED = 17  # fixed: the same 40 inputs every run


@pytest.fixture(scope="module")
def templates(tmp_path_factory):
    return fz.make_templates(tmp_path_factory.mktemp("templates"), runner=fz.in_process)


def _cases(surface: str, n: int, templates) -> list[fz.Case]:
    rnd = random.Random(f"{SEED}-{surface}")
    ctx = {"keywords": fz.grammar_keywords(), "actions": fz.cli_actions(), "templates": templates}
    return [fz.generate(surface, rnd, ctx) for _ in range(n)]


def _judged(case: fz.Case, templates, tmp_path: Path) -> tuple[str, str, str]:
    cwd = tmp_path / "in"
    shutil.rmtree(cwd, ignore_errors=True)
    cwd.mkdir()
    fz.materialise(case, cwd, templates)
    if case.signal is None:
        res = fz.in_process(case.argv, cwd, timeout=60)
    else:
        res = fz.execute(case.argv, cwd, timeout=60, sig=case.signal, delay=case.delay)
    return fz.judge(case, res, cwd)


@pytest.mark.parametrize("surface,n", [("model", 10), ("cli", 10), ("yaml", 8), ("folders", 8)])
def test_a_seeded_slice_of_each_surface_ends_cleanly(surface, n, templates, tmp_path):
    outcomes = []
    for case in _cases(surface, n, templates):
        outcome, sig, detail = _judged(case, templates, tmp_path)
        assert outcome != "finding", f"{sig}\n{case.argv}\n{case.note}\n{detail}"
        outcomes.append(outcome)
    # the slice tries both sides of the oracle: inputs accepted and inputs refused
    assert "located" in outcomes and ({"ok", "unstable", "limit"} & set(outcomes)), outcomes


@pytest.mark.parametrize("command,sig,delay", [("run", signal.SIGINT, 1.5), ("run", signal.SIGTERM, 1.0),
                                               ("sweep", signal.SIGHUP, 2.5), ("sweep", signal.SIGKILL, 2.5)])
def test_a_signal_ends_lqa_with_its_code_and_nothing_left_behind(command, sig, delay, templates, tmp_path):
    rnd = random.Random(SEED)
    case = fz.signal_case(rnd)
    case.argv = ["run", "m.lqa", "--time", "100000", "--quiet", "--out", "r"] if command == "run" else \
        ["sweep", "exp.yaml", "--workers", "2", "--quiet"]
    case.signal, case.delay = int(sig), delay
    outcome, found, detail = _judged(case, templates, tmp_path)
    assert outcome == "interrupted", f"{found}: {detail}"


# ---- the oracle itself: it must see what it is there to see ---------------------------------------------

def test_the_oracle_calls_a_traceback_a_hang_and_an_unlocated_message_findings(tmp_path):
    case = fz.Case("model", ["check", "m.lqa"])
    tb = 'Traceback (most recent call last):\n  File "/x/lqa/lang/check.py", line 9, in check\nValueError: max() arg\n'
    assert fz.judge(case, fz.Result(1, "", tb, 0.1), tmp_path)[:2] == \
        ("finding", "model: lqa check: ValueError at check.py:9 in check")
    assert fz.judge(case, fz.Result(None, "", "", 60), tmp_path)[1] == "model: lqa check: hang"
    assert fz.judge(case, fz.Result(1, "", "MemoryError\n", 1), tmp_path)[0] == "finding"
    assert fz.judge(case, fz.Result(1, "", "m.lqa: cannot place it\n", 1), tmp_path)[0] == "finding"  # no line:col
    assert fz.judge(case, fz.Result(1, "", "m.lqa:3:4: unknown type 'Q'\n", 1), tmp_path)[0] == "located"
    assert fz.judge(case, fz.Result(-11, "", "", 1), tmp_path)[0] == "finding"


def test_the_oracle_sees_summary_rows_that_share_a_folder(tmp_path):
    sw = tmp_path / "sw"
    (sw / "x=0.1" / "seed-1").mkdir(parents=True)
    (sw / "summary.csv").write_text("run,x,seed,status\nx=0.1/seed-1,0.1,1,completed\nx=0.1/seed-1,0.1,1,completed\n")
    case = fz.Case("yaml", ["sweep", "exp.yaml", "--out", "sw"])
    outcome, sig, _ = fz.judge(case, fz.Result(0, "", "", 1), tmp_path)
    assert outcome == "finding" and "more than one summary row" in sig


def test_the_generator_writes_every_part_of_the_grammar_for_every_engine():
    rnd = random.Random(3)
    texts = {e: "".join(fz.gen_model(rnd, e) for _ in range(150)) for e in ("liquid", "lattice", "well-mixed")}
    for piece in ("world {", "type ", "shape ", "valence", "bond ", "angle stiffness", "place ", "->", "@", "^n",
                  "open", "0 ->", ".", "at ", "every", "param ", "wall", "obstacle", "within", "in disc"):
        assert piece in texts["liquid"], piece
    for piece in ("world lattice", "moves ", "in moore", "put in", "rebond"):
        assert piece in texts["lattice"], piece
    assert "world well-mixed" in texts["well-mixed"]


def test_the_oracle_calls_a_completed_run_without_rows_lost_data(tmp_path):
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "run.json").write_text('{"status": "completed"}')
    (tmp_path / "r" / "counts.csv").write_text("t,A\n")
    case = fz.Case("model", ["run", "m.lqa", "--out", "r"])
    assert fz.judge(case, fz.Result(0, "", "", 1), tmp_path)[1] == "model: lqa run: completed run without counts.csv rows"
    (tmp_path / "r" / "counts.csv").write_text("t,A\n0,5\n")
    assert fz.judge(case, fz.Result(0, "", "", 1), tmp_path)[0] == "ok"


def test_the_oracle_reads_the_last_out_as_lqa_does(tmp_path):
    # a harness finding of the first 20-minute run: 'sweep --out o --out sub/o' wrote sub/o, as argparse
    # takes the last --out, and the oracle looked in o
    assert fz._out_of(["sweep", "e.yaml", "--out", "o", "--out", "sub/o"]) == "sub/o"
    assert fz._out_of(["run", "m.lqa"]) == "r"


def test_the_oracle_takes_a_message_that_names_an_argument_with_colons(tmp_path):
    # a harness finding of the 20-minute run: 'lqa check tcp://[::1' answers 'tcp://[::1: cannot read the model'
    case = fz.Case("cli", ["check", "tcp://[::1"])
    assert fz.judge(case, fz.Result(1, "", "tcp://[::1: cannot read the model: No such file\n", 1), tmp_path)[0] == "located"
