"""Issue 9 item 5: `lqa run --trajectory FILE.gsd`, one GSD frame per sample, read back with gsd.hoomd."""
from __future__ import annotations

import csv
import os
import subprocess
import sys

import numpy as np
import pytest

from lqa import load_text
from lqa.cli import main
from lqa.engines import make_engine
from lqa.runtime.runner import RunOptions, run
from lqa.runtime.trajectory import TrajectoryWriter, quaternions
from tests.conftest import MODELS

gsd_hoomd = pytest.importorskip("gsd.hoomd")

# Bodies appear (L -> 2S), disappear (K + 2S -> K + L), bond and unbond: the frames change size.
CHEMISTRY = """
model "small autopoiesis"
world { size 12 x 12; brownian 4; seed 5 }
type S "substrate" { shape circle 0.4; mass 1 }
type L "link"      { shape square 0.9; mass 2; valence 2 }
type K "catalyst"  { shape triangle 0.9; mass 3; tether 8 }
place 1 K at (0, 0)
place 90 S random
composition:    K + 2S -> K + L
concatenation:  L^n + L -> L^(n+1)  where ring >= 4
disintegration: L -> 2S @ 0.1
"""


def test_round_trip_equals_the_engines_frames(tmp_path):
    model = load_text(CHEMISTRY)
    sim = make_engine(model, seed=5)
    path = tmp_path / "t.gsd"
    kept = []
    with TrajectoryWriter(path, model) as w:
        for k in range(12):
            sim.run_until(k * 1.0)
            f = sim.frame()
            w.write(f, sim.steps)
            kept.append((f, sim.steps))
    assert len({f.n for f, _ in kept}) > 1, "bodies should come and go in this chemistry"
    assert sum(len(f.bonds) for f, _ in kept) > 0, "and bond"
    with gsd_hoomd.open(str(path)) as traj:
        assert len(traj) == len(kept)
        for g, (f, step) in zip(traj, kept):
            assert g.configuration.step == step and g.configuration.dimensions == 2
            assert g.configuration.box[:2].tolist() == [12.0, 12.0]
            assert g.particles.N == f.n
            assert g.particles.types == ["S", "L", "K"]
            assert g.particles.typeid.tolist() == f.kinds.tolist()
            np.testing.assert_allclose(g.particles.position[:, :2], f.positions, rtol=1e-6, atol=1e-5)
            assert (g.particles.position[:, 2] == 0).all()
            q = g.particles.orientation
            np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1, atol=1e-6)
            back = 2 * np.arctan2(q[:, 3], q[:, 0])  # the angle about z, modulo 2 pi
            np.testing.assert_allclose(np.angle(np.exp(1j * (back - f.angles))), 0, atol=1e-5)
            assert g.bonds.N == len(f.bonds)
            assert g.bonds.group.tolist() == f.bonds.tolist()
            assert g.bonds.types == ["L-L"] and set(g.bonds.typeid.tolist()) <= {0}
            assert g.log["particles/lqa_uid"].tolist() == f.ids.tolist()
            assert g.log["lqa/t"][0] == pytest.approx(f.t)


def test_run_writes_a_frame_per_sample_as_counts_csv_says(tmp_path):
    model = load_text(CHEMISTRY)
    path = tmp_path / "run.gsd"
    run(model, RunOptions(time=8, every=0.5, out=tmp_path / "out", quiet=True, trajectory=str(path)))
    with open(tmp_path / "out" / "counts.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    with gsd_hoomd.open(str(path)) as traj:
        assert len(traj) == len(table) == 17
        for g, row in zip(traj, table):
            assert g.log["lqa/t"][0] == pytest.approx(float(row["t"]))
            per_type = np.bincount(g.particles.typeid, minlength=3).tolist()
            assert per_type == [int(row["S"]), int(row["L"]), int(row["K"])]
            assert g.bonds.N == int(row["bonds"])
        # A body's uid follows it: the one catalyst, never destroyed, keeps its uid in every frame.
        k_uids = {int(g.log["particles/lqa_uid"][g.particles.typeid == 2][0]) for g in traj}
        assert len(k_uids) == 1


def test_quaternions_rotate_about_z():
    q = quaternions(np.array([np.pi / 2]))[0]
    w, z = q[0], q[3]
    # Rotating (1, 0, 0) by q gives (cos a, sin a, 0) with a = pi/2.
    x_rot = (w * w - z * z, 2 * w * z)
    assert x_rot == pytest.approx((0.0, 1.0))


def test_cli_trajectory_and_a_wrong_suffix(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(MODELS / "decay.lqa"), "--time", "3", "--quiet", "--out", "d",
                 "--trajectory", "d.gsd"]) == 0
    with gsd_hoomd.open("d/d.gsd") as traj:  # a bare file name goes into the run folder
        assert len(traj) == 4
    assert main(["run", str(MODELS / "decay.lqa"), "--time", "1", "--trajectory", "d.xyz"]) == 2
    assert "expected a file ending in .gsd" in capsys.readouterr().err


def test_runs_without_a_trajectory_never_import_gsd(tmp_path):
    code = ("import sys, lqa.cli; lqa.cli.main(sys.argv[1:]); print('gsd' in sys.modules)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = subprocess.run([sys.executable, "-c", code, "run", str(MODELS / "decay.lqa"), "--time", "1", "--quiet",
                          "--out", "a"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.stdout.strip().splitlines()[-1] == "False", out.stderr
