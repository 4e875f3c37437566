"""The liquid engine: the automaton as bodies on pymunk, with Brownian kicks, contact and rate handlers.

Per step Python does work in proportion to the events (contacts that some
rule names, reactions that fire); everything per body goes through numpy and
``pymunk.batch``. Reactions are never applied inside pymunk's callbacks: the
callbacks only note contacts, and the reactions they make possible run after
the step, in the order the contacts began, so runs are reproducible.

>>> from lqa import load_text
>>> m = load_text("world { size 10 x 10 }\\ntype A { mass 1 }\\ntype B { mass 1 }\\n"
...               "place 50 A random\\nA -> B @ 1\\n")
>>> sim = LiquidEngine(m, seed=3)
>>> sim.run_until(1.0)
>>> sim.counts()["A"] + sim.counts()["B"]
50
"""
from __future__ import annotations

import contextlib
import gc
import math
from itertools import repeat

import numpy as np
import pymunk
import pymunk.batch as batch

from lqa.chem import bonds as bondgraph
from lqa.chem.compile import Program, Transform, compile_rules
from lqa.engines.base import Engine, Invariants, RunawayLimit
from lqa.engines.contact import ContactChemistry
from lqa.runtime.frame import Frame
from lqa.lang.geometry import UNSUPPORTED_BOUNDARIES, clearance
from lqa.lang.limits import MAX_BODIES
from lqa.lang.model import KICKS, Model, ParticleType
from lqa.chem.placement import place_seeded
from lqa.lang.source import LqaError
from lqa.lang.suggest import did_you_mean

ALL_CATEGORIES = 0xFFFFFFFF
MAX_SUBSTEPS = 1024  # adaptive sub-stepping never splits a step further
BROKEN_BOND = 1.0  # a bond stretched to twice its rest length (|length/rest - 1| > 1) means the solver has lost it
ANGLE_RECHECK = 0.25  # seconds between retries of touching pairs that an angle guard turned down
SOURCE_TRIES = 32  # random spots a source tries for a new body before it counts the body as refused
SOURCE_FULL = 16  # bodies in a row refused in one step after which a source's region counts as full
ADD_TRIES = 400  # random spots 'at T: place N X random' tries per body before giving that body up
_VEL = batch.BodyFields.VELOCITY
_FORCE = batch.BodyFields.FORCE
_ID_POS_VEL = batch.BodyFields.BODY_ID | batch.BodyFields.POSITION | batch.BodyFields.VELOCITY
_ID_ANGLE_POS = batch.BodyFields.BODY_ID | batch.BodyFields.ANGLE | batch.BodyFields.POSITION  # floats: angle, x, y


def _c_setters() -> bool:
    """Can the hot paths call chipmunk's setters directly? pymunk's properties are thin wrappers over
    them, but each set costs about 1.5 us in Python (a mixin's __setattr__, then the property), and an
    event sets a dozen: half the cost of an event at 10 000 bodies. Needs pymunk's ``_body``,
    ``_shape`` and ``_space`` (pymunk 7.4); without them the properties are used."""
    try:
        from pymunk._chipmunk import ffi

        probe, space = pymunk.Body(1, 1), pymunk.Space()
        return hasattr(probe, "_body") and hasattr(pymunk.Circle(probe, 1), "_shape") and \
            hasattr(space, "_space") and hasattr(_cp, "cpSpaceReindexShapesForBody") and \
            hasattr(pymunk.Arbiter(ffi.NULL, space), "_arbiter")
    except Exception:  # noqa: BLE001 - any pymunk that differs: the properties
        return False


try:
    from pymunk._chipmunk import lib as _cp
except ImportError:  # pragma: no cover - pymunk without its cffi module
    _cp = None
C_SETTERS = _c_setters()


def uniform_source(rng: np.random.Generator) -> tuple:
    """``(f, state)`` such that ``f(state)`` is the next ``rng.random()``: the same draw from the same
    stream, through numpy's cffi interface to the bit generator (0.3 us against 0.7 us a call);
    ``rng.random`` itself where that interface is missing (no cffi).

    >>> a, b = np.random.default_rng(4), np.random.default_rng(4)
    >>> f, state = uniform_source(b)
    >>> [a.random(), a.standard_normal(), a.random()] == [f(state), b.standard_normal(), f(state)]
    True
    """
    try:
        interface = rng.bit_generator.cffi
        return interface.next_double, interface.state
    except Exception:  # noqa: BLE001 - numpy without cffi, or another bit generator
        return (lambda _: rng.random()), None


def put_body(space: pymunk.Space, body: pymunk.Body, pos, angle: float, velocity, spin: float) -> None:
    """Place a body (position, angle, velocity, spin) and reindex its shapes, so queries see it at once."""
    if C_SETTERS:
        b = body._body
        _cp.cpBodySetPosition(b, pos)
        _cp.cpBodySetAngle(b, angle)
        _cp.cpBodySetVelocity(b, velocity)
        _cp.cpBodySetAngularVelocity(b, spin)
        _cp.cpSpaceReindexShapesForBody(space._space, b)
        return
    body.position, body.angle, body.velocity, body.angular_velocity = pos, angle, velocity, spin
    space.reindex_shapes_for_body(body)


def set_velocity(body: pymunk.Body, velocity) -> None:
    if C_SETTERS:
        _cp.cpBodySetVelocity(body._body, velocity)
    else:
        body.velocity = velocity


def set_mass(body: pymunk.Body, mass: float, moment: float) -> None:
    if C_SETTERS:
        _cp.cpBodySetMass(body._body, mass)
        _cp.cpBodySetMoment(body._body, moment)
    else:
        body.mass, body.moment = mass, moment


def set_shape(shape: pymunk.Shape, friction: float, elasticity: float, collision_type: int) -> None:
    if C_SETTERS:
        s = shape._shape
        _cp.cpShapeSetFriction(s, friction)
        _cp.cpShapeSetElasticity(s, elasticity)
        _cp.cpShapeSetCollisionType(s, collision_type)
    else:
        shape.friction, shape.elasticity, shape.collision_type = friction, elasticity, collision_type


_C_FILTERS: dict = {}  # pymunk.ShapeFilter -> (chipmunk's struct of it, the pointer that owns the struct)


def c_filter(f: pymunk.ShapeFilter):
    """A shape filter as chipmunk's struct, made once: cffi converts a named tuple anew at every call
    (about 0.5 us of the 1 us that setting a filter costs)."""
    got = _C_FILTERS.get(f)
    if got is None:
        from pymunk._chipmunk import ffi

        owner = ffi.new("cpShapeFilter *", (f.group, f.categories, f.mask))
        got = _C_FILTERS[f] = (owner[0], owner)
    return got[0]


def set_filter(shape: pymunk.Shape, f: pymunk.ShapeFilter) -> None:
    if C_SETTERS:
        _cp.cpShapeSetFilter(shape._shape, c_filter(f))
    else:
        shape.filter = f


def body_velocity(body: pymunk.Body) -> tuple[float, float]:
    """(vx, vy) of a body, read without making a Vec2d."""
    if C_SETTERS:
        v = _cp.cpBodyGetVelocity(body._body)
        return v.x, v.y
    vx, vy = body.velocity
    return vx, vy


def mass_momentum_centre(body: pymunk.Body) -> tuple[float, float, float, float, float]:
    """(m, vx, vy, x, y) of a body, read without making Vec2d objects."""
    if C_SETTERS:
        b = body._body
        v, p = _cp.cpBodyGetVelocity(b), _cp.cpBodyGetPosition(b)
        return _cp.cpBodyGetMass(b), v.x, v.y, p.x, p.y
    (vx, vy), (x, y) = body.velocity, body.position
    return body.mass, vx, vy, x, y


# The angles of the spots a new body beside its parent tries, on rings of 8, 12, 16 and 20 (_free_spot).
TWO_PI = 2 * math.pi  # (a name: ``2 * math.pi`` in a hot path is a multiplication at every call)
RING_ANGLES = tuple(tuple(2 * math.pi * j / n for j in range(n)) for n in (8, 12, 16, 20))
NOTHING = pymunk.ShapeFilter(categories=0, mask=0)  # a parked body's shapes: they meet and are found by nothing
PROBE = pymunk.ShapeFilter(categories=ALL_CATEGORIES)  # a free-spot query: finds every outline but parked ones


MORTON_FROM = 10_000  # a start of this many bodies or more is made in Morton order (docs/performance.md)


def morton_order(xy: np.ndarray, bits: int = 16) -> np.ndarray:
    """Indices that sort points along the Z-order (Morton) curve of a 2^bits grid over their bounding box.

    Bodies made in this order lie in memory roughly as they lie in space, so chipmunk's step, which
    walks each body's neighbours, finds more of them in the cache: 12 % less cpu per body-step at
    100 000 bodies (``benchmarks/floor_growth.py``).

    >>> morton_order(np.array([[1.0, 1.0], [0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])).tolist()
    [1, 2, 3, 0]
    """
    if len(xy) == 0:
        return np.zeros(0, dtype=np.int64)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    cells = ((xy - lo) / np.maximum(hi - lo, 1e-12) * (2**bits - 1)).astype(np.uint64)

    def spread(v: np.ndarray) -> np.ndarray:  # the bits of v with a zero between each two
        v = v & np.uint64(0xFFFF)
        for shift, mask in ((8, 0x00FF00FF), (4, 0x0F0F0F0F), (2, 0x33333333), (1, 0x55555555)):
            v = (v | (v << np.uint64(shift))) & np.uint64(mask)
        return v

    code = spread(cells[:, 0]) | (spread(cells[:, 1]) << np.uint64(1))
    return np.argsort(code, kind="stable")


class BodyLimit(RunawayLimit):
    """A run would hold more bodies than fit in memory."""


@contextlib.contextmanager
def gc_paused():
    """Python's cycle collector held off while many bodies are made at once.

    Each body brings a dozen tracked objects, so making 100 000 of them
    triggers collections that rescan everything made so far: 1.0 of 2.1 s of
    cpu at 50 000 bodies and 1.2 to 2.0 of 4.5 s at 100 000 (measured for
    issue 10). Nothing made here is garbage, so nothing is lost by waiting;
    the collector runs as usual afterwards.
    """
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def release_space(space: pymunk.Space) -> bool:
    """Free a pymunk space and its contents in time linear in their number; the space is left empty.

    Left to pymunk, a space is freed by removing its shapes one by one, and
    chipmunk's ``cpSpaceRemoveShape`` walks every bin of the space's contact
    cache (a table as large as the most contacts it ever held) and searches
    the contact array: linear per shape, quadratic in all (issue 19: 109 of
    128 s of cpu at 100 000 bodies). No order of removal avoids it, so the
    space is freed without removals: every shape, body and constraint in it
    is given a finalizer that only frees its own memory (``cpShapeFree``,
    ``cpBodyFree``, ``cpConstraintFree``, never touching the space), then the
    space itself is freed at once (``cpSpaceFree``), while all its bodies are
    still alive. The Python objects stay valid (positions, velocities) until
    they are collected, but belong to no space and must not be added to one.
    The ``Space`` object is given a new, empty chipmunk space.

    This uses pymunk's private attributes (``_space``, ``_shapes``, ...; pymunk
    7.4): on a pymunk without them nothing is done, the space is left to
    pymunk, and False is returned. ``tests/test_teardown.py`` fails if the
    teardown stops being linear.
    """
    from pymunk._chipmunk import ffi, lib

    needed = ("_space", "_shapes", "_bodies", "_constraints", "_static_body", "_handlers", "_locked", "threaded")
    if not all(hasattr(space, a) for a in needed):
        return False
    if space._locked:
        raise RuntimeError("a pymunk space cannot be released inside its own step")
    shapes = list(space._shapes)
    constraints = list(space._constraints)
    bodies = dict.fromkeys(space._bodies)
    if space._static_body is not None:
        bodies[space._static_body] = None
    for s in shapes:
        if s.body is not None:
            bodies[s.body] = None
    for c in constraints:
        bodies[c.a] = bodies[c.b] = None
    with gc_paused():
        for objects, attr, free in ((shapes, "_shape", lib.cpShapeFree), (bodies, "_body", lib.cpBodyFree),
                                    (constraints, "_constraint", lib.cpConstraintFree)):
            for o in objects:
                raw = getattr(o, attr)
                ffi.gc(raw, None)  # pymunk's finalizer would remove it from the space first
                setattr(o, attr, ffi.gc(raw, free))
        raw = space._space
        ffi.gc(raw, None)
        if space.threaded:
            lib.cpHastySpaceFree(raw)
            space._space = ffi.gc(lib.cpHastySpaceNew(), lib.cpHastySpaceFree)
        else:
            lib.cpSpaceFree(raw)
            space._space = ffi.gc(lib.cpSpaceNew(), lib.cpSpaceFree)
        for held in ("_shapes", "_bodies", "_constraints", "_handlers", "_removed_shapes", "_post_step_callbacks",
                     "_add_later", "_remove_later", "_bodies_to_check"):
            getattr(space, held, {}).clear()
        space._static_body = None
    return True


class Particle:
    """One body of the world: its pymunk body and shapes, its kind and bonds."""

    __slots__ = ("uid", "kind", "body", "bid", "cp", "shapes", "bonds", "touching", "tether", "alive", "version")

    def __init__(self, uid: int, kind: int, body: pymunk.Body, bid: int | None = None):
        self.uid = uid
        self.kind = kind
        self.body = body
        self.bid = body.id if bid is None else bid  # pymunk's body id, read once (the property costs 1.6 us)
        self.cp = body._body if C_SETTERS else None  # chipmunk's body, for the event paths' direct calls
        self.shapes: list[pymunk.Shape] = []
        self.bonds: dict[Particle, pymunk.Constraint] = {}
        self.touching: dict[Particle, int] = {}  # partner -> number of shape pairs in contact
        self.tether: pymunk.Constraint | None = None
        self.alive = True
        self.version = 0  # bumped when the kind changes: stale scheduled events are skipped

    def __repr__(self) -> str:
        return f"Particle({self.uid}, kind={self.kind})"


_UNSTABLE_HINTS = {
    "nonfinite": "the physics produced an infinite or NaN position: try a smaller --dt, a softer bond "
                 "(a lower 'bond spring' frequency), a weaker tether or brownian, or more --iterations",
    "escaped": "bodies crossed a wall: try a smaller --dt, '--max-move 1' to sub-step fast bodies, "
               "weaker brownian motion, or fewer or smaller bodies",
    "bond_stretch": "a bond stretched to more than twice its rest length: try a smaller --dt (a spring needs "
                    "frequency x dt well below 0.1), 'bond pin' or 'bond slide', or more --iterations",
}



def kick_scale(delta: float, mass: float, gamma: float, dt: float) -> float:
    """Standard deviation of the velocity kick per axis that makes pymunk's step an exact OU step.

    The kick is applied as a force for one step, so it enters after pymunk has
    multiplied the velocity by ``a = exp(-gamma dt)``: ``v' = a v + s xi``. The
    stationary variance ``s^2 / (1 - a^2)`` equals the continuous value
    ``delta^2 / (2 gamma m^2)`` for any dt, not only as dt -> 0.

    >>> round(kick_scale(15, 5, math.log(2), 1 / 60), 4)
    0.3851
    """
    if delta <= 0 or mass <= 0:
        return 0.0
    if gamma <= 0:  # no damping: the plain Wiener increment (energy grows without bound)
        return delta / mass * math.sqrt(dt)
    var = delta**2 / (2 * gamma * mass**2)
    return math.sqrt(var * -math.expm1(-2 * gamma * dt))


def stationary_sigma(delta: float, mass: float, gamma: float) -> float:
    """Standard deviation of one velocity component at the stationary temperature.

    >>> round(stationary_sigma(15, 5, math.log(2)), 3)
    2.548
    """
    return delta / (mass * math.sqrt(2 * gamma)) if delta > 0 and 0 < gamma < math.inf else 0.0

AUTO_MAX_MOVE = 1.0  # radii per sub-step when sub-stepping is switched on by "auto"


def substeps_needed(model: Model, dt: float, limit: float = AUTO_MAX_MOVE) -> bool:
    """Would a fast Brownian body (4 standard deviations of its stationary speed per axis)
    move more than ``limit`` smallest radii in one step?

    >>> from lqa import load_text
    >>> calm = load_text("world { brownian 15; damping 0.5 }\\ntype S { shape circle 0.5; mass 5 }\\n")
    >>> substeps_needed(calm, 1 / 60), substeps_needed(calm, 0.2)
    (False, True)
    """
    w = model.world
    gamma = w.gamma
    r_min = min((t.shape.radius for t in model.types), default=1.0)
    for t in model.types:
        delta = t.delta(w)
        if delta <= 0:
            continue
        if not 0 < gamma < math.inf:
            return True
        speed = stationary_sigma(delta, t.mass, gamma) * math.sqrt(2)
        if 4 * speed * dt > limit * r_min:
            return True
    return False


class LiquidEngine(ContactChemistry, Engine):
    """A running liquid automaton: a pymunk space plus the reaction handlers of a model.

    ``seed``, ``dt``, ``iterations`` override the model's world block.
    ``max_move`` (in units of the smallest body radius) turns on adaptive
    sub-stepping: a step in which the fastest body would move further is split.
    ``max_move="auto"`` turns it on, at one radius, only where the Brownian
    speeds make it needed (:func:`substeps_needed`), so calm scenes pay nothing.
    """

    kind = "liquid"
    summary = "bodies of any shape in continuous 2D space, on pymunk"
    time_unit = "s"
    default_time = 100.0
    rule_kinds = frozenset({"contact", "bonding", "spontaneous", "source", "graph"})
    features = frozenset({"sources", "sinks", "open rules", "regions", "obstacles"})
    world_keys = frozenset({"size", "boundary", "brownian", "damping", "gravity", "dt", "seed", "iterations",
                            "substeps", "kick"})
    type_keys = frozenset({"shape", "mass", "valence", "brownian", "diffusion", "tether", "sensor", "bond", "friction",
                           "elasticity", "color", "passes", "angle"})
    rule_options = frozenset()
    run_options = frozenset({"dt", "iterations", "threads", "max_move", "kick"})
    max_threads = 2  # pymunk's threaded solver: 1 or 2
    # Its own (ke, rings, enclosed), and those the run computes from its frames and firings (lqa.runtime.observers).
    observables = frozenset({"ke", "rings", "enclosed", "clusters", "bonds", "bound", "free", "msd", "D", "rdf",
                             "density", "rate"})

    @classmethod
    def header(cls) -> str:
        return "world { ... }"  # the plain world block: the language's first engine

    @classmethod
    def check_model(cls, model: Model) -> list:
        """The arena, its physics and its geometry (obstacles, circle, regions)."""
        from lqa.lang.geometry import check_geometry

        return check_liquid_world(model) + check_geometry(model)

    @classmethod
    def placement_problem(cls, model: Model):
        from lqa.chem.placement import capacity_problem

        return capacity_problem(model)

    @classmethod
    def failure_hint(cls, invariant: str, model: Model, frame) -> str:
        """What to try when an invariant fails: a smaller step, more iterations, a larger arena."""
        hint = _UNSTABLE_HINTS.get(invariant, "try a smaller --dt or more --iterations")
        kinds = np.asarray(frame.kinds, dtype=np.int64)
        if invariant == "escaped" and kinds.size:
            w, h = model.world.size
            area = np.array([ty.shape.area for ty in model.types])[kinds].sum()
            if area > 0.75 * w * h:  # denser than discs can pack at random: no physics keeps them in
                hint = (f"the bodies cover {area / (w * h):.0%} of the arena, more than fits (rules that turn "
                        f"bodies into larger ones can do this): make the arena larger or the bodies smaller")
        return hint

    def __init__(self, model: Model, seed: int | None = None, dt: float | None = None,
                 iterations: int | None = None, max_move: float | str | None = None, threads: int = 1,
                 kick: str | None = None):
        self.model = model
        self.threads = threads
        w = model.world
        # "force": the OU kick as a one-step force (the solver may absorb it against a neighbour);
        # "velocity": added to the velocities before the step, where the solver sees it as motion.
        self.kick = kick or w.kick
        if self.kick not in KICKS:
            raise ValueError(f"kick must be one of {', '.join(KICKS)}, not {self.kick!r}")
        self.seed = w.seed if seed is None else int(seed)
        self.dt = float(w.dt if dt is None else dt)
        self.rng = np.random.default_rng(self.seed)
        self.t = 0.0
        self.steps = 0
        self.plan: Program = compile_rules(model)
        self.types: tuple[ParticleType, ...] = model.types
        n_kinds = len(model.types)
        self._counts = [0] * n_kinds  # bodies of each kind (a list: a numpy element costs 0.4 us to bump)
        self.n_bonds = 0
        # Bumped when a bond or a body's kind changes: what the closure sample may keep between samples.
        self._graph_version = 0
        self._closure_cache: tuple | None = None
        self.events = np.zeros(len(model.rules), dtype=np.int64)  # firings per rule
        # Sensor shapes overlap by design, so a model with sensors cannot report overlaps.
        self.invariants = Invariants(max_overlap=None if any(t.sensor for t in model.types) else 0.0)
        self.max_move = max_move if max_move != "auto" else None
        self.substeps_taken = 0
        self._uid = 0
        self._by_body: dict[pymunk.Body, Particle] = {}
        self._by_id: dict[int, Particle] = {}  # pymunk body id -> particle
        self._kind_by_id: dict[int, int] = {}  # pymunk body id -> kind, for building kick rows in bulk
        self._particles: dict[int, Particle] = {}  # uid -> particle, in creation order

        space = pymunk.Space(threaded=threads > 1)
        if threads > 1:
            space.threads = threads
        iterations = int(w.iterations if iterations is None else iterations)
        if not 1 <= iterations <= 1000:  # Chipmunk aborts the process on 0
            raise ValueError(f"iterations must be from 1 to 1000, not {iterations}")
        space.iterations = iterations
        space.damping = w.damping
        space.gravity = w.gravity
        self.space = space
        self._by_ptr: dict = {}  # chipmunk's body pointer -> particle, for the contact callbacks
        if C_SETTERS:
            from pymunk._chipmunk import ffi

            self._c_query = (space._space, ffi.NULL, _cp.cpSpacePointQueryNearest, _cp.cpShapeGetSensor)
            self._out_bodies = (ffi.new("cpBody *[1]"), ffi.new("cpBody *[1]"))  # out-parameters, reused
            self._out_shapes = (ffi.new("cpShape *[1]"), ffi.new("cpShape *[1]"))
        self._shape_hits, self._arbiters = self._query_callbacks() if C_SETTERS else (None, None)
        self._uniform = uniform_source(self.rng)  # (f, state): f(state) is the next self.rng.random()
        self.gamma = w.gamma
        self._substeps = max(1, int(w.substeps))

        # Per kind: mass, moment, Brownian delta, kick scale, collision types and filters.
        self._delta = np.array([t.delta(w) for t in model.types], float)
        self._mass = np.array([t.mass for t in model.types], float)
        self._radius = np.array([t.shape.radius for t in model.types], float)
        self._radii = [t.shape.radius for t in model.types]  # (the same, as Python numbers for the event paths)
        self._moments = [self._moment(k) for k in range(n_kinds)]
        self._kind_mass = [float(t.mass) for t in model.types]
        self._kind_force = self._kick_forces(self.dt / self._substeps)
        self.brownian = bool(np.any(self._kind_force > 0))
        # The kick rows, in pymunk's body order: the engine's dynamic bodies in the order they were
        # added (a body never leaves the space: a destroyed one is parked, below), then the static body.
        self._rows_dirty = True  # rebuild every row from pymunk's ids (at the start, after set_value)
        self._row_scale = np.zeros(0)
        self._row_kind = np.zeros(0, dtype=np.int64)
        self._row_real = np.zeros(0, dtype=bool)
        self._row_kicked: np.ndarray | None = None
        self._kicked_stale = False  # a row turned kicked or unkicked since _row_kicked was made
        self._row_ids = np.zeros(0, dtype=np.int64)
        self._row_scale_by_n: dict[int, np.ndarray] = {}  # sub-step count -> row kick scales
        self._row_of: dict[int, int] = {}  # body id -> its row, for every body the engine ever added
        self._rows_dyn = 0  # the rows of the arrays that are dynamic bodies (the static body's follow)
        self._appended: list[int] = []  # ids of bodies added since the arrays were last extended
        self._row_pending: dict[int, int] = {}  # row -> kind, changed since the rows were last patched
        # Pools (issue 18): pymunk's cpSpaceRemoveShape walks the space's whole contact cache, so
        # removing a body costs time linear in N. A destroyed body is parked instead: it stays in the
        # space, colliding with nothing, at a spot of its own outside the arena, and the next body of
        # the same geometry reuses it. It waits one pymunk step first (_parking), in which pymunk
        # reports the end of its old contacts, so a reused body's contacts begin afresh.
        geometries: list = []
        for t in model.types:
            if (t.shape, t.sensor) not in geometries:
                geometries.append((t.shape, t.sensor))
        self._geometry = [geometries.index((t.shape, t.sensor)) for t in model.types]
        self._pools: list[list[tuple]] = [[] for _ in geometries]  # (body, shapes, id, last kind), ready
        self._parking: list[tuple] = []  # (geometry, body, shapes, id, last kind) parked since the last step
        reach = max((max(t.shape.radius, t.sensor or 0.0) for t in model.types), default=1.0)
        span = max(*w.size, 2 * w.arena.radius)
        self._park_gap = 2 * reach + 1.0
        self._park_origin = (-span / 2, -(2.5 * span + 10.0 + self._park_gap))  # below the thick walls
        self._retyped: list[tuple[Particle, int]] = []  # converted in place: contacts to settle after a step
        self._recipes: dict[int, tuple] = {}  # id(Transform) -> (it, ...): _recipe
        self._changes: dict[tuple[int, int], tuple] = {}  # (old kind, new kind) -> what to set: _differs
        # Geometries whose outlines are discs about the body's centre: turning the body moves none of them.
        self._round = [shape.kind == "circle" for shape, _ in geometries]
        self._bounds: dict[int, tuple] = {}  # kind -> where its centre may be: _spot_bounds
        self._sigmas: dict[int, float] = {}  # kind -> its stationary speed per axis: _thermal_velocity
        self._any_sensor = any(t.sensor for t in model.types)  # (else a query never finds a sensor)
        self._handled: set[tuple[int, int]] = set()  # collision-type pairs with lqa's contact callbacks
        self._get = batch.Buffer()
        self._set = batch.Buffer()

        watched = self.plan.watched_pairs
        self._kinds_filtered = any(t.sensor or t.passes for t in model.types)  # (_category)
        self._sensor_mask = self._sensor_masks(watched)
        self._sensor_filter = {k: pymunk.ShapeFilter(categories=self._category(k), mask=m)
                               for k, m in self._sensor_mask.items()}
        self._body_filter = [self._filter_for(k) for k in range(n_kinds)]
        if C_SETTERS:  # the same filters as chipmunk's structs, for the hot paths (c_filter)
            self._c_body_filter = [c_filter(f) for f in self._body_filter]
            self._c_sensor_filter = {k: c_filter(f) for k, f in self._sensor_filter.items()}
            self._c_nothing, self._c_probe = c_filter(NOTHING), c_filter(PROBE)
        self._guard_blocked: dict[tuple[int, int], tuple[Particle, Particle]] = {}
        self._angle_blocked: dict[tuple[int, int], tuple[Particle, Particle]] = {}
        self._angle_recheck = max(1, int(round(ANGLE_RECHECK / self.dt)))
        self._init_chemistry()  # the matching and scheduling state (lqa.engines.contact)
        self._stretched: tuple | None = None  # the most stretched bond at the last sample (for messages)
        self._angles = None
        if any(t.angle is not None for t in model.types):
            from lqa.engines.angles import AngleSprings

            self._angles = AngleSprings([t.angle for t in model.types])
        # Open systems: rules whose firings change the mass in the arena are accounted (mass_in, mass_out).
        self._open_rules = {i for i, r in enumerate(model.rules) if r.is_open and not r.is_source}
        self.refused_by_rule = np.zeros(len(model.rules), dtype=np.int64)  # bodies a source found no room for
        if max_move == "auto" and substeps_needed(model, self.dt):
            self.max_move = AUTO_MAX_MOVE
        self._install_handlers(watched)
        n = len(model.types)
        # Kinds whose shapes some contact callback watches: a body converted in place to one of them has
        # its contacts read after the next step (_settle_retyped); to another kind, it has none to read.
        handled_types = {c for pair in self._handled for c in pair}
        self._settles = [k + 1 in handled_types or n + k + 1 in handled_types for k in range(n)]
        self._tethered = [t.tether > 0 for t in model.types]
        self._arena = w.arena
        if w.boundary == "walls":
            self._add_walls()
        elif w.boundary == "circle":
            self._add_circle_wall()
        self._add_obstacles()

        kinds, xy, angles = place_seeded(model, self.seed, self.rng)  # once: lqa check placed them
        if len(kinds) >= MORTON_FROM:  # neighbours in space made one after another: neighbours in memory
            order = morton_order(np.asarray(xy, dtype=float).reshape(-1, 2))
            kinds, xy, angles = kinds[order], xy[order], angles[order]
        with gc_paused():
            for k, (x, y), a in zip(kinds.tolist(), xy.tolist(), angles.tolist()):
                self._new_particle(k, (x, y), a, (0.0, 0.0))
        # Brownian start: each body begins at the stationary temperature, not at rest.
        self._thermalize()
        self.invariants.mass_start = self.total_mass()

    # ---- set-up -------------------------------------------------------------
    def _kick_forces(self, dt: float) -> np.ndarray:
        """Per kind, the standard deviation of the force that delivers the velocity kick in a step of dt.

        With ``kick velocity`` it is instead the velocity added before the step: pymunk then damps
        it with the rest, ``v' = a (v + u)``, so ``u = s / a`` keeps the step the exact OU step.
        """
        if self.kick == "velocity":
            a = math.exp(-self.gamma * dt) if self.gamma > 0 else 1.0
            if a == 0:
                return np.zeros(len(self._delta))
            return np.array([kick_scale(d, m, self.gamma, dt) / a for d, m in zip(self._delta, self._mass)])
        return np.array([kick_scale(d, m, self.gamma, dt) * m / dt for d, m in zip(self._delta, self._mass)])

    def _sensor_masks(self, watched: set[tuple[int, int]]) -> dict[int, int]:
        """A sensor shape only meets the kinds its rules name: the rest cost the broadphase nothing."""
        masks = {}
        for k, t in enumerate(self.types):
            if t.sensor:
                partners = {b for a, b in watched if a == k}
                masks[k] = sum(self._category(b) for b in partners) if len(self.types) < 32 else ALL_CATEGORIES
        return masks

    def _filter_for(self, kind: int) -> pymunk.ShapeFilter:
        """``passes T``: bodies of this kind and of T move through each other (a permeable membrane)."""
        mask = ALL_CATEGORIES
        me = self.types[kind]
        if len(self.types) < 32:
            for i, t in enumerate(self.types):
                if t.name in me.passes or me.name in t.passes:
                    mask &= ~(1 << i)
        return pymunk.ShapeFilter(categories=self._category(kind), mask=mask)

    def _category(self, kind: int) -> int:
        """A kind's filter category. Categories only tell kinds apart for ``passes`` and sensors' masks:
        without those (or with 32 kinds or more) every kind has them all, so that a conversion in place
        has no filter to set (the same collisions and queries: a filter only rejects pairs)."""
        return 1 << kind if len(self.types) < 32 and self._kinds_filtered else ALL_CATEGORIES

    def _add_walls(self) -> None:
        """Walls as thick static boxes: a body would have to jump a whole arena width to tunnel."""
        w, h = self.model.world.size
        t = max(w, h)
        body = self.space.static_body
        for cx, cy, bw, bh in ((0, h / 2 + t / 2, w + 2 * t, t), (0, -h / 2 - t / 2, w + 2 * t, t),
                               (w / 2 + t / 2, 0, t, h), (-w / 2 - t / 2, 0, t, h)):
            box = pymunk.Poly(body, [(cx - bw / 2, cy - bh / 2), (cx + bw / 2, cy - bh / 2),
                                     (cx + bw / 2, cy + bh / 2), (cx - bw / 2, cy + bh / 2)])
            box.friction = 0.2
            self.space.add(box)

    def _add_circle_wall(self, pieces: int = 256) -> None:
        """A circular arena: a ring of thick static segments whose inner faces touch the circle from outside.

        Each chord's middle lies at R + thickness from the centre, so its inner
        face is at R; between middles the face bulges out by at most
        (R + t)(1/cos(pi/pieces) - 1), 0.0015 for R = 15 with 256 pieces.
        """
        radius = self.model.world.arena.radius
        t = max(1.0, radius / 4)  # thick, so a fast body cannot tunnel through in one step
        reach = (radius + t) / math.cos(math.pi / pieces)
        corners = [(reach * math.cos(2 * math.pi * i / pieces), reach * math.sin(2 * math.pi * i / pieces))
                   for i in range(pieces)]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            seg = pymunk.Segment(self.space.static_body, a, b, t)
            seg.friction = 0.2
            self.space.add(seg)

    def _add_obstacles(self) -> None:
        """Static obstacles of the model (lqa.lang.geometry.Obstacle): thick segments, discs and convex polygons."""
        body = self.space.static_body
        for ob in self.model.obstacles:
            if ob.kind == "segment":
                shape = pymunk.Segment(body, ob.points[0], ob.points[1], ob.radius)
            elif ob.kind == "circle":
                shape = pymunk.Circle(body, ob.radius, ob.points[0])
            else:
                shape = pymunk.Poly(body, list(ob.vertices))
            shape.friction, shape.elasticity = ob.friction, ob.elasticity
            self.space.add(shape)

    def _install_handlers(self, watched: set[tuple[int, int]]) -> None:
        n = len(self.types)
        raw = self._chipmunk_callbacks() if C_SETTERS else None
        self._raw_callbacks = raw  # (cffi frees a callback with its object: kept as long as the space)
        for a, b in watched:
            if a > b:
                continue
            pairs = [(a + 1, b + 1)]
            if self.types[a].sensor:
                pairs.append((n + a + 1, b + 1))
            if self.types[b].sensor and (a != b or not self.types[a].sensor):
                pairs.append((a + 1, n + b + 1))
            if a == b and self.types[a].sensor:
                pairs.append((a + 1, n + a + 1))
            for ca, cb in pairs:
                self.space.on_collision(ca, cb, begin=self._begin, separate=self._separate)
                handler = getattr(getattr(self.space, "_handlers", {}).get((ca, cb)), "_handler", None)
                if raw is not None and handler is not None:  # chipmunk calls lqa's callbacks, not pymunk's
                    handler.beginFunc, handler.separateFunc = raw
                self._handled.update(((ca, cb), (cb, ca)))

    def _query_callbacks(self) -> tuple:
        """C callbacks (cffi's ``ffi.callback``) for chipmunk's shape query and a body's arbiters, each
        with the list it fills: ``((hits, on_hit), (arbiters, on_arbiter))``, or ``(None, None)``
        where cffi cannot make callbacks. pymunk's own make a contact-point set of every hit and an
        ``Arbiter`` of every arbiter."""
        from pymunk._chipmunk import ffi

        hits: list = []
        arbiters: list = []
        try:
            on_hit = ffi.callback("void(cpShape *, cpContactPointSet *, void *)",
                                  lambda shape, points, data: hits.append(shape))
            on_arbiter = ffi.callback("void(cpBody *, cpArbiter *, void *)",
                                      lambda body, arbiter, data: arbiters.append(arbiter))
        except Exception:  # noqa: BLE001 - no executable memory for callbacks, say: pymunk's route
            return None, None
        return (hits, on_hit), (arbiters, on_arbiter)

    def _chipmunk_callbacks(self) -> tuple | None:
        """``begin`` and ``separate`` as chipmunk's own C callbacks (cffi's ``ffi.callback``), or None
        where cffi cannot make them. pymunk's route runs its wrapper and makes an ``Arbiter`` object
        before lqa's handler sees the contact: 10 000 instructions a callback, about one callback per
        event (docs/performance.md, events, the third round). These read the arbiter's bodies at once;
        what they note is what :meth:`_begin` and :meth:`_separate` note."""
        from pymunk._chipmunk import ffi

        get_bodies, (out_a, out_b), by_ptr = _cp.cpArbiterGetBodies, self._out_bodies, self._by_ptr
        touch, untouch = self._touch, self._untouch

        def begin(arbiter, space, data) -> None:
            get_bodies(arbiter, out_a, out_b)
            touch(by_ptr.get(out_a[0]), by_ptr.get(out_b[0]))

        def separate(arbiter, space, data) -> None:
            get_bodies(arbiter, out_a, out_b)
            pa = by_ptr.get(out_a[0])
            if pa is not None:  # (the contacts of a destroyed, parked body end here: nothing to note)
                untouch(pa, by_ptr.get(out_b[0]))

        try:
            kind = "void(cpArbiter *, cpSpace *, void *)"
            return ffi.callback(kind, begin), ffi.callback(kind, separate)
        except Exception:  # noqa: BLE001 - no executable memory for callbacks, say: pymunk's route
            return None

    # ---- contact bookkeeping (called from inside pymunk's step) -------------
    def _pair(self, arbiter: pymunk.Arbiter) -> tuple[Particle | None, Particle | None]:
        """The particles of an arbiter's two bodies (None for the walls and parked bodies). Read through
        chipmunk where it can be (2 us, against 11 us for pymunk's ``shapes`` and their ``body``)."""
        if C_SETTERS:
            out_a, out_b = self._out_bodies
            _cp.cpArbiterGetBodies(arbiter._arbiter, out_a, out_b)
            return self._by_ptr.get(out_a[0]), self._by_ptr.get(out_b[0])
        sa, sb = arbiter.shapes
        return self._by_body.get(sa.body), self._by_body.get(sb.body)

    def _begin(self, arbiter: pymunk.Arbiter, space, data) -> None:
        """pymunk's ``begin`` (where lqa's own C callbacks are not installed)."""
        pa, pb = self._pair(arbiter)
        self._touch(pa, pb)

    def _separate(self, arbiter: pymunk.Arbiter, space, data) -> None:
        pa, pb = self._pair(arbiter)
        self._untouch(pa, pb)

    def _touch(self, pa: Particle | None, pb: Particle | None) -> None:
        """A contact began: one more shape pair of pa and pb touches; a first one is a candidate."""
        if pa is None or pb is None or pa is pb:
            return
        n = pa.touching.get(pb, 0)
        pa.touching[pb] = n + 1
        pb.touching[pa] = n + 1
        if n == 0:
            self._candidates.append((pa, pb))

    def _untouch(self, pa: Particle | None, pb: Particle | None) -> None:
        """A contact ended (a destroyed body's contacts end here, with no particle)."""
        if pa is None or pb is None or pa is pb:
            return
        n = pa.touching.get(pb, 0) - 1
        if n > 0:
            pa.touching[pb] = n
            pb.touching[pa] = n
        else:
            pa.touching.pop(pb, None)
            pb.touching.pop(pa, None)
            if self._rate_armed:
                # A contact ended: the rate of each hub's rules changes; redraw it (memoryless).
                self._rearm(pa)
                self._rearm(pb)

    # ---- bodies -------------------------------------------------------------
    def _shapes_for(self, kind: int, body: pymunk.Body) -> list[pymunk.Shape]:
        t = self.types[kind]
        s = t.shape
        if s.kind == "circle":
            shape: pymunk.Shape = pymunk.Circle(body, s.size)
        else:
            shape = pymunk.Poly(body, s.vertices())
        shape.friction = t.friction
        shape.elasticity = t.elasticity
        shape.collision_type = kind + 1
        shape.filter = self._body_filter[kind]
        shapes = [shape]
        if t.sensor:
            sensor = pymunk.Circle(body, t.sensor)
            sensor.sensor = True
            sensor.collision_type = len(self.types) + kind + 1
            sensor.filter = pymunk.ShapeFilter(categories=self._category(kind), mask=self._sensor_mask[kind])
            shapes.append(sensor)
        return shapes

    def _moment(self, kind: int) -> float:
        t = self.types[kind]
        if t.shape.kind == "circle":
            return pymunk.moment_for_circle(t.mass, 0, t.shape.size)
        return pymunk.moment_for_poly(t.mass, t.shape.vertices())

    def _new_particle(self, kind: int, pos, angle: float, velocity) -> Particle:
        particles = self._particles
        if len(particles) >= MAX_BODIES:
            raise BodyLimit(f"the rules made more than {MAX_BODIES} bodies, the most a run holds "
                            f"(lqa/lang/limits.py); the run stops here")
        body, shapes, bid = self._body_for(kind, pos, angle, velocity)
        self._uid += 1
        p = Particle(self._uid, kind, body, bid)
        p.shapes = shapes
        self._by_body[body] = p
        if p.cp is not None:
            self._by_ptr[p.cp] = p
        self._by_id[bid] = p
        self._kind_by_id[bid] = kind
        self._row_pending[self._row_of[bid]] = kind  # (_set_row, inlined)
        particles[p.uid] = p
        if self._tethered[kind]:
            self._attach_tether(p)
        self._counts[kind] += 1
        self._graph_version += 1
        if kind in self._spont_total:
            self._schedule_spontaneous(p)
        return p

    def _body_for(self, kind: int, pos, angle: float, velocity) -> tuple[pymunk.Body, list[pymunk.Shape], int]:
        """A body and shapes of ``kind`` at ``pos``, in the space: a parked one of its geometry if there
        is one (set to the kind and reset: position, angle, velocity, spin, shapes' properties), else new."""
        pool = self._pools[self._geometry[kind]]
        if not pool:
            t = self.types[kind]
            body = pymunk.Body(t.mass, self._moment(kind))
            body.position = pos
            body.angle = angle
            body.velocity = velocity
            shapes = self._shapes_for(kind, body)
            self.space.add(body, *shapes)  # appended to pymunk's bodies: the next row
            bid = body.id
            self._row_of[bid] = len(self._row_of)
            self._appended.append(bid)
            return body, shapes, bid
        body, shapes, bid, last = pool.pop()
        if C_SETTERS:
            b = body._body
            if last != kind:  # (-1 after set_value: every property is set again)
                self._set_properties(b, shapes, last, kind)
            _cp.cpShapeSetFilter(shapes[0]._shape, self._c_body_filter[kind])
            if len(shapes) > 1:
                _cp.cpShapeSetFilter(shapes[1]._shape, self._c_sensor_filter[kind])
            # (put_body, inlined) queries see it at once, as an added body
            _cp.cpBodySetPosition(b, pos)
            _cp.cpBodySetAngle(b, angle)
            _cp.cpBodySetVelocity(b, velocity)
            _cp.cpBodySetAngularVelocity(b, 0.0)
            _cp.cpSpaceReindexShapesForBody(self._c_query[0], b)
            return body, shapes, bid
        if last != kind:
            t = self.types[kind]
            set_mass(body, t.mass, self._moments[kind])
            set_shape(shapes[0], t.friction, t.elasticity, kind + 1)
            if t.sensor:
                shapes[1].collision_type = len(self.types) + kind + 1
        set_filter(shapes[0], self._body_filter[kind])
        if len(shapes) > 1:
            set_filter(shapes[1], self._sensor_filter[kind])
        put_body(self.space, body, pos, angle, velocity, 0.0)
        return body, shapes, bid

    def _differs(self, old: int, new: int) -> tuple[bool, bool, bool, bool]:
        """What a body of kind ``old`` must have set to be of kind ``new``, worked out once per pair:
        (mass and moment, friction, elasticity, filters); everything for ``old`` -1 (a property changed).

        A shape always holds its kind's values, so a property that two kinds share is not set again
        (one cffi call less each: 600 to 1 300 instructions).
        """
        got = self._changes.get((old, new))
        if got is None:
            if old < 0:
                got = (True, True, True, True)
            else:
                a, b = self.types[old], self.types[new]
                got = (self._kind_mass[old] != self._kind_mass[new] or self._moments[old] != self._moments[new],
                       a.friction != b.friction, a.elasticity != b.elasticity,
                       self._body_filter[old] != self._body_filter[new]
                       or self._sensor_filter.get(old) != self._sensor_filter.get(new))
            self._changes[(old, new)] = got
        return got

    def _set_properties(self, b, shapes: list[pymunk.Shape], old: int, kind: int, filters: bool = False) -> None:
        """Through chipmunk: the mass, moment, friction, elasticity and collision types of ``kind`` on a
        body (chipmunk's ``b``) and its shapes that hold those of kind ``old`` (-1: unknown), and with
        ``filters`` its filters too."""
        mass, friction, elasticity, filter_differs = self._changes.get((old, kind)) or self._differs(old, kind)
        if mass:
            _cp.cpBodySetMass(b, self._kind_mass[kind])
            _cp.cpBodySetMoment(b, self._moments[kind])
        raw = shapes[0]._shape
        t = self.types[kind]
        if friction:
            _cp.cpShapeSetFriction(raw, t.friction)
        if elasticity:
            _cp.cpShapeSetElasticity(raw, t.elasticity)
        _cp.cpShapeSetCollisionType(raw, kind + 1)
        if len(shapes) > 1:
            _cp.cpShapeSetCollisionType(shapes[1]._shape, len(self.types) + kind + 1)
        if filters and filter_differs:
            _cp.cpShapeSetFilter(raw, self._c_body_filter[kind])
            if len(shapes) > 1:
                _cp.cpShapeSetFilter(shapes[1]._shape, self._c_sensor_filter[kind])

    def _park(self, kind: int, body: pymunk.Body, shapes: list[pymunk.Shape], bid: int) -> None:
        """Take a body out of the world without removing it from the space (O(log N), not O(N)).

        It collides with and is found by nothing (a filter of no categories), rests at a spot of its
        own below the arena (bodies never stack, so the broadphase finds no pairs among them) at rest,
        gets no kick (its row's kind is -1), and is reused after the next step
        (:meth:`_after_pymunk_step`). A body whose outlines are all discs about its centre keeps its
        angle and spin (which move no outline of it; they are set when it is reused).
        """
        row = self._row_of[bid]
        x0, y0 = self._park_origin
        gap = self._park_gap
        spot = (x0 + (row % 1024) * gap, y0 - (row // 1024) * gap)
        geometry = self._geometry[kind]
        if C_SETTERS:
            nothing = self._c_nothing
            for shape in shapes:
                _cp.cpShapeSetFilter(shape._shape, nothing)
            b = body._body
            _cp.cpBodySetPosition(b, spot)
            _cp.cpBodySetVelocity(b, (0.0, 0.0))
            if not self._round[geometry]:
                _cp.cpBodySetAngle(b, 0.0)
                _cp.cpBodySetAngularVelocity(b, 0.0)
            _cp.cpSpaceReindexShapesForBody(self._c_query[0], b)
        else:
            for shape in shapes:
                shape.filter = NOTHING
            if self._round[geometry]:
                body.position, body.velocity = spot, (0.0, 0.0)
                self.space.reindex_shapes_for_body(body)
            else:
                put_body(self.space, body, spot, 0.0, (0.0, 0.0), 0.0)
        self._row_pending[row] = -1  # (_set_row, inlined)
        self._parking.append((geometry, body, shapes, bid, kind))

    def _after_pymunk_step(self) -> None:
        """Bodies parked before this step have had their contacts' ends reported: they may be reused."""
        pools = self._pools
        for geometry, body, shapes, bid, kind in self._parking:
            pools[geometry].append((body, shapes, bid, kind))
        self._parking.clear()

    def _end_contacts(self, p: Particle) -> None:
        """p's contacts end now, as pymunk's ``separate`` would report them (p leaves, or changes kind)."""
        touching = p.touching
        if touching:
            if self._rate_armed:
                for q in list(touching):
                    q.touching.pop(p, None)
                    self._rearm(q)  # its rated rules lost a partner: redraw (memoryless)
            else:
                for q in touching:
                    del q.touching[p]
            touching.clear()
        if self._armed_by_uid:
            self._disarm(p)

    def _attach_tether(self, p: Particle) -> None:
        """``tether F``: a zero-length spring of stiffness F to where the body is now."""
        f = self.types[p.kind].tether
        if f > 0:
            if getattr(self.space, "_static_body", True) is None:
                self._rows_dirty = True  # pymunk makes its static body now: a row after the dynamic ones
            spring = pymunk.DampedSpring(self.space.static_body, p.body, tuple(p.body.position), (0, 0), 0.0, f, 0.0)
            p.tether = spring
            self.space.add(spring)

    def _detach(self, p: Particle) -> None:
        """Remove a particle's bonds and tether (its bonds die with it or with its old kind)."""
        for other in list(p.bonds):
            self._unbond(p, other)
        if p.tether is not None:
            self.space.remove(p.tether)
            p.tether = None

    def _destroy(self, p: Particle) -> None:
        """A body leaves the world: its bonds and contacts end, and its pymunk body is parked for reuse."""
        if p.bonds or p.tether is not None:
            self._detach(p)
        if p.touching or self._armed_by_uid:
            self._end_contacts(p)
        p.alive = False
        p.version += 1
        body, bid, kind = p.body, p.bid, p.kind
        del self._by_body[body]
        if p.cp is not None:
            del self._by_ptr[p.cp]
        del self._by_id[bid]
        del self._kind_by_id[bid]
        del self._particles[p.uid]
        self._counts[kind] -= 1
        self._graph_version += 1
        self._park(kind, body, p.shapes, bid)

    def _convert(self, p: Particle, kind: int, keep_bonds: bool = False) -> None:
        """Change a body's type: same body and position, new shape and mass.

        It loses its bonds, except in rules that write bonds (``keep_bonds``), where a
        body is an atom changing state: it keeps the bonds the rule does not break.
        When the old and new kinds have the same geometry the shapes are retyped in
        place (:meth:`_retype`). Otherwise the particle moves to a body of the new
        geometry (a parked one, or a new one) at the same place, angle and velocity,
        and its old body is parked (:meth:`_swap_body`); only a body that keeps bonds
        (whose joints hold its pymunk body) has its shapes removed and new ones
        added, which makes chipmunk scan every cached contact of the space.
        """
        if keep_bonds:
            if p.tether is not None:
                self.space.remove(p.tether)
                p.tether = None
        elif p.bonds or p.tether is not None:
            self._detach(p)
        geometry = self._geometry
        if geometry[p.kind] == geometry[kind]:
            self._retype(p, kind)
        else:
            old_kind = p.kind
            if p.bonds:
                self.space.remove(*p.shapes)
                self._set_kind(p, kind)
                p.shapes = self._shapes_for(kind, p.body)
                self.space.add(*p.shapes)
            else:
                self._swap_body(p, kind)
            if self._radii[kind] > self._radii[old_kind]:
                self._make_room(p)
        if self._tethered[kind]:
            self._attach_tether(p)
        if kind in self._spont_total:
            self._schedule_spontaneous(p)
        if p.bonds:
            if self._angles is not None:
                self._angles.changed(p)
            if self.plan.pair_rules:
                for q in p.bonds:  # the old kinds' pair events are stale (version); the new kinds' start now
                    self._schedule_pair(p, q)

    def _clamp_inside(self, body: pymunk.Body, r: float) -> None:
        """Keep a centre at least r from the walls (or at the arena's middle if it is narrower than 2r)."""
        if self.model.world.boundary == "circle":
            c, radius = pymunk.Vec2d(*self._arena.center), max(self._arena.radius - r, 0.0)
            d = body.position - c
            if d.length > radius:
                body.position = c + (d.normalized() * radius if d.length > 0 else d)
                self.space.reindex_shapes_for_body(body)
            return
        if self.model.world.boundary != "walls":
            return
        w, h = self.model.world.size
        if C_SETTERS:
            xy = _cp.cpBodyGetPosition(body._body)
            x, y = xy.x, xy.y
        else:
            x, y = body.position
        hx, hy = max(w / 2 - r, 0.0), max(h / 2 - r, 0.0)
        cx, cy = min(max(x, -hx), hx), min(max(y, -hy), hy)
        if (cx, cy) != (x, y):
            body.position = (cx, cy)
            self.space.reindex_shapes_for_body(body)

    def _overlapping(self, p: Particle) -> list[Particle]:
        """Bodies whose outlines overlap p's outline (sensors and walls aside), in the order chipmunk
        finds them. Through chipmunk's shape query with a callback of lqa's where it can (pymunk's
        builds a contact-point set of every overlap: a body that grows overlaps two or three)."""
        if C_SETTERS and self._shape_hits is not None:
            hits, callback = self._shape_hits
            hits.clear()
            _cp.cpSpaceShapeQuery(self._c_query[0], p.shapes[0]._shape, callback, self._c_query[1])
            by_ptr, body_of, sensor = self._by_ptr, _cp.cpShapeGetBody, _cp.cpShapeGetSensor
            out = []
            for shape in hits:
                other = by_ptr.get(body_of(shape))
                if other is not None and other is not p and not sensor(shape) and other not in out:
                    out.append(other)
            return out
        out = []
        for q in self.space.shape_query(p.shapes[0]):
            other = self._by_body.get(q.shape.body)
            if other is not None and other is not p and not q.shape.sensor and other not in out:
                out.append(other)
        return out

    def _make_room(self, p: Particle) -> None:
        """A body that grew in place: keep it inside the walls, and out of the bodies it swallowed.

        A neighbour whose centre the grown outline now covers has no sensible way
        out, and the solver would throw it hard (through a wall, in a crowd): it is
        put at touching distance on its own side instead, inside the walls.
        Shallower overlaps are left to the solver, which undoes them gently.
        """
        r = self._radii[p.kind]
        self._clamp_inside(p.body, r)
        inner = self.types[p.kind].shape.inradius
        pos = p.body.position
        for q in self._overlapping(p):
            if q.cp is not None:  # (the common case, a neighbour left to the solver, without Vec2d objects)
                xy = _cp.cpBodyGetPosition(q.cp)
                dx, dy = xy.x - pos.x, xy.y - pos.y
                if math.sqrt(dx**2 + dy**2) >= inner:  # (Vec2d.length's arithmetic)
                    continue
            d = q.body.position - pos
            if d.length >= inner:
                continue
            if d.length < 1e-9:
                a = float(self.rng.uniform(0, 2 * math.pi))
                d = pymunk.Vec2d(math.cos(a), math.sin(a))
            rq = self.types[q.kind].shape.radius
            q.body.position = pos + d.normalized() * (r + rq)
            self.space.reindex_shapes_for_body(q.body)
            self._clamp_inside(q.body, rq)

    def _set_kind(self, p: Particle, kind: int, body_ready: bool = False) -> None:
        self._counts[p.kind] -= 1
        p.kind = kind
        p.version += 1
        if not body_ready:
            set_mass(p.body, self.types[kind].mass, self._moments[kind])
        self._counts[kind] += 1
        self._kind_by_id[p.bid] = kind
        self._row_pending[self._row_of[p.bid]] = kind  # (_set_row, inlined)
        self._graph_version += 1

    def _swap_body(self, p: Particle, kind: int) -> None:
        """A change of shape without removals: p moves to a body of the new kind's geometry, placed
        where its old body is (angle, velocity and spin too); the old body is parked. p's contacts
        end now and the new body's begin after the next step, as a removal and an addition report them."""
        old_kind, old_body, old_shapes, old_bid = p.kind, p.body, p.shapes, p.bid
        if p.touching or self._armed_by_uid:
            self._end_contacts(p)
        if C_SETTERS:
            b = p.cp
            xy, v = _cp.cpBodyGetPosition(b), _cp.cpBodyGetVelocity(b)
            spin = _cp.cpBodyGetAngularVelocity(b)
            body, shapes, bid = self._body_for(kind, (xy.x, xy.y), _cp.cpBodyGetAngle(b), (v.x, v.y))
            if spin:
                _cp.cpBodySetAngularVelocity(body._body, spin)
            del self._by_ptr[b]
        else:
            spin = old_body.angular_velocity
            body, shapes, bid = self._body_for(kind, tuple(old_body.position), old_body.angle,
                                               tuple(old_body.velocity))
            if spin:
                body.angular_velocity = spin
        del self._by_body[old_body]
        del self._by_id[old_bid]
        del self._kind_by_id[old_bid]
        p.body, p.shapes, p.bid = body, shapes, bid
        self._by_body[body] = p
        if C_SETTERS:
            p.cp = body._body
            self._by_ptr[p.cp] = p
        self._by_id[bid] = p
        self._set_kind(p, kind, body_ready=True)
        self._park(old_kind, old_body, old_shapes, old_bid)

    def _same_geometry(self, a: int, b: int) -> bool:
        ta, tb = self.types[a], self.types[b]
        return ta.shape == tb.shape and ta.sensor == tb.sensor

    def _retype(self, p: Particle, kind: int) -> None:
        """Convert in place: new collision types, filters, friction and mass on the same shapes.

        The contact bookkeeping is made to read as if the shapes had been removed and
        added again: the old kind's contacts end now (as ``separate`` would report),
        and the contacts that the new kind's rules watch begin after the next step
        (as ``begin`` would report), in :meth:`_settle_retyped`. Chipmunk keeps the
        contacts themselves, with their warm-started impulses, so the trajectory
        after the conversion differs from that of a removal, not its statistics.
        """
        if p.touching or self._armed_by_uid:
            self._end_contacts(p)
        old = p.kind
        if C_SETTERS:  # only the properties that differ are set (_differs)
            self._set_kind(p, kind, body_ready=True)
            self._set_properties(p.cp, p.shapes, old, kind, filters=True)
        else:
            t = self.types[kind]
            self._set_kind(p, kind, body_ready=self.types[old].mass == t.mass)  # the same geometry: moment
            set_shape(p.shapes[0], t.friction, t.elasticity, kind + 1)
            set_filter(p.shapes[0], self._body_filter[kind])
            if t.sensor:
                sensor = p.shapes[1]
                sensor.collision_type = len(self.types) + kind + 1
                set_filter(sensor, self._sensor_filter[kind])
        if self._settles[kind]:  # (a kind that no handled pair names has no contacts to settle)
            self._retyped.append((p, p.version))

    def _arbiter_partners(self, p: Particle) -> list[Particle | None]:
        """The bodies at the other end of p's arbiters whose shape pair a contact callback watches
        (None for one that is no particle), in chipmunk's order of p's arbiters."""
        handled = self._handled
        out: list[Particle | None] = []
        if C_SETTERS and self._arbiters is not None:  # through chipmunk, without pymunk's Arbiter objects
            arbiters, callback = self._arbiters
            arbiters.clear()
            _cp.cpBodyEachArbiter(p.cp, callback, self._c_query[1])
            if not self._any_sensor:  # a body has one shape, whose collision type is its kind's + 1
                out_a, out_b = self._out_bodies
                bodies_of, by_ptr = _cp.cpArbiterGetBodies, self._by_ptr
                for arb in arbiters:
                    bodies_of(arb, out_a, out_b)
                    a, b = by_ptr.get(out_a[0]), by_ptr.get(out_b[0])
                    # (a wall's or a parked body's shape has a type no callback watches: no particle here)
                    if a is not None and b is not None and (a.kind + 1, b.kind + 1) in handled:
                        out.append(b if a is p else a)
                return out
            out_a, out_b = self._out_shapes
            shapes_of, type_of, body_of, by_ptr = (_cp.cpArbiterGetShapes, _cp.cpShapeGetCollisionType,
                                                   _cp.cpShapeGetBody, self._by_ptr)
            for arb in arbiters:
                shapes_of(arb, out_a, out_b)
                sa, sb = out_a[0], out_b[0]
                if (type_of(sa), type_of(sb)) in handled:
                    a, b = by_ptr.get(body_of(sa)), by_ptr.get(body_of(sb))
                    out.append(b if a is p else a)
            return out
        by_body = self._by_body

        def note(arb: pymunk.Arbiter) -> None:
            sa, sb = arb.shapes
            if (sa.collision_type, sb.collision_type) in handled:
                out.append(by_body.get(sb.body if sa.body is p.body else sa.body))

        p.body.each_arbiter(note)
        return out

    def _settle_retyped(self) -> None:
        """After a step: the watched contacts of bodies retyped before it, as ``begin`` would give them.

        A contact that lasted through the conversion raises no ``begin`` (chipmunk
        updates its handler silently), and one that ended in that step was reported
        to the old kind's handler: both are read here from the body's arbiters.
        """
        for p, version in self._retyped:
            if not p.alive or p.version != version:
                continue
            found: dict[Particle, int] = {}
            for q in self._arbiter_partners(p):
                if q is not None and q is not p:
                    found[q] = found.get(q, 0) + 1
            for q in list(p.touching):
                if q not in found:
                    del p.touching[q]
                    q.touching.pop(p, None)
            for q, n in found.items():
                if q not in p.touching:
                    self._candidates.append((p, q))
                p.touching[q] = n
                q.touching[p] = n
        self._retyped.clear()

    def _free_spot(self, kind: int, site: tuple[float, float], near: float) -> tuple[float, float]:
        """A position near ``site`` where a new body of ``kind`` overlaps nothing (or the site itself).

        The spots tried lie on rings ever further from the site (8, 12, 16, 20 spots, the first at
        touching distance ``near``), from an angle drawn at random; the first inside the arena that
        no outline comes within the body's radius of is taken.
        """
        r = self._radii[kind]
        next_double, state = self._uniform
        start = next_double(state) * TWO_PI  # (rng.random() * 2 pi: rng.uniform(0, 2 pi)'s draw and value)
        sx, sy = site
        cos, sin = math.cos, math.sin
        if C_SETTERS:  # _first_free's loop, inlined: a search tries 7 spots on average at area fraction 0.3
            raw, null, nearest, sensor = self._c_query
            probe = self._c_probe
            hw, hh, disc, cx, cy, inside = self._spot_bounds(kind)
            sensors = self._any_sensor
            for ring, angles in enumerate(RING_ANGLES):
                dist = near + r * (1.05 + 0.9 * ring)
                for a in angles:
                    a += start
                    x, y = sx + dist * cos(a), sy + dist * sin(a)
                    if not (-hw <= x <= hw and -hh <= y <= hh) or (disc and (x - cx) ** 2 + (y - cy) ** 2 > inside):
                        continue
                    shape = nearest(raw, (x, y), r, probe, null)
                    if not shape or (sensors and sensor(shape) and self._only_sensors((x, y), r)):
                        return (x, y)
        else:
            spot = self._first_free(kind, ((sx + (near + r * (1.05 + 0.9 * ring)) * cos(start + a),
                                            sy + (near + r * (1.05 + 0.9 * ring)) * sin(start + a))
                                           for ring, angles in enumerate(RING_ANGLES) for a in angles))
            if spot is not None:
                return spot
        w, h = self.model.world.size
        x, y = min(max(site[0], -w / 2 + r), w / 2 - r), min(max(site[1], -h / 2 + r), h / 2 - r)
        a = self._arena
        if a.kind == "disc" and not a.contains(x, y, r):  # pull it in along the radius
            dx, dy = x - a.center[0], y - a.center[1]
            k = max(a.radius - r, 0.0) / max(math.hypot(dx, dy), 1e-12)
            x, y = a.center[0] + dx * k, a.center[1] + dy * k
        return (x, y)

    def _spot_bounds(self, kind: int) -> tuple:
        """Where the centre of a body of this kind may be: (half width, half height, in a disc?, the
        disc's centre x, y, and its squared radius less the body's), worked out once per kind."""
        got = self._bounds.get(kind)
        if got is None:
            r = self.types[kind].shape.radius
            w, h = self.model.world.size
            arena = self._arena  # (a box arena is the world's box about the origin)
            got = self._bounds[kind] = (w / 2 - r, h / 2 - r, arena.kind == "disc", *arena.center,
                                        max(arena.radius - r, 0.0) ** 2)
        return got

    def _only_sensors(self, xy: tuple[float, float], r: float) -> bool:
        """No outline but sensors within r of the point (the nearest-point query finds sensors too)."""
        return not any(not q.shape.sensor for q in self.space.point_query(xy, r, PROBE))

    # ---- bonds --------------------------------------------------------------
    def _bond(self, a: Particle, b: Particle, spec_kind: int | None = None) -> None:
        """Join two bodies with the joint of ``spec_kind``'s type (a's, unless a rule says)."""
        spec = self.types[a.kind if spec_kind is None else spec_kind].bond
        ba, bb = a.body, b.body
        # Rest length: the centre distance at which the two shapes just touch. The distance at
        # the moment of bonding would include the overlap of that step, so it shrinks as dt grows.
        rest = (ba.position - bb.position).length
        if b in a.touching:
            try:
                contact = a.shapes[0].shapes_collide(b.shapes[0])
            except AssertionError:  # pymunk asserts when outlines do not meet (a sensor contact)
                contact = None
            if contact is not None and contact.points:
                rest += max(0.0, -min(pt.distance for pt in contact.points))
        # Bodies a rule bonds without their outlines touching (a sensor's reach, A.B + C -> A + B.C,
        # created products) keep the distance they have: a shorter rest length would start the bond
        # stretched past what the bond_stretch invariant allows, and pymunk's shapes_collide fails on a gap.
        if spec.kind == "pin":
            c: pymunk.Constraint = pymunk.PinJoint(ba, bb)
        elif spec.kind == "slide":
            c = pymunk.SlideJoint(ba, bb, (0, 0), (0, 0), spec.min, spec.max)
        else:
            # Box2D's soft distance joint in pymunk terms: stiffness and damping from
            # frequency and damping ratio over the pair's reduced mass.
            m = ba.mass * bb.mass / (ba.mass + bb.mass)
            omega = 2 * math.pi * spec.frequency
            c = pymunk.DampedSpring(ba, bb, (0, 0), (0, 0), rest, m * omega**2, 2 * m * spec.damping_ratio * omega)
        c.collide_bodies = False  # as Box2D's joints: bonded neighbours do not collide
        self.space.add(c)
        a.bonds[b] = c
        b.bonds[a] = c
        self.n_bonds += 1
        self._graph_version += 1
        if self._angles is not None:
            self._angles.bonded(a, b)
        if self.plan.pair_rules:
            self._schedule_pair(a, b)

    def _unbond(self, a: Particle, b: Particle) -> None:
        if self._angles is not None:
            self._angles.unbonded(a, b)
        c = a.bonds.pop(b)
        del b.bonds[a]
        self.space.remove(c)
        self.n_bonds -= 1
        self._graph_version += 1
        # Freed valence can let touching pairs bond, and guards blocked before may pass now.
        for p in (a, b):
            for q in p.touching:
                self._candidates.append((p, q))
        if self._guard_blocked:
            self._candidates.extend(self._guard_blocked.values())
            self._guard_blocked.clear()

    def _position(self, p: Particle) -> tuple[float, float]:
        if p.cp is not None:
            xy = _cp.cpBodyGetPosition(p.cp)
            return (xy.x, xy.y)
        return tuple(p.body.position)

    @staticmethod
    def _angles_ok(a: Particle, b: Particle, min_angle: float) -> bool:
        """Varela's rule at a: the new bond a-b makes at least ``min_angle`` degrees with a's other bonds."""
        if not a.bonds:
            return True
        return bondgraph.angle_ok(tuple(a.body.position), tuple(b.body.position),
                                  (tuple(q.body.position) for q in a.bonds), min_angle)

    # ---- reactions ----------------------------------------------------------
    def _transform(self, index: int, tr: Transform, bodies: list[Particle], keep_bonds: bool = False,
                   thermal_start: bool = True) -> list[Particle]:
        """Destroy, convert and create as ``tr`` says, carrying the changed bodies' momentum to the
        products and accounting an open rule's mass; returns the bodies created.

        ``thermal_start``: a body made from nothing (no reactant changed) starts at the temperature
        rather than at rest.
        """
        recipe = self._recipes.get(id(tr))
        if recipe is None or recipe[0] is not tr:
            recipe = self._recipe(tr)
        _, changed_slots, new_mass, near = recipe
        momentum_x = momentum_y = mass = cx = cy = 0.0
        kind_mass = self._kind_mass  # (a body's mass is its kind's, set where it is made or converted)
        create = tr.create
        fast = C_SETTERS  # chipmunk's getters and setters, on the particles' own chipmunk bodies
        if not create:  # no site needed, and no momentum without products: only what is needed is read
            for s in changed_slots:
                p = bodies[s]
                m = kind_mass[p.kind]
                if new_mass:
                    if fast:
                        xy = _cp.cpBodyGetVelocity(p.cp)
                        vx, vy = xy.x, xy.y
                    else:
                        vx, vy = body_velocity(p.body)
                    momentum_x += m * vx
                    momentum_y += m * vy
                mass += m
            site = None
        else:
            for s in changed_slots:
                p = bodies[s]
                m = kind_mass[p.kind]
                if fast:
                    xy, at = _cp.cpBodyGetVelocity(p.cp), _cp.cpBodyGetPosition(p.cp)
                    vx, vy, x, y = xy.x, xy.y, at.x, at.y
                else:
                    _, vx, vy, x, y = mass_momentum_centre(p.body)
                momentum_x += m * vx
                momentum_y += m * vy
                cx += m * x
                cy += m * y
                mass += m
            site = (cx / mass, cy / mass) if mass else self._position(bodies[0])
        v = (momentum_x / new_mass, momentum_y / new_mass) if new_mass else (0.0, 0.0)
        if index in self._open_rules:  # an open rule: the difference enters or leaves the system
            self._account(new_mass - mass)
        for s in tr.destroy:
            self._destroy(bodies[s])
        for s, k in tr.convert:
            p = bodies[s]
            self._convert(p, k, keep_bonds=keep_bonds)
            if fast:
                _cp.cpBodySetVelocity(p.cp, v)  # (after _convert: a change of shape moves p to another body)
            else:
                set_velocity(p.body, v)
        if not create:
            return []
        created = []
        next_double, state = self._uniform
        for k in create:
            pos = self._free_spot(k, site, near)
            # Made from nothing (X -> 2X open): no momentum to share, so it starts at the temperature.
            vel = v if mass or not thermal_start else self._thermal_velocity(k)
            created.append(self._new_particle(k, pos, next_double(state) * TWO_PI, vel))
        return created

    def _recipe(self, tr: Transform) -> tuple:
        """What an event of ``tr`` needs every time, worked out once: the slots that change, the products'
        mass, and how far from the site created bodies go (the largest converted radius)."""
        changed = tuple(s for s in range(len(tr.slots)) if s not in tr.keep)
        new_mass = sum(self.types[k].mass for _, k in tr.convert) + sum(self.types[k].mass for k in tr.create)
        near = max((self.types[k].shape.radius for _, k in tr.convert), default=0.0)
        recipe = self._recipes[id(tr)] = (tr, changed, new_mass, near)
        return recipe

    # ---- open systems: sources, and the mass that enters and leaves -----------
    def _account(self, dm: float) -> None:
        self.invariants.account(dm)

    def _thermal_velocity(self, kind: int) -> tuple[float, float]:
        """A velocity drawn from the stationary distribution of a free body of this kind."""
        sigma = self._sigmas.get(kind)
        if sigma is None:
            sigma = self._sigmas[kind] = float(stationary_sigma(self._delta[kind], self._mass[kind], self.gamma))
        if sigma <= 0:
            return (0.0, 0.0)
        vx, vy = self.rng.standard_normal(2).tolist()  # (the same draws and products as an array's)
        return (vx * sigma, vy * sigma)

    def _random_free_spot(self, kind: int, region, tries: int = SOURCE_TRIES) -> tuple[float, float] | None:
        """A uniform random point of the region where a body of this kind overlaps no outline, or None."""
        return self._first_free(kind, self._random_points(region, tries, self._radii[kind]))

    def _random_points(self, region, n: int, margin: float):
        """``region.sample(self.rng, n, margin)``'s points, as (x, y) pairs. A box's are worked out from one
        array of draws as numpy's ``uniform`` works them out (``low + (high - low) * u``, then the centre
        added), and only as far as they are read: the same draws, the same doubles, without the four
        array operations (a source's new body usually takes the first or second point)."""
        if region.kind != "box":
            xs, ys = region.sample(self.rng, n, margin=margin)
            return zip(xs.tolist(), ys.tolist())
        cx, cy = region.center
        hw, hh = max(region.size[0] / 2 - margin, 0.0), max(region.size[1] / 2 - margin, 0.0)
        u = self.rng.random(2 * n).tolist()  # (xs from the first n draws, ys from the next n, as sample's)
        sx, sy = hw - -hw, hh - -hh
        return ((cx + (-hw + sx * u[i]), cy + (-hh + sy * u[n + i])) for i in range(n))

    def _first_free(self, kind: int, points) -> tuple[float, float] | None:
        """The first of ``points`` inside the arena where a body of this kind would overlap no outline."""
        r = self._radii[kind]
        hw, hh, disc, cx, cy, inside = self._spot_bounds(kind)
        # The outlines within r of the point are those a disc of radius r there would overlap: a
        # point query (no probe body to make, no contact sets built as a shape query does), and
        # chipmunk's own nearest-point query where it can be called directly (1.3 us, not 5.4), with
        # the filter made into chipmunk's struct once. (Testing each point first against the outlines
        # that blocked earlier ones was measured: it saves 9 % of the queries' cost, not worth it.)
        raw, null, nearest, sensor = self._c_query if C_SETTERS else (None, None, None, None)
        probe = self._c_probe if C_SETTERS else PROBE
        for x, y in points:
            if abs(x) > hw or abs(y) > hh or (disc and (x - cx) ** 2 + (y - cy) ** 2 > inside):
                continue
            if raw is not None:
                shape = nearest(raw, (x, y), r, probe, null)
                if not shape:
                    return (x, y)
                hit_sensor = sensor(shape)
            else:
                hit = self.space.point_query_nearest((x, y), r, PROBE)
                if hit is None:
                    return (x, y)
                hit_sensor = hit.shape.sensor
            if hit_sensor and self._only_sensors((x, y), r):
                return (x, y)
        return None

    def _feed(self) -> None:
        """Sources fire a Poisson(k * area * dt) number of times this step: exact for any dt."""
        next_double, state = self._uniform
        for sp in self.plan.sources:
            n = int(self.rng.poisson(sp.rate * sp.region.area * self.dt))
            missed = 0  # bodies in a row this step that found no room
            for fired in range(n):
                if missed >= SOURCE_FULL:
                    # The region gave no room to SOURCE_FULL bodies in a row (SOURCE_FULL * SOURCE_TRIES
                    # random spots): it is full for this step, and the rest of its firings are refused
                    # in one count, so a source of 10^6 a second into a full arena costs a step what a
                    # few refusals cost.
                    rest = (n - fired) * len(sp.create)
                    self.refused_by_rule[sp.index] += rest
                    self.invariants.refused += rest
                    self.events[sp.index] += n - fired
                    break
                for k in sp.create:
                    pos = self._random_free_spot(k, sp.region)
                    if pos is None:
                        missed += 1
                        self.refused_by_rule[sp.index] += 1
                        self.invariants.refused += 1
                        continue
                    missed = 0
                    self._new_particle(k, pos, next_double(state) * TWO_PI, self._thermal_velocity(k))
                    self._account(self.types[k].mass)
                self.events[sp.index] += 1

    # ---- stepping -----------------------------------------------------------
    def _rebuild_rows(self, ids: np.ndarray) -> None:
        """Every row from scratch, from body ids in pymunk's order: kind, kick scale, and which row is
        whose. The rows are kept up to date by :meth:`_set_row` and :meth:`_extend_rows` in between."""
        # pymunk's batch also lists the space's static body (it holds the walls): kind -1, never kicked,
        # as are parked bodies (absent from _kind_by_id).
        id_list = ids.tolist()
        kinds = np.fromiter(map(self._kind_by_id.get, id_list, repeat(-1, ids.size)), dtype=np.int64,
                            count=ids.size)
        self._row_kind = kinds
        self._row_real = kinds >= 0
        self._row_ids = ids.copy()
        mine = self._row_of
        self._row_of = {bid: row for row, bid in enumerate(id_list) if bid in mine}
        self._rows_dyn = len(self._row_of)
        if self._rows_dyn != len(mine) or any(b not in self._row_of for b in id_list[:self._rows_dyn]):
            # Not the layout that _extend_rows assumes (the engine's bodies first, in the order added):
            # a pymunk that orders its bodies otherwise; rebuild at every change rather than be wrong.
            self._rows_dyn = -1
        self._appended.clear()
        self._row_pending.clear()
        self._rows_dirty = False
        self._rescale_rows()

    def _rescale_rows(self) -> None:
        # (kind -1 picks the appended 0: the static body, also in a model with no types at all)
        self._force_of = np.append(self._kind_force, 0.0)  # kind -> kick scale, -1 (parked, static) -> 0
        force = np.where(self._row_real, self._force_of[self._row_kind], 0.0)
        self._row_scale = np.repeat(force, 2)
        self._n_kicked = 2 * int(np.count_nonzero(force))  # nonzero scales (kept by _patch_rows, _extend_rows)
        self._row_scale_by_n = {}
        self._kicked_stale = True

    def _set_row(self, bid: int, kind: int) -> None:
        """One body's kind changed (-1: parked): noted, O(1); the rows are patched in one go before
        they are next read (:meth:`_patch_rows`)."""
        self._row_pending[self._row_of[bid]] = kind

    def _patch_rows(self) -> None:
        """The rows noted by :meth:`_set_row`: kinds, kick scales, and whether the kicked set changed."""
        pending = self._row_pending
        rows = np.fromiter(pending.keys(), dtype=np.int64, count=len(pending))
        kinds = np.fromiter(pending.values(), dtype=np.int64, count=len(pending))
        pending.clear()
        inside = rows < self._rows_dyn  # (rows of bodies added since are made by _extend_rows)
        if not inside.all():
            rows, kinds = rows[inside], kinds[inside]
        force = self._force_of[kinds]  # (kind -1: the appended 0)
        even = 2 * rows
        kicked, was = force != 0, self._row_scale[even] != 0
        change = int(np.count_nonzero(kicked)) - int(np.count_nonzero(was))
        if change or not np.array_equal(was, kicked):
            self._kicked_stale = True
            self._n_kicked += 2 * change
        self._row_kind[rows] = kinds
        self._row_real[rows] = kinds >= 0
        self._row_scale[even] = force
        self._row_scale[even + 1] = force
        self._row_scale_by_n = {}

    def _extend_rows(self) -> None:
        """Rows for the bodies added since, between the dynamic rows and the static body's (one copy)."""
        new = self._appended
        kinds = np.fromiter(map(self._kind_by_id.get, new, repeat(-1, len(new))), dtype=np.int64, count=len(new))
        ids = np.array(new, dtype=np.int64)
        force = self._force_of[kinds]  # (kind -1: the appended 0)
        self._n_kicked += 2 * int(np.count_nonzero(force))
        d = self._rows_dyn
        self._row_kind = np.concatenate([self._row_kind[:d], kinds, self._row_kind[d:]])
        self._row_real = self._row_kind >= 0
        self._row_ids = np.concatenate([self._row_ids[:d], ids, self._row_ids[d:]])
        self._row_scale = np.concatenate([self._row_scale[:2 * d], np.repeat(force, 2), self._row_scale[2 * d:]])
        self._rows_dyn += len(new)
        self._appended.clear()
        self._row_scale_by_n = {}
        self._kicked_stale = True

    def _kicked_rows(self) -> np.ndarray | None:
        """The rows that get a kick, or None when nearly all do (index only when it saves draws:
        the static body row alone is not worth it)."""
        if self._kicked_stale:
            # (the count of kicked rows is kept as they change: the O(N) search only when it is used)
            many = self._n_kicked >= 0.9 * self._row_scale.size
            self._row_kicked = None if many else np.flatnonzero(self._row_scale)
            self._kicked_stale = False
        return self._row_kicked

    def _rows_for(self, ids: np.ndarray) -> None:
        """Bring the rows up to date and check them against body ids just read from pymunk (a sample
        or a frame); rebuild them if they disagree."""
        if self._rows_dirty or (self._appended and self._rows_dyn < 0):
            self._rebuild_rows(ids)  # (not _rows_current: the caller's arrays are views of self._get)
        elif self._appended:
            self._extend_rows()
        if self._row_pending:
            self._patch_rows()
        if ids.size and not np.array_equal(ids, self._row_ids):
            self._rebuild_rows(ids)

    def _rows_current(self) -> None:
        if self._rows_dirty or (self._appended and self._rows_dyn < 0):
            self._rebuild_rows(np.frombuffer(self._ids_buffer(), dtype=np.int64))
        elif self._appended:
            self._extend_rows()
        if self._row_pending:
            self._patch_rows()

    def _scale_for(self, n: int) -> np.ndarray:
        """Row kick scales for a step split into n sub-steps (cached: rows change rarely)."""
        if n == self._substeps:
            return self._row_scale
        scale = self._row_scale_by_n.get(n)
        if scale is None:
            force = self._kick_forces(self.dt / n)
            scale = np.repeat(np.where(self._row_real, np.append(force, 0.0)[self._row_kind], 0.0), 2)
            self._row_scale_by_n[n] = scale
        return scale

    def _velocities(self) -> np.ndarray:
        buf = self._get
        buf.clear()
        batch.get_space_bodies(self.space, _VEL, buf)
        return np.frombuffer(buf.float_buf(), dtype=np.float64)

    def _kick(self, n: int | None = None) -> None:
        """Brownian kicks for all bodies at once, as one step's force: no read-back needed.

        ``n`` is the number of sub-steps this step is split into (default: the model's).
        """
        self._rows_current()
        scale = self._scale_for(self._substeps if n is None else n)
        kicked = self._kicked_rows()
        if kicked is None:
            noise = self.rng.standard_normal(scale.size)
            noise *= scale
        else:  # some bodies have no Brownian motion (or are parked): draw numbers only for those that do
            noise = np.zeros(scale.size)
            noise[kicked] = self.rng.standard_normal(kicked.size) * scale[kicked]
        if self.kick == "velocity":
            noise += self._velocities()
            self._set.set_float_buf(noise)
            batch.set_space_bodies(self.space, _VEL, self._set)
            return
        self._set.set_float_buf(noise)
        batch.set_space_bodies(self.space, _FORCE, self._set)

    def _ids_buffer(self):
        buf = self._get
        buf.clear()
        batch.get_space_bodies(self.space, batch.BodyFields.BODY_ID, buf)
        return buf.int_buf()

    def _thermalize(self) -> None:
        """Start every Brownian body at the stationary temperature rather than at rest."""
        if not self.brownian or not self._particles:
            return
        ids = np.frombuffer(self._ids_buffer(), dtype=np.int64)
        self._rebuild_rows(ids)
        sigma = np.array([stationary_sigma(d, m, self.gamma) for d, m in zip(self._delta, self._mass)])
        v = np.repeat(np.where(self._row_real, sigma[self._row_kind], 0.0), 2) * self.rng.standard_normal(2 * ids.size)
        self._set.set_float_buf(v)
        batch.set_space_bodies(self.space, _VEL, self._set)

    def step(self) -> None:
        """Advance one dt: Brownian kicks, pymunk, then the reactions that became due."""
        n = self._substeps
        if self.max_move and self._particles:
            v = self._velocities()
            vmax = float(np.abs(v).max()) * math.sqrt(2) if v.size else 0.0
            limit = self.max_move * self._min_radius()
            if limit > 0 and math.isfinite(vmax):  # a non-finite speed is left to the 'nonfinite' invariant
                n = max(n, min(MAX_SUBSTEPS, math.ceil(vmax * self.dt / limit)))
            if n != self._substeps:
                self.substeps_taken += n - self._substeps
        dt_sub = self.dt / n
        for i in range(n):
            if self.brownian:
                self._kick(n)
            if self._angles is not None:
                self._angles.apply(self._particles.values())
            self.space.step(dt_sub)
            if self._parking:
                self._after_pymunk_step()
            if self._retyped:
                self._settle_retyped()
            if n > 1 and self._candidates and i < n - 1:
                # A contact that begins and ends within one step must still count.
                self.t = (self.steps + (i + 1) / n) * self.dt
                self._react_contacts()
        self.steps += 1
        self.t = self.steps * self.dt
        if self._retry:
            self._candidates.extend(self._retry)
            self._retry = []
        if self._angle_blocked and self.steps % self._angle_recheck == 0:
            self._candidates.extend(self._angle_blocked.values())
            self._angle_blocked.clear()
        if self._candidates:
            self._react_contacts()
        if self._schedule and self._schedule[0][0] <= self.t:
            self._fire_due()
            if self._candidates:
                self._react_contacts()
        if self.plan.sources:
            self._feed()

    def _min_radius(self) -> float:
        return min(t.shape.radius for t in self.types)

    def meta(self) -> dict:
        from lqa.lang.model import diffusion_table

        return {"iterations": self.space.iterations, "max_move": self.max_move, "threads": self.threads,
                "kick": self.kick, "diffusion": diffusion_table(self.model)}

    def close(self) -> None:
        """Free the pymunk space and the bodies in it now, in time linear in their number.

        Dropped without it, CPython frees the space through pymunk, which costs
        chipmunk time quadratic in the number of bodies (:func:`release_space`).
        After ``close`` the engine cannot step or be observed; closing twice
        does nothing.
        """
        space, self.space = self.space, None
        if space is not None:
            release_space(space)

    # ---- observation (at sample times only) ---------------------------------
    def counts(self) -> dict[str, int]:
        """Bodies of each type and the number of bonds."""
        out = {t.name: c for t, c in zip(self.types, self._counts)}
        out["bonds"] = self.n_bonds
        return out

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body ids, positions (N, 2) and velocities (N, 2) of all bodies, in pymunk's order."""
        buf = self._get
        buf.clear()
        batch.get_space_bodies(self.space, _ID_POS_VEL, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        f = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
        return ids, f[:, 0:2].copy(), f[:, 2:4].copy()

    def observe(self, names=None) -> dict[str, float]:
        """Kinetic energy and closure observables (those of ``names``), and the invariant checks."""
        want = self.observables if names is None else frozenset(names)
        ids, pos, vel = self.state()
        self._rows_for(ids)
        real = self._row_real
        ids, pos, vel = ids[real], pos[real], vel[real]
        row: dict[str, float] = {}
        if "ke" in want:
            mass = self._mass[self._row_kind[real]]
            row["ke"] = float(np.mean(0.5 * mass * np.einsum("ij,ij->i", vel, vel))) if ids.size else 0.0
        inv = self.invariants
        finite = np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
        nonfinite = int(ids.size - np.count_nonzero(finite))
        escaped = 0
        if self.model.world.boundary in ("walls", "circle") and ids.size:
            # Outside means wholly past a wall's inner face; a body pressed into a wall is still in.
            # Inside an obstacle means its centre is past the obstacle's surface.
            r = self._radius[self._row_kind[real]]
            out = ~self.model.world.arena.contains(pos[:, 0], pos[:, 1], -r)
            if self.model.obstacles:
                out |= clearance(self.model.obstacles, pos[:, 0], pos[:, 1]) < 0
            escaped = int(np.count_nonzero(out))
        inv.nonfinite = max(inv.nonfinite, nonfinite)
        inv.escaped = max(inv.escaped, escaped)
        if (nonfinite or escaped) and inv.first_failure is None:
            inv.first_failure = "nonfinite" if nonfinite else "escaped"
            inv.first_failure_t = self.t
        if want & {"rings", "enclosed"}:  # the bond graph's cycles: only for a model that bonds
            rings, enclosed = self._closure()
            row.update({k: v for k, v in (("rings", rings), ("enclosed", enclosed)) if k in want})
        if self.n_bonds:
            inv.max_bond_stretch = max(inv.max_bond_stretch, self._bond_stretch())
            if inv.max_bond_stretch > BROKEN_BOND and inv.first_failure is None:
                inv.first_failure, inv.first_failure_t = "bond_stretch", self.t
                inv.first_failure_detail = self._stretch_message()
        if inv.max_overlap is not None:
            inv.max_overlap = max(inv.max_overlap, self._deepest_overlap())
        return row

    def _deepest_overlap(self) -> float:
        """Deepest penetration among touching shapes, from pymunk's arbiters in one batch call."""
        buf = self._get
        buf.clear()
        batch.get_space_arbiters(self.space, batch.ArbiterFields.DISTANCE_1, buf)
        d = np.frombuffer(buf.float_buf(), dtype=np.float64)
        return float(max(0.0, -d.min())) if d.size else 0.0

    def _bonded_graph(self) -> tuple[list[Particle], np.ndarray]:
        """Bonded particles and the bonds as index pairs into that list."""
        return bondgraph.edge_list(self._particles.values())

    def _closure(self) -> tuple[int, int]:
        if self.n_bonds < 3:
            return 0, 0
        from lqa.chem.observe import rings_and_enclosed, ring_cycles

        # The graph, its rings and the catalysts change only with a bond or a kind: a sample
        # between two such changes reads just the positions of the few bodies involved.
        cache = self._closure_cache
        if cache is None or cache[0] != self._graph_version:
            bonded, edges = self._bonded_graph()
            catalyst_kinds = {self.model.type_index(n) for n in self.model.catalysts}
            cats = [p for p in self._particles.values() if p.kind in catalyst_kinds and not p.bonds]
            mask = np.zeros(len(bonded) + len(cats), dtype=bool)
            mask[len(bonded):] = True
            cache = self._closure_cache = (self._graph_version, bonded + cats, edges, mask,
                                           ring_cycles(edges) if edges.size else [])
        _, bodies, edges, mask, cycles = cache
        pts = np.array([tuple(p.body.position) for p in bodies], dtype=float).reshape(-1, 2)
        return rings_and_enclosed(pts, edges, mask, cycles)

    def _bond_stretch(self) -> float:
        worst, which = 0.0, None
        for c in self.space.constraints:
            if isinstance(c, pymunk.DampedSpring) and c.a is not self.space.static_body and c.rest_length > 0:
                d = (c.a.position - c.b.position).length
                s = abs(d / c.rest_length - 1)
                if s > worst:
                    worst, which = s, (c, d)
        if which is not None and worst > BROKEN_BOND:
            c, d = which
            self._stretched = (self._by_body.get(c.a), self._by_body.get(c.b), d, c.rest_length)
        return worst

    def _stretch_message(self) -> str:
        """Which bond broke the invariant, and what to try (the limit is BROKEN_BOND)."""
        if self._stretched is None:
            return ""
        a, b, d, rest = self._stretched
        name = lambda p: f"{self.types[p.kind].name} #{p.uid}" if p is not None else "a body"  # noqa: E731
        spec = self.types[a.kind].bond if a is not None else None
        half = 2 / self.dt
        dt = f"1/{round(half)}" if abs(half - round(half)) < 1e-6 else f"{self.dt / 2:.3g}"
        msg = (f"the bond {name(a)}-{name(b)} is {d:.3g} long, {d / rest:.2f} times its rest length {rest:.3g}; "
               f"the limit is {1 + BROKEN_BOND:g} times (BROKEN_BOND), where the solver has lost the bond. ")
        if spec is not None and spec.kind == "spring" and 2 * math.pi * spec.frequency * self.dt < 0.3:
            msg += (f"Its joint 'bond spring {spec.frequency:g} {spec.damping_ratio:g}' is soft for the Brownian "
                    "kicks: try a stiffer spring (the default is 4 Hz, ratio 0.5), 'bond pin', "
                    "or less Brownian motion")
        else:
            msg += (f"Try a smaller time step (--dt {dt}), more solver iterations "
                    f"(--iterations {2 * self.space.iterations}), or a softer, better-damped 'bond spring'")
        return msg

    def frame(self) -> Frame:
        """Positions, angles, kinds and bonds of every body (for drawing), in pymunk's body order.

        One batch read for the positions and angles, the kinds from the kick rows: a movie frame
        of 700 bodies costs 0.2 ms here, where a Python walk over the bodies cost 1.9 ms.
        """
        buf = self._get
        buf.clear()
        batch.get_space_bodies(self.space, _ID_ANGLE_POS, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        f = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 3)  # angle, x, y
        self._rows_for(ids)
        real = self._row_real if ids.size else np.zeros(0, dtype=bool)
        ids = ids[real]
        pos, ang = f[real, 1:3].copy(), f[real, 0].copy()
        kinds = self._row_kind[real].copy() if ids.size else np.zeros(0, dtype=np.int64)
        row = dict(zip(ids.tolist(), range(ids.size)))
        by_id = self._by_id
        uids = np.fromiter((by_id[i].uid for i in ids.tolist()), dtype=np.int64, count=ids.size)
        bonds = [(row[p.body.id], row[q.body.id]) for p in self._particles.values() if p.bonds
                 for q in p.bonds if row[p.body.id] < row[q.body.id]]
        return Frame(self.t, pos, ang, kinds, np.array(bonds, dtype=np.int64).reshape(-1, 2), uids)

    def total_mass(self) -> float:
        """Bodies of each kind times the kind's mass: every body carries its type's mass (set where
        it is made or converted), and a sum over kinds costs nothing per body at each sample."""
        return math.fsum(c * m for c, m in zip(self._counts, self._mass.tolist()))

    @property
    def particles(self) -> list[Particle]:
        return list(self._particles.values())

    @property
    def count_by_kind(self) -> np.ndarray:
        """Bodies of each kind, indexed like ``model.types``."""
        return np.array(self._counts, dtype=np.int64)

    # ---- perturbations (issue 7): called between steps by lqa.runtime.events, which keeps the books ----
    def add_bodies(self, type_name: str, count: int, within: float | None = None,
                   center: tuple[float, float] = (0.0, 0.0)) -> float:
        """Place up to ``count`` bodies at uniform random free spots of the arena (or of the disc of
        radius ``within`` about ``center``), at the stationary temperature; returns the mass added.
        A body for which no free spot turns up in ``ADD_TRIES`` draws is not placed."""
        from lqa.lang.model import Region

        kind = self.model.type_index(type_name)
        region = Region("disc", tuple(center), radius=within) if within is not None else self._arena
        added = 0.0
        for _ in range(int(count)):
            # A region that gave this kind no room in ADD_TRIES draws is full until a step moves the
            # bodies or the bodies change: 'every 1e-5: place 1 A random' in a full arena would search
            # 400 spots at each of its 500 000 firings.
            full = (self.steps, kind, region, len(self._particles))
            if full == getattr(self, "_full_for_adding", None):
                continue
            pos = self._random_free_spot(kind, region, tries=ADD_TRIES)
            if pos is None:
                self._full_for_adding = full
                continue
            self._new_particle(kind, pos, float(self.rng.uniform(0, 2 * math.pi)), self._thermal_velocity(kind))
            added += self.types[kind].mass
        return added

    def remove_bodies(self, type_name: str, count: int, nearest: str | None = None) -> float:
        """Remove ``count`` bodies of a type, drawn at random or, with ``nearest``, those whose centres lie
        closest to a body of that type (ties by age); their bonds go with them. Returns the mass removed."""
        kind = self.model.type_index(type_name)
        pool = [p for p in self._particles.values() if p.kind == kind]
        count = min(int(count), len(pool))
        if count <= 0:
            return 0.0
        if nearest is None:
            chosen = [pool[i] for i in sorted(self.rng.choice(len(pool), size=count, replace=False).tolist())]
        else:
            near = self.model.type_index(nearest)
            targets = np.array([tuple(p.body.position) for p in self._particles.values() if p.kind == near],
                               dtype=float).reshape(-1, 2)
            if targets.size == 0:
                return 0.0
            pos = np.array([tuple(p.body.position) for p in pool], dtype=float)
            d = np.sqrt(((pos[:, None, :] - targets[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
            chosen = [pool[i] for i in np.argsort(d, kind="stable")[:count].tolist()]
        mass = 0.0
        for p in chosen:
            mass += p.body.mass
            self._destroy(p)
        return mass

    def set_value(self, name: str, value: float) -> None:
        """Change a world key, a rule's rate or a type's property from now on (names as for --set).

        Rates take effect at once: every pending waiting time is redrawn (the
        process is memoryless). A new mass applies to the bodies already there.
        """
        from lqa.lang.overrides import apply_overrides, resolve

        target = resolve(self.model, name)
        if target.kind in ("param", "place") or name in ("world.dt", "world.seed") or (
                target.kind == "type" and target.key in ("size", "sensor")):
            raise ValueError(f"'{name}' cannot change during a run on the liquid engine")
        self.model = apply_overrides(self.model, {name: value}, check_result=False)
        self.types = self.model.types
        w = self.model.world
        if target.kind == "world":
            if target.key == "iterations":
                self.space.iterations = int(value)
            elif target.key == "substeps":
                self._substeps = max(1, int(value))
            self.space.damping = w.damping
            self.gamma = w.gamma
        elif target.kind == "rule":
            index = next(i for i, r in enumerate(self.model.rules) if r.name == target.owner)
            self._replan({index: self.model.rules[index].rate})
            return
        else:
            kind = self.model.type_index(target.owner)
            t = self.types[kind]
            for p in [q for q in self._particles.values() if q.kind == kind]:
                if target.key == "mass":
                    p.body.mass = t.mass
                    p.body.moment = self._moment(kind)
                elif target.key in ("friction", "elasticity"):
                    setattr(p.shapes[0], target.key, getattr(t, target.key))
                elif target.key == "tether":
                    if p.tether is not None:
                        self.space.remove(p.tether)
                        p.tether = None
                    self._attach_tether(p)  # anchored where the body is now
                elif target.key == "valence":
                    self._candidates.extend((p, q) for q in p.touching)  # freed valence may bond at once
        self._delta = np.array([t.delta(w) for t in self.types], float)
        self._mass = np.array([t.mass for t in self.types], float)
        self._kind_force = self._kick_forces(self.dt / self._substeps)
        self.brownian = bool(np.any(self._kind_force > 0))
        self._moments = [self._moment(k) for k in range(len(self.types))]
        self._kind_mass = [float(t.mass) for t in self.types]
        self._tethered = [t.tether > 0 for t in self.types]
        self._rows_dirty = True
        self._recipes.clear()  # (a product's mass may have changed)
        self._bounds.clear()
        self._sigmas.clear()
        # Parked bodies take every property of their next kind afresh (a mass, friction... changed).
        self._pools = [[(b, s, i, -1) for b, s, i, _ in pool] for pool in self._pools]
        self._parking = [(g, b, s, i, -1) for g, b, s, i, _ in self._parking]

    def _replan(self, rates: dict[int, float]) -> None:
        """New rates (rule index -> rate): the Program with them, and every pending waiting time redrawn."""
        self.plan = self.plan.with_rates(rates)
        self._index_plan()
        self._rate_armed.clear()
        self._armed_by_uid.clear()
        for p in self._particles.values():
            p.version += 1  # what is on the schedule for it is stale now
        for p in self._particles.values():
            self._schedule_spontaneous(p)
            self._rearm(p)
            if self.plan.pair_rules:  # bonded pairs' events ('A.B -> ...') are redrawn too
                for q in p.bonds:
                    if p.uid < q.uid:
                        self._schedule_pair(p, q)


# ---- lqa check of the liquid engine's world -----------------------------------------------
BOUNDARIES = ("walls", "circle", "none")


def check_liquid_world(model: Model) -> list[LqaError]:
    """The liquid engine's world: its size, boundary, kick, Brownian strength, damping and step."""
    w, errs = model.world, []
    sp = lambda key: w.spans.get(key)  # noqa: E731
    if w.size[0] <= 0 or w.size[1] <= 0:
        errs.append(LqaError(f"the arena must have a positive size, not {w.size[0]:g} x {w.size[1]:g}", sp("size")))
    if w.boundary not in BOUNDARIES and w.boundary not in UNSUPPORTED_BOUNDARIES:  # those: check_geometry
        errs.append(LqaError(f"unknown boundary '{w.boundary}'; the boundaries are {', '.join(BOUNDARIES)}",
                             sp("boundary"), did_you_mean(w.boundary, BOUNDARIES)))
    if w.kick not in KICKS:
        errs.append(LqaError(f"unknown kick '{w.kick}'; the kicks are {', '.join(KICKS)}", sp("kick"),
                             did_you_mean(w.kick, KICKS)))
    if w.brownian < 0:
        errs.append(LqaError("the Brownian strength must be 0 (off) or positive", sp("brownian")))
    if not 0 < w.damping <= 1:
        errs.append(LqaError(f"damping is the fraction of velocity kept after one second: between 0 and 1, not {w.damping:g}",
                             sp("damping")))
    if not 0 < w.dt <= 1:
        errs.append(LqaError(f"dt must be a time step in seconds, above 0 and at most 1, not {w.dt:g}", sp("dt")))
    if w.seed < 0:
        errs.append(LqaError("the seed must not be negative", sp("seed")))
    for key in ("iterations", "substeps"):
        if getattr(w, key) < 1:
            errs.append(LqaError(f"{key} must be at least 1", sp(key)))
    if w.damping == 1 and any(t.delta(w) > 0 for t in model.types):
        errs.append(LqaError("Brownian motion needs damping below 1: without it the kinetic energy grows for ever",
                             sp("damping") or sp("brownian")))
    return errs


Simulation = LiquidEngine  # the name earlier versions used
