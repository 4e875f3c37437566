"""plot_run on synthetic run folders: every figure is written and opens, short runs survive."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")

from lqa.analysis.plot import phase_field, plot_run  # noqa: E402


def write_counts(d: Path, n: int, closure: bool = True, dt: float = 0.5, seed: int = 0) -> Path:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    L = np.cumsum(np.r_[0, rng.integers(-1, 3, max(n - 1, 0))]).clip(0)
    S = 700 - 2 * L
    bonds = np.maximum(0, L - rng.integers(0, 4, n))
    cols = {"t": t, "S": S, "L": L, "K": np.ones(n), "bonds": bonds, "ke": rng.random(n)}
    if closure:
        enc = ((t > t.max() * 0.3) & (t < t.max() * 0.6) | (t > t.max() * 0.8)).astype(int) if n else t
        cols["rings"] = enc + (t > t.max() * 0.9) if n else t
        cols["enclosed"] = enc
    d.mkdir(parents=True, exist_ok=True)
    rows = [",".join(cols)] + [",".join(f"{v:g}" for v in r) for r in zip(*cols.values())]
    (d / "counts.csv").write_text("\n".join(rows) + "\n")
    meta = {"types": [{"name": "S", "label": "substrate", "role": "substrate"},
                      {"name": "L", "label": "link", "role": "link"},
                      {"name": "K", "label": "catalyst", "role": "catalyst"}]}
    (d / "run.json").write_text(json.dumps(meta))
    return d


NAMES = ["counts", "rates", "phase", "closure"]


@pytest.mark.parametrize("fmt", ["png", "svg"])
def test_plot_run_writes_all_figures(tmp_path: Path, fmt: str):
    d = write_counts(tmp_path / "run", 200)
    paths = plot_run(d, window=10.0, fmt=fmt)
    assert [p.name for p in paths] == [f"{n}.{fmt}" for n in NAMES]
    for p in paths:
        assert p.parent == d and p.exists() and p.stat().st_size > 1000
        if fmt == "png":
            img = matplotlib.image.imread(p)
            h, w = img.shape[:2]
            assert 300 <= h <= 2000 and 500 <= w <= 2000
            assert img[..., :3].std() > 0.01  # not a blank canvas
        else:
            text = p.read_text()
            assert text.lstrip().startswith("<?xml") and "<svg" in text


def test_plot_run_without_closure_columns(tmp_path: Path):
    d = write_counts(tmp_path / "old", 50, closure=False)
    paths = plot_run(d)
    assert [p.name for p in paths] == ["counts.png", "rates.png", "phase.png"]
    assert not (d / "closure.png").exists()


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_plot_run_short_runs(tmp_path: Path, n: int):
    d = write_counts(tmp_path / f"short{n}", n)
    paths = plot_run(d, fmt="png")
    assert len(paths) == 4
    for p in paths:
        assert matplotlib.image.imread(p).shape[0] > 100


def test_plot_run_without_run_json_and_odd_names(tmp_path: Path):
    d = tmp_path / "odd$name"
    d.mkdir()
    rows = ["t,sub_a,link^b,cat,bonds,ke,extra"] + [f"{i},{10 - i},{i},1,{i // 2},0,{i}" for i in range(8)]
    (d / "counts.csv").write_text("\n".join(rows) + "\n")
    notes: list[str] = []
    # No run.json and names that are not the paper's letters: no roles, so no phase plot, and a note says why.
    assert [p.name for p in plot_run(d, notes=notes)] == ["counts.png", "rates.png"]
    assert "--roles TYPE=substrate" in notes[0]
    assert [p.name for p in plot_run(d, roles={"sub_a": "substrate"})] == ["counts.png", "rates.png", "phase.png"]


def test_phase_field_means_next_step():
    db = np.array([0, 1, 0, 1, 0, 2])
    ds = np.array([0, -2, 0, -2, 0, -4])
    states, vec = phase_field(db, ds)
    assert states.tolist() == [[0, 0], [1, -2]]
    # From (0,0) the next states are (1,-2), (1,-2), (2,-4): mean step (4/3, -8/3).
    assert vec[0] == pytest.approx([4 / 3, -8 / 3])
    assert vec[1] == pytest.approx([-1, 2])
    assert phase_field(np.array([1]), np.array([1]))[0].shape == (0, 2)


def test_import_does_not_load_matplotlib():
    code = "import sys, lqa.analysis.plot; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "False"
