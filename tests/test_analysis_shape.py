"""Outputs shaped by the model (issue 15, items 3 to 6): time-course summaries of sweeps, figures whose
colours and titles come from the model and whose text fits, statistics pooled across seeds, paths."""
from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from lqa.experiments.schema import ExperimentErrors, read_experiment
from lqa.experiments.summary import parse_summary, run_row, summary_columns

ROOT = Path(__file__).resolve().parents[1]

# A hand-made epidemic: I rises to 7 at t = 3 and falls; R ends at 9; I first reaches 5 at t = 2.
COUNTS = "t,S,I,R,bonds\n0,10,1,0,0\n1,8,3,0,0\n2,4,5,2,0\n3,1,7,3,0\n4,1,4,6,0\n5,1,1,9,0\n"


def _run_folder(d: Path, counts: str = COUNTS, **meta) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "counts.csv").write_text(counts)
    (d / "run.json").write_text(json.dumps({"status": "completed", **meta}))
    return d


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(textwrap.dedent(text))
    return p


# ---- item 3: summaries of time courses ---------------------------------------------------------
def test_summaries_of_a_hand_made_counts_table(tmp_path):
    d = _run_folder(tmp_path / "r")
    wanted = [parse_summary(x) for x in ("peak(I)", "peak_time(I)", "final(R)", "time_to(I >= 5)",
                                          "time_to(S < 2)", "time_to(I > 100)")]
    row = run_row(d, ["S", "I", "R"], (0.0, 5.0), wanted)
    assert row["peak(I)"] == 7 and row["peak_time(I)"] == 3 and row["final(R)"] == 9
    assert row["time_to(I>=5)"] == 2 and row["time_to(S<2)"] == 3
    assert row["time_to(I>100)"] is None  # never reached: no value, not a made-up one
    # within a window: the peak and the final value of that part only
    row = run_row(d, ["S", "I", "R"], (4.0, 5.0), wanted)
    assert row["peak(I)"] == 4 and row["peak_time(I)"] == 4 and row["final(R)"] == 9
    cols = summary_columns(["x"], ["S", "I", "R"], wanted)
    assert "peak(I)" in cols and "time_to(I>=5)" in cols and cols.index("peak(I)") > cols.index("R_mean")


def test_a_summary_of_the_first_of_equal_peaks_and_canonical_names():
    s = parse_summary("peak_time( I )")
    assert s.text == "peak_time(I)" and s.of(np.arange(4.0), {"I": np.array([1.0, 5, 5, 2])}) == 1.0
    assert parse_summary("time_to(I>=1e2)").text == "time_to(I>=100)"


@pytest.mark.parametrize("item,message", [
    ("top(I)", "unknown summary 'top'"),
    ("peak(I >= 3)", "only time_to takes a condition"),
    ("time_to(I)", "time_to needs a condition"),
    ("time_to(I >= x)", "'x' is not a number"),
    ("peak I", "is not a summary"),
])
def test_bad_summaries_are_located_in_the_yaml(tmp_path, item, message):
    p = _write(tmp_path, "e.yaml", f"""\
        model: {ROOT / 'models' / 'sir.lqa'}
        grid:
          infection.rate: [0.1, 0.2]
        summary:
          - peak(I)
          - {item}
        """)
    with pytest.raises(ExperimentErrors) as err:
        read_experiment(p)
    text = err.value.render()
    assert message in text and f"e.yaml:6:5:" in text and "^" in text


def test_a_summary_of_a_column_the_model_lacks_is_located(tmp_path):
    from lqa.experiments.sweep import plan

    p = _write(tmp_path, "e.yaml", f"""\
        model: {ROOT / 'models' / 'sir.lqa'}
        grid:
          infection.rate: [0.1, 0.2]
        summary: [peak(I), final(Q)]
        """)
    with pytest.raises(ExperimentErrors) as err:
        plan(read_experiment(p))
    text = err.value.render()
    assert "e.yaml:4:20:" in text and "no column 'Q'" in text


def test_a_scale_names_swept_values_and_log_needs_positive_ones(tmp_path):
    p = _write(tmp_path, "e.yaml", f"""\
        model: {ROOT / 'models' / 'sir.lqa'}
        grid:
          infection.rate: [0, 0.2]
        scale: {{infection.rat: log, infection.rate: log}}
        """)
    with pytest.raises(ExperimentErrors) as err:
        read_experiment(p)
    text = err.value.render()
    assert "'scale' names 'infection.rat', which is not swept" in text and "did you mean 'infection.rate'" in text
    assert "values <= 0, which a log scale cannot show" in text


def test_geometric_grids_get_log_axes():
    from lqa.experiments.figures import geometric, x_scale

    assert geometric([0.1, 0.2, 0.4, 0.8, 1.6]) and geometric([1, 10, 100])
    assert not geometric([1, 2, 3, 4, 5]) and not geometric([0, 1, 2]) and not geometric([1, 10])
    pts = [{"values": {"k": v}} for v in (1.0, 2.0, 3.0)]
    assert x_scale({"points": pts}, "k") == "linear" and x_scale({"points": pts, "scale": {"k": "log"}}, "k") == "log"


def _sir_sweep(tmp_path: Path, monkeypatch) -> Path:
    """The shipped SIR sweep, cut to two points, one seed and 20 s: its folder."""
    from lqa.cli import main

    monkeypatch.chdir(tmp_path)
    p = _write(tmp_path, "e.yaml", f"""\
        model: {ROOT / 'models' / 'sir.lqa'}
        time: 20
        seeds: 1
        grid:
          infection.rate: [0.4, 1.6]
        summary: [peak(I), peak_time(I), final(R), time_to(I >= 50)]
        out: out
        workers: 1
        """)
    assert main(["sweep", str(p), "--quiet"]) == 0
    return tmp_path / "out"


def test_a_sweep_summarises_time_courses_with_the_model_s_title_and_colours(tmp_path, monkeypatch, capsys):
    from lqa.cli import main
    from lqa.experiments import figures

    out = _sir_sweep(tmp_path, monkeypatch)
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert {"peak(I)", "peak_time(I)", "final(R)", "time_to(I>=50)"} <= set(header)
    capsys.readouterr()
    assert main(["stats", "out"]) == 0
    text = capsys.readouterr().out
    assert "SIR epidemic among moving agents" in text and "peak(I)" in text and "window 0-20 s" in text
    drawn = []
    real = figures._figure

    def keep(*a, **k):
        fig = real(*a, **k)
        drawn.append(fig)
        return fig

    monkeypatch.setattr(figures, "_figure", keep)
    assert main(["plot", "out"]) == 0
    sweep_fig = drawn[-1]
    assert sweep_fig.get_suptitle().startswith("SIR epidemic among moving agents")
    axes = sweep_fig.axes
    assert [a.get_ylabel() for a in axes][:2] == ["peak of I (count)", "time of I's peak (s)"]
    from matplotlib.colors import to_hex

    # one swept name: each panel's line is its type's colour, the colour of the snapshot
    assert to_hex(axes[0].lines[0].get_color()) == "#d62728" and to_hex(axes[2].lines[0].get_color()) == "#7f7f7f"
    assert axes[0].get_xscale() == "linear"  # two values are no grid to call log-spaced
    _fits(sweep_fig)


# ---- layout: text inside the figure ----------------------------------------------------------
def _fits(fig) -> None:
    """Every text the figure draws (titles, labels, tick labels, legends) lies inside it: each axes' tight
    box (what it draws, its labels and legends included, in pixels), the suptitle and the figure's texts."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    box = fig.bbox
    boxes = [(f"axes {ax.get_title() or ax.get_ylabel()!r}", ax.get_tightbbox(renderer)) for ax in fig.axes]
    texts = list(fig.texts) + ([fig._suptitle] if fig._suptitle is not None else []) + list(fig.legends)
    boxes += [(repr(getattr(t, "get_text", lambda: "legend")()), t.get_window_extent(renderer)) for t in texts
              if t.get_visible()]
    assert boxes
    for what, ext in boxes:
        assert ext.x0 >= box.x0 - 1 and ext.x1 <= box.x1 + 1 and ext.y0 >= box.y0 - 1 and ext.y1 <= box.y1 + 1, \
            f"{what} at {ext} leaves the figure {box}"
