"""Outputs shaped by the model (issue 15, items 3 to 6): time-course summaries of sweeps, figures whose
colours and titles come from the model and whose text fits, statistics pooled across seeds, paths."""
from __future__ import annotations

import json
import math
import re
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


@pytest.fixture(scope="module")
def sir_sweep(tmp_path_factory) -> Path:
    """The shipped SIR sweep, cut to two points, two seeds and 20 s, made once for this file: its folder
    (a test that changes it works on a copy)."""
    from lqa.cli import main

    tmp = tmp_path_factory.mktemp("sir-sweep")
    p = _write(tmp, "e.yaml", f"""\
        model: {ROOT / 'models' / 'sir.lqa'}
        time: 20
        seeds: 2
        grid:
          infection.rate: [0.4, 1.6]
        summary: [peak(I), peak_time(I), final(R), time_to(I >= 50), time_to(I >= 1000)]
        out: {tmp / 'out'}
        workers: 1
        """)
    assert main(["sweep", str(p), "--quiet"]) == 0
    return tmp / "out"


def _copy(folder: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(folder, tmp_path / folder.name))


def test_a_sweep_summarises_time_courses_with_the_model_s_title_and_colours(sir_sweep, tmp_path, monkeypatch,
                                                                              capsys):
    from lqa.cli import main
    from lqa.experiments import figures

    monkeypatch.chdir(tmp_path)
    out = _copy(sir_sweep, tmp_path)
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


# ---- item 4: figures --------------------------------------------------------------------------
def _sir_run(tmp_path: Path, *extra: str, time: str = "5") -> Path:
    from lqa.cli import main

    out = tmp_path / "sir"
    assert main(["run", str(ROOT / "models" / "sir.lqa"), "--time", time, "--quiet", "--out", str(out), *extra]) == 0
    return out


def _figures(monkeypatch) -> list:
    """Every figure lqa.analysis.plot makes from here on, to look at what it drew."""
    from lqa.analysis import plot

    made = []
    real = plot._figure

    def keep(*a, **k):
        fig = real(*a, **k)
        made.append(fig)
        return fig

    monkeypatch.setattr(plot, "_figure", keep)
    return made


def test_plot_lines_take_the_types_colours_that_the_snapshot_draws(tmp_path, monkeypatch):
    from matplotlib.colors import to_hex

    from lqa import load
    from lqa.analysis.plot import plot_run
    from lqa.drawing.draw import make_painter

    out = _sir_run(tmp_path)
    meta = json.loads((out / "run.json").read_text())
    assert [(t["name"], t["color"]) for t in meta["types"]] == [("S", "#1f77b4"), ("I", "#d62728"), ("R", "#7f7f7f")]
    made = _figures(monkeypatch)
    plot_run(out)
    counts, rates = made[0], made[1]
    painter = make_painter(load(str(ROOT / "models" / "sir.lqa")), pixels=200)
    drawn = {t.name: "#%02x%02x%02x" % rgb for t, rgb in zip(painter.model.types, painter._fill)}
    for fig in (counts, rates):
        lines = {ln.get_label().split(" (")[0].split(":")[0]: to_hex(ln.get_color()) for ax in fig.axes
                 for ln in ax.get_lines() if not ln.get_label().startswith("_")}
        assert lines["susceptible"] == drawn["S"] and lines["infected"] == drawn["I"]
        assert lines["recovered"] == drawn["R"]
    legend = counts.axes[0].get_legend()
    assert [to_hex(h.get_color()) for h in legend.legend_handles] == [drawn["S"], drawn["I"], drawn["R"]]


def test_observables_of_a_type_are_drawn_in_its_colour_too(tmp_path, monkeypatch):
    from matplotlib.colors import to_hex

    from lqa.analysis import observed
    from lqa.analysis.plot import plot_run

    out = _sir_run(tmp_path, "--observe", "msd(S),msd(I)", time="3")
    made = []
    real = observed._figure
    monkeypatch.setattr(observed, "_figure", lambda *a, **k: made.append(real(*a, **k)) or made[-1])
    assert "msd.png" in [f.name for f in plot_run(out)]
    lines = {ln.get_label(): to_hex(ln.get_color()) for ax in made[-1].axes for ln in ax.get_lines()}
    assert lines["msd(S)"] == "#1f77b4" and lines["msd(I)"] == "#d62728"


def test_a_run_recorded_without_colours_takes_them_from_its_unchanged_model(tmp_path):
    from lqa.analysis.stats import load_run

    out = _sir_run(tmp_path, time="2")
    meta = json.loads((out / "run.json").read_text())
    for t in meta["types"]:
        del t["color"]
    (out / "run.json").write_text(json.dumps(meta))
    assert load_run(out).colors["I"] == "#d62728"
    meta["model_sha256"] = "0" * 64  # the model file changed since: its colours are not trusted
    (out / "run.json").write_text(json.dumps(meta))
    assert load_run(out).colors == {}


LONG_TITLE = ("An SIR epidemic among moving agents in a crowded square, with imported cases, "
              "a vaccination drive and a second wave")


@pytest.mark.filterwarnings("error::UserWarning")  # a layout that collapsed is a failure too
@pytest.mark.parametrize("size", [(4.0, 3.0), (14.0, 6.0)])  # smaller than the default, and wider
def test_no_title_label_or_event_is_cut_at_any_figure_size(tmp_path, monkeypatch, size):
    from lqa.analysis import plot

    d = _run_folder(tmp_path / "r", title=LONG_TITLE, seed=3, time_unit="s",
                    types=[{"name": n, "label": w, "color": c} for n, w, c in
                           (("S", "susceptible", "#1f77b4"), ("I", "infected", "#d62728"),
                            ("R", "recovered", "#7f7f7f"))])
    (d / "events.csv").write_text('t,event\n2,"at 2: place 10 I random within 4 of (10.5, -3.25) in the square"\n'
                                  '2,at 2: remove 20 S nearest I\n4,at 4: remove 10% S\n')
    real = plot._figure
    made = []
    monkeypatch.setattr(plot, "_figure", lambda w=8.0, h=4.5: made.append(real(*size)) or made[-1])
    plot.plot_run(d, window=2.0)
    assert len(made) >= 2
    for fig in made:
        _fits(fig)


@pytest.mark.filterwarnings("error::UserWarning")  # a layout that collapsed is a failure too
@pytest.mark.parametrize("size", [(4.0, 3.0)])
def test_the_paper_s_figures_fit_too(tmp_path, monkeypatch, size):
    """A Varela-like run (substrate, link, catalyst, bonds, closure, long rule names): counts, rates with
    the -2 dL/dt overlay and its note, reactions, phase and closure, at a small and a wide size."""
    from lqa.analysis import plot

    rows = "".join(f"{t},{700 - 2 * (t // 2)},{t // 2},1,{max(0, t // 2 - 1)},0.5,{int(t > 20)},{int(t > 25)}\n"
                   for t in range(40))
    d = _run_folder(tmp_path / "v", "t,S,L,K,bonds,ke,rings,enclosed\n" + rows, title=LONG_TITLE, seed=2)
    (d / "reactions.csv").write_text("t,composition of a link from two substrates,concatenation of links into "
                                     "chains,disintegration\n" + "".join(f"{t},{t},{t // 2},{t // 5}\n"
                                                                          for t in range(40)))
    real = plot._figure
    made = []
    monkeypatch.setattr(plot, "_figure", lambda w=8.0, h=4.5: made.append(real(*size)) or made[-1])
    names = [f.name for f in plot.plot_run(d)]
    assert names == ["counts.png", "rates.png", "reactions.png", "phase.png", "closure.png"]
    for fig in made:
        _fits(fig)


def test_events_at_one_time_share_one_marker_with_all_their_labels(tmp_path, monkeypatch):
    from lqa.analysis.plot import plot_run

    d = _run_folder(tmp_path / "r")
    (d / "events.csv").write_text('t,event\n2,"at 2: place 10 I random within 4 of (0, 0)"\n'
                                  '2,at 2: remove 3 S nearest I\n4,at 4: remove 10% S\n')
    made = _figures(monkeypatch)
    plot_run(d)
    counts = made[0]
    ax = counts.axes[0]
    marks = [ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert sorted(marks) == [2, 4]  # one line per time, not one per event
    numbers = [t.get_text() for t in ax.texts]
    assert numbers == ["1", "2"]
    key = [t.get_text() for t in counts.legends[0].get_texts()]
    assert key[0].replace("\n", " ") == "1: t = 2 s: place 10 I random within 4 of (0, 0); remove 3 S nearest I"
    assert key[1] == "2: t = 4 s: remove 10% S"


def test_the_moving_average_window_is_a_tenth_of_the_run_unless_given(tmp_path, monkeypatch, capsys):
    from lqa.cli import main

    rows = "".join(f"{t},{100 - t},{t},0,0\n" for t in range(61))
    d = _run_folder(tmp_path / "r", "t,S,I,R,bonds\n" + rows)
    made = _figures(monkeypatch)
    assert main(["plot", str(d)]) == 0
    assert "(6 s centred moving average)" in made[1].axes[0].get_title()
    assert len(made) == 2  # counts and rates (no rules, no roles: nothing else)
    assert main(["plot", str(d), "--window", "15"]) == 0
    assert "(15 s centred moving average)" in made[3].axes[0].get_title()


# ---- item 5: statistics -----------------------------------------------------------------------
def test_time_units_come_from_run_json(tmp_path, monkeypatch):
    from lqa.analysis.plot import plot_run
    from lqa.analysis.stats import format_stats, run_stats

    d = _run_folder(tmp_path / "lat", time_unit="steps")
    (d / "reactions.csv").write_text("t,grow\n" + "".join(f"{t},{2 * t}\n" for t in range(6)))
    made = _figures(monkeypatch)
    plot_run(d)
    seconds = re.compile(r"\(s\)|\bper s\b|\d s\b|/s\b")  # "s" as a unit, not inside "steps"
    for fig in made:
        for ax in fig.axes:
            for text in (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()):
                assert not seconds.search(text), text
    assert made[0].axes[0].get_xlabel() == "time (steps)" and "per step" in made[1].axes[0].get_ylabel()
    assert "(0.5 steps centred moving average)" in made[1].axes[0].get_title()
    text = format_stats(run_stats([d]))
    assert "t_end 5.0 steps" in text and "per step" in text and not seconds.search(text)


def _correlated(seed: int, n: int, rho: float) -> str:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=n)
    y = rho * x + math.sqrt(1 - rho ** 2) * rng.normal(size=n)
    return "t,A,B,bonds\n" + "".join(f"{i},{100 + 10 * a:.6f},{100 + 10 * b:.6f},0\n" for i, (a, b) in enumerate(zip(x, y)))


def test_correlations_across_seeds_are_pooled_by_fisher_z_against_scipy(tmp_path):
    from scipy import stats as sp

    from lqa.analysis.stats import format_stats, run_stats

    sizes = (30, 50, 80)
    dirs = [_run_folder(tmp_path / f"s{k}", _correlated(k, n, 0.3)) for k, n in enumerate(sizes)]
    got = run_stats(dirs)
    rs = []
    for d, n in zip(dirs, sizes):
        c = np.loadtxt(d / "counts.csv", delimiter=",", skiprows=1)
        rs.append(sp.pearsonr(c[:, 1], c[:, 2]).statistic)
    w = np.array(sizes) - 3
    z = np.dot(w, np.arctanh(rs)) / w.sum()
    pooled = got["pooled"]["A~B"]
    assert pooled["r"] == pytest.approx(np.tanh(z), rel=1e-12)
    assert pooled["p"] == pytest.approx(2 * sp.norm.sf(abs(z) * math.sqrt(w.sum())), rel=1e-9)
    # never the mean of the runs' p-values
    ps = [r["pearson"]["A~B"]["p"] for r in got["runs"]]
    assert abs(pooled["p"] - np.mean(ps)) > 1e-3
    assert "pearson.A~B.p" not in got["aggregate"] and "pearson.A~B.r" not in got["aggregate"]
    text = format_stats(got)
    assert "correlations pooled across runs (Fisher z" in text and f"r(A, B) = {np.tanh(z):.3f}" in text


def test_a_single_run_pooled_is_the_fisher_test_of_its_r():
    from scipy import stats as sp

    from lqa.analysis.stats import pool_correlations

    d = pool_correlations([(0.4, 28)])
    assert d["r"] == pytest.approx(0.4) and d["p"] == pytest.approx(2 * sp.norm.sf(np.arctanh(0.4) * 5), rel=1e-12)
    assert pool_correlations([(None, 10), (0.5, 3)])["runs"] == 0  # no weight: undefined, not 0


def test_stopped_runs_are_named_with_their_reason_and_left_out_unless_asked(tmp_path, capsys):
    from lqa.cli import main

    ok = [_run_folder(tmp_path / f"ok{k}", _correlated(k, 40, 0.5)) for k in range(2)]
    bad = _run_folder(tmp_path / "bad", "t,A,B,bonds\n" + "".join(f"{i},{1000 + i},{-i},0\n" for i in range(40)))
    meta = json.loads((bad / "run.json").read_text())
    meta.update(status="unstable", error="mass drifted by 3 at t = 12 s: try a smaller dt")
    (bad / "run.json").write_text(json.dumps(meta))
    cut = _run_folder(tmp_path / "cut", _correlated(7, 40, 0.5))
    meta = json.loads((cut / "run.json").read_text())
    meta.update(status="interrupted", signal="SIGTERM", error=None)
    (cut / "run.json").write_text(json.dumps(meta))
    dirs = [str(d) for d in (*ok, bad, cut)]
    assert main(["stats", *dirs]) == 0
    text = capsys.readouterr().out
    assert "STOPPED unstable: mass drifted by 3 at t = 12 s: try a smaller dt" in text
    assert "bad (" in text and "left out of the figures across runs" in text and "interrupted by SIGTERM" in text
    assert "across 2 runs" in text
    assert main(["stats", *dirs, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    means = [r["columns"]["A"]["mean"] for r in got["runs"][:2]]
    assert got["aggregate"]["columns.A.mean"]["mean"] == pytest.approx(np.mean(means))  # 1000s left out
    assert [r["name"] for r in got["left_out"]] == ["bad", "cut"] and got["pooled"]["A~B"]["runs"] == 2
    assert main(["stats", *dirs, "--json", "--include-failed"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["aggregate"]["columns.A.mean"]["n"] == 4 and got["left_out"] == []


def test_plot_of_a_stopped_run_says_so(tmp_path, monkeypatch, capsys):
    from lqa.cli import main

    d = _run_folder(tmp_path / "r")
    meta = json.loads((d / "run.json").read_text())
    meta.update(status="unstable", error="a body escaped the arena at t = 5 s")
    (d / "run.json").write_text(json.dumps(meta))
    made = _figures(monkeypatch)
    assert main(["plot", str(d)]) == 0
    assert "this run stopped before its end: unstable: a body escaped the arena at t = 5 s" in capsys.readouterr().err
    assert "(stopped: unstable at t = 5 s)" in made[0].axes[0].get_title().replace("\n", " ")


def test_a_sweep_names_its_stopped_runs_and_can_include_them(sir_sweep, tmp_path, capsys):
    from lqa.cli import main

    out = _copy(sir_sweep, tmp_path)
    run = next(out.glob("infection.rate=0.4/seed-1"))
    meta = json.loads((run / "run.json").read_text())
    meta.update(status="unstable", error="a body escaped the arena at t = 3 s")
    (run / "run.json").write_text(json.dumps(meta))
    import csv

    with open(out / "summary.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:  # as the sweep writes the row of a run that stopped
        if r["run"] == "infection.rate=0.4/seed-1":
            r.update(status="unstable", error="a body escaped the arena at t = 3 s")
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    capsys.readouterr()
    assert main(["stats", str(out)]) == 0
    text = capsys.readouterr().out
    assert ("run infection.rate=0.4/seed-1 stopped unstable: a body escaped the arena at t = 3 s (left out of "
            "the means") in text
    assert main(["stats", str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["points"][0]["seeds"] == 1 and got["points"][0]["failed"] == 1 and got["completed"] == 3
    assert main(["stats", str(out), "--json", "--include-failed"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["points"][0]["seeds"] == 2 and got["stopped"][0]["included"] is True
    assert main(["stats", str(out), "--include-failed"]) == 0
    assert "(stopped runs included)" in capsys.readouterr().out


# ---- item 6: paths ----------------------------------------------------------------------------
def test_bare_file_names_go_into_the_run_folder(tmp_path, monkeypatch):
    from lqa.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["run", str(ROOT / "models" / "sir.lqa"), "--time", "2", "--quiet", "--out", "runs/sir",
                 "--snapshot", "end.png", "--movie", "m.gif", "--trajectory", "t.gsd"]) == 0
    assert all((tmp_path / "runs" / "sir" / f).stat().st_size > 0 for f in ("end.png", "m.gif", "t.gsd"))
    assert not (tmp_path / "end.png").exists()
    # a path that names a folder, even the current one, is taken as written
    assert main(["run", str(ROOT / "models" / "sir.lqa"), "--time", "1", "--quiet", "--out", "runs/b",
                 "--snapshot", "./here.png"]) == 0
    assert (tmp_path / "here.png").is_file() and not (tmp_path / "runs" / "b" / "here.png").exists()


def test_missing_parent_folders_of_outputs_are_made(tmp_path, monkeypatch):
    from lqa.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["run", str(ROOT / "models" / "sir.lqa"), "--time", "2", "--quiet", "--out", "runs/sir",
                 "--snapshot", "runs/sir/end.png", "--movie", "pics/deep/m.gif"]) == 0
    assert (tmp_path / "runs" / "sir" / "end.png").is_file() and (tmp_path / "pics" / "deep" / "m.gif").is_file()


def test_a_file_in_the_way_of_an_output_folder_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    from lqa.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    assert main(["run", str(ROOT / "models" / "sir.lqa"), "--time", "2", "--quiet", "--out", "r",
                 "--snapshot", "afile/deeper/end.png"]) == 2
    err = capsys.readouterr().err
    assert "--snapshot afile/deeper/end.png: afile is a file, not a folder" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()  # nothing made: refused before the run


def test_the_shipped_sir_sweep_plans_its_summaries_on_a_log_spaced_grid(monkeypatch):
    from lqa.experiments.figures import geometric
    from lqa.experiments.sweep import plan

    monkeypatch.chdir(ROOT)
    e = read_experiment(ROOT / "models" / "experiments" / "sir-sweep.yaml")
    runs, base = plan(e)
    assert [s.text for s in e.summary] == ["peak(I)", "peak_time(I)", "final(R)", "time_to(I>=50)"]
    assert len(runs) == 20 and geometric(e.grid["infection.rate"]) and base.title == "SIR epidemic among moving agents"


def test_points_csv_holds_each_point_s_mean_sd_and_seeds(sir_sweep):
    import csv

    from lqa.experiments.summary import read_sweep

    _, runs = read_sweep(sir_sweep)
    with open(sir_sweep / "points.csv", newline="") as f:
        points = list(csv.DictReader(f))
    assert [float(x["infection.rate"]) for x in points] == [0.4, 1.6]
    for point in points:
        peaks = [r["peak(I)"] for r in runs if r["infection.rate"] == float(point["infection.rate"])]
        assert float(point["peak(I)_mean"]) == pytest.approx(np.mean(peaks))
        assert float(point["peak(I)_sd"]) == pytest.approx(np.std(peaks, ddof=1))
        assert point["seeds"] == "2" and point["peak(I)_n"] == "2"
        assert point["time_to(I>=1000)_mean"] == "" and point["time_to(I>=1000)_n"] == "0"  # 400 agents: never
