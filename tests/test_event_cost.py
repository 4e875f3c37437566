"""Cheap events in the liquid engine (issue 18): parked and reused bodies, rows kept up to date in place.

A destroyed body is parked (it stays in the pymunk space, colliding with nothing, outside the arena)
and reused by the next body of its geometry; the kick rows are patched and extended rather than
rebuilt. These tests check that the bookkeeping says what a rebuild from scratch says, that a
reused body carries nothing of its earlier life, and that the chemistry is what it was.
"""
from __future__ import annotations

import math

import numpy as np
import pymunk
import pytest

from lqa import load_text
from lqa.engines.liquid import NOTHING, LiquidEngine

# A + B <-> C with births and deaths of a fourth kind and a shape change: every path an event takes.
CHURN = """
world {{ size 24 x 24; boundary walls; brownian 15; damping 0.5; seed {seed} }}
type A {{ shape circle 0.5; mass 5; friction 0.2 }}
type B {{ shape circle 0.5; mass 5; friction 0.6; elasticity 0.3 }}
type C {{ shape circle 0.5; mass 10; friction 0.2 }}
type D {{ shape circle 0.4; mass 2 }}
type T {{ shape circle 0.7; mass 2 }}
place 60 A random
place 60 B random
place 40 C random
place 30 D random
bind: A + B -> C
split: C -> A + B @ 1
birth: 0 -> D @ 0.05
death: D -> 0 @ 0.5
grow: D -> T @ 0.5
shrink: T -> D @ 0.5
"""


def arbiter_contacts(sim: LiquidEngine) -> dict[tuple[int, int], int]:
    """Watched shape pairs in contact now, from pymunk's arbiters (test_speed's reading), less the bodies
    retyped since the last step: their contacts are read after the next."""
    from test_speed import touching_from_arbiters

    pending = {p.uid for p, _ in sim._retyped}
    return {k: v for k, v in touching_from_arbiters(sim).items() if not pending & set(k)}


def recorded_contacts(sim: LiquidEngine) -> dict[tuple[int, int], int]:
    pending = {p.uid for p, _ in sim._retyped}
    return {(p.uid, q.uid): n for p in sim.particles for q, n in p.touching.items() if not pending & {p.uid, q.uid}}


def parked(sim: LiquidEngine) -> list[tuple]:
    """(body, shapes) of every parked body, ready or waiting out its step."""
    return [(b, s) for pool in sim._pools for b, s, _, _ in pool] + [(b, s) for _, b, s, _, _ in sim._parking]


@pytest.fixture(scope="module")
def churned() -> LiquidEngine:
    sim = LiquidEngine(load_text(CHURN.format(seed=3)), seed=3)
    sim.run_until(4.0)
    return sim


def test_every_kind_of_event_fired(churned):
    names = [r.name for r in churned.model.rules]
    fired = dict(zip(names, churned.events.tolist()))
    assert all(fired[n] > 20 for n in names), fired


def test_incremental_rows_agree_with_rows_built_from_scratch(churned):
    sim = churned
    sim._rows_current()
    kept = (sim._row_kind.copy(), sim._row_scale.copy(), sim._row_ids.copy(), dict(sim._row_of))
    ids = np.frombuffer(sim._ids_buffer(), dtype=np.int64).copy()
    assert np.array_equal(kept[2], ids)  # the rows are in pymunk's body order
    sim._rebuild_rows(ids)
    assert np.array_equal(kept[0], sim._row_kind)
    assert np.array_equal(kept[1], sim._row_scale)
    assert kept[3] == sim._row_of
    # each live body's row holds its kind and kick; parked rows and the static body's hold -1 and 0
    for p in sim.particles:
        row = sim._row_of[p.bid]
        assert sim._row_kind[row] == p.kind
        assert sim._row_scale[2 * row] == sim._kind_force[p.kind] > 0
    for body, _ in parked(sim):
        row = sim._row_of[body.id]
        assert sim._row_kind[row] == -1 and sim._row_scale[2 * row] == 0
    assert np.count_nonzero(sim._row_real) == len(sim.particles)


def test_bodies_are_reused_and_never_removed_from_the_space(monkeypatch):
    sim = LiquidEngine(load_text(CHURN.format(seed=5)), seed=5)
    removed = []
    real_remove = sim.space.remove
    monkeypatch.setattr(sim.space, "remove", lambda *objs: (removed.extend(o for o in objs if isinstance(
        o, (pymunk.Body, pymunk.Shape))), real_remove(*objs)))
    most = len(sim.particles)
    for _ in range(180):
        sim.step()
        most = max(most, len(sim.particles))
    assert removed == []  # neither bodies nor shapes: removals are what cost O(N)
    start = 190
    made = sim._uid - start  # particles made by the rules over the run
    dynamic = [b for b in sim.space.bodies if b.body_type == pymunk.Body.DYNAMIC]
    assert made > 150 and len(dynamic) - start < made / 3  # most of them are parked bodies reused
    assert most <= len(dynamic)
    # what is in the space is the live bodies and the parked ones, nothing else
    assert len(dynamic) == len(sim.particles) + len(parked(sim))
    assert {id(p.body) for p in sim.particles}.isdisjoint({id(b) for b, _ in parked(sim)})


def test_parked_bodies_are_out_of_the_world(churned):
    sim = churned
    w, h = sim.model.world.size
    assert parked(sim)
    spots = set()
    for body, shapes in parked(sim):
        assert body not in sim._by_body and body.id not in sim._by_id
        assert all(s.filter == NOTHING for s in shapes)
        assert body.position.y < -h  # below the arena and its walls
        assert body.velocity == (0, 0) or sim.model.world.gravity != (0, 0)
        spots.add(tuple(body.position))
    assert len(spots) == len(parked(sim))  # each at its own spot: parked bodies never stack
    # queries of the world (free spots, overlaps) do not see them
    for body, shapes in parked(sim)[:5]:
        assert sim.space.point_query_nearest(tuple(body.position), 0.1, pymunk.ShapeFilter()) is None


def test_a_reused_body_is_reset_to_its_new_kind():
    m = load_text(CHURN.format(seed=7))
    sim = LiquidEngine(m, seed=7)
    sim.run_until(1.0)
    b_kind = m.type_index("B")
    a_kind = m.type_index("A")
    pool = sim._pools[sim._geometry[b_kind]]
    assert pool, "A + B -> C parks B bodies"
    body, shapes, bid, last = pool[-1]
    body.angular_velocity = 3.0  # as if it had been spinning when it was parked
    p = sim._new_particle(a_kind, (1.0, 2.0), 0.5, (0.25, -0.5))
    assert p.body is body and p.bid == bid == body.id
    t = m.types[a_kind]
    assert tuple(p.body.position) == (1.0, 2.0) and p.body.angle == 0.5
    assert tuple(p.body.velocity) == (0.25, -0.5) and p.body.angular_velocity == 0.0
    assert p.body.mass == t.mass and p.body.moment == pytest.approx(pymunk.moment_for_circle(t.mass, 0, 0.5))
    shape = p.shapes[0]
    assert shape.collision_type == a_kind + 1
    assert (shape.friction, shape.elasticity) == (t.friction, t.elasticity)
    assert shape.filter == sim._body_filter[a_kind]
    assert p.touching == {} and p.bonds == {} and p.alive
    sim._rows_current()
    assert sim._row_kind[sim._row_of[bid]] == a_kind
    # the space sees it where it was put, at once (a free-spot query must not place a body on it)
    hit = sim.space.point_query_nearest((1.0, 2.0), 0.0, pymunk.ShapeFilter())
    assert hit is not None and hit.shape is shape


def test_touching_agrees_with_pymunk_through_destroys_creations_and_shape_changes():
    sim = LiquidEngine(load_text(CHURN.format(seed=11)), seed=11)
    for _ in range(150):
        sim.step()
        assert recorded_contacts(sim) == arbiter_contacts(sim)
    assert sim.events.sum() > 200


def test_a_sensor_model_with_rates_keeps_touching_right():
    """models/bimolecular.lqa's kind: A has a reach (sensor), A + B -> C at a rate, C -> A + B."""
    text = """
world { size 16 x 16; brownian 3; damping 0.5; seed 2 }
type A { shape circle 0.5; mass 1; sensor 0.7 }
type B { shape circle 0.5; mass 2 }
type C { shape circle 0.7; mass 3 }
place 60 A random
place 60 B random
association: A + B -> C @ 2
dissociation: C -> A + B @ 0.5
"""
    sim = LiquidEngine(load_text(text), seed=2)
    reach, slack = 0.7 + 0.5, 0.25  # A's sensor meets B's outline; slack: a fast body's move in one step
    for _ in range(200):
        sim.step()
        # (pymunk lists no sensor arbiters on a body, so touching is checked against the geometry)
        live = {p.uid: p for p in sim.particles}
        a = [p for p in sim.particles if p.kind == 0]
        b = [p for p in sim.particles if p.kind == 1]
        for p in sim.particles:
            for q, n in p.touching.items():
                assert q.uid in live and p in q.touching and q.touching[p] == n
                assert {p.kind, q.kind} == {0, 1} and (p.body.position - q.body.position).length < reach + slack
        for p in a:
            for q in b:
                if (p.body.position - q.body.position).length < reach - slack:
                    assert q in p.touching, (p, q)
    assert sim.events[0] > 20 and sim.events[1] > 20
    assert sim.counts()["A"] + sim.counts()["C"] == 60 == sim.counts()["B"] + sim.counts()["C"]


def test_shape_change_keeps_the_particle_and_moves_it_to_a_body_of_the_new_shape():
    text = """
world { size 20 x 20; brownian 5; damping 0.5; seed 4 }
type A { shape circle 0.5; mass 1 }
type T { shape circle 0.8; mass 1 }
place 40 A random
grow: A -> T @ 2
shrink: T -> A @ 2
"""
    m = load_text(text)
    sim = LiquidEngine(m, seed=4)
    sim.run_until(3.0)
    assert sim.events.min() > 50
    for p in sim.particles:
        radius = m.types[p.kind].shape.radius
        assert p.shapes[0].radius == radius and p.shapes[0].body is p.body
        assert sim._by_body[p.body] is p and sim._by_id[p.bid] is p and sim._kind_by_id[p.bid] == p.kind
    assert len(sim.particles) == 40 == sim.counts()["A"] + sim.counts()["T"]
    assert sim.total_mass() == sim.invariants.mass_start


def test_mass_books_balance_and_counts_match_the_bodies(churned):
    sim = churned
    inv = sim.invariants
    assert sim.total_mass() == pytest.approx(inv.mass_start + inv.mass_in - inv.mass_out + inv.mass_added
                                             - inv.mass_removed, abs=1e-9)
    kinds = np.bincount([p.kind for p in sim.particles], minlength=len(sim.types))
    assert np.array_equal(kinds, sim.count_by_kind)
    assert inv.first_failure is None
    # the frame holds the live bodies only, none of the parked ones
    frame = sim.frame()
    assert len(frame.kinds) == len(sim.particles)
    assert sorted(frame.ids.tolist()) == sorted(p.uid for p in sim.particles)
    assert np.all(np.abs(frame.positions) <= 12)


def test_the_same_seed_gives_byte_identical_counts(tmp_path):
    from lqa.cli import main

    model = tmp_path / "churn.lqa"
    model.write_text(CHURN.format(seed=9))
    for name in ("a", "b"):
        assert main(["run", str(model), "--time", "3", "--every", "0.5", "--out", str(tmp_path / name),
                     "--quiet"]) == 0
    first = (tmp_path / "a" / "counts.csv").read_bytes()
    assert first == (tmp_path / "b" / "counts.csv").read_bytes()
    assert (tmp_path / "a" / "reactions.csv").read_bytes() == (tmp_path / "b" / "reactions.csv").read_bytes()
    assert len(first.splitlines()) == 8


def test_a_parked_body_falls_with_gravity_and_bothers_nothing():
    text = """
world { size 12 x 12; gravity 0 -5; brownian 2; damping 0.5; seed 1 }
type A { shape circle 0.5; mass 1 }
place 30 A random
death: A -> 0 @ 1
"""
    sim = LiquidEngine(load_text(text), seed=1)
    sim.run_until(2.0)
    assert sim.events[0] > 10
    assert all(math.isfinite(b.position.y) for b, _ in parked(sim))
    assert sim.invariants.first_failure is None and sim.invariants.escaped == 0


def test_a_large_start_is_made_in_morton_order_and_stays_reproducible(monkeypatch):
    import lqa.engines.liquid as liquid

    m = load_text("world { size 20 x 20; brownian 5; damping 0.5; seed 2 }\ntype A\nplace 150 A random\n")
    positions = lambda e: np.array([tuple(p.body.position) for p in e.particles])  # noqa: E731
    plain = positions(LiquidEngine(m, seed=2))  # below MORTON_FROM: the placement's order
    monkeypatch.setattr(liquid, "MORTON_FROM", 100)
    one, two = LiquidEngine(m, seed=2), LiquidEngine(m, seed=2)
    start = positions(one)
    assert np.array_equal(start, plain[liquid.morton_order(plain)])  # the same bodies, sorted
    gap = lambda p: np.linalg.norm(np.diff(p, axis=0), axis=1).mean()  # noqa: E731
    assert gap(start) < gap(plain) / 2  # one after another in the list means near in space
    for _ in range(30):
        one.step()
        two.step()
    assert np.array_equal(positions(one), positions(two))


SENSED = """
world { size 16 x 16; brownian 3; damping 0.5; seed 2 }
type A { shape circle 0.5; mass 1; sensor 0.7 }
type B { shape circle 0.5; mass 2 }
type C { shape circle 0.7; mass 3 }
type P { shape square 0.8; mass 2 }
place 50 A random
place 50 B random
place 10 P random
association: A + B -> C @ 5
dissociation: C -> A + B @ 1
turn: P -> P + B @ 1 open
lose: B -> 0 @ 0.5 open
"""


@pytest.mark.parametrize("text", [CHURN.format(seed=3), SENSED], ids=["churn", "sensors-and-boxes"])
def test_the_fast_paths_run_as_pymunks_own_properties_do(monkeypatch, text):
    """The event paths call chipmunk directly (filters as structs, an inlined free-spot search, cached
    recipes, velocities without Vec2d); with C_SETTERS off they go through pymunk's properties and
    queries. The two runs must be the same run, bit for bit."""
    import lqa.engines.liquid as liquid

    def run(fast: bool):
        monkeypatch.setattr(liquid, "C_SETTERS", fast)
        with LiquidEngine(load_text(text), seed=3) as sim:  # (closed before C_SETTERS is put back)
            for _ in range(150):
                sim.step()
            return sim.events.tolist(), sorted((p.uid, p.kind, tuple(p.body.position), tuple(p.body.velocity))
                                               for p in sim.particles)

    fast, plain = run(True), run(False)
    assert sum(fast[0]) > 100 and min(fast[0]) > 0
    assert fast == plain


def test_a_new_body_goes_to_the_first_ring_spot_that_overlaps_nothing():
    """_free_spot against the geometry worked out from the bodies' positions: the spot it returns is
    the first spot of its rings (from the same random start) that is inside the walls and that no
    outline comes within the new body's radius of."""
    m = load_text(CHURN.format(seed=5))
    sim = LiquidEngine(m, seed=5)
    for _ in range(30):
        sim.step()
    w, h = m.world.size
    kind = m.type_index("B")
    r = m.types[kind].shape.radius
    bodies = [(tuple(p.body.position), m.types[p.kind].shape.radius) for p in sim.particles]
    tried = found = 0
    for p in sim.particles[:60]:
        site, near = tuple(p.body.position), m.types[p.kind].shape.radius
        state = sim.rng.bit_generator.state
        start = sim.rng.random() * 2 * math.pi
        sim.rng.bit_generator.state = state  # _free_spot draws the same start
        spot = sim._free_spot(kind, site, near)
        expected = None
        for ring, n in enumerate((8, 12, 16, 20)):
            dist = near + r * (1.05 + 0.9 * ring)
            for j in range(n):
                a = start + 2 * math.pi * j / n
                x, y = site[0] + dist * math.cos(a), site[1] + dist * math.sin(a)
                if abs(x) > w / 2 - r or abs(y) > h / 2 - r:
                    continue
                if all(math.dist((x, y), c) - rc >= r for c, rc in bodies):
                    expected = (x, y)
                    break
            if expected is not None:
                break
        tried += 1
        if expected is None:  # every spot blocked: the site itself, inside the walls
            assert spot == pytest.approx((min(max(site[0], r - w / 2), w / 2 - r), min(max(site[1], r - h / 2), h / 2 - r)))
        else:
            found += 1
            assert spot == pytest.approx(expected, abs=1e-12)
    assert tried == 60 and found > 40
