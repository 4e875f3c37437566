"""``world spheres``: gravity, tethers and pin and slide bonds (issue 16), against analytic values.

Each statistical test has a fixed seed and states its standard error; the tolerances are about four of
them (plus a stated bias where the method has one), so each gives the same answer on every machine.
kT = m γ D (the liquid's temperature), γ = −ln(damping), mobility μ = 1/(m γ).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lqa import load_text
from lqa.cli import main
from lqa.engines.spheres import TETHER_RELAX, SpheresEngine


def _by_uid(sim: SpheresEngine) -> np.ndarray:
    """Positions in the order of the bodies' uids (rows are reordered as the run goes)."""
    f = sim.frame()
    return f.positions[np.argsort(f.ids)]


def _shape(dims: int) -> str:
    return "circle" if dims == 2 else "sphere"


# ---- tethers --------------------------------------------------------------------------------------
@pytest.mark.parametrize("dims,dynamics", [(2, "brownian"), (3, "brownian"), (2, "langevin"), (3, "langevin")])
def test_a_tethered_body_has_variance_kT_over_F_per_axis(dims, dynamics):
    """``tether 10``: a zero-length spring to where the body was placed, so each coordinate is an
    Ornstein–Uhlenbeck process of stationary variance kT/F. Bodies far apart (anchors at least 3 apart,
    10 standard deviations of the position past touching), so they never meet.

    Brownian (Euler–Maruyama, a = μFh ≤ TETHER_RELAX): the discrete chain's variance is
    kT/F / (1 − a/2) (1.8 % above kT/F here); tested against that within 4 standard errors and against
    kT/F within the stated bias 2.6 % plus 4 standard errors. Langevin (BAOAB, exact for a harmonic
    potential's positions): kT/F within 4 standard errors. The standard error is the spread of the
    bodies' own variances (independent bodies) over √bodies: 0.6–0.9 % here (asserted below 1.2 %)."""
    damping = 0.5 if dynamics == "brownian" else 0.01
    kT = 0.5 * math.log(2)  # the same temperature in both: D = kT/γ (m = 1)
    D = kT / -math.log(damping)
    bodies = 20 if dynamics == "brownian" else 40
    size = "size 600 x 600" if dims == 2 else "dims 3; size 60 x 60 x 60"
    m = load_text(f"world spheres {{ {size}; dynamics {dynamics}; damping {damping}; dt 0.1; seed 3 }}\n"
                  f"type A {{ shape {_shape(dims)} 0.5; diffusion {D:.12g}; tether 10 }}\nplace {bodies} A random\n")
    with SpheresEngine(m) as sim:
        anchors = _by_uid(sim)
        apart = np.linalg.norm(anchors[:, None] - anchors[None, :], axis=2) + 1e9 * np.eye(bodies)
        assert apart.min() > 3
        for _ in range(20):
            sim.step()
        xs = []
        for _ in range(1000 if dynamics == "brownian" else 2000):
            sim.step()
            xs.append(_by_uid(sim) - anchors)
        a = float(sim._mobility[0]) * 10 * sim.dt_sub
    ratio = (np.array(xs) ** 2).mean(axis=(0, 2)) / (kT / 10)  # each body's variance over kT/F
    r, se = ratio.mean(), ratio.std(ddof=1) / math.sqrt(bodies)
    print(f"tether {dims}D {dynamics}: variance / (kT/F) = {r:.4f} ± {se:.4f}"
          + (f" (Euler–Maruyama's 1/(1 − a/2) = {1 / (1 - a / 2):.4f})" if dynamics == "brownian" else ""))
    assert se < 0.012, se
    if dynamics == "brownian":
        assert a <= TETHER_RELAX
        assert abs(r * (1 - a / 2) - 1) < 4 * se, (r, 1 / (1 - a / 2), se)
        assert abs(r - 1) < 0.026 + 4 * se
    else:
        assert abs(r - 1) < 4 * se, (r, se)


def test_a_tether_follows_its_body_through_reordering_and_conversion():
    """The anchors move with their rows: 2400 tethered bodies (rows reordered by cell every 50 steps,
    from 2000 bodies) keep their own anchors, and a body that becomes a tethered type is anchored where it
    is when it changes (the compiled chemistry's react()), as is one made by the rule layer."""
    text = ("world spheres { size 120 x 120; boundary periodic; seed 2 }\n"
            "type A { shape circle 0.5; diffusion 0.05; tether 5 }\ntype B { shape circle 0.5; diffusion 0.05; tether 5 }\n"
            "place 2400 A random\nA -> B @ 0.05\n")
    for compiled in (None, False):
        with SpheresEngine(load_text(text), compiled=compiled) as sim:
            assert sim._fast == (compiled is None)
            n = sim._n
            start = dict(zip(sim._uid[:n].tolist(), map(tuple, sim._pos[:n].tolist())))
            for step in range(120):
                before = dict(zip(sim._uid[:sim._n].tolist(), sim._kind[:sim._n].tolist()))
                sim.step()
                n = sim._n
                for u, k, x, anchor in zip(sim._uid[:n].tolist(), sim._kind[:n].tolist(), sim._pos[:n], sim._anchor[:n]):
                    if k == 1 and before[u] == 0:  # converted this step: anchored where it is now
                        assert np.array_equal(anchor, x)
                    elif k == 0:
                        assert tuple(anchor.tolist()) == start[u]
            assert sim.steps >= 100 and sim.count_by_kind[1] > 100


# ---- gravity --------------------------------------------------------------------------------------
@pytest.mark.parametrize("dims,dynamics", [(2, "brownian"), (3, "brownian"), (2, "langevin"), (3, "langevin")])
def test_density_under_gravity_falls_off_with_scale_kT_over_mg(dims, dynamics):
    """Gravity against the floor: the barometric density ∝ exp(−m g z / kT), so a centre's mean height
    above the lowest it can be (a radius over the floor) is kT/(m g) = λ = 1 (the box, 15 high, is 15 λ:
    the cut-off changes the mean by e^(−15)), and a share e^(−2) of the time it is above 2λ.

    80 bodies, dilute (2D: 80 in 8000 across, a density at the floor of 0.01 per unit area, B₂ρ = 1.6 %;
    3D: 300 x 300 across, 0.0009 per unit volume), so the gas is ideal to about 1 %. The standard error
    is the spread of the bodies' mean heights over √80: 1.1–1.4 % (asserted below 1.6 %)."""
    damping = 0.5 if dynamics == "brownian" else 0.05
    D, lam = 2.0, 1.0
    g = -math.log(damping) * D / lam  # kT/(m g) = γ D / g = λ
    world = (f"size 8000 x 15; gravity 0 {-g:.12g}" if dims == 2 else f"dims 3; size 300 x 300 x 15; gravity 0 0 {-g:.12g}")
    m = load_text(f"world spheres {{ {world}; dynamics {dynamics}; damping {damping}; dt 0.5; seed 4 }}\n"
                  f"type A {{ shape {_shape(dims)} 0.5; diffusion {D} }}\nplace 80 A random\n")
    h = []
    with SpheresEngine(m) as sim:
        for _ in range(40):
            sim.step()
        for _ in range(400):
            sim.step()
            h.append(sim.frame().positions[:, dims - 1] + 7.0)
        assert sim.invariants.escaped == 0
    h = np.array(h) / lam
    assert h.min() >= -1e-9
    se = h.mean(axis=0).std(ddof=1) / math.sqrt(h.shape[1])
    print(f"gravity {dims}D {dynamics}: mean height / λ = {h.mean():.4f} ± {se:.4f}, "
          f"share above 2λ / e^-2 = {(h > 2).mean() / math.exp(-2):.3f}")
    assert se < 0.016, se
    assert abs(h.mean() - 1) < 4 * se, (h.mean(), se)
    assert abs((h > 2).mean() / math.exp(-2) - 1) < 0.1  # the tail (its standard error is about 2.5 %)


@pytest.mark.parametrize("dims,dynamics", [(2, "brownian"), (3, "brownian"), (3, "langevin")])
def test_bodies_fall_at_g_over_gamma(dims, dynamics):
    """In a periodic box nothing holds bodies up: the mean displacement along g is (g/γ) t in Brownian
    dynamics, and (g/γ)(t − (1 − e^(−γt))/γ) in Langevin from thermal velocities. The pair forces sum to
    zero, so crowding does not change the mean; its standard error is √(2 D t / N) (Brownian;
    2D[t − (1 − e^(−γt))/γ]/N in Langevin): 1.4 % of the drift here; 4 of them."""
    g, t, n = 0.5, 20.0, 200
    gamma = math.log(2)
    vec = ("0 " * (dims - 1) + f"{-g}").strip()
    size = "size 40 x 40" if dims == 2 else "dims 3; size 16 x 16 x 16"
    m = load_text(f"world spheres {{ {size}; boundary periodic; dynamics {dynamics}; gravity {vec}; dt 0.05; seed 8 }}\n"
                  f"type A {{ shape {_shape(dims)} 0.5; diffusion 0.1 }}\nplace {n} A random\n")
    with SpheresEngine(m) as sim:
        uids, x0 = sim.unwrapped()
        x0 = x0[np.argsort(uids)]
        for _ in range(round(t / 0.05)):
            sim.step()
        uids, x1 = sim.unwrapped()
        x1 = x1[np.argsort(uids)]
    fall = -(x1 - x0)[:, dims - 1].mean()
    span = t if dynamics == "brownian" else t - (1 - math.exp(-gamma * t)) / gamma
    expected = g / gamma * span
    se = math.sqrt(2 * 0.1 * span / n)
    print(f"fall {dims}D {dynamics}: {fall:.4f} against {expected:.4f} ± {se:.4f}")
    assert abs(fall - expected) < 4 * se, (fall, expected, se)
    across = (x1 - x0)[:, 0].mean()  # no drift across g
    assert abs(across) < 4 * se


# ---- pin and slide bonds ----------------------------------------------------------------------------
def _chains(dims: int, dynamics: str, bond: str, seed: int = 5) -> str:
    size = "size 24 x 24" if dims == 2 else "dims 3; size 12 x 12 x 12"
    return (f"world spheres {{ {size}; boundary periodic; dynamics {dynamics}; dt 0.05; seed {seed} }}\n"
            f"type M {{ shape {_shape(dims)} 0.5; valence 2; {bond}; diffusion 0.2 }}\n"
            "place 120 M random\nchain: M^n + M -> M^(n+1) where ring >= 5\n")


def _bond_lengths(sim: SpheresEngine) -> dict[tuple[int, int], float]:
    """Every bond's length now (minimum image), by the two bodies' uids."""
    f = sim.frame()
    out = {}
    for i, j in f.bonds.tolist():
        d = f.positions[i] - f.positions[j]
        d -= sim.box * np.rint(d / sim.box)
        out[tuple(sorted((int(f.ids[i]), int(f.ids[j]))))] = float(np.linalg.norm(d))
    return out


@pytest.mark.parametrize("dims,dynamics", [(2, "brownian"), (3, "brownian"), (2, "langevin"), (3, "langevin")])
def test_pin_bonds_keep_the_length_they_formed_with(dims, dynamics):
    """``bond pin``: each bond's length at every later step end equals its length at the step end it
    formed (the projection's tolerance is 1e-10 of the length; 1e-9 asserted), over 6 s of chains that
    form, jostle and close into rings (hundreds of sub-steps each)."""
    with SpheresEngine(load_text(_chains(dims, dynamics, "bond pin"))) as sim:
        formed: dict = {}
        worst = 0.0
        for _ in range(120):
            sim.step()
            for key, length in _bond_lengths(sim).items():
                r0 = formed.setdefault(key, length)
                worst = max(worst, abs(length / r0 - 1))
        lengths = np.array(list(formed.values()))
        assert len(formed) > 40 and sim.n_bonds > 30
        print(f"pin {dims}D {dynamics}: {len(formed)} bonds, largest |length / formed − 1| {worst:.2e}, "
              f"most sweeps {sim.constraint_stat[1]:.0f}")
        assert worst < 1e-9, worst
        assert lengths.std() > 0.005  # the lengths are the ones they formed with, not one rest length
        assert sim.constraint_stat[0] <= 1e-10 and sim.invariants.escaped == 0
        assert sim.bond_stretch() < 1e-9


@pytest.mark.parametrize("dims,dynamics", [(2, "brownian"), (3, "brownian"), (2, "langevin")])
def test_slide_bonds_stay_within_min_and_max(dims, dynamics):
    """``bond slide 1.2 1.6`` of bodies that touch at 1.0: the bonds form at contact (below MIN), their
    ends are moved out to MIN as they form, and they are held within [1.2, 1.6] at every step end (to
    1e-9), and move within it (not a pin: a spread of lengths, some at each bound)."""
    with SpheresEngine(load_text(_chains(dims, dynamics, "bond slide 1.2 1.6"))) as sim:
        seen = []
        for _ in range(120):
            sim.step()
            seen += list(_bond_lengths(sim).values())
        seen = np.array(seen)
        print(f"slide {dims}D {dynamics}: {seen.size} lengths in [{seen.min():.12f}, {seen.max():.12f}]")
        assert seen.size > 1000
        assert seen.min() >= 1.2 * (1 - 1e-9) and seen.max() <= 1.6 * (1 + 1e-9), (seen.min(), seen.max())
        assert (seen < 1.21).mean() > 0.02 and (seen > 1.59).mean() > 0.02 and ((seen > 1.3) & (seen < 1.5)).mean() > 0.1


def test_pins_keep_the_pairs_weighted_centre():
    """A pin moves its two ends along the bond by amounts in proportion to their mobilities, so the
    pair's centre weighted by 1/μ (the friction) is what the free motion made it: with one body 4 times
    as heavy, one projection moves the light one 4 times as far."""
    from lqa.engines import spheres_bonds as B

    pos = np.array([[0.0, 0.0], [1.3, 0.0]])
    old = np.array([[-1.0, 0.0]])
    mob = np.array([1.0, 0.25])
    before = pos.copy()
    B.constrain_positions(pos, np.zeros_like(pos), np.zeros((2, 2), dtype=np.int64), np.array([0, 1]),
                          np.array([0.5, 0.5]), np.array([0]), np.array([1]), np.array([1.0]), np.array([1.0]), old,
                          mob, np.ones(2) * 10, False, False, 0.01, np.zeros(2))
    assert np.linalg.norm(pos[0] - pos[1]) == pytest.approx(1.0, abs=1e-12)
    moved = pos - before
    assert moved[0, 0] == pytest.approx(4 * -moved[1, 0]) and moved[0, 0] > 0
    weighted = (before / mob[:, None]).sum(axis=0)
    assert np.allclose((pos / mob[:, None]).sum(axis=0), weighted, atol=1e-12)


# ---- the shipped models, threads, refusals -------------------------------------------------------------
def test_fields_and_constraints_are_byte_identical_for_any_thread_count(tmp_path):
    """Gravity, tethers and pin bonds above PARALLEL_FROM bodies (so the kernels run on two threads): the
    fields are each row's own sum and the projection runs on one thread in bond order, so counts.csv and
    every position are the same to the bit for 1 and 2 threads."""
    from lqa.engines.spheres import PARALLEL_FROM

    n = PARALLEL_FROM + 200
    side = math.sqrt(n * math.pi * 0.25 / 0.25)
    text = (f"world spheres {{ size {side:.4f} x {side:.4f}; boundary walls; gravity 0 -0.05; seed 6 }}\n"
            "type M { shape circle 0.5; valence 2; bond pin; diffusion 0.05 }\n"
            "type S { shape circle 0.5; valence 2; bond slide 1 1.4; diffusion 0.05 }\n"
            "type T { shape circle 0.5; diffusion 0.05; tether 4 }\n"
            f"place {n // 3} M random\nplace {n // 3} S random\nplace {n - 2 * (n // 3)} T random\n"
            "chain: M^n + M -> M^(n+1) where ring >= 5\nslide: S + S -> S.S\nwear: T -> M @ 0.2\n")
    p = tmp_path / "m.lqa"
    p.write_text(text)
    for threads in ("1", "2"):
        assert main(["run", str(p), "--time", "0.25", "--threads", threads, "--out", str(tmp_path / threads)]) == 0
    one, two = ((tmp_path / t / "counts.csv").read_bytes() for t in ("1", "2"))
    assert one == two
    m = load_text(text)
    with SpheresEngine(m, threads=1) as a, SpheresEngine(m, threads=2) as b:
        for _ in range(12):
            a.step()
            b.step()
        assert a.n_bonds > 50 and a.counts() == b.counts() and np.array_equal(a.events, b.events)
        ua, xa = a.unwrapped()
        ub, xb = b.unwrapped()
        assert np.array_equal(ua, ub) and np.array_equal(xa, xb)


@pytest.mark.parametrize("text,where,says", [
    ("world spheres { dims 3; size 9 x 9 x 9; gravity 0 -1 }\ntype A { shape sphere 0.5 }\n", ":1:41:",
     "three components"),
    ("world spheres { gravity 0 -1 -2 }\ntype A\n", ":1:17:", "3D world's"),
    ("world { gravity 0 -1 -2 }\ntype A\n", ":1:9:", "3D world's"),
    ("world spheres { }\ntype A { friction 0.3 }\n", ":2:10:", "belongs to the liquid engine"),
    # an obstacle's elasticity or friction is refused at the option, not at the statement's start
    ("world spheres { }\ntype A\nobstacle circle 1 at (0, 0) (3, 0) elasticity 0.3\n", ":3:36:",
     "soft surfaces without friction or elasticity"),
    ("world spheres { }\ntype A\nwall (0, 0) (4, 0) friction 0.1\n", ":3:20:", "without friction"),
])
def test_what_the_fields_refuse(tmp_path, capsys, text, where, says):
    p = tmp_path / "m.lqa"
    p.write_text(text)
    assert main(["check", str(p)]) == 1
    err = capsys.readouterr().err
    assert where in err and says in err, err


def test_gravity_in_3d_is_three_components():
    m = load_text("world spheres { dims 3; size 9 x 9 x 9; gravity 1 2 -3 }\ntype A { shape sphere 0.5; mass 2 }\n")
    with SpheresEngine(m) as sim:
        assert sim._gforce.tolist() == [[2.0, 4.0, -6.0]]


def test_a_settled_column_keeps_its_foot_apart():
    """The chosen repulsion under gravity (spheres.pair_stiffness): a pile 10 bodies deep in a box 1.5
    wide (one column: two side by side need 2) settles with its lowest pairs overlapping less than σ/20 (K ≥ 20 n m g / σ, n = H/σ = 30 the
    tallest column the box holds, so a pile of 10 overlaps about 10/(20·30) σ at its foot). With the
    thermal choice alone (K = 200 kT/σ², kT = 0.0007 here) the same pile would overlap by more than σ:
    the weight above the foot, 9 m g = 90, over K = 0.14 per unit of overlap."""
    m = load_text("world spheres { size 1.5 x 30; gravity 0 -10; damping 0.5; dt 0.05; seed 2 }\n"
                  "type A { shape circle 0.5; diffusion 0.001 }\n"
                  + "".join(f"place 1 A at (0, {-14 + 1.5 * k})\n" for k in range(10)))
    with SpheresEngine(m) as sim:
        assert sim.stiffness[0, 0] == pytest.approx(20 * 30 * 10.0)
        for _ in range(200):
            sim.step()
        pos = sim.frame().positions
    pos = pos[np.argsort(pos[:, 1])]
    y, gaps = pos[:, 1], np.linalg.norm(np.diff(pos, axis=0), axis=1)  # (the pile may zigzag: distances)
    assert y[0] < -14.4  # it has settled on the floor (a centre a radius above -15)
    assert gaps.min() > 1 - 1 / 20, gaps
