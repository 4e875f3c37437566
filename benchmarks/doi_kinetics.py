"""Mass-action constants on world spheres in 3D (the Doi λ–ρ rates) against mass action (issue 16, item 4).

Three checks, each over several seeds, with standard errors, printed as the tables of docs/spheres.md
("Reaction radii and mass-action constants"):

1. ``A + B -> C @ k mass-action within ρ`` from equal numbers in a periodic box: the fraction of A left
   at the half-life of the mass-action ODE, t½ = 1/(k a₀), against 1/2; also against the same text on
   the well-mixed engine (Gillespie, exact mass action), and against the ODE with the diffusion
   transient of the rate coefficient, k(t) ≈ k (1 + k / (4πD √(πDt))) (any short-range reaction in 3D).
2. ``A + B <-> C`` (``unbind: C -> A + B @ k_off mass-action``): the time-averaged C at equilibrium
   against the exact mean of the chemical master equation, [C]/([A][B]) = k / k_off.
3. Both at two or three dt.

    python benchmarks/doi_kinetics.py                # the tables (several minutes of cpu)
    python benchmarks/doi_kinetics.py --quick        # fewer seeds

The scenes keep the Doi model's own finite-density effects small: the A–B pairs do not repel (world
spheres's choice for mass-action reactants), the other pairs repel at volume fractions near 1 %, and
the densities make the diffusion transient about 1 % of ∫k dt (docs/spheres.md gives the estimates).
"""
from __future__ import annotations

import argparse
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lqa import load_text  # noqa: E402
from lqa.engines import doi  # noqa: E402


# ---- scenes ------------------------------------------------------------------------------------
def _types(engine: str, D_each: float, radius: float) -> str:
    """A, B and C (twice A's mass): spheres of a radius and D on world spheres; counts only, well mixed."""
    if engine != "spheres":
        return "type A\ntype B\ntype C { mass 2 }\n"
    return "".join(f"type {t} {{ shape sphere {radius}; {'mass 2; ' if t == 'C' else ''}diffusion {D_each} }}\n"
                   for t in "ABC")


def _within(engine: str, rho: float) -> str:
    return f" within {rho}" if engine == "spheres" else ""


def irreversible_text(n: int, k: float, D_each: float, radius: float, rho: float, t_half: float,
                      seed: int, dt: float, engine: str = "spheres") -> str:
    """A + B -> C @ k mass-action within ρ, n of each, in the periodic cube whose a₀ gives t½ = 1/(k a₀)."""
    side = (n * k * t_half) ** (1 / 3)
    world = (f"world spheres {{ dims 3; size {side!r} x {side!r} x {side!r}; boundary periodic; seed {seed}; dt {dt} }}"
             if engine == "spheres" else f"world well-mixed {{ size {side!r} x {side!r} x {side!r}; seed {seed}; dt {dt} }}")
    return (f"{world}\n{_types(engine, D_each, radius)}"
            f"place {n} A random\nplace {n} B random\nbind: A + B -> C @ {k!r} mass-action{_within(engine, rho)}\n")


def twin_text(n: int, k: float, D_each: float, radius: float, rho: float, t_half: float,
              seed: int, dt: float, engine: str = "spheres") -> str:
    """2A -> C @ k mass-action within ρ, n A's, in the periodic cube whose a₀ gives t½ = 1/(k a₀).

    lqa's convention for two bodies of one type: dC/dt = k[A]²/2, so da/dt = −k a², the equation of
    A + B -> C with equal numbers (:func:`ode_fraction`): each pair of A's within ρ reacts at the λ
    that an A and a B of the same D_A + D_B would (docs/spheres.md)."""
    side = (n * k * t_half) ** (1 / 3)
    world = (f"world spheres {{ dims 3; size {side!r} x {side!r} x {side!r}; boundary periodic; seed {seed}; dt {dt} }}"
             if engine == "spheres" else f"world well-mixed {{ size {side!r} x {side!r} x {side!r}; seed {seed}; dt {dt} }}")
    return (f"{world}\n{_types(engine, D_each, radius)}"
            f"place {n} A random\nbind: 2A -> C @ {k!r} mass-action{_within(engine, rho)}\n")


def reversible_text(n: int, k: float, k_off: float, side: float, D_each: float, radius: float, rho: float,
                    seed: int, dt: float, engine: str = "spheres") -> str:
    """A + B <-> C with mass-action constants k and k_off, n of A and of B at the start."""
    world = (f"world spheres {{ dims 3; size {side} x {side} x {side}; boundary periodic; seed {seed}; dt {dt} }}"
             if engine == "spheres" else f"world well-mixed {{ size {side} x {side} x {side}; seed {seed}; dt {dt} }}")
    return (f"{world}\n{_types(engine, D_each, radius)}"
            f"place {n} A random\nplace {n} B random\nbind: A + B -> C @ {k} mass-action{_within(engine, rho)}\n"
            f"unbind: C -> A + B @ {k_off} mass-action\n")


def run_counts(text: str, times: list[float]) -> list[dict]:
    """The counts at each of ``times`` (a fresh engine of the model's kind)."""
    from lqa.engines import make_engine

    e = make_engine(load_text(text))
    out = []
    for t in times:
        e.run_until(t)
        out.append(e.counts())
    return out


def fraction_left(text: str, t_half: float, n: int) -> float:
    """A left at t½, as a fraction of the n placed."""
    return run_counts(text, [t_half])[0]["A"] / n


def equilibrium_mean(text: str, burn: float, until: float, every: float = 1.0) -> float:
    """The mean count of C sampled every ``every`` seconds from ``burn`` to ``until``."""
    times = list(np.arange(burn, until + 1e-9, every))
    return float(np.mean([c["C"] for c in run_counts(text, times)]))


# ---- references ----------------------------------------------------------------------------------
def ode_fraction(k: float, a0: float, t: float) -> float:
    """a/a₀ of da/dt = −k a² (equal numbers of A and B)."""
    return 1.0 / (1.0 + k * a0 * t)


def transient_fraction(k: float, a0: float, t: float, D: float) -> float:
    """a/a₀ with the long-time rate coefficient of a short-range reaction in 3D, k(t) = k (1 + k/(4πD√(πDt)))."""
    integral = k * t + 2 * k * k * math.sqrt(t) / (4 * math.pi * D * math.sqrt(math.pi * D))
    return 1.0 / (1.0 + a0 * integral)


def cme_mean(n: int, k: float, k_off: float, volume: float) -> float:
    """The exact mean of C in the stationary law of the master equation of A + B <-> C (n of each at first):
    π(c + 1)/π(c) = (k/V)(n − c)² / (k_off (c + 1))."""
    logp = [0.0]
    for c in range(n):
        logp.append(logp[-1] + math.log(k / volume * (n - c) ** 2 / (k_off * (c + 1))))
    logp = np.array(logp)
    p = np.exp(logp - logp.max())
    return float((np.arange(n + 1) * p).sum() / p.sum())


def mean_se(xs) -> tuple[float, float]:
    xs = np.asarray(xs, dtype=float)
    return float(xs.mean()), float(xs.std(ddof=1) / math.sqrt(xs.size)) if xs.size > 1 else float("nan")


# ---- the checks ------------------------------------------------------------------------------------
IRR = dict(n=400, k=0.1 * doi.diffusion_limit(1.0, 1.0), D_each=0.5, radius=0.5, rho=1.0, t_half=80.0)
REV = dict(n=300, k=2.0, k_off=0.1, side=20, D_each=0.5, radius=0.3, rho=1.0)


def _irr(args):
    seed, dt, engine = args
    p = IRR
    return fraction_left(irreversible_text(p["n"], p["k"], p["D_each"], p["radius"], p["rho"], p["t_half"], seed, dt,
                                           engine), p["t_half"], p["n"])


def _rev(args):
    seed, dt, engine = args
    p = REV
    return equilibrium_mean(reversible_text(p["n"], p["k"], p["k_off"], p["side"], p["D_each"], p["radius"],
                                            p["rho"], seed, dt, engine), 30.0, 200.0)


def _job(job):
    return (_irr if job[0] == "irr" else _rev)(job[1:])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer seeds")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    seeds_irr = range(1, 7 if args.quick else 13)
    seeds_dt = range(1, 4 if args.quick else 5)
    seeds_rev = range(1, 3 if args.quick else 5)
    p = IRR
    a0 = 1 / (p["k"] * p["t_half"])
    D = 2 * p["D_each"]
    lam = doi.doi_lambda(p["k"], D, p["rho"])
    print(f"irreversible: n = {p['n']} + {p['n']}, k = {p['k']:.4g} (0.1 of 4πDρ), D = {D}, ρ = {p['rho']}, "
          f"radius {p['radius']}, a0 = {a0:.4g}, t½ = {p['t_half']} s, λ = {lam:.4g} /s "
          f"(λ V_ρ = {lam * doi.ball_volume(p['rho']):.4g})")
    ode = ode_fraction(p["k"], a0, p["t_half"])
    trans = transient_fraction(p["k"], a0, p["t_half"], D)
    # Most important first, each result printed as it comes: a run cut short still gives its lines.
    jobs = [("irr", s, 0.05, e) for s in seeds_irr for e in ("spheres", "well-mixed")]
    jobs += [("rev", s, 0.05, e) for s in seeds_rev for e in ("spheres", "well-mixed")]
    jobs += [("irr", s, dt, "spheres") for s in seeds_dt for dt in (0.1, 0.025)]
    jobs += [("rev", s, 0.025, "spheres") for s in seeds_rev]
    irr, rev = {}, {}
    with ProcessPoolExecutor(args.workers) as pool:
        for job, value in zip(jobs, pool.map(_job, jobs)):
            (irr if job[0] == "irr" else rev)[job[1:]] = value
            print(f"result {' '.join(map(str, job))} {value!r}", flush=True)
    print(f"\n| engine | dt | seeds | A left at t½ / n (± se) | / mass-action ODE ({ode:.3f}) | "
          f"/ ODE with the transient ({trans:.4f}) |\n|---|---:|---:|---:|---:|---:|")
    for engine, dt, seeds in (("spheres", 0.1, seeds_dt), ("spheres", 0.05, seeds_irr), ("spheres", 0.025, seeds_dt),
                              ("well-mixed", 0.05, seeds_irr)):
        m, se = mean_se([irr[(s, dt, engine)] for s in seeds])
        print(f"| {engine} | {dt} | {len(seeds)} | {m:.4f} ± {se:.4f} | {m / ode:.3f} ± {se / ode:.3f} | "
              f"{m / trans:.3f} ± {se / trans:.3f} |")
    q = REV
    volume = q["side"] ** 3
    exact = cme_mean(q["n"], q["k"], q["k_off"], volume)
    lam = doi.doi_lambda(q["k"], 2 * q["D_each"], q["rho"])
    print(f"\nreversible: n = {q['n']} + {q['n']}, k = {q['k']}, k_off = {q['k_off']}, box {q['side']}^3, "
          f"D = {2 * q['D_each']}, ρ = {q['rho']}, radius {q['radius']}: λ = {lam:.4g}, "
          f"μ = {doi.split_rate(q['k_off'], lam, q['k'], q['rho']):.4g}; C sampled each second from 30 to 200 s")
    print(f"\n| engine | dt | seeds | mean C (± se) | / exact mean of the master equation ({exact:.2f}) |"
          "\n|---|---:|---:|---:|---:|")
    for engine, dt in (("spheres", 0.05), ("spheres", 0.025), ("well-mixed", 0.05)):
        m, se = mean_se([rev[(s, dt, engine)] for s in seeds_rev])
        print(f"| {engine} | {dt} | {len(seeds_rev)} | {m:.2f} ± {se:.2f} | {m / exact:.3f} ± {se / exact:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
