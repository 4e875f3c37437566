"""Where a sub-step of world spheres goes: each kernel timed alone, in one process, at N bodies.

The diffusion scene of ``spheres_speed.py`` (discs or spheres of radius 0.5, area fraction 0.3 in 2D and
volume fraction 0.2 in 3D, D = 0.05, dt = 1/60), stepped 40 times so that a pair list is in place, then
each kernel called on the engine's own arrays and timed by the wall clock, the fastest of ``--reps``
calls, in ns a body: the motion, the cell search (bin, sort, copy, forces; the whole of it as a step
without a list runs it), and the pair list's parts (the check, a build, the listed pairs' forces, the
conversion of the fixed-point sums). Last, the mean of 20 whole steps, with the list and with the cell
search alone (``SpheresEngine`` with the list switched off), and the list's counts over them.

    python benchmarks/spheres_parts.py                 # 2D and 3D at 10^5
    python benchmarks/spheres_parts.py --n 1000000 --dims 2
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from lqa import load_text
from lqa.engines import make_engine
from lqa.engines import spheres_kernels as K
from lqa.engines import spheres_verlet as V

try:
    from benchmarks.spheres_speed import scene
except ImportError:  # run as a script from benchmarks/
    from spheres_speed import scene


def _fastest(f, n: int, reps: int) -> float:
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e9


def _steps(sim, steps: int, rounds: int = 3) -> float:
    """ns a body-step: the fastest of ``rounds`` means of ``steps`` whole steps."""
    return _fastest(lambda: [sim.step() for _ in range(steps)], sim._n, rounds) / steps


def parts(n: int, dims: int, reps: int) -> dict[str, float]:
    """Each kernel's ns a body, and whole steps with and without the list (see the module's text)."""
    text = scene("spheres", n, False, dims)
    sim = make_engine(load_text(text))
    for _ in range(40):
        sim.step()
    n = sim._n
    cell_of, start, order, spos, skind, ifrc = sim._ws
    vsi, vsf, vref, vpi, vpj, voff, vcnt = sim._vl
    cut2 = K._cutoff2(sim._sig2, sim._touch2)
    fs = K._fixed_scale(sim.stiffness, sim._sig2)
    off = K.pair_list_workspace(sim._pos.shape[0], sim.dims, False)
    out: dict[str, float] = {}
    pos0 = sim._pos.copy()
    out["motion"] = _fastest(lambda: K._move(
        sim._pos, sim._vel, sim._force, sim._image, sim._kind, sim._uid, 0, n, sim._radius, sim._mobility,
        sim._noise_amp, sim._inv_mass, sim._c1, sim._c2, sim.box, sim.periodic, sim.langevin, sim.dt_sub,
        np.uint64(7)), n, reps)
    sim._pos[:] = pos0
    out["cell search"] = _fastest(lambda: K._pairs_s(
        sim._pos, sim._kind, sim._uid, n, sim.box, sim.periodic, sim._nc, sim._sig2, sim._touch2, sim.stiffness,
        sim._force, sim._watched, False, False, sim._keys, sim._kcap, sim._kcount, sim._deep, *sim._ws, *off),
        n, reps)
    out["list: check"] = _fastest(lambda: V._scan(sim._pos, 0, n, vref, sim.box, sim.periodic), n, reps)

    def build():
        vsi[V.I_STABLE] = max(vsi[V.I_STABLE], 1)
        V.build_s(sim._pos, sim._kind, n, sim.box, sim.periodic, cut2, cell_of, start, order, spos, skind, vsi,
                  vsf, vref, vpi, vpj, voff, vcnt)

    build()  # twice: the first lays the chunks out by the counts of the benchmark's own build
    build()
    out["list: build"] = _fastest(build, n, reps)
    out["list: pairs a body"] = float(vsf[V.F_PAIRS])
    out["list: skin / cut-off"] = float(vsf[V.F_SKIN])
    out["list: forces"] = _fastest(lambda: V.forces_s(
        sim._pos, sim._kind, sim._uid, sim.box, sim.periodic, sim._sig2, sim._touch2, sim.stiffness, fs, ifrc,
        sim._watched, False, False, sim._keys, sim._kcap, sim._kcount, sim._deep, vsi, vpi, vpj, voff, vcnt),
        n, reps)
    out["list: convert and zero"] = _fastest(lambda: K._to_float(sim._force, ifrc, 0, n, 1.0 / fs, True), n, reps)
    with make_engine(load_text(text)) as a, make_engine(load_text(text)) as b:
        b._vl[0][V.I_ENABLED] = 0
        for _ in range(40):
            a.step()
            b.step()
        u0, b0, d0 = (int(a._vl[0][k]) for k in (V.I_USED, V.I_BUILDS, V.I_DIRECT))
        out["step, list"] = _steps(a, 20)
        out["step, cell search only"] = _steps(b, 20)
        out["list: sub-steps served"] = int(a._vl[0][V.I_USED]) - u0
        out["list: builds"] = int(a._vl[0][V.I_BUILDS]) - b0
        out["list: cell-search sub-steps"] = int(a._vl[0][V.I_DIRECT]) - d0
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--dims", type=int, nargs="+", default=[2, 3])
    ap.add_argument("--reps", type=int, default=15)
    a = ap.parse_args(argv)
    for d in a.dims:
        print(f"# {d}D diffusion, N = {a.n} (ns a body, the fastest of {a.reps} calls; steps: mean of 20)")
        for k, v in parts(a.n, d, a.reps).items():
            print(f"{k:32s} {v:8.2f}" if isinstance(v, float) else f"{k:32s} {v:8d}")


if __name__ == "__main__":
    main()
