"""cpu µs per particle-step: lqa's `world spheres` against ReaDDy and Smoldyn (and lqa's liquid engine), one run.

Issue 16, item 3. The scenes are those of benchmarks/spheres_speed.py (its ``scene()`` gives lqa's model
text): N discs of radius 0.5 at area fraction 0.3 in a square box with walls (2D), or N spheres of radius 0.5
at volume fraction 0.2 in a cube with walls (3D); D = 0.05 for every type, dt = 1/60; "diffusion" has one
type and no rules; "A + B <-> C" starts with N/2 A and N/2 B and has ``A + B -> C @ 1`` (per contact per
second, contact at centre distance 1.0) and ``C -> A + B @ 0.1``. Each tool's own version of the scene is
built by :func:`tool_config` and written down in docs/spheres.md ("Against ReaDDy and Smoldyn").

Every measurement is a fresh child process of the tool's own Python (lqa from its venv, ReaDDy and Smoldyn
from theirs: lqa does not import them, nor they lqa). The child builds the scene (its set-up and placement
timed with ``time.process_time``), takes ``warmup`` untimed steps, then ``steps`` timed steps, and prints its
figures as one JSON line; the parent also reads the child's whole cpu from ``os.wait4``. Rounds are
interleaved: one round runs every tool on every scene for one N, then the next round; the figure is the
median over rounds. Costs are per particle present (the mean of the counts before and after the block).
Each lqa scene is first run once untimed, so that numba's disk cache holds every kernel before timing.
``--lqa-commit REV`` times lqa as committed (unpacked by ``git archive``), not the checkout's edits
(``--lqa-src DIR``: a source tree); ``--before REV`` (or a DIR) adds lqa spheres from that commit as
one more tool, ``spheres-before``, interleaved with the rest: a before/after of the same run.

    python benchmarks/spheres_vs_tools.py --lqa-commit HEAD --json small.json   # N = 10^3, 10^4, 10^5, 3 rounds
    python benchmarks/spheres_vs_tools.py --lqa-commit HEAD --n 1000000 --rounds 1 --json big.json
    python benchmarks/spheres_vs_tools.py --from-json a.json b.json --plot docs/img/spheres-vs-tools.png
    python benchmarks/spheres_vs_tools.py --n 1000 --rounds 1 --steps 20 --tools spheres   # a smoke run
    python benchmarks/spheres_vs_tools.py --lqa-commit HEAD --before HEAD~3 --tools spheres readdy --dims 3

ReaDDy and Smoldyn are found by ``--readdy-python`` / ``--smoldyn-python`` (defaults /tmp/rd/bin/python and
/tmp/sm/bin/python, when they exist); a tool whose Python is missing or cannot import it is said and left out.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RADIUS = 0.5
FRACTION_2D = 0.3  # the same as benchmarks/spheres_speed.py
FRACTION_3D = 0.2  # (random sequential addition places spheres readily up to about 0.25)
DIFFUSION = 0.05
DT = 1 / 60
K_BIND = 1.0  # A + B -> C, per contact per second (contact: centre distance <= 2 * RADIUS)
K_UNBIND = 0.1  # C -> A + B, per second
DAMPING = 0.5  # lqa's world damping in spheres_speed.scene: gamma = -ln(0.5)
STIFFNESS = 200.0  # lqa's chosen repulsion: K_ij = 200 kT_ij / sigma_ij^2 per pair (docs/spheres.md, "Soft repulsion")
SLAB = 1.5  # ReaDDy's 2D scene: the box's thickness in z (one cell layer; the particles are held at z = 0)

TOOLS = ("spheres", "spheres-before", "liquid", "readdy", "readdy-ua", "smoldyn")
LABELS = {"spheres": "lqa spheres", "spheres-before": "lqa spheres before", "liquid": "lqa liquid",
          "readdy": "ReaDDy SingleCPU", "readdy-ua": "ReaDDy, approximate handler", "smoldyn": "Smoldyn"}
LQA_TOOLS = ("spheres", "spheres-before", "liquid")  # run by lqa's Python; spheres-before from BEFORE_SRC
DEFAULT_PYTHON = {"readdy": "/tmp/rd/bin/python", "smoldyn": "/tmp/sm/bin/python"}
MAKE_VENV = {"readdy": "python3 -m venv /tmp/rd && /tmp/rd/bin/pip install readdy",
             "smoldyn": "/root/.pyenv/versions/3.10.13/bin/python -m venv /tmp/sm && /tmp/sm/bin/pip install smoldyn numpy"}


@dataclass(frozen=True)
class Scene:
    """One physical scene: N bodies of radius 0.5 in a box of side ``side`` (walls), one or three types.

    >>> s = Scene(1000, False, 2)
    >>> round(s.fraction, 3), s.key
    (0.3, '2D diffusion')
    """

    n: int
    reactions: bool
    dims: int

    @property
    def side(self) -> float:
        """The box's side, as lqa's model text writes it (6 significant digits), so every tool has the same box."""
        target = FRACTION_2D if self.dims == 2 else FRACTION_3D
        return float(f"{(self.n * self.body_volume / target) ** (1 / self.dims):.6g}")

    @property
    def body_volume(self) -> float:
        return math.pi * RADIUS**2 if self.dims == 2 else 4 / 3 * math.pi * RADIUS**3

    @property
    def fraction(self) -> float:
        """Area (2D) or volume (3D) fraction of the bodies in the box."""
        return self.n * self.body_volume / self.side**self.dims

    @property
    def key(self) -> str:
        return f"{self.dims}D " + ("A + B <-> C" if self.reactions else "diffusion")

    def kT(self, mass: float = 1.0) -> float:
        """lqa's temperature of a type of this mass with ``diffusion 0.05``: kT = m gamma D."""
        return mass * -math.log(DAMPING) * DIFFUSION

    def lqa_stiffness(self, mass_i: float = 1.0, mass_j: float = 1.0) -> float:
        """lqa's repulsion K_ij (force per unit overlap) of a pair of these masses at D = DIFFUSION: 200 kT_ij /
        sigma^2 with kT_ij = (D_i + D_j) / (mu_i + mu_j), the pair's relative coordinate's temperature."""
        mu_i, mu_j = 1 / (mass_i * -math.log(DAMPING)), 1 / (mass_j * -math.log(DAMPING))
        return STIFFNESS * 2 * DIFFUSION / (mu_i + mu_j) / (2 * RADIUS) ** 2


def tool_config(tool: str, scene: Scene) -> dict:
    """Everything one tool's child needs to build ``scene``: the tool's own version of it, in its coordinates.

    Each config names ``n``, ``dims`` and the box the centres move in (``low``, ``high``), so a test can
    check that every tool runs the same scene.

    >>> c = tool_config("smoldyn", Scene(1000, True, 2))
    >>> c["low"], c["binding_radius"]
    ([0.5, 0.5], 1.0)
    """
    L, r = scene.side, RADIUS
    base = {"tool": tool, "n": scene.n, "dims": scene.dims, "reactions": scene.reactions, "dt": DT,
            "diffusion": DIFFUSION, "radius": r, "side": L}
    if tool in LQA_TOOLS:
        sys.path.insert(0, str(ROOT))
        from benchmarks.spheres_speed import scene as lqa_scene

        engine = "liquid" if tool == "liquid" else "spheres"
        return dict(base, model=lqa_scene(engine, scene.n, scene.reactions, scene.dims),
                    low=[r] * scene.dims, high=[L - r] * scene.dims)
    if tool in ("readdy", "readdy-ua"):
        # ReaDDy's box is centred on 0; walls are its box potential (harmonic outside the centres' region).
        # Its drift per unit force is D/kT (kT = 1 here) for every type, lqa's mu_i = 1/(m_i gamma). A pair's
        # relative coordinate relaxes at K_ij (mu_i + mu_j) in lqa and at k 2 D in ReaDDy; lqa's K_ij makes
        # that 200 (D_i + D_j) / sigma^2 for every pair, so one k = K_AA / kT_A (= 200 / sigma^2 in ReaDDy's
        # kT = 1) gives every pair, and the box, the same relaxation in both.
        k = scene.lqa_stiffness() / scene.kT(1.0)
        lo, hi = [-L / 2 + r] * scene.dims, [L / 2 - r] * scene.dims
        box = [L + 2.0] * scene.dims
        if scene.dims == 2:  # a slab: one cell layer thick, the centres held at z = 0 by the box potential
            box.append(SLAB)
        return dict(base, low=lo, high=hi, box=box, force_constant=k, kbt=1.0,
                    handler="UncontrolledApproximation" if tool == "readdy-ua" else "Gillespie",
                    fusion_rate=K_BIND, educt_distance=2 * r, fission_rate=K_UNBIND, product_distance=2 * r)
    if tool == "smoldyn":
        # point molecules (no excluded volume) in the centres' region with reflecting sides; binding when
        # within 2r, with probability 1 - exp(-k dt) per step (Smoldyn's reaction_probability), as lqa's.
        return dict(base, low=[r] * scene.dims, high=[L - r] * scene.dims, binding_radius=2 * r,
                    reaction_probability=1 - math.exp(-K_BIND * DT), unbind_rate=K_UNBIND, unbind_radius=2 * r)
    raise ValueError(f"unknown tool {tool!r}")


# ---------------------------------------------------------------------------------------------- children
def _child_lqa(cfg: dict, warmup: int, steps: int) -> dict:
    from lqa import load_text
    from lqa.engines import make_engine

    t0 = time.process_time()
    sim = make_engine(load_text(cfg["model"]))
    setup = time.process_time() - t0

    def bodies() -> int:
        return int(sum(v for k, v in sim.counts().items() if k != "bonds"))

    for _ in range(1 + warmup):  # ReaDDy and Smoldyn take their first step in set-up: the same start here
        sim.step()
    before = bodies()
    t0 = time.process_time()
    for _ in range(steps):
        sim.step()
    stepping = time.process_time() - t0
    after = bodies()
    extra = {"substeps": getattr(sim, "nsub", 1), "threads": getattr(sim, "threads", 1)}
    counts = {k: int(v) for k, v in sim.counts().items() if k != "bonds"}
    sim.close()
    return {"setup_s": setup, "step_s": stepping, "before": before, "after": after, "counts": counts, **extra}


def _child_readdy(cfg: dict, warmup: int, steps: int, seed: int) -> dict:
    import numpy as np
    import readdy

    t0 = time.process_time()
    system = readdy.ReactionDiffusionSystem(cfg["box"], periodic_boundary_conditions=[False] * 3, unit_system=None)
    kinds = ["A", "B", "C"] if cfg["reactions"] else ["A"]
    lo, hi = list(cfg["low"]), list(cfg["high"])
    if cfg["dims"] == 2:
        lo, hi = lo + [-1e-3], hi + [1e-3]
    for a in kinds:
        system.add_species(a, cfg["diffusion"])
        system.potentials.add_box(a, cfg["force_constant"], lo, [h - l for h, l in zip(hi, lo)])
    for i, a in enumerate(kinds):
        for b in kinds[i:]:
            system.potentials.add_harmonic_repulsion(a, b, cfg["force_constant"], 2 * cfg["radius"])
    if cfg["reactions"]:
        system.reactions.add_fusion("bind", "A", "B", "C", cfg["fusion_rate"], cfg["educt_distance"])
        system.reactions.add_fission("unbind", "C", "A", "B", cfg["fission_rate"], cfg["product_distance"])
    sim = system.simulation(kernel="SingleCPU", reaction_handler=cfg["handler"])
    sim.show_progress = False
    rng = np.random.default_rng(seed)
    n = cfg["n"]
    pos = np.zeros((n, 3))
    pos[:, : cfg["dims"]] = rng.uniform(cfg["low"], cfg["high"], (n, cfg["dims"]))
    if cfg["reactions"]:
        sim.add_particles("A", pos[: n // 2])
        sim.add_particles("B", pos[n // 2:])
    else:
        sim.add_particles("A", pos)
    # ReaDDy builds its kernel's state and neighbour lists at a run: one step of it is counted as set-up,
    # as for Smoldyn (lqa's engine is whole when make_engine returns)
    sim.run(1, cfg["dt"], show_summary=False)
    setup = time.process_time() - t0

    def counts() -> dict:
        out: dict[str, int] = {}
        for p in sim.current_particles:
            out[p.type] = out.get(p.type, 0) + 1
        return out

    sim.run(warmup, cfg["dt"], show_summary=False)
    before = sum(counts().values())
    t0 = time.process_time()
    sim.run(steps, cfg["dt"], show_summary=False)
    stepping = time.process_time() - t0
    c = counts()
    return {"setup_s": setup, "step_s": stepping, "before": before, "after": sum(c.values()), "counts": c}


def _child_smoldyn(cfg: dict, warmup: int, steps: int, seed: int) -> dict:
    import smoldyn

    t0 = time.process_time()
    sim = smoldyn.Simulation(low=cfg["low"], high=cfg["high"], boundary_type="r", log_level=4, seed=seed,
                             quit_at_end=True)
    kinds = ["A", "B", "C"] if cfg["reactions"] else ["A"]
    species = {a: sim.addSpecies(a, difc=cfg["diffusion"]) for a in kinds}
    if cfg["reactions"]:
        # rate=-1: use the binding radius and the probability given (Smoldyn's default rate 0 ignores them)
        sim.addReaction("bind", [species["A"], species["B"]], [species["C"]], rate=-1,
                        binding_radius=cfg["binding_radius"], reaction_probability=cfg["reaction_probability"])
        unbind = sim.addReaction("unbind", [species["C"]], [species["A"], species["B"]], rate=cfg["unbind_rate"])
        unbind.productPlacement("unbindrad", cfg["unbind_radius"])
        species["A"].addToSolution(cfg["n"] // 2)
        species["B"].addToSolution(cfg["n"] - cfg["n"] // 2)
    else:
        species["A"].addToSolution(cfg["n"])
    dt = cfg["dt"]
    # Smoldyn sets itself up (virtual boxes, reactions) at its first run: one step of it is counted as set-up
    sim.run(dt, dt, display=False, overwrite=True, log_level=4)
    setup = time.process_time() - t0
    state = smoldyn._smoldyn.MolecState.all

    def counts() -> dict:
        return {a: int(sim.getMoleculeCount(a, state)) for a in kinds}

    sim.runUntil((1 + warmup) * dt, dt, display=False, overwrite=True)
    before = sum(counts().values())
    t0 = time.process_time()
    sim.runUntil((1 + warmup + steps) * dt, dt, display=False, overwrite=True)
    stepping = time.process_time() - t0
    c = counts()
    return {"setup_s": setup, "step_s": stepping, "before": before, "after": sum(c.values()), "counts": c}


def child_main(spec: dict) -> None:
    """Run one measurement (in the tool's own Python) and print it as a ``RESULT {json}`` line."""
    t0 = time.process_time()
    tool, cfg = spec["tool"], spec["config"]
    if tool in LQA_TOOLS:
        import lqa.engines  # (import cost kept out of set-up, as for the other tools)
        imported = time.process_time() - t0
        out = _child_lqa(cfg, spec["warmup"], spec["steps"])
        out["lqa"] = str(Path(lqa.engines.__file__).parent.parent)
    elif tool in ("readdy", "readdy-ua"):
        import readdy  # noqa: F401
        imported = time.process_time() - t0
        out = _child_readdy(cfg, spec["warmup"], spec["steps"], spec["seed"])
    else:
        import smoldyn  # noqa: F401
        imported = time.process_time() - t0
        out = _child_smoldyn(cfg, spec["warmup"], spec["steps"], spec["seed"])
    out["import_s"] = imported
    sys.stdout.flush()
    print("RESULT " + json.dumps(out), flush=True)


# ---------------------------------------------------------------------------------------------- parent
def tool_python(tool: str, paths: dict) -> str | None:
    """The Python that runs ``tool``: lqa's own for lqa, else the given or default venv, if it imports the tool."""
    if tool in LQA_TOOLS:
        return sys.executable
    which = "readdy" if tool.startswith("readdy") else "smoldyn"
    py = paths.get(which) or DEFAULT_PYTHON[which]
    if not Path(py).exists():
        return None
    ok = subprocess.run([py, "-c", f"import {which}"], capture_output=True).returncode == 0
    return py if ok else None


def run_child(python: str, spec: dict) -> dict:
    """Run one measurement in a fresh process; add the child's whole cpu (user + system) from os.wait4."""
    import tempfile

    env = dict(os.environ, OMP_NUM_THREADS="1")  # one core: no library may start its own threads
    src = BEFORE_SRC if spec["tool"] == "spheres-before" else (LQA_SRC if spec["tool"] in LQA_TOOLS else "")
    if src:
        env["PYTHONPATH"] = src  # ahead of the editable install: lqa from that source tree
    with tempfile.TemporaryFile("w+") as errfile:  # a file, not a pipe: a chatty child cannot block on it
        proc = subprocess.Popen([python, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
                                stdout=subprocess.PIPE, stderr=errfile, text=True, env=env,
                                cwd=tempfile.gettempdir())  # no checkout on sys.path by accident
        out = proc.stdout.read()
        proc.stdout.close()
        _, status, usage = os.wait4(proc.pid, 0)
        errfile.seek(0)
        err = errfile.read()
    proc.returncode = os.waitstatus_to_exitcode(status)
    lines = [ln for ln in out.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{spec['tool']} N={spec['config']['n']} failed ({proc.returncode}):\n{err[-2000:]}")
    result = json.loads(lines[-1][len("RESULT "):])
    result["child_cpu_s"] = usage.ru_utime + usage.ru_stime
    particles = (result["before"] + result["after"]) / 2
    result["us_per_particle_step"] = result["step_s"] / (spec["steps"] * max(particles, 1)) * 1e6
    return result


def steps_for(n: int, budget: float = 2e6) -> tuple[int, int]:
    """(warm-up, timed) steps for N bodies: a few million particle-steps a block, the same for every tool.

    >>> steps_for(1000), steps_for(100_000), steps_for(1_000_000)
    ((10, 2000), (10, 20), (3, 5))
    """
    steps = max(5, min(2000, int(budget / n)))
    return (10 if n < 1_000_000 else 3), steps


def jobs(n: int, tools: list[str], dims: list[int]) -> list[tuple[Scene, str]]:
    """The (scene, tool) pairs of one round: the liquid engine only in 2D and up to 10^5 bodies,
    ReaDDy's approximate handler only where there are reactions."""
    out = []
    for d in dims:
        for reactions in (False, True):
            for tool in tools:
                if tool == "liquid" and (d == 3 or n > 100_000):
                    continue
                if tool == "readdy-ua" and not reactions:
                    continue
                out.append((Scene(n, reactions, d), tool))
    return out


def measure(ns: list[int], rounds: int, tools: list[str], dims: list[int], seed: int, steps: int | None,
            log=print, save=None) -> list[dict]:
    """Every (scene, tool, round) measurement, interleaved: all jobs of one N, round after round.

    ``save(records)`` is called after each one, so a long run stopped early keeps what it measured."""
    records = []
    for n in ns:
        warmup, nsteps = steps_for(n)
        if steps:
            nsteps = steps
        for rnd in range(rounds):
            for scene, tool in jobs(n, tools, dims):
                spec = {"tool": tool, "config": tool_config(tool, scene), "warmup": warmup, "steps": nsteps,
                        "seed": seed + rnd}
                python = PYTHONS[tool]
                r = run_child(python, spec)
                rec = {"scene": scene.key, "n": n, "tool": tool, "round": rnd, "steps": nsteps, "warmup": warmup,
                       **r}
                records.append(rec)
                if save:
                    save(records)
                log(f"# {scene.key:14s} N={n:<8d} round {rnd + 1}: {LABELS[tool]:40s} "
                    f"{r['us_per_particle_step']:8.3f} µs/particle-step, set-up {r['setup_s']:6.2f} s, "
                    f"counts {r['counts']}", flush=True)
    return records


PYTHONS: dict[str, str] = {}
LQA_SRC = ""  # a source tree to import lqa from (--lqa-commit, --lqa-src); empty: the installed lqa
BEFORE_SRC = ""  # the tree of the tool spheres-before (--before)


def prime(tools: list[str], dims: list[int]) -> None:
    """Run each lqa scene once, untimed, so numba's on-disk cache holds every kernel before timing.

    3000 bodies and 60 steps: the spheres engine reorders its arrays by cell every 50 steps from 2000 bodies
    (lqa/engines/spheres.py), and that kernel too must be compiled before it is timed."""
    for scene, tool in jobs(3000, [t for t in tools if t in LQA_TOOLS], dims):
        run_child(PYTHONS[tool], {"tool": tool, "config": tool_config(tool, scene), "warmup": 2, "steps": 60,
                                  "seed": 0})


def summarise(records: list[dict]) -> dict:
    """{(scene, n, tool): {"us": median µs/particle-step, "setup": median set-up s, "rounds": k, ...}}."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault((r["scene"], r["n"], r["tool"]), []).append(r)
    out = {}
    for key, rs in groups.items():
        out[key] = {"us": statistics.median(r["us_per_particle_step"] for r in rs),
                    "setup": statistics.median(r["setup_s"] for r in rs), "rounds": len(rs),
                    "lo": min(r["us_per_particle_step"] for r in rs), "hi": max(r["us_per_particle_step"] for r in rs),
                    "substeps": rs[0].get("substeps")}
    return out


def _n(n: int) -> str:
    """A particle count as the issue writes it.

    >>> _n(100_000), _n(150)
    ('10^5', '150')
    """
    k = round(math.log10(n)) if n > 0 else 0
    return f"10^{k}" if 10**k == n else str(n)


SCENES = ("2D diffusion", "2D A + B <-> C", "3D diffusion", "3D A + B <-> C")


def table(summary: dict) -> str:
    """Markdown: per scene and N, each tool's µs per particle-step (median) and other tool / lqa spheres."""
    present = [t for t in TOOLS if any(k[2] == t for k in summary)]
    others = [t for t in present if t != "spheres"]
    head = ("| scene | N | rounds | " + " | ".join(LABELS[t] for t in present) + " | "
            + " | ".join(f"{LABELS[t]} / spheres" for t in others) + " |")
    rows = [head, "|---|---:|---:|" + "---:|" * (len(present) + len(others))]
    for sc in SCENES:
        for n in sorted({k[1] for k in summary if k[0] == sc}):
            cell = {t: summary.get((sc, n, t)) for t in present}
            base = cell.get("spheres")
            rounds = max(c["rounds"] for c in cell.values() if c)
            vals = [f"{c['us']:.3g}" if c else "–" for c in cell.values()]
            ratios = [f"{cell[t]['us'] / base['us']:.1f}" if cell[t] and base else "–" for t in others]
            rows.append(f"| {sc} | {_n(n)} | {rounds} | " + " | ".join(vals) + " | " + " | ".join(ratios) + " |")
    return "\n".join(rows)


def startup_table(summary: dict) -> str:
    """Markdown: median set-up and placement cpu seconds per tool (imports of the tool's library not counted)."""
    present = [t for t in TOOLS if any(k[2] == t for k in summary)]
    rows = ["| scene | N | " + " | ".join(LABELS[t] for t in present) + " |", "|---|---:|" + "---:|" * len(present)]
    for sc in SCENES:
        for n in sorted({k[1] for k in summary if k[0] == sc}):
            vals = [f"{summary[(sc, n, t)]['setup']:.2f}" if (sc, n, t) in summary else "–" for t in present]
            rows.append(f"| {sc} | {_n(n)} | " + " | ".join(vals) + " |")
    return "\n".join(rows)


def targets(summary: dict) -> list[tuple[str, str, bool | None]]:
    """Issue 16's target ratios, each (what, measured, met): None where a side was not measured."""
    def ratio(sc, n, tool):
        a, b = summary.get((sc, n, tool)), summary.get((sc, n, "spheres"))
        return a["us"] / b["us"] if a and b else None

    out = []

    def add(what, r, need, strict=False):
        if r is None:
            out.append((what, "not measured", None))
        else:
            out.append((what, f"{r:.2f}x", r > need if strict else r >= need))

    add("2D diffusion, 10^5: ≥ 10x cheaper than ReaDDy SingleCPU", ratio("2D diffusion", 100_000, "readdy"), 10)
    for n in sorted({k[1] for k in summary if k[0] == "2D diffusion" and k[1] >= 10_000}):
        add(f"2D diffusion, {_n(n)}: cheaper than Smoldyn",
            ratio("2D diffusion", n, "smoldyn"), 1, strict=True)
    add("2D A + B <-> C, 10^5: ≥ 5x cheaper than ReaDDy, approximate handler",
        ratio("2D A + B <-> C", 100_000, "readdy-ua"), 5)
    add("3D diffusion, 10^5: ≥ 10x cheaper than ReaDDy SingleCPU", ratio("3D diffusion", 100_000, "readdy"), 10)
    add("2D diffusion, 10^5: ≥ 20x cheaper than the liquid engine (task B's target, this run)",
        ratio("2D diffusion", 100_000, "liquid"), 20)
    add("2D A + B <-> C, 10^5: ≥ 20x cheaper than the liquid engine (task B's target, this run)",
        ratio("2D A + B <-> C", 100_000, "liquid"), 20)
    return out


def targets_table(summary: dict) -> str:
    rows = ["| target | measured ratio | met |", "|---|---:|---|"]
    for what, got, met in targets(summary):
        rows.append(f"| {what} | {got} | {'–' if met is None else ('met' if met else 'not met')} |")
    return "\n".join(rows)


def plot(summary: dict, path: str) -> None:
    """Log-log: µs per particle-step against N, one panel per scene, one line per tool (min-max as bars)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True, sharey=True)
    styles = {"spheres": ("C0", "o"), "spheres-before": ("C7", "x"), "liquid": ("C1", "s"), "readdy": ("C2", "^"), "readdy-ua": ("C4", "v"),
              "smoldyn": ("C3", "D")}
    for ax, sc in zip(axes.flat, SCENES):
        for t in TOOLS:
            pts = sorted((k[1], v) for k, v in summary.items() if k[0] == sc and k[2] == t)
            if not pts:
                continue
            xs = [p[0] for p in pts]
            ys = [p[1]["us"] for p in pts]
            err = [[y - p[1]["lo"] for y, p in zip(ys, pts)], [p[1]["hi"] - y for y, p in zip(ys, pts)]]
            c, m = styles[t]
            ax.errorbar(xs, ys, yerr=err, color=c, marker=m, label=LABELS[t], capsize=3)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_title(sc)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel("N (particles)")
    for ax in axes[:, 0]:
        ax.set_ylabel("cpu µs per particle-step (one core)")
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="lower center", ncol=3, frameon=False)
    fig.suptitle("Cost per particle-step against N (median of the rounds; bars: min–max)")
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(records: list[dict]) -> str:
    s = summarise(records)
    return ("µs of cpu per particle-step (median over rounds), and each tool's cost over lqa spheres':\n\n"
            + table(s) + "\n\nSet-up and placement, cpu s (median):\n\n" + startup_table(s)
            + "\n\nIssue 16's targets:\n\n" + targets_table(s))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--n", type=int, nargs="+", default=[1000, 10_000, 100_000],
                    help="particle counts (add 1000000 for the long run)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3], choices=[2, 3])
    ap.add_argument("--tools", nargs="+", default=list(TOOLS), choices=TOOLS)
    ap.add_argument("--steps", type=int, help="timed steps per block (default: about 2e6 particle-steps)")
    ap.add_argument("--seed", type=int, default=1, help="ReaDDy's placement and Smoldyn's seed (+ round)")
    ap.add_argument("--readdy-python", default=None, help=f"default {DEFAULT_PYTHON['readdy']}")
    ap.add_argument("--smoldyn-python", default=None, help=f"default {DEFAULT_PYTHON['smoldyn']}")
    ap.add_argument("--lqa-commit", metavar="REV", help="import lqa from this commit (unpacked by git archive "
                    "into a temporary folder), so that edits in progress in the checkout are not measured")
    ap.add_argument("--lqa-src", metavar="DIR", help="import lqa from this source tree (as --lqa-commit does)")
    ap.add_argument("--before", metavar="REV", help="add lqa spheres from this commit (or source tree DIR) as the "
                    "tool spheres-before, interleaved with the others: a before/after in one run")
    ap.add_argument("--no-prime", action="store_true", help="skip the untimed runs that fill numba's cache first")
    ap.add_argument("--json", help="write every measurement to this file")
    ap.add_argument("--from-json", nargs="+", help="no run: report (and plot) the measurements in these files")
    ap.add_argument("--plot", help="write the log-log plot here (e.g. docs/img/spheres-vs-tools.png)")
    args = ap.parse_args(argv)
    if args.child:
        child_main(json.loads(args.child))
        return
    if args.from_json:
        records = [r for f in args.from_json for r in json.loads(Path(f).read_text())["records"]]
    else:
        paths = {"readdy": args.readdy_python, "smoldyn": args.smoldyn_python}
        tools = []
        if args.before and "spheres-before" not in args.tools:
            args.tools = [*args.tools, "spheres-before"]
        if not args.before:
            args.tools = [t for t in args.tools if t != "spheres-before"]
        for t in args.tools:
            py = tool_python(t, paths)
            if py is None:
                which = "readdy" if t.startswith("readdy") else "smoldyn"
                print(f"# {LABELS[t]}: not measured: no Python at {paths[which] or DEFAULT_PYTHON[which]} that "
                      f"imports {which} (make one: {MAKE_VENV[which]}; or pass --{which}-python PATH)")
                continue
            PYTHONS[t] = py
            tools.append(t)
        print(f"# tools: {', '.join(f'{LABELS[t]} ({PYTHONS[t]})' for t in tools)}")
        global LQA_SRC, BEFORE_SRC
        LQA_SRC = args.lqa_src or (snapshot(args.lqa_commit) if args.lqa_commit else "")
        if args.before:
            BEFORE_SRC = args.before if Path(args.before).is_dir() else snapshot(args.before)
            LABELS["spheres-before"] = f"lqa spheres before ({Path(BEFORE_SRC).name})"
        started = time.time()
        if not args.no_prime:
            prime(tools, args.dims)
        print(f"# primed numba's cache in {time.time() - started:.0f} s wall; lqa from {LQA_SRC or 'the installed lqa'}",
              flush=True)
        meta = {"argv": sys.argv[1:], "git": _git_head(), "lqa_src": LQA_SRC, "before_src": BEFORE_SRC,
                "scenes": [asdict(Scene(n, r, d)) for n in args.n for r in (False, True) for d in args.dims]}

        def save(records: list[dict]) -> None:
            if args.json:
                Path(args.json).write_text(json.dumps({"meta": meta, "records": records}, indent=1))

        records = measure(args.n, args.rounds, tools, args.dims, args.seed, args.steps, save=save)
        print(f"# {time.time() - started:.0f} s wall")
    print(report(records))
    if args.plot:
        plot(summarise(records), args.plot)
        print(f"# plot: {args.plot}")


def snapshot(rev: str, under: str = "/tmp") -> str:
    """Unpack commit ``rev`` of this repository into UNDER/lqa-src-HASH (once) and return that folder.

    ``grammars/`` is copied to ``lqa/grammars`` too: the installed package holds it there (pyproject's
    package-dir), and an editable install would otherwise hand the checkout's own grammar to this lqa.
    """
    import io
    import shutil
    import tarfile

    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True, text=True,
                         check=True).stdout.strip()
    dest = Path(under) / f"lqa-src-{sha}"
    if not (dest / "lqa" / "grammars" / "lqa.lark").exists():
        data = subprocess.run(["git", "-C", str(ROOT), "archive", sha], capture_output=True, check=True).stdout
        dest.mkdir(parents=True, exist_ok=True)
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(dest)
        shutil.copytree(dest / "grammars", dest / "lqa" / "grammars", dirs_exist_ok=True)
    return str(dest)


def _git_head() -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True).stdout.strip()
    except OSError:
        return ""


if __name__ == "__main__":
    main()
