"""Reaction radii (``within R``) and mass-action constants (``mass-action``, the Doi λ–ρ relation in 3D).

docs/spheres.md, "Reaction radii and mass-action constants", states the equations and the choices;
benchmarks/doi_kinetics.py makes the larger checks of its table.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lqa import load_text
from lqa.engines import doi
from lqa.lang.check import check
from lqa.lang.parser import parse
from lqa.lang.source import Source


def _errors(text: str) -> list:
    return check(parse(Source("m.lqa", text)))


def _messages(text: str) -> list[str]:
    return [e.message for e in _errors(text)]


TYPES3 = """type A { shape sphere 0.5; diffusion 0.5 }
type B { shape sphere 0.5; diffusion 0.5 }
type C { shape sphere 0.5; mass 2; diffusion 0.5 }
"""
WORLD3 = "world spheres { dims 3; size 20 x 20 x 20; boundary periodic; seed 3 }\n"


# ---- the Doi relation ------------------------------------------------------------------------
@pytest.mark.parametrize("D,rho", [(1.0, 1.0), (0.1, 2.5), (3.0, 0.2)])
def test_doi_lambda_inverts_the_erban_chapman_relation_over_its_whole_range(D, rho):
    limit = doi.diffusion_limit(D, rho)
    for g in (1e-6, 1e-3, 0.1, 0.5, 0.9, 0.999):
        lam = doi.doi_lambda(g * limit, D, rho)
        assert doi.doi_k(lam, D, rho) == pytest.approx(g * limit, rel=1e-10)


def test_doi_limits_reaction_limited_and_diffusion_limited():
    D, rho = 0.7, 1.3
    lam = 1e-5  # reaction-limited: every pair within ρ reacts at λ, k = λ V_ρ
    assert doi.doi_k(lam, D, rho) == pytest.approx(lam * 4 / 3 * math.pi * rho**3, rel=1e-4)
    assert doi.doi_k(1e12, D, rho) == pytest.approx(4 * math.pi * D * rho, rel=1e-5)  # Smoluchowski
    # in between the constant is below both λ V_ρ and 4πDρ (diffusion refills the ball too slowly)
    lam = 2.0
    k = doi.doi_k(lam, D, rho)
    assert k < min(lam * doi.ball_volume(rho), doi.diffusion_limit(D, rho))


def test_doi_k_against_the_radial_diffusion_equation_solved_numerically():
    """The closed form against the steady state of D ∇²c = λ c 1{r<ρ} with c(∞) = 1, integrated by RK4
    (an independent check): with u = r c, u'' = (λ/D) u inside ρ, u(0) = 0, and u linear outside, so
    c = 1 − a/r there with a = ρ − u(ρ)/u'(ρ), and k = 4πDa (the flux that reaches the ball)."""
    for D, rho, lam in ((0.5, 1.0, 3.0), (1.0, 1.5, 0.2), (0.1, 0.5, 40.0)):
        n = 4000
        h = rho / n
        q = lam / D
        y = np.array([0.0, 1.0])  # (u, u')
        f = lambda v: np.array([v[1], q * v[0]])  # noqa: E731
        for _ in range(n):
            k1 = f(y)
            k2 = f(y + h / 2 * k1)
            k3 = f(y + h / 2 * k2)
            k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        a = rho - y[0] / y[1]
        assert 4 * math.pi * D * a == pytest.approx(doi.doi_k(lam, D, rho), rel=1e-9)


def test_doi_lambda_refuses_k_at_or_above_the_diffusion_limit():
    with pytest.raises(ValueError, match="4πDρ"):
        doi.doi_lambda(doi.diffusion_limit(1.0, 1.0), 1.0, 1.0)


def test_split_rate_gives_the_mass_action_equilibrium_by_detailed_balance():
    k, k_off, rho = 2.0, 0.1, 1.0
    lam = doi.doi_lambda(k, 1.0, rho)
    mu = doi.split_rate(k_off, lam, k, rho)
    assert lam * doi.ball_volume(rho) / mu == pytest.approx(k / k_off)  # [C]/([A][B]) = λ V_ρ / μ


# ---- the language ----------------------------------------------------------------------------
def test_within_and_mass_action_parse_in_any_order_and_print_back():
    m = parse(Source("m", WORLD3 + TYPES3 + "param k = 1\nbind: A + B -> C @ k mass-action within 1.5\n"
                     "C -> A + B mass-action @ 0.1\n"))
    bind, split = m.rules
    assert (bind.within, bind.mass_action, bind.rate) == (1.5, True, 1.0)
    assert bind.text() == "A + B -> C @ 1 mass-action within 1.5"
    assert split.mass_action and split.mass_action_form == "split" and bind.mass_action_form == "pair"
    assert set(bind.option_spans) == {"within", "mass-action"}
    assert bind.option_spans["within"].column == 34


def test_an_option_written_twice_is_refused_at_the_second():
    with pytest.raises(Exception, match="within"):
        parse(Source("m", WORLD3 + TYPES3 + "A + B -> C @ 1 within 1 within 2\n"))


@pytest.mark.parametrize("world,takers", [("world { size 20 x 20 }", "spheres"),
                                          ("world lattice { size 20 x 20 }", "spheres")])
def test_engines_that_cannot_refuse_within_at_the_option_naming_spheres(world, takers):
    text = world + "\ntype A\ntype B\ntype C { mass 2 }\nA + B -> C @ 1 within 1.5\n"
    errs = [e for e in _errors(text) if "within" in e.message]
    assert errs and takers in errs[0].message and (errs[0].span.line, errs[0].span.column) == (5, 16)


def test_the_well_mixed_engine_refuses_within_but_takes_mass_action():
    base = "world well-mixed { size 10 x 10 x 10 }\ntype A\ntype B\ntype C { mass 2 }\n"
    assert any("within" in m and "spheres" in m for m in _messages(base + "A + B -> C @ 1 within 1\n"))
    assert _messages(base + "A + B -> C @ 1 mass-action\nC -> A + B @ 0.1 mass-action\n") == []


def test_mass_action_is_refused_in_2d_at_its_option_pointing_to_rate():
    text = ("world spheres { size 20 x 20 }\ntype A\ntype B\ntype C { mass 2 }\n"
            "bind: A + B -> C @ 1 mass-action\n")
    errs = [e for e in _errors(text) if "mass-action" in e.message]
    assert len(errs) == 1 and "2D" in errs[0].message and "rate(RULE)" in errs[0].hint
    assert (errs[0].span.line, errs[0].span.column) == (5, 22)


def test_mass_action_at_or_above_the_diffusion_limit_is_refused_at_its_rate():
    # D = 1, ρ = 1 (the sum of the radii): 4πDρ = 12.57
    errs = [e for e in _errors(WORLD3 + TYPES3 + "bind: A + B -> C @ 13 mass-action\n") if "4πDρ" in e.message]
    assert len(errs) == 1 and "12.566" in errs[0].message and errs[0].span.column == 18
    assert _messages(WORLD3 + TYPES3 + "bind: A + B -> C @ 12 mass-action\n") == []


@pytest.mark.parametrize("rule,words", [
    ("A + B -> C mass-action", "no rate"),
    ("A + B + C -> 2C @ 1 mass-action", "is neither"),
    ("C -> A + B @ 1 mass-action", "has none"),  # a split without its forward rule
    ("A + B + C -> C + C @ 1 within 2", "3 reactant bodies"),
    ("C -> A + B @ 1 within 2", "1 reactant bodies"),
])
def test_forms_that_have_no_reaction_radius_or_mass_action_constant_are_refused(rule, words):
    assert any(words in m for m in _messages(WORLD3 + TYPES3 + rule + "\n")), _messages(WORLD3 + TYPES3 + rule)


def test_two_bodies_of_one_type_take_a_mass_action_constant_with_the_pairs_doi_rate():
    """'2A -> C @ k mass-action' (dC/dt = k[A]²/2, so da/dt = −k a²): λ is the Doi rate of an A and a B of
    the same D_A + D_B, and the reverse 'C -> 2A' converts as a split does (docs/spheres.md)."""
    text = (WORLD3 + TYPES3 + "place 20 A random\nbind: 2A -> C @ 2 mass-action within 1.5\n"
            "unbind: C -> 2A @ 0.1 mass-action\n")
    assert _messages(text) == []
    m = load_text(text)
    fwd, back = doi.conversions(m)[0], doi.conversions(m)[1]
    assert fwd.D == 1.0 and fwd.rho == 1.5 and fwd.rate == doi.doi_lambda(2.0, 1.0, 1.5)
    assert back.split and back.rate == doi.split_rate(0.1, fwd.rate, 2.0, 1.5)
    assert doi.conversions(load_text(text.replace("2A -> C @ 2", "A + A -> C @ 2")))[0] == fwd
    well = load_text("world well-mixed { size 10 x 10 x 10 }\ntype A\ntype C { mass 2 }\n2A -> C @ 3 mass-action\n")
    assert doi.conversions(well)[0].rate == 3 / 1000  # per pair of A's: k / V
    errs = _errors(WORLD3 + TYPES3 + "bind: 2A -> C @ 7 mass-action\n")  # 4πDρ = 4π·1·1 = 12.57 for A with A
    assert errs == []
    assert any("D = D_A + D_A = 1" in m for m in _messages(WORLD3 + TYPES3 + "bind: 2A -> C @ 13 mass-action\n"))


def test_within_inside_a_repelling_pair_and_two_radii_for_one_pair_are_refused():
    msgs = _messages(WORLD3 + TYPES3 + "A + B -> C @ 1 within 0.6\n")
    assert any("inside the sum of the radii" in m for m in msgs)
    assert _messages(WORLD3 + TYPES3 + "A + B -> C @ 1 mass-action within 0.6\n") == []  # they do not repel
    msgs = _messages(WORLD3 + TYPES3 + "A + B -> C @ 1 within 2\nA + B -> A + A @ 1\n")
    assert any("one reaction distance for a pair" in m for m in msgs)


def test_langevin_dynamics_refuse_a_mass_action_constant():
    world = WORLD3.replace("seed 3", "seed 3; dynamics langevin")
    assert any("Brownian" in m for m in _messages(world + TYPES3 + "A + B -> C @ 1 mass-action\n"))


def test_the_limit_of_a_reaction_radius():
    assert any("reaction radius" in m for m in _messages(WORLD3 + TYPES3 + "A + B -> C @ 1 within 1e5\n"))


# ---- the engines -----------------------------------------------------------------------------
def _pairs_within(pos, kinds, a, b, R, box):
    d = pos[:, None, :] - pos[None, :, :]
    d -= box * np.rint(d / box)
    r = np.sqrt((d ** 2).sum(-1))
    ka, kb = kinds[:, None], kinds[None, :]
    mask = ((ka == a) & (kb == b)) | ((ka == b) & (kb == a))
    return int(np.count_nonzero(np.triu(mask & (r < R), 1)))


@pytest.mark.parametrize("compiled", [None, False])
def test_within_is_the_contact_distance_of_both_chemistries(compiled):
    """Every A-B pair closer than R is a contact, whatever its radii; the rule layer's touching sets and the
    compiled chemistry's contact count both equal a brute-force count (a rate too small to fire)."""
    from lqa.engines.spheres import SpheresEngine

    m = load_text(WORLD3 + "type A { shape sphere 0.3; diffusion 0.05 }\ntype B { shape sphere 0.3; diffusion 0.05 }\n"
                  "type C { shape sphere 0.3; mass 2 }\nplace 200 A random\nplace 200 B random\n"
                  "A + B -> C @ 1e-9 within 2.5\n")
    e = SpheresEngine(m, compiled=compiled)
    for _ in range(3):
        e.step()
        f = e.frame()
        want = _pairs_within(f.positions, f.kinds, 0, 1, 2.5, np.array(f.box))
        got = e.last_contacts if e._fast else sum(len(b.touching) for b in e._rows if b.kind == 0)
        assert got == want and want > 50


def test_explain_and_run_json_show_lambda_and_rho(tmp_path):
    from lqa.cli import main

    path = tmp_path / "m.lqa"
    path.write_text(WORLD3 + TYPES3 + "place 20 A random\nplace 20 B random\n"
                    "bind: A + B -> C @ 2 mass-action within 1.5\nunbind: C -> A + B @ 0.1 mass-action\n")
    lam = doi.doi_lambda(2.0, 1.0, 1.5)
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["check", "--explain", str(path)]) == 0
    assert f"lambda = {lam:.6g} per second within rho = 1.5" in out.getvalue()
    assert main(["run", str(path), "--time", "0.5", "--out", str(tmp_path / "run")]) == 0
    info = json.loads((tmp_path / "run" / "run.json").read_text())
    ma = json.dumps(info)
    assert '"lambda": ' + repr(lam) in ma and '"rho": 1.5' in ma and '"mu": ' in ma


# ---- kinetics and equilibrium (small versions of benchmarks/doi_kinetics.py) -------------------------
def test_a_mass_action_split_places_its_products_uniformly_within_rho():
    """The split of C puts B uniformly in the ball of radius ρ around A (detailed balance of the Doi model):
    (r/ρ)³ is uniform on [0, 1], mean 1/2, with 200 splits (standard error 0.02; each B's nearest A is its
    partner but for about 1 %, the box being dilute), in the compiled chemistry and in the rule layer."""
    from lqa.engines.spheres import SpheresEngine

    text = ("world spheres { dims 3; size 80 x 80 x 80; boundary periodic; seed 3; dt 0.01 }\n"
            "type A { shape sphere 0.3; diffusion 0.001 }\ntype B { shape sphere 0.3; diffusion 0.001 }\n"
            "type C { shape sphere 0.3; mass 2; diffusion 0.001 }\n"
            "place 200 C random\nbind: A + B -> C @ 1e-4 mass-action within 2\nunbind: C -> A + B @ 1e3 mass-action\n")
    for compiled in (None, False):
        e = SpheresEngine(load_text(text), compiled=compiled)
        e.step()  # every C splits within one step (μ dt is large); the bodies hardly move in it
        f = e.frame()
        a, b = f.positions[f.kinds == 0], f.positions[f.kinds == 1]
        assert len(a) == len(b) == 200
        d = b[:, None, :] - a[None, :, :]
        d -= 80 * np.rint(d / 80)
        u = (np.sqrt((d ** 2).sum(-1)).min(axis=1) / 2.0) ** 3
        assert u.max() < 1.01 and abs(u.mean() - 0.5) < 0.06 and abs(np.mean(u < 0.25) - 0.25) < 0.1, u.mean()


def test_the_well_mixed_engine_fires_a_mass_action_pair_at_k_over_v():
    """Gillespie with k / V per pair is exact mass action: A left at the ODE's t½ over 20 seeds of 400 + 400
    (standard error of the mean about 0.004; the stochastic correction at this size is below 0.002)."""
    from benchmarks import doi_kinetics as b

    p = dict(b.IRR)
    left = [b.fraction_left(b.irreversible_text(p["n"], p["k"], p["D_each"], p["radius"], p["rho"], p["t_half"],
                                                seed, 0.5, "well-mixed"), p["t_half"], p["n"]) for seed in range(1, 21)]
    assert np.mean(left) == pytest.approx(0.5, abs=0.015)


def test_the_well_mixed_engine_fires_a_mass_action_twin_at_k_over_v():
    """2A -> C @ k mass-action: each pair of A's at k / V, so da/dt = −k a² and a/a₀ = 1/2 at t½ = 1/(k a₀):
    20 seeds of 400 A (standard error of the mean about 0.006; tolerance 0.02, 3 of them)."""
    from benchmarks import doi_kinetics as b

    p = dict(b.IRR)
    left = [b.fraction_left(b.twin_text(p["n"], p["k"], p["D_each"], p["radius"], p["rho"], p["t_half"],
                                        seed, 0.5, "well-mixed"), p["t_half"], p["n"]) for seed in range(1, 21)]
    assert np.mean(left) == pytest.approx(0.5, abs=0.02)


@pytest.mark.slow  # about 12 s of cpu (4 seeds of 400 bodies)
def test_mass_action_kinetics_of_a_twin_in_3d_follow_the_doi_rate():
    """2A -> C @ k mass-action with k = 0.3 of 4πDρ (D = 2 D_A): the A left at t½ against the same ODE with
    its transient as A + B (0.482); 4 seeds of 400 A, standard error about 0.01 (measured 0.007), tolerance
    0.045 as for A + B. Taking the k of dC/dt = k[A]² instead (λ of 2k) would leave 1/3 by the ODE."""
    from benchmarks import doi_kinetics as b

    n, k, D_each, radius, rho, t_half = 400, 0.3 * doi.diffusion_limit(1.0, 1.0), 0.5, 0.5, 1.0, 20.0
    want = b.transient_fraction(k, 1 / (k * t_half), t_half, 2 * D_each)
    left = [b.fraction_left(b.twin_text(n, k, D_each, radius, rho, t_half, seed, 0.05), t_half, n)
            for seed in (1, 2, 3, 4)]
    assert np.mean(left) == pytest.approx(want, abs=0.045), left


@pytest.mark.slow  # about 12 s of cpu (4 seeds of 24 000 steps of 600 bodies)
def test_mass_action_kinetics_in_3d_follow_the_doi_rate():
    """A + B -> C @ k mass-action, k = 0.3 of 4πDρ so that λ V_ρ = 1.56 k: the A left at t½ = 1/(k a₀) over
    4 seeds of 300 + 300 against the ODE with its diffusion transient (b.transient_fraction: 0.482). The
    standard error is about 0.015 (1/√1200 of 0.5), the tolerance 0.045; a rate of k / V_ρ per pair within
    ρ (no Doi correction) would leave about 0.56, and k itself as λ about 0.34."""
    from benchmarks import doi_kinetics as b

    n, k, D_each, radius, rho, t_half = 300, 0.3 * doi.diffusion_limit(1.0, 1.0), 0.5, 0.5, 1.0, 20.0
    a0 = 1 / (k * t_half)
    want = b.transient_fraction(k, a0, t_half, 2 * D_each)
    left = [b.fraction_left(b.irreversible_text(n, k, D_each, radius, rho, t_half, seed, 0.05), t_half, n)
            for seed in (1, 2, 3, 4)]
    assert np.mean(left) == pytest.approx(want, abs=0.045), left


@pytest.mark.slow  # about 25 s of cpu
def test_the_reversible_equilibrium_is_the_mass_action_one():
    """A + B <-> C with k = 5 (0.4 of 4πDρ, within 2) and k_off = 0.1: mean C from 20 to 120 s over 3 seeds of
    100 + 100 in a box of 16.5³ against the exact mean of the master equation (40.1). Its standard error is
    about 0.7 (a relaxation time of 4 s); the tolerance 2.5 (6 %). Without the split's conversion (μ = k_off)
    the equilibrium constant would be λ V_ρ / k_off, 1.9 times larger: 51 C."""
    from benchmarks import doi_kinetics as b

    n, k, k_off, side = 100, 5.0, 0.1, 16.5
    exact = b.cme_mean(n, k, k_off, side ** 3)
    got = [b.equilibrium_mean(b.reversible_text(n, k, k_off, side, 0.25, 0.3, 2.0, seed, 0.05), 20.0, 120.0)
           for seed in (1, 2, 3)]
    assert np.mean(got) == pytest.approx(exact, abs=2.5), (got, exact)


def test_a_new_k_during_a_run_is_a_new_lambda_and_mu():
    from lqa.engines.spheres import SpheresEngine

    e = SpheresEngine(load_text(WORLD3 + TYPES3 + "place 10 A random\nplace 10 B random\n"
                                "bind: A + B -> C @ 2 mass-action within 1.5\nunbind: C -> A + B @ 0.1 mass-action\n"))
    e.set_value("bind.rate", 3.0)
    lam = doi.doi_lambda(3.0, 1.0, 1.5)
    assert e._mass_action[0].rate == pytest.approx(lam) and float(e._r_rate[0]) == pytest.approx(lam)
    assert e._mass_action[1].rate == pytest.approx(doi.split_rate(0.1, lam, 3.0, 1.5))
