"""Bonds as part of the chemistry: the bond notation (A.B), rules that make and break bonds,
guards on bond counts and chain lengths, chain-member reactants, and bond angle stiffness.

Statistical checks use fixed seeds; their tolerances are stated where they are made.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lqa.chem import bonds as bondgraph
from lqa import load_text
from lqa.chem.compile import GraphPlan, compile_rules
from lqa.engines.liquid import LiquidEngine
from lqa.runtime.runner import RunOptions, run
from lqa.lang.source import ModelErrors

BIND = """world { size 20 x 20; brownian 2; damping 0.5 }
type A { shape circle 0.5; mass 1; valence 1 }
type B { shape circle 0.5; mass 2; valence 2 }
place 80 A random
place 80 B random
bind:   A + B -> A.B            # on contact, if both have free valence
"""


def messages(text: str) -> list[str]:
    with pytest.raises(ModelErrors) as info:
        load_text(text, "m.lqa")
    return [f"{e.span.line}:{e.span.column}: {e.message}" for e in info.value.errors]


def bonded_kinds(sim) -> set[tuple[str, str]]:
    names = [t.name for t in sim.model.types]
    return {tuple(sorted((names[p.kind], names[q.kind]))) for p in sim.particles for q in p.bonds}


# ---- grammar --------------------------------------------------------------
def test_every_bond_form_parses_and_prints_as_written():
    m = load_text("""type A { valence 2 }\ntype B { valence 2 }\ntype C { valence 2 }\ntype D { valence 2 }
type M { valence 2 }\ntype F\ntype P
bind:   A + B -> A.B
unbind: A.B -> A + B @ 0.2
state:  A.B -> C.D
third:  A.B + C -> A + B.C
member: M^n + F -> M^n + P where n >= 3
count:  A + C -> A.C where bonds(A) < 2, chain(C) == 1
chain:  F + M -> P + M where chain(M) >= 3
""")
    texts = [r.text() for r in m.rules]
    assert texts == ["A + B -> A.B", "A.B -> A + B @ 0.2", "A.B -> C.D", "A.B + C -> A + B.C",
                     "M^n + F -> M^n + P where n >= 3", "A + C -> A.C where bonds(A) < 2 where chain(C) == 1",
                     "F + M -> P + M where chain(M) >= 3"]
    bind, unbind, state, third = m.rules[:4]
    assert [t.bond_next for t in bind.products] == [True, False]
    assert unbind.is_pair_rule and state.is_pair_rule and not third.is_pair_rule
    assert m.rules[5].guards[0].of == "A" and m.rules[5].guards[0].name == "bonds"
    assert "A" not in m.catalysts and "B" not in m.catalysts  # bodies that bond are not catalysts


def test_angle_stiffness_forms():
    m = load_text("type A { valence 2; angle stiffness 5 }\ntype B { valence 2; angle stiffness 5 rest 120 }\n"
                  "type C { valence 2; angle stiffness 2.5 min 90; bond spring 4 0.5 }\n")
    assert [(t.angle.mode, t.angle.stiffness, t.angle.degrees) for t in m.types] == [
        ("formed", 5, 0), ("rest", 5, 120), ("min", 2.5, 90)]


def test_plans_match_bodies_by_position_in_rules_that_write_bonds():
    m = load_text("type a3 { valence 2 }\ntype a6 { valence 2 }\ntype a2 { valence 2 }\ntype A { valence 2 }\n"
                  "type B { valence 2 }\ntype C { valence 2 }\n"
                  "a3 + a6 -> a2.a3\nA.B + C -> A + B.C\nA.B -> A + B @ 0.2\n")
    plan = compile_rules(m)
    hutton, steal, unbind = plan.graph
    assert hutton.transform.convert == ((0, 2), (1, 0)) and hutton.make == ((0, 1, 2),)
    assert steal.transform.keep == (0, 1, 2) and steal.breaks == ((0, 1),) and steal.make == ((1, 2, 4),)
    assert unbind.on_bond and unbind.breaks == ((0, 1),)
    assert plan.bonds == () and plan.contact == ()  # old plan kinds untouched
    assert (3, 5) in plan.watched_pairs  # A touches C


# ---- checks ---------------------------------------------------------------
@pytest.mark.parametrize("text, expected", [
    ("type A { valence 2 }\ntype B { valence 2 }\ntype C { valence 2 }\nA.B.C -> A + B + C @ 1\n",
     "4:5: a bonded complex joins two bodies (A.B); longer ones are not supported"),
    ("type A { valence 2 }\ntype B { valence 2 }\n2A.B -> A + A + B @ 1\n",
     "3:1: '2A' in a bonded pair: a count cannot be bonded"),
    ("type A { valence 1 }\ntype B\nA + B -> A.B\n",
     "3:12: the rule 'A + B -> A.B' bonds B, but type B has no valence"),
    ("type A { valence 1 }\ntype B { valence 1 }\ntype Q\nA + B -> A.B where bonds(Q) < 1\n",
     "4:26: 'bonds(Q)' names type Q, which is not a reactant of the rule 'A + B -> A.B where bonds(Q) < 1'"),
    ("type A { valence 1 }\ntype B { valence 1 }\nA + B -> A.B where chain >= 2.5\n",
     "3:20: 'chain' counts bodies or bonds: compare it with a whole number, not 2.5"),
    ("type L { valence 2 }\nL^n + L -> L^(n+1) where bonds(L) < 2\n",
     "2:26: the guard 'bonds(L)' is not supported on the bonding rule X^n + X -> X^(n+1)"),
    ("type A { valence 1 }\ntype B { valence 1 }\nA.B -> A + B @ 1 where chain >= 3\n",
     "3:24: the guard 'chain' is not supported on a bonded-pair rule (A.B -> ...)"),
    ("type A\ntype B\nA -> B @ 1 where bonds(A) == 0\n",
     "3:18: the guard 'bonds(A)' applies to contact rules, not to a spontaneous rule"),
    ("type M { valence 2 }\ntype F\ntype P\nM^n + F -> P + F\n",
     "4:1: a chain (X^n) may appear only in a bonding rule of the form X^n + X -> X^(n+1), or kept on both sides"),
    ("type M { valence 2 }\ntype F\ntype P\nM^(n+1) + F -> M^(n+1) + P\n",
     "4:1: 'M^(n + 1)' is not supported here"),
    ("type A { valence 1 }\ntype B { valence 1 }\nA + B -> A.B where size >= 2\n", "3:20: unknown guard 'size'"),
    ("type A { valence 1 }\ntype B { valence 1 }\nA + B -> A.B where bond(A) < 1\n", "3:20: unknown guard 'bond(A)'"),
    ("type A { valence 1; angle stiffness 5 }\n", "1:21: angle stiffness acts between two bonds of a body"),
    ("type A { valence 2; angle stiffness 0 }\n", "1:21: angle stiffness needs a positive stiffness K"),
    ("type A { valence 2; angle stiffness 1 min 190 }\n", "1:21: angle stiffness needs a positive stiffness K"),
    ("type A { mass 1; valence 1 }\ntype B { mass 2; valence 1 }\nA.B -> A + A @ 1\n",
     "3:1: the rule 'A.B -> A + A @ 1' does not conserve mass: the reactants weigh 3 but the products weigh 2"),
])
def test_misuse_gives_located_errors(text, expected):
    out = messages(text)
    assert any(line.startswith(expected) for line in out), out


def test_bonds_have_no_mass_and_cli_error_is_located(tmp_path):
    load_text("type A { mass 1; valence 1 }\ntype B { mass 2; valence 1 }\ntype C { mass 3 }\n"
              "A + B -> A.B\nA.B -> C @ 1\nC -> A.B @ 0.1\n".replace("C -> A.B @ 0.1\n", ""))
    with pytest.raises(ModelErrors) as info:
        load_text("type A { valence 1 }\ntype B\nA + B -> A.B\n", "m.lqa")
    text = str(info.value)
    assert "m.lqa:3:12: the rule 'A + B -> A.B' bonds B, but type B has no valence" in text
    assert "hint: give it one: 'type B { valence 1 }'" in text


# ---- engine: making and breaking -------------------------------------------
def test_bind_makes_bonds_between_types_within_each_types_valence():
    sim = LiquidEngine(load_text(BIND), seed=4)
    sim.run_until(8.0)
    assert bonded_kinds(sim) == {("A", "B")}
    for p in sim.particles:
        assert len(p.bonds) <= sim.model.types[p.kind].valence
    assert sim.n_bonds == sim.events[0] > 40  # every firing made one bond, none broke
    assert max(len(p.bonds) for p in sim.particles if p.kind == 1) == 2


def test_bond_count_guard_limits_bonds_below_valence():
    sim = LiquidEngine(load_text(BIND.replace("A.B            #", "A.B where bonds(B) < 1 #")), seed=4)
    sim.run_until(8.0)
    assert sim.n_bonds > 30
    assert max(len(p.bonds) for p in sim.particles if p.kind == 1) == 1


def test_mixed_bond_takes_the_first_types_joint():
    sim = LiquidEngine(load_text(BIND.replace("valence 1 }", "valence 1; bond pin }")), seed=4)
    sim.run_until(3.0)
    joints = {type(c).__name__ for p in sim.particles for c in p.bonds.values()}
    assert joints == {"PinJoint"}


def test_unbind_waiting_times_are_exponential():
    """Each bond's life, from the step it formed to the step it broke, is Exp(k) up to one step.

    With N lifetimes the sample mean has standard error (1/k)/sqrt(N); the test allows 4 of
    them (fixed seed, so it is deterministic; a correct engine passes 99.99 % of seeds).
    The Kolmogorov-Smirnov distance to Exp(k) must be below 1.63/sqrt(N), its 1 % level.
    """
    k = 0.5
    sim = LiquidEngine(load_text(BIND + f"unbind: A.B -> A + B @ {k}\n"), seed=11, dt=1 / 30)
    born: dict[int, float] = {}
    lives: list[float] = []
    for _ in range(int(30 / sim.dt)):
        sim.step()
        now = {id(c): c for p in sim.particles for c in p.bonds.values()}
        for key in list(born):
            if key not in now:
                lives.append(sim.t - born.pop(key))
        for key in now:
            born.setdefault(key, sim.t)
    n = len(lives)
    assert n > 400
    mean = float(np.mean(lives))
    assert abs(mean - 1 / k) < 4 * (1 / k) / math.sqrt(n) + sim.dt, (mean, n)
    x = np.sort(lives)
    ecdf = np.arange(1, n + 1) / n
    ks = float(np.max(np.abs(ecdf - (1 - np.exp(-k * x)))))
    assert ks < 1.63 / math.sqrt(n) + k * sim.dt, (ks, n)
    names = [r.name for r in sim.model.rules]
    events = dict(zip(names, sim.events.tolist()))
    assert events["unbind"] >= n and events["bind"] == events["unbind"] + sim.n_bonds


def test_run_json_counts_each_named_rule(tmp_path):
    m = load_text(BIND + "unbind: A.B -> A + B @ 0.2\n")
    summary = run(m, RunOptions(time=3, out=tmp_path, quiet=True))
    events = json.loads((tmp_path / "run.json").read_text())["events"]
    assert set(events) == {"bind", "unbind"} and events["bind"] > 0 and events["unbind"] > 0
    assert summary["counts"]["bonds"] == events["bind"] - events["unbind"]


HUTTON_LIKE = """world { size 20 x 20; brownian 2; damping 0.5 }
type a1 { mass 1; valence 2 }
type a2 { mass 1; valence 2 }
type b1 { mass 2; valence 2 }
type b5 { mass 2; valence 2 }
type C  { mass 3; valence 1 }
place 40 a1 random
place 40 b1 random
place 30 C random
bind:   a1 + b1 -> a1.b1
signal: a1.b1 -> a2.b5
steal:  b5.a2 + C -> b5 + a2.C
"""


def test_bonded_pair_changes_type_and_a_third_body_takes_a_partner():
    sim = LiquidEngine(load_text(HUTTON_LIKE), seed=3)
    mass0 = sim.total_mass()
    sim.run_until(10.0)
    ev = dict(zip([r.name for r in sim.model.rules], sim.events.tolist()))
    c = sim.counts()
    # 'signal' has no rate: every a1-b1 bond turns into a2-b5 at the end of the step it formed.
    assert ("a1", "b1") not in bonded_kinds(sim)
    assert ev["signal"] == ev["bind"] == c["a2"] == c["b5"] > 10
    assert ev["steal"] > 0 and ("C", "a2") in bonded_kinds(sim)
    assert c["a1"] + c["a2"] == 40 and c["b1"] + c["b5"] == 40 and c["C"] == 30
    # conversions keep the bonds the rule does not name: an a2 keeps its C after stealing.
    assert sim.n_bonds == sum(len(p.bonds) for p in sim.particles) // 2
    assert sim.total_mass() == mass0  # bonds have no mass: exact


def test_chain_member_reactant_and_chain_length_guard():
    text = """world { size 24 x 24; brownian 3; damping 0.5 }
type M { shape circle 0.5; mass 2; valence 2 }
type F { shape circle 0.4; mass 1 }
type P { shape circle 0.4; mass 1 }
place 60 M random
place 60 F random
grow:   M^n + M -> M^(n+1)
mark:   M^n + F -> M^n + P where n >= 3
"""
    seen: list[int] = []

    class Watched(LiquidEngine):
        def _apply_graph(self, gp: GraphPlan, bodies):
            seen.append(bondgraph.cluster_size(bodies[0]))
            super()._apply_graph(gp, bodies)

    sim = Watched(load_text(text), seed=2)
    sim.run_until(10.0)
    assert len(seen) == sim.events[1] == sim.counts()["P"] > 5
    assert min(seen) >= 3
    free = LiquidEngine(load_text(text.replace(" where n >= 3", "")), seed=2)
    free.run_until(10.0)
    assert free.counts()["P"] > sim.counts()["P"]  # without the guard, monomers and dimers mark too


# ---- bond angle stiffness ---------------------------------------------------
TRIMER = """world {{ size 12 x 12; brownian 1.5; damping 0.5 }}
type X {{ shape circle 0.5; mass 1; valence 2{angle} }}
type Y {{ shape circle 0.5; mass 1; valence 1 }}
place 1 X at (0, 0)
place 1 Y at (0.9, 0)
place 1 Y at (0, 0.9)
arm: X + Y -> X.Y
"""


def _angle_series(text: str) -> np.ndarray:
    sim = LiquidEngine(load_text(text), seed=5)
    out = []
    for i in range(1, 301):
        sim.run_until(i * 0.05)
        x = next(p for p in sim.particles if p.kind == 0)
        if len(x.bonds) == 2:
            a, b = (tuple(q.body.position) for q in x.bonds)
            from lqa.engines.angles import angle_between
            out.append(math.degrees(angle_between(a, tuple(x.body.position), b)))
    return np.array(out)


def test_angle_stiffness_holds_the_angle_the_bond_formed_at():
    stiff = _angle_series(TRIMER.format(angle="; angle stiffness 20"))
    loose = _angle_series(TRIMER.format(angle=""))
    assert len(stiff) > 250 and len(loose) > 250
    assert abs(np.median(stiff) - 90) < 10 and np.percentile(np.abs(stiff - 90), 95) < 20
    assert np.percentile(np.abs(loose - 90), 95) > 30  # free to swing: the spring is what holds it


def test_one_sided_angle_spring_keeps_the_angle_above_its_minimum():
    text = TRIMER.format(angle="; angle stiffness 20 min 150")
    series = _angle_series(text)
    assert np.median(series[len(series) // 2:]) > 140  # opened from 90 to 150 and more, then held


def test_angle_forces_sum_to_zero_and_push_towards_rest():
    from lqa.engines.angles import angle_forces

    rng = np.random.default_rng(0)
    xi, xj, xk = rng.normal(size=(3, 50, 2))
    v = np.zeros((50, 2))
    phi, fi, fj, fk = angle_forces(xi, xj, xk, v, v, v, np.full(50, np.pi / 2), np.ones(50), np.zeros(50),
                                   np.zeros(50, dtype=bool))
    assert np.allclose(fi + fj + fk, 0)
    cross = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # noqa: E731
    assert np.allclose(cross(xi, fi) + cross(xj, fj) + cross(xk, fk), 0)  # no torque about the origin
    # moving each end along its force opens the angle when below rest and closes it when above
    step = 1e-4
    from lqa.engines.angles import angle_between
    for n in range(50):
        after = angle_between(xi[n] + step * fi[n], xj[n] + step * fj[n], xk[n] + step * fk[n])
        assert abs(after - np.pi / 2) <= abs(phi[n] - np.pi / 2) + 1e-12


# ---- the bond_stretch message -----------------------------------------------
def test_bond_stretch_failure_names_the_bond_and_what_to_try(tmp_path):
    text = """world { size 20 x 20; boundary none; brownian 3; damping 0.5 }
type A { shape circle 0.3; mass 1; valence 1; bond spring 0.05 0.1 }
type B { shape circle 0.3; mass 1; valence 1 }
place 60 A random
place 60 B random
bind: A + B -> A.B
"""
    summary = run(load_text(text), RunOptions(time=20, out=tmp_path, quiet=True, max_move=0))
    assert summary["status"] == "unstable", summary["status"]
    err = summary["error"]
    assert err.startswith("invariant 'bond_stretch' failed at t = ")
    assert "the bond A #" in err and "B #" in err and "times its rest length" in err
    assert "the limit is 2 times (BROKEN_BOND)" in err and "try a stiffer spring" in err


def test_rated_bind_fusion_and_same_type_cut_conserve_mass_exactly():
    text = """world { size 20 x 20; brownian 2; damping 0.5 }
type A { shape circle 0.5; mass 1; valence 1; sensor 0.8 }
type B { shape circle 0.5; mass 2; valence 2 }
type C { shape circle 0.6; mass 3 }
type L { shape circle 0.5; mass 1; valence 2 }
place 80 A random
place 80 B random
place 60 L random
bind:  A + B -> A.B @ 1
fuse:  A.B -> C @ 0.5
split: C -> A + B @ 0.2
grow:  L^n + L -> L^(n+1)
cut:   L.L -> L + L @ 0.3
"""
    sim = LiquidEngine(load_text(text), seed=2)
    mass0 = sim.total_mass()
    sim.run_until(6.0)
    ev = dict(zip([r.name for r in sim.model.rules], sim.events.tolist()))
    assert all(ev[k] > 10 for k in ev), ev
    c = sim.counts()
    assert c["A"] + c["C"] == 80 and c["B"] + c["C"] == 80 and c["L"] == 60
    assert bonded_kinds(sim) <= {("A", "B"), ("L", "L")}
    assert sim.total_mass() == mass0


@pytest.mark.parametrize("name, time, fired", [
    ("template", 40.0, ("pairA", "ligate", "releaseA", "mature")),
    ("hutton", 40.0, ("seed1", "seed3", "R1", "R2_ea", "R3_a")),
    ("scl", 10.0, ("composition", "concatenation")),
])
def test_shipped_bond_models_run_their_chemistry(name, time, fired):
    from tests.conftest import MODELS

    sim = LiquidEngine(load_text((MODELS / f"{name}.lqa").read_text()), seed=1)
    mass0 = sim.total_mass()
    sim.run_until(time)
    sim.observe()
    ev = dict(zip([r.name for r in sim.model.rules], sim.events.tolist()))
    assert all(ev[k] > 0 for k in fired), {k: ev[k] for k in fired}
    assert sim.invariants.first_failure is None
    assert sim.total_mass() == pytest.approx(mass0, rel=1e-12)
