"""The engine: each rule kind, conservation, determinism, and analytic rates and temperature.

Statistical tests use fixed seeds and tolerances of five standard deviations
or more of the estimate, so a correct engine fails far less than once in a
million runs even with other seeds.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from lqa import load_text
from lqa.engines.liquid import LiquidEngine as Simulation, kick_scale


def sim_of(text: str, **kw) -> Simulation:
    return Simulation(load_text(text), **kw)


@pytest.mark.parametrize("dt", [1 / 60, 1.0])
def test_decay_follows_exponential_law_at_any_dt(dt):
    n, k = 4000, 0.5
    sim = sim_of(f"world {{ size 200 x 200; brownian 0 }}\ntype A {{ shape circle 0.3 }}\ntype B {{ shape circle 0.3 }}\n"
                 f"place {n} A random\nA -> B @ {k}\n", seed=7, dt=dt)
    for t in (1.0, 2.0, 4.0):
        sim.run_until(t)
        p = math.exp(-k * t)
        sigma = math.sqrt(n * p * (1 - p))
        assert abs(sim.counts()["A"] - n * p) < 5 * sigma, (t, sim.counts())
        assert sim.counts()["A"] + sim.counts()["B"] == n


def test_competing_spontaneous_rules_split_by_rate():
    n = 3000
    sim = sim_of(f"world {{ size 200 x 200; brownian 0 }}\ntype A {{ shape circle 0.3 }}\ntype B {{ shape circle 0.3 }}\n"
                 f"type C {{ shape circle 0.3 }}\nplace {n} A random\nA -> B @ 0.3\nA -> C @ 0.1\n", seed=2, dt=0.1)
    sim.run_until(20.0)
    b, c = sim.counts()["B"], sim.counts()["C"]
    assert b + c > 0.99 * n
    frac = b / (b + c)
    assert abs(frac - 0.75) < 5 * math.sqrt(0.75 * 0.25 / (b + c))


@pytest.mark.parametrize("dt", [1 / 10, 1 / 60])
def test_dilute_brownian_gas_reaches_analytic_temperature(dt):
    delta, d, m = 4.0, 0.1, 2.0
    gamma = -math.log(d)
    sim = sim_of(f"world {{ size 200 x 200; brownian {delta}; damping {d} }}\n"
                 f"type A {{ shape circle 0.2; mass {m}; elasticity 1 }}\nplace 400 A random\n", seed=3, dt=dt)
    kes = []
    for i in range(1, 121):
        sim.run_until(i * 0.5)
        kes.append(sim.observe()["ke"])
    expected = delta**2 / (2 * gamma * m)
    assert abs(np.mean(kes) / expected - 1) < 0.03, (np.mean(kes), expected)


def test_kick_scale_is_exact_ou_step():
    # v' = a v + s xi, so var = a^2 var + s^2 at stationarity, with a = exp(-gamma dt).
    delta, m, gamma, dt = 3.0, 2.0, 0.7, 0.1
    s = kick_scale(delta, m, gamma, dt)
    a2 = math.exp(-2 * gamma * dt)
    assert math.isclose(s**2 / (1 - a2), delta**2 / (2 * gamma * m**2))


BIMOLECULAR = """
world {{ size 30 x 30; brownian 3; damping 0.5 }}
type A {{ shape circle 0.5; mass 1 }}
type B {{ shape circle 0.5; mass 2 }}
type C {{ shape circle 0.6; mass 3 }}
place 150 A random
place 150 B random
A + B -> C {rate}
"""


@pytest.mark.parametrize("rate", ["", "@ 5"])
def test_bimolecular_keeps_a_equal_b_and_conserves(rate):
    sim = sim_of(BIMOLECULAR.format(rate=rate), seed=4)
    mass0 = sim.total_mass()
    fired = 0
    for i in range(1, 21):
        sim.run_until(i * 0.5)
        c = sim.counts()
        assert c["A"] == c["B"] and c["A"] + c["C"] == 150
        fired = c["C"]
    assert fired > 10
    assert math.isclose(sim.total_mass(), mass0)


def test_momentum_is_carried_into_products():
    sim = sim_of("world { size 30 x 30; brownian 0; damping 1 }\ntype A { mass 1 }\ntype B { mass 3 }\n"
                 "type C { mass 4 }\nplace 1 A at (-3, 0)\nplace 1 B at (3, 0)\nA + B -> C\n")
    a, b = sim.particles
    a.body.velocity = (6.0, 1.0)
    b.body.velocity = (-1.0, 1.0)
    p0 = np.array([1 * 6.0 + 3 * -1.0, 1 * 1.0 + 3 * 1.0])
    sim.run_until(2.0)
    (c,) = sim.particles
    assert sim.types[c.kind].name == "C"
    assert np.allclose(np.array(tuple(c.body.velocity)) * 4, p0, atol=1e-6)


def test_composition_needs_one_catalyst_touching_two_substrates_at_once():
    text = ("world { size 20 x 20; brownian 0; damping 1 }\n"
            "type K { shape circle 1; mass 3 }\ntype S { shape circle 0.5; mass 1 }\ntype L { shape circle 0.6; mass 2 }\n"
            "place 1 K at (0, 0)\nplace 1 S at (3, 0)\nplace 1 S at (-3, 0)\nK + 2S -> K + L\n")
    one = sim_of(text)
    k, s1, s2 = one.particles
    s1.body.velocity = (-2.0, 0)  # only one S reaches the catalyst: nothing happens
    one.run_until(3.0)
    assert one.counts() == {"K": 1, "S": 2, "L": 0, "bonds": 0}
    both = sim_of(text)
    k, s1, s2 = both.particles
    s1.body.velocity, s2.body.velocity = (-2.0, 0), (2.0, 0)
    both.run_until(3.0)
    assert both.counts() == {"K": 1, "S": 0, "L": 1, "bonds": 0}
    # The L is one of the S bodies converted in place.
    assert {p.uid for p in both.particles} <= {k.uid, s1.uid, s2.uid}


POLYMER = """
world {{ size 20 x 20; brownian 4; damping 0.3 }}
type M {{ shape circle 0.6; mass 2; valence {valence}; bond {bond} }}
type W {{ shape circle 0.6; mass 2 }}
place 150 M random
M^n + M -> M^(n+1) where ring >= {ring}
M -> W @ 0.05
W -> M @ 0.2
"""


def _graph_checks(sim: Simulation, valence: int, ring: int) -> None:
    from lqa.chem.observe import ring_cycles

    for p in sim.particles:
        assert len(p.bonds) <= valence
        assert all(q.alive and p in q.bonds for q in p.bonds)
        if sim.types[p.kind].name == "W":
            assert not p.bonds  # a decayed body took its bonds with it
    bonded, edges = sim._bonded_graph()
    assert len(edges) == sim.n_bonds == len(sim.space.constraints)
    for cycle in ring_cycles(edges):
        assert len(cycle) >= ring


@pytest.mark.parametrize("valence, bond, ring", [(2, "spring 4 0.5", 4), (3, "pin", 5), (2, "slide 1 1.4", 3)])
def test_chains_respect_valence_and_ring_guard(valence, bond, ring):
    sim = sim_of(POLYMER.format(valence=valence, bond=bond, ring=ring), seed=5)
    for i in range(1, 11):
        sim.run_until(i * 1.0)
        _graph_checks(sim, valence, ring)
    assert sim.n_bonds > 20


TRIANGLE = """world {{ size 10 x 10; brownian 0; damping 1 }}
type M {{ shape circle 0.6; mass 2; valence 2; bond pin }}
place 1 M at (0, 0)
place 1 M at (1.15, 0)
place 1 M at (0.575, 0.996)
M^n + M -> M^(n+1){guard}
"""


@pytest.mark.parametrize("guard, bonds, rings", [("", 3, [3]), (" where ring >= 4", 2, []), (" where ring >= 3", 3, [3])])
def test_three_touching_bodies_close_a_triangle_only_when_the_guard_allows(guard, bonds, rings):
    # Three bodies placed touching each other, nothing moving: the bonding rule joins every touching
    # pair it may. Without a guard (or 'ring >= 3') the third bond closes a ring of 3; 'ring >= 4' refuses it.
    from lqa.chem.observe import ring_cycles

    sim = sim_of(TRIANGLE.format(guard=guard), seed=1)
    sim.run_until(1.0)
    _, edges = sim._bonded_graph()
    assert sim.n_bonds == bonds
    assert sorted(len(c) for c in ring_cycles(edges)) == rings
    assert sim.observe()["rings"] == len(rings)
    _graph_checks(sim, 2, 3)


def test_ring_cycles_of_a_hand_built_bond_graph():
    # A triangle 0-1-2, a square 3-4-5-6 sharing body 2 through a tail 2-3, a pentagon sharing an edge
    # with the square (6-7-8-9-5), a duplicate bond and a loose chain: cycle rank E - V + C = 3.
    from lqa.chem.observe import ring_cycles

    edges = np.array([[0, 1], [1, 2], [2, 0], [2, 3], [3, 4], [4, 5], [5, 6], [6, 3], [6, 7], [7, 8], [8, 9],
                      [9, 5], [1, 0], [10, 11], [11, 12]])
    cycles = ring_cycles(edges)
    assert len(cycles) == 3
    unique = {frozenset(map(frozenset, zip(c, c[1:] + c[:1]))) for c in cycles}
    bonds = {frozenset(e) for e in edges.tolist()}
    for c in cycles:  # each is a closed walk over real bonds, visiting a body once
        assert len(set(c)) == len(c) and all(frozenset(p) in bonds for p in zip(c, c[1:] + c[:1]))
    assert len(unique) == 3 and sorted(len(c) for c in cycles)[0] == 3
    assert {0, 1, 2} in [set(c) for c in cycles]


def test_sensor_widens_the_neighbourhood_without_colliding():
    text = ("world { size 30 x 30; brownian 0; damping 1 }\n"
            "type E { shape circle 0.5; mass 1; sensor {r} }\ntype S { shape circle 0.3; mass 1 }\ntype P { shape circle 0.3; mass 1 }\n"
            "place 1 E at (0, 0)\nplace 1 S at (2.5, 0)\nE + S -> E + P\n")
    far = sim_of(text.replace("{r}", "1"))
    near = sim_of(text.replace("{r}", "3"))
    for sim in (far, near):
        sim.run_until(0.5)
    assert far.counts()["P"] == 0
    assert near.counts()["P"] == 1
    # The sensor does not push: the product keeps its place.
    (p,) = [q for q in near.particles if near.types[q.kind].name == "P"]
    assert abs(p.body.position.x - 2.5) < 1e-6


def test_tether_pulls_a_body_back_to_where_it_was_placed():
    sim = sim_of("world { size 30 x 30; brownian 20; damping 0.5 }\ntype K { shape circle 0.5; mass 1; tether 50 }\n"
                 "type F { shape circle 0.5; mass 1 }\nplace 1 K at (3, 4)\nplace 1 F at (-3, -4)\n", seed=1)
    dist_k, dist_f = [], []
    for i in range(1, 41):
        sim.run_until(i * 0.25)
        k, f = sim.particles
        dist_k.append((k.body.position - (3, 4)).length)
        dist_f.append((f.body.position - (-3, -4)).length)
    # Equipartition: <|x|^2> = 2 kT / F with kT = delta^2 / (2 gamma m): about 2.9 here.
    assert np.sqrt(np.mean(np.square(dist_k))) < 3.5
    assert max(dist_f) > 3.5


def test_same_seed_same_run_other_seed_other_run():
    text = open(__import__("tests.conftest", fromlist=["MODELS"]).MODELS / "varela.lqa").read()

    def counts(seed):
        sim = sim_of(text, seed=seed)
        rows = []
        for i in range(1, 9):
            sim.run_until(i * 1.0)
            rows.append((tuple(sim.counts().values()), round(sim.observe()["ke"], 9)))
        return rows

    assert counts(1) == counts(1)
    assert counts(1) != counts(2)


def test_products_are_placed_without_overlap():
    sim = sim_of("world { size 40 x 40; brownian 0; damping 0.5 }\ntype L { shape square 1.8; mass 10 }\n"
                 "type S { shape circle 0.5; mass 5 }\nplace 30 L random\nL -> 2S @ 5\n", seed=1)
    sim.run_until(3.0)
    assert sim.counts()["S"] == 60
    pos = np.array([tuple(p.body.position) for p in sim.particles])
    d = np.sqrt(((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)) + np.eye(len(pos)) * 99
    assert d.min() > 0.9  # two unit discs that do not overlap (within the solver's slop)


def test_adaptive_substeps_keep_a_hot_coarse_run_inside_the_walls():
    text = ("world { size 10 x 10; brownian 100; damping 0.5; dt 0.1 }\ntype A { shape circle 0.2; mass 1 }\n"
            "place 50 A random\n")
    sim = sim_of(text, seed=1, max_move=0.5)
    for i in range(1, 21):
        sim.run_until(i * 0.5)
        sim.observe()
    assert sim.substeps_taken > 0
    assert sim.invariants.escaped == 0 and sim.invariants.nonfinite == 0
    # Without sub-steps the same scene tunnels through the walls: the test can fail.
    bare = sim_of(text, seed=1)
    for i in range(1, 21):
        bare.run_until(i * 0.5)
        bare.observe()
    assert bare.invariants.escaped > 0


def test_passes_lets_one_type_move_through_another():
    text = ("world { size 30 x 30; brownian 0; damping 1 }\n"
            "type S { shape circle 0.5; mass 1 {passes} }\ntype L { shape square 1.8; mass 2 }\n"
            "place 1 L at (0, 0)\nplace 1 S at (-4, 0)\n")
    for passes, through in (("", False), ("; passes L", True)):
        sim = sim_of(text.replace("{passes}", passes))
        l, s = sim.particles
        s.body.velocity = (4.0, 0.0)
        sim.run_until(2.5)
        assert (s.body.position.x > 1.5) is through, (passes, s.body.position)


ANGLE = """
world {{ size 30 x 30; brownian 0; damping 1 }}
type L {{ shape circle 0.5; mass 1; valence 2; bond pin }}
place 1 L at (0, 0)
place 1 L at (0.95, 0)
place 1 L at ({x}, {y})
L^n + L -> L^(n+1) where angle >= 90
"""


def test_angle_guard_forbids_sharp_bond_angles():
    straight = sim_of(ANGLE.format(x=1.9, y=0))  # 180 degrees at the middle body: allowed
    straight.run_until(0.2)
    assert straight.n_bonds == 2
    sharp = sim_of(ANGLE.format(x=0.475, y=0.82))  # an equilateral corner, 60 degrees: refused
    sharp.run_until(0.5)
    assert sharp.n_bonds == 1


def test_a_hub_touching_many_partners_keeps_firing():
    # K starts touching four S (a sensor holds them in reach): two compositions, not one.
    sim = sim_of("world { size 20 x 20; brownian 0; damping 0.1 }\n"
                 "type K { shape circle 0.5; mass 3; sensor 2.5 }\ntype S { shape circle 0.4; mass 1 }\n"
                 "type L { shape circle 0.5; mass 2 }\nplace 1 K at (0, 0)\nplace 1 S at (1.5, 0)\n"
                 "place 1 S at (-1.5, 0)\nplace 1 S at (0, 1.5)\nplace 1 S at (0, -1.5)\nK + 2S -> K + L\n")
    sim.run_until(1.0)
    assert sim.counts()["L"] == 2 and sim.counts()["S"] == 0


def test_rated_contact_keeps_its_rate_when_another_contact_ends():
    # Two S held in a catalyst's reach give K + S -> K + S @ 1 two chances a second; a third S
    # flying through the reach and out again must not stop the clock.
    text = ("world { size 40 x 40; brownian 0; damping 1 }\n"
            "type K { shape circle 0.5; mass 1; sensor 2 }\ntype S { shape circle 0.3; mass 1 }\n"
            "place 1 K at (0, 0)\nplace 1 S at (1.5, 0)\nplace 1 S at (-1.5, 0)\nplace 1 S at (-10, 1.2)\n"
            "tick: K + S -> K + S @ 1\n")
    sim = sim_of(text, seed=11)
    sim.particles[3].body.velocity = (8.0, 0.0)
    sim.run_until(20.0)
    fired = int(sim.events[0])
    # Poisson with mean about 40 (plus the passer's brief share): 5 sigma is about 32.
    assert 15 < fired < 75, fired


@pytest.mark.parametrize("dt", [1 / 10, 1 / 240])
def test_bond_rest_length_is_the_contact_distance_at_any_dt(dt):
    sim = sim_of("world { size 40 x 40; brownian 0; damping 1 }\ntype M { shape circle 0.5; mass 1; valence 1 }\n"
                 "place 1 M at (-3, 0)\nplace 1 M at (3, 0)\nM^n + M -> M^(n+1)\n", dt=dt)
    a, b = sim.particles
    a.body.velocity, b.body.velocity = (6.0, 0.0), (-6.0, 0.0)
    sim.run_until(1.0)
    (spring,) = [c for c in sim.space.constraints]
    assert abs(spring.rest_length - 1.0) < 0.02


def test_contacts_that_begin_and_end_within_one_step_react_when_substepping():
    text = ("world { size 40 x 40; brownian 0; damping 1; dt 0.1 }\n"
            "type K { shape circle 0.5; mass 100 }\ntype S { shape circle 0.5; mass 1 }\ntype P { shape circle 0.5; mass 1 }\n"
            "place 1 K at (0, 0)\nplace 1 S at (-10, 0.9)\nK + S -> K + P\n")
    sim = sim_of(text, max_move=0.5)
    sim.particles[1].body.velocity = (100.0, 0.0)
    sim.run_until(0.5)
    assert sim.counts()["P"] == 1


def test_temperature_holds_when_some_steps_are_substepped():
    # A threshold near the typical speed: some steps split, others not. The kick of a whole
    # step must not inherit a sub-step's scale (it did once, heating the gas).
    delta, d, m = 4.0, 0.1, 2.0
    gamma = -math.log(d)
    sim = sim_of(f"world {{ size 200 x 200; brownian {delta}; damping {d} }}\n"
                 f"type A {{ shape circle 0.2; mass {m}; elasticity 1 }}\nplace 400 A random\n",
                 seed=3, dt=0.1, max_move=2.2)
    kes = []
    for i in range(1, 121):
        sim.run_until(i * 0.5)
        kes.append(sim.observe()["ke"])
    assert 0.2 * sim.steps < sim.substeps_taken < 0.8 * sim.steps  # about half the steps split in two
    expected = delta**2 / (2 * gamma * m)
    assert abs(np.mean(kes) / expected - 1) < 0.03, (np.mean(kes), expected, sim.substeps_taken)
