"""benchmarks/spheres_vs_tools.py (issue 16, item 3): every tool is handed the same scene, and a tiny run works.

No test here times anything (the benchmark measures; tests only check what it builds and that it runs).
ReaDDy and Smoldyn live in their own venvs (docs/spheres.md, "Against ReaDDy and Smoldyn"); the test that
drives them is skipped where they are not installed.
"""
from __future__ import annotations

import json
import math

import pytest

from benchmarks import spheres_vs_tools as svt
from lqa import load_text
from lqa.engines import make_engine

ROOT = svt.ROOT

SCENES = [svt.Scene(n, reactions, dims) for n in (1000, 100_000) for reactions in (False, True) for dims in (2, 3)]
TOOLS = ("spheres", "liquid", "readdy", "readdy-ua", "smoldyn")


def _tools_for(scene: svt.Scene) -> list[str]:
    return [t for t in TOOLS if not (t == "liquid" and scene.dims == 3)]


@pytest.mark.parametrize("scene", SCENES, ids=[f"{s.key}-{s.n}" for s in SCENES])
def test_every_tool_gets_the_same_bodies_box_and_fraction(scene):
    target = svt.FRACTION_2D if scene.dims == 2 else svt.FRACTION_3D
    assert scene.fraction == pytest.approx(target, rel=1e-5)  # the side is rounded to 6 digits
    for tool in _tools_for(scene):
        cfg = svt.tool_config(tool, scene)
        assert (cfg["n"], cfg["dims"], cfg["reactions"]) == (scene.n, scene.dims, scene.reactions), tool
        assert (cfg["radius"], cfg["diffusion"], cfg["dt"]) == (0.5, 0.05, 1 / 60), tool
        # the centres move in the same region: the box less one radius at each wall
        widths = [h - lo for lo, h in zip(cfg["low"], cfg["high"])]
        assert widths == pytest.approx([scene.side - 1.0] * scene.dims), tool
        box = cfg["side"] ** scene.dims
        assert scene.n * scene.body_volume / box == pytest.approx(target, rel=1e-5), tool


@pytest.mark.parametrize("scene", SCENES[:4], ids=[s.key for s in SCENES[:4]])
def test_lqa_model_text_is_that_scene(scene):
    for tool in ("spheres", "liquid") if scene.dims == 2 else ("spheres",):
        model = load_text(svt.tool_config(tool, scene)["model"])
        assert model.world.size == pytest.approx((scene.side, scene.side))
        if scene.dims == 3:
            assert model.world.depth == pytest.approx(scene.side)
        assert sum(p.count for p in model.placements) == scene.n
        assert {t.shape.size for t in model.types} == {svt.RADIUS}
        assert {t.diffusion for t in model.types} == {svt.DIFFUSION}
        rates = sorted(r.rate for r in model.rules)
        assert rates == ([svt.K_UNBIND, svt.K_BIND] if scene.reactions else [])


@pytest.mark.parametrize("reactions", [False, True])
def test_readdy_force_constant_matches_lqa_drift_per_overlap(reactions):
    """ReaDDy's one k relaxes every pair as lqa's K_ij does: k (D_i + D_j) / kT = K_ij (mu_i + mu_j) for
    each pair of kinds (A, B of mass 1 and C of mass 2 at the same D). This checks the benchmark's copy of
    lqa's rule (K_ij = 200 kT_ij / sigma^2) against the engine itself."""
    scene = svt.Scene(200, reactions, 2)
    engine = make_engine(load_text(svt.tool_config("spheres", scene)["model"]))
    try:
        K = engine.stiffness
        mass = [t.mass for t in engine.types]
    finally:
        engine.close()
    cfg = svt.tool_config("readdy", scene)
    gamma = -math.log(svt.DAMPING)
    for i, mi in enumerate(mass):
        for j, mj in enumerate(mass):
            assert K[i, j] == pytest.approx(scene.lqa_stiffness(mi, mj))
            relax_lqa = K[i, j] * (1 / (mi * gamma) + 1 / (mj * gamma))
            assert 2 * cfg["diffusion"] / cfg["kbt"] * cfg["force_constant"] == pytest.approx(relax_lqa)
    assert cfg["educt_distance"] == cfg["product_distance"] == 2 * svt.RADIUS


def test_smoldyn_fires_a_contact_as_lqa_does():
    cfg = svt.tool_config("smoldyn", svt.Scene(1000, True, 2))
    assert cfg["binding_radius"] == 2 * svt.RADIUS
    assert cfg["reaction_probability"] == pytest.approx(1 - math.exp(-svt.K_BIND * svt.DT))


def test_jobs_leave_out_the_liquid_in_3d_and_past_1e5_and_the_approximate_handler_without_reactions():
    one = svt.jobs(100_000, list(TOOLS), [2, 3])
    assert ("liquid" in {t for s, t in one if s.dims == 2}) and not any(t == "liquid" and s.dims == 3 for s, t in one)
    assert not any(t == "readdy-ua" and not s.reactions for s, t in one)
    assert not any(t == "liquid" for _, t in svt.jobs(1_000_000, list(TOOLS), [2]))


def test_targets_say_met_not_met_and_not_measured():
    summary = {("2D diffusion", 100_000, "spheres"): {"us": 0.1}, ("2D diffusion", 100_000, "readdy"): {"us": 0.5},
               ("2D diffusion", 100_000, "smoldyn"): {"us": 0.2}}
    got = {what: (ratio, met) for what, ratio, met in svt.targets(summary)}
    assert got["2D diffusion, 10^5: ≥ 10x cheaper than ReaDDy SingleCPU"] == ("5.00x", False)
    assert got["2D diffusion, 10^5: cheaper than Smoldyn"] == ("2.00x", True)
    assert got["3D diffusion, 10^5: ≥ 10x cheaper than ReaDDy SingleCPU"] == ("not measured", None)


def test_a_tiny_lqa_only_run_reports_and_plots(tmp_path, capsys):
    out = tmp_path / "r.json"
    png = tmp_path / "p.png"
    svt.main(["--n", "150", "--rounds", "1", "--steps", "3", "--dims", "2", "--tools", "spheres",
              "--no-prime", "--json", str(out), "--plot", str(png)])
    text = capsys.readouterr().out
    records = json.loads(out.read_text())["records"]
    assert {(r["scene"], r["tool"]) for r in records} == {(s, t) for s in ("2D diffusion", "2D A + B <-> C")
                                                          for t in ("spheres",)}
    for r in records:
        assert r["us_per_particle_step"] > 0 and r["child_cpu_s"] >= r["step_s"]
        assert r["before"] >= 75 and sum(r["counts"].values()) == r["after"]  # A + B -> C at most halves them
    assert "| 2D diffusion | 150 | 1 |" in text
    assert png.stat().st_size > 10_000
    # the report is made again from the file alone
    svt.main(["--from-json", str(out)])
    assert "| 2D A + B <-> C | 150 | 1 |" in capsys.readouterr().out


@pytest.mark.parametrize("tool", ["readdy-ua", "smoldyn"])  # (readdy differs from readdy-ua by a handler's name)
def test_a_tiny_run_of_each_other_tool(tool, tmp_path):
    python = svt.tool_python(tool, {})
    if python is None:
        pytest.skip(f"{tool} is not installed (docs/spheres.md says how to make its venv)")
    scene = svt.Scene(100, True, 2)
    spec = {"tool": tool, "config": svt.tool_config(tool, scene), "warmup": 2, "steps": 3, "seed": 1}
    r = svt.run_child(python, spec)
    assert r["us_per_particle_step"] > 0
    assert set(r["counts"]) <= {"A", "B", "C"} and sum(r["counts"].values()) == r["after"]
    # every A + B -> C removes one body, every C -> A + B adds one: bodies + C stays N
    assert r["after"] + r["counts"].get("C", 0) == scene.n


def test_a_snapshot_of_a_commit_imports_its_own_lqa_and_grammar(tmp_path):
    """--lqa-commit: lqa and its grammar come from the commit's tree, not from the checkout being edited."""
    import subprocess
    import sys

    src = svt.snapshot("HEAD", under=str(tmp_path))
    code = ("import importlib.resources as r, lqa; "
            "print(lqa.__file__); print(r.files('lqa.grammars').joinpath('lqa.lark'))")
    out = subprocess.run([sys.executable, "-c", code], env={"PYTHONPATH": src, "PATH": "/usr/bin:/bin"},
                         cwd=tmp_path, capture_output=True, text=True, check=True).stdout.split()
    assert out == [f"{src}/lqa/__init__.py", f"{src}/lqa/grammars/lqa.lark"]


def test_before_adds_lqa_spheres_from_another_tree_interleaved(tmp_path, capsys):
    """--before DIR: the tool spheres-before runs lqa from that tree in the same rounds, and the table
    gives its cost over the current lqa's (a before/after of one run)."""
    before = tmp_path / "old"  # another tree: this lqa's files by links (numba's cache stays warm), its grammar
    (before / "lqa").mkdir(parents=True)
    for f in (ROOT / "lqa").iterdir():
        (before / "lqa" / f.name).symlink_to(f)
    if not (before / "lqa" / "grammars").exists():  # (a checkout keeps it at the top, as snapshot() knows)
        (before / "lqa" / "grammars").symlink_to(ROOT / "grammars")
    out = tmp_path / "r.json"
    svt.main(["--n", "150", "--rounds", "1", "--steps", "3", "--dims", "3", "--tools", "spheres",
              "--before", str(before), "--no-prime", "--json", str(out)])
    text = capsys.readouterr().out
    records = json.loads(out.read_text())["records"]
    assert [r["tool"] for r in records] == ["spheres", "spheres-before"] * 2  # one round, two scenes
    assert {r["lqa"] for r in records if r["tool"] == "spheres-before"} == {str(before / "lqa")}
    assert {r["lqa"] for r in records if r["tool"] == "spheres"} != {str(before / "lqa")}
    assert "lqa spheres before (old) / spheres" in text
