"""Issue 9 item 1: `lqa plot` and `lqa stats` for any model, not only Varela's.

Three chemistries as a new user writes them: a closed Lotka-Volterra (X + Y -> 2Y, Y -> X),
Michaelis-Menten (E + S <-> ES -> E + P) and Varela's. Each is run briefly in process, then
plotted and summarised through the CLI's own entry point.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from lqa import load_text
from lqa.cli import main
from lqa.runtime.record import infer_roles
from lqa.runtime.runner import RunOptions, run
from lqa.analysis.stats import load_run, run_stats
from tests.conftest import MODELS

matplotlib = pytest.importorskip("matplotlib")

LV = """
model "Lotka-Volterra (closed)"
world { size 14 x 14; brownian 3; seed 4 }
type X "prey"     { shape circle 0.4 }
type Y "predator" { shape circle 0.4 }
place 80 X random
place 10 Y random
predation: X + Y -> 2Y @ 2
death:     Y -> X @ 0.2
"""

MM = """
model "Michaelis-Menten"
world { size 14 x 14; brownian 3; seed 2 }
type E  "enzyme"    { shape circle 0.5; mass 2 }
type S  "substrate" { shape circle 0.35; mass 1 }
type ES "complex"   { shape circle 0.6; mass 3 }
type P  "product"   { shape circle 0.35; mass 1 }
place 10 E random
place 80 S random
binding:   E + S -> ES
unbinding: ES -> E + S @ 0.2
catalysis: ES -> E + P @ 0.5
"""


def _run(tmp_path: Path, text: str, name: str, time: float = 15) -> Path:
    path = tmp_path / f"{name}.lqa"
    path.write_text(text)
    from lqa.lang.loader import load

    out = tmp_path / name
    assert run(load(str(path)), RunOptions(time=time, out=out, quiet=True))["status"] == "completed"
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("any")
    return {"lv": _run(tmp, LV, "lv"), "mm": _run(tmp, MM, "mm"),
            "varela": _run(tmp, (MODELS / "varela.lqa").read_text(), "varela", time=12)}


def test_roles_only_where_the_structure_implies_them():
    assert infer_roles(load_text(LV)) == {}  # Y is on both sides of X + Y -> 2Y, but 1 != 2: no catalyst
    assert infer_roles(load_text(MM)) == {}  # E turns into ES: not unchanged, so no catalyst
    assert infer_roles(load_text((MODELS / "varela.lqa").read_text())) == {
        "S": "substrate", "L": "link", "K": "catalyst"}
    assert infer_roles(load_text((MODELS / "sensing.lqa").read_text())) == {"E": "catalyst", "S": "substrate"}
    # Two catalysts for one rule: neither is singled out.
    two = load_text("type A\ntype B\ntype S\ntype P\nA + B + S -> A + B + P\n")
    assert infer_roles(two) == {"S": "substrate"}
    # A body that bonds is changed by the rule, not a catalyst of it.
    bind = load_text("type A { valence 1 }\ntype B { valence 1 }\ntype S\nA + B -> A.B\nA + S -> A + B\n")
    assert infer_roles(bind) == {"A": "catalyst", "S": "substrate"}


def test_reactions_csv_counts_each_rule_over_time(runs):
    for key, rules in (("lv", ["predation", "death"]), ("mm", ["binding", "unbinding", "catalysis"])):
        d = runs[key]
        with open(d / "reactions.csv", newline="") as fh:
            table = list(csv.reader(fh))
        assert table[0] == ["t", *rules]
        counts = list(csv.reader(open(d / "counts.csv")))
        assert [r[0] for r in table[1:]] == [r[0] for r in counts[1:]]  # one row per sample, same times
        cumulative = np.array([[int(x) for x in r[1:]] for r in table[1:]])
        assert (np.diff(cumulative, axis=0) >= 0).all() and (cumulative[0] == 0).all()
        events = json.loads((d / "run.json").read_text())["events"]
        assert cumulative[-1].tolist() == [events[r] for r in rules]
    # The counts follow from the firings: in LV, X = X0 - predation + death at every sample.
    lv = load_run(runs["lv"])
    x = lv.columns["X"]
    assert np.array_equal(x, 80 - lv.reactions["predation"] + lv.reactions["death"])


def test_plot_draws_every_type_titled_by_the_model(runs, capsys):
    assert main(["plot", str(runs["lv"])]) == 0
    written = capsys.readouterr().out.split()
    assert [Path(p).name for p in written] == ["counts.png", "rates.png", "reactions.png"]
    for p in written:
        img = matplotlib.image.imread(p)
        assert img.shape[1] > 500 and img[..., :3].std() > 0.01
    from lqa.analysis.plot import _series, _title

    lv = load_run(runs["lv"])
    assert _series(lv, None) == ["X", "Y"]  # both species; no bonds column drawn for a model without bonds
    assert _title(lv, "Counts") == "Counts - Lotka-Volterra (closed), seed 4"
    assert lv.name == "lv" and "lv" not in _title(lv, "Counts")
    mm = load_run(runs["mm"])
    assert _series(mm, None) == ["E", "S", "ES", "P"]
    assert _series(mm, ["S", "P"]) == ["S", "P"]
    assert main(["plot", str(runs["mm"]), "--types", "S,P", "--format", "svg"]) == 0
    assert (runs["mm"] / "counts.svg").exists()


def test_plot_varela_keeps_the_papers_figures(runs, capsys):
    assert main(["plot", str(runs["varela"])]) == 0
    names = [Path(p).name for p in capsys.readouterr().out.split()]
    assert names == ["counts.png", "rates.png", "reactions.png", "phase.png", "closure.png"]


def test_stats_for_any_model_has_no_nan_and_says_why_r_is_undefined(runs, capsys):
    for key in runs:
        assert main(["stats", str(runs[key])]) == 0
        text = capsys.readouterr().out
        assert "nan" not in text.lower()
        if key != "varela":
            assert "catalyst" not in text and "substrate  " not in text  # no invented roles
    assert main(["stats", str(runs["varela"])]) == 0
    text = capsys.readouterr().out
    assert "r(S, K) undefined: K is constant" in text and "dS = -2 dL check" in text
    assert "Varela autopoiesis" in text
    assert main(["stats", str(runs["mm"]), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)  # valid JSON: no NaN tokens
    r = result["runs"][0]
    assert r["title"] == "Michaelis-Menten" and r["conservation"] is None
    assert set(r["events"]) == {"binding", "unbinding", "catalysis"}
    assert r["events"]["catalysis"]["total"] == r["columns"]["P"]["max"]  # each catalysis makes one P


def test_stats_types_and_roles_options(runs, capsys):
    s = run_stats([runs["lv"]], types=["Y"])["runs"][0]
    assert s["types"] == ["Y"] and "X" not in s["columns"] and s["pearson"] == {}
    # LV with roles given: X + Y -> 2Y turns one X into one Y, so the check is dX = -1 dY, and holds exactly.
    assert main(["stats", str(runs["lv"]), "--roles", "X=substrate,Y=link"]) == 0
    text = capsys.readouterr().out
    assert "dX = -1 dY check: slope dX/dY = -1.000 (expect -1), max |dX + 1 dY| = 0.000" in text
    # MM: no single rule turns S into P (it goes through ES): said so, not computed with a made-up ratio.
    assert main(["stats", str(runs["mm"]), "--roles", "S=substrate,P=link"]) == 0
    assert "no rule turns S into P: the check dS = -k dP is skipped" in capsys.readouterr().out
    for args, needle in ((["--roles", "X=solvent"], "'solvent' is not a role"),
                         (["--roles", "Q=substrate"], "--roles names Q, not a type"),
                         (["--types", "X,Q"], "--types names Q, not a type")):
        assert main(["stats", str(runs["lv"]), *args]) == 2
        assert needle in capsys.readouterr().err
        assert main(["plot", str(runs["lv"]), *args]) == 2
        assert needle in capsys.readouterr().err


def test_undefined_reasons():
    from lqa.analysis.stats import undefined_reason

    assert undefined_reason(("A", "B"), np.ones(5), np.ones(5)) == "A and B are constant"
    assert undefined_reason(("A", "B"), np.arange(5.0), np.arange(5.0) ** 2) is None
    assert undefined_reason(("A", "B"), np.array([1.0, np.nan, 2, 3]), np.array([1.0, 2, np.nan, 3])) \
        == "only 2 samples (3 needed)"


def test_the_documented_examples_check():
    from lqa.lang.loader import load

    for path in sorted((MODELS.parent / "docs" / "examples").glob("*.lqa")):
        load(str(path))
