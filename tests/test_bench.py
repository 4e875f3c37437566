"""The benchmark machinery (not the benchmarks): the Pareto front, the table and CSV, one tiny run."""
from __future__ import annotations

import math

import pytest

from lqa.shipped import bench_module

bench = bench_module()  # benchmarks/bench.py, as lqa bench loads it
Config, Result, Setting = bench.Config, bench.Result, bench.Setting


def _result(benchmark="b", metric="m", dt=1 / 60, iterations=10, max_move=None, wall=0.01, error=0.1, noise=math.nan):
    s = Setting(dt, iterations, max_move)
    return Result(benchmark, metric, s.label, dt, iterations, max_move, wall, 1.0 + error, 1.0, error, noise)


def test_pareto_front_keeps_exactly_the_points_nothing_beats_on_both():
    pts = [(1.0, 0.5), (2.0, 0.1), (3.0, 0.2), (0.5, 1.0), (2.0, 0.3), (4.0, 0.05), (5.0, 0.05)]
    # (3, 0.2) is beaten by (2, 0.1); (2, 0.3) by (2, 0.1); (5, 0.05) by (4, 0.05)
    assert bench.pareto_front(pts) == [3, 0, 1, 5]


def test_pareto_front_edge_cases():
    assert bench.pareto_front([]) == []
    assert bench.pareto_front([(1.0, 1.0)]) == [0]
    assert bench.pareto_front([(1.0, 1.0), (1.0, 1.0)]) == [0, 1]  # ties dominate neither
    assert bench.pareto_front([(1.0, math.nan), (2.0, 1.0)]) == [1]


def test_ladder_settings_and_labels():
    lad = bench.ladder([1 / 240, 1 / 60, 1 / 10], iterations=(5, 10, 20), max_move_at=(1 / 10,))
    labels = [s.label for s in lad]
    assert labels == ["dt=1/240 it=10 mm=off", "dt=1/60 it=10 mm=off", "dt=1/10 it=10 mm=off",
                      "dt=1/60 it=5 mm=off", "dt=1/60 it=20 mm=off", "dt=1/10 it=10 mm=0.5"]
    assert [s.is_base for s in lad].count(True) == 1
    assert bench.dt_label(1 / 15) == "1/15" and bench.dt_label(0.3) == "0.3"


def test_rel_wall_is_against_the_base_setting_of_the_same_benchmark():
    rows = [_result("a", dt=1 / 60, wall=0.02), _result("a", dt=1 / 10, wall=0.005),
            _result("b", dt=1 / 10, wall=0.004)]
    bench.fill_rel_wall(rows)
    assert rows[0].rel_wall == 1.0 and rows[1].rel_wall == pytest.approx(0.25)
    assert math.isnan(rows[2].rel_wall)  # no base setting measured for b


def test_table_and_csv_round_trip(tmp_path):
    rows = [_result("temperature", "ke", wall=0.0123, error=-0.004, noise=0.002),
            _result("bonds", "max", dt=1 / 10, iterations=20, max_move=0.5, wall=2e-3, error=0.5)]
    bench.fill_rel_wall(rows)
    table = bench.format_table(rows).splitlines()
    assert table[0].startswith("| benchmark") and "wall s/sim s" in table[0] and "error" in table[0]
    assert len(table) == 4 and len({len(line) for line in table}) == 1  # aligned
    assert "dt=1/10 it=20 mm=0.5" in table[3] and "0.0123" in table[2]
    bench.write_csv(rows, tmp_path / "bench.csv")
    back = bench.read_csv(tmp_path / "bench.csv")
    assert [r.setting for r in back] == [r.setting for r in rows]
    assert back[0].error == rows[0].error and back[1].max_move == 0.5 and back[0].max_move is None
    assert math.isnan(back[1].noise) and back[1].iterations == 20


def test_plot_is_written_from_synthetic_results(tmp_path):
    rows = [_result("a", dt=dt, wall=w, error=e, noise=0.01) for dt, w, e in
            [(1 / 240, 0.05, 0.001), (1 / 60, 0.01, 0.02), (1 / 10, 0.003, 0.2), (1 / 30, 0.02, 0.0)]]
    rows.append(_result("b", "x", wall=0.01, error=math.nan))  # not plotted
    bench.plot_pareto(rows, tmp_path / "pareto.png")
    assert (tmp_path / "pareto.png").stat().st_size > 5000


def test_a_tiny_benchmark_gives_its_rows():
    # How long it takes is measured by benchmarks/refusal_times.py, not asserted here.
    rows = bench.bench_temperature(Config.tiny())
    assert {r.metric for r in rows} == {"ke", "D"} and len(rows) == 4
    for r in rows:
        assert r.wall_per_sim_s > 0 and math.isfinite(r.error) and r.noise > 0
        assert abs(r.error) < 0.5  # sixty discs for three seconds: coarse, but the right size


def test_main_writes_csv_and_plot_and_rejects_unknown_names(tmp_path, capsys):
    assert bench.main(quick=True, out=tmp_path, only=["nonsense"]) == 2
    assert bench.main(quick=True, out=tmp_path, only=["decay"], config=Config.tiny()) == 0
    out = capsys.readouterr().out
    assert "## decay" in out and "dt=1/60 it=10 mm=off" in out
    rows = bench.read_csv(tmp_path / "bench.csv")
    assert {r.benchmark for r in rows} == {"decay"} and len(rows) == 2
    assert (tmp_path / "pareto.png").exists()
