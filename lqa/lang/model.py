"""The model: plain immutable data mirroring the paper's L = (W, P, B, J, R).

A :class:`Model` is what the parser yields and the engine runs; it knows
nothing of lark or pymunk. Each object keeps the :class:`~lqa.lang.source.Span` of
the text it came from, so later checks can point at it.

>>> from lqa import load_text
>>> m = load_text('type A { mass 2 }\\ntype B { mass 2 }\\nA -> B @ 0.5\\n')
>>> m.rules[0].rate, [t.name for t in m.types]
(0.5, ['A', 'B'])
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from lqa.lang.geometry import Obstacle
from lqa.lang.source import Span

NO_SPAN = Span(0, 0)


# ---- World W -----------------------------------------------------------
# How the Brownian kick enters pymunk's step (docs/language.md, "The temperature of a crowd").
KICKS = ("force", "velocity")


@dataclass(frozen=True)
class World:
    """The arena and its physics. Every field has the language's default."""

    size: tuple[float, float] = (30.0, 30.0)
    boundary: str = "walls"
    brownian: float = 1.0  # delta, the Wiener strength
    damping: float = 0.5  # fraction of velocity kept after one second
    gravity: tuple[float, ...] = (0.0, 0.0)  # an acceleration: two components, three in a 3D world
    dt: float = 1 / 60
    seed: int = 1
    iterations: int = 10  # pymunk solver iterations
    substeps: int = 1
    kick: str = "force"  # how the Brownian kick enters pymunk's step: "force" or "velocity"
    dims: int = 2  # world spheres: 2 (discs) or 3 (spheres)
    depth: float = 0.0  # world spheres in 3D: the third length of 'size X x Y x Z' (0: none written)
    dynamics: str = "brownian"  # world spheres: "brownian" (overdamped) or "langevin" (with inertia)
    repulsion: float = 0.0  # world spheres: stiffness of the soft repulsion, force per overlap (0: chosen stable)
    kind: str = "liquid"  # which engine runs it: "liquid" (pymunk) or "lattice"
    spans: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def arena(self) -> Region:
        """The arena's shape as a Region: the ``size`` box, or its inscribed circle for ``boundary circle``."""
        return arena_region(self)

    @property
    def gamma(self) -> float:
        """Damping rate per second: d = exp(-gamma) is the fraction kept per second."""
        return -math.log(self.damping) if self.damping > 0 else math.inf


# ---- Particle types P --------------------------------------------------
@dataclass(frozen=True)
class Shape:
    """``circle R`` (radius), ``square SIDE``, ``triangle R`` (centre to corner), ``sphere R`` (world spheres)."""

    kind: str = "circle"
    size: float = 0.5

    @property
    def radius(self) -> float:
        """Radius of the smallest disc around the centre that holds the shape."""
        if self.kind == "square":
            return self.size / math.sqrt(2)
        return self.size

    @property
    def area(self) -> float:
        if self.kind in ("circle", "sphere"):  # a sphere's: its cross-section, what a picture from above shows
            return math.pi * self.size**2
        if self.kind == "square":
            return self.size**2
        return 3 * math.sqrt(3) / 4 * self.size**2  # equilateral, circumradius R

    @property
    def inradius(self) -> float:
        """Radius of the largest disc about the centre inside the shape."""
        if self.kind == "square":
            return self.size / 2
        if self.kind == "triangle":
            return self.size / 2
        return self.size

    def vertices(self) -> list[tuple[float, float]]:
        """Polygon corners about the centre (empty for a circle)."""
        if self.kind == "square":
            h = self.size / 2
            return [(-h, -h), (h, -h), (h, h), (-h, h)]
        if self.kind == "triangle":
            r = self.size
            return [(r * math.cos(a), r * math.sin(a)) for a in (math.pi / 2, math.pi * 7 / 6, math.pi * 11 / 6)]
        return []


@dataclass(frozen=True)
class BondSpec:
    """How bonds of a type behave: ``spring HZ RATIO``, ``pin`` or ``slide MIN MAX``."""

    kind: str = "spring"
    frequency: float = 4.0  # Hz, for springs
    damping_ratio: float = 0.5
    min: float = 0.0  # for slide joints
    max: float = 0.0


@dataclass(frozen=True)
class AngleSpec:
    """``angle stiffness K [rest D | min D]``: an angular spring at a body between each two of its bonds.

    ``mode`` "formed": the rest angle is the angle the two bonds made when the
    second formed (a chain keeps the angles its rules chose); "rest": a fixed
    rest angle of ``degrees``; "min": no torque above ``degrees``, a spring below.
    """

    stiffness: float  # K in energy per radian squared: E = K (theta - theta0)^2 / 2
    mode: str = "formed"
    degrees: float = 0.0


@dataclass(frozen=True)
class ParticleType:
    """A kind of particle: its shape, mass and how it moves and bonds."""

    name: str
    label: str = ""
    shape: Shape = Shape()
    mass: float = 1.0
    valence: int = 0
    brownian: float | None = None  # None: the world's delta; 0: off
    diffusion: float | None = None  # D: sets the Brownian strength from the free-particle relation
    tether: float = 0.0
    sensor: float = 0.0
    bond: BondSpec = BondSpec()
    friction: float = 0.2
    elasticity: float = 0.0
    color: str | None = None
    passes: tuple[str, ...] = ()  # types this one moves through without colliding (a permeable membrane)
    angle: AngleSpec | None = None  # angle stiffness between each two bonds of a body of this type
    moves: str = "holes"  # lattice only: "holes" (pulled into holes), "step" (also steps itself), "fixed"
    displaces: tuple[str, ...] = ()  # lattice only: types a stepping body of this type pushes aside
    span: Span = NO_SPAN
    spans: dict = field(default_factory=dict, compare=False, hash=False)

    def delta(self, world: World) -> float:
        """This type's Brownian strength: its own, or from its ``diffusion D``, or the world's (0 is off).

        A free body's velocity is an Ornstein-Uhlenbeck process (docs/language.md, "Brownian motion")
        whose positions diffuse with D = δ² / (2 m² γ²); ``diffusion D`` inverts it: δ = m γ √(2D).

        >>> w = World(damping=0.5)
        >>> round(ParticleType("A", mass=2, diffusion=0.5).delta(w), 6) == round(2 * math.log(2), 6)
        True
        """
        if self.brownian is not None:  # its own δ (a --set of brownian wins over the file's diffusion)
            return self.brownian
        if self.diffusion is not None:
            return self.mass * world.gamma * math.sqrt(2 * self.diffusion) if math.isfinite(world.gamma) else 0.0
        return world.brownian

    def diffusion_coefficient(self, world: World) -> float:
        """D of a free body of this type: ``diffusion D``, or δ² / (2 m² γ²) from brownian, damping and mass.

        >>> w = World(brownian=3, damping=0.5)
        >>> round(ParticleType("A", mass=2).diffusion_coefficient(w), 4)   # 9 / (2 * 4 * ln(2)^2)
        2.3415
        >>> ParticleType("B", diffusion=0.25).diffusion_coefficient(w)
        0.25
        """
        if self.brownian is None and self.diffusion is not None:
            return float(self.diffusion)
        delta, gamma = self.delta(world), world.gamma
        if delta <= 0:
            return 0.0
        if not 0 < gamma < math.inf:
            return math.inf  # no damping: the velocity itself diffuses, positions do not settle to a D
        return delta**2 / (2 * self.mass**2 * gamma**2)

    def diffusion_from(self, world: World) -> str:
        """Which keys give this type's D, for ``lqa check --explain`` and run.json."""
        if self.brownian is None and self.diffusion is not None:
            return "diffusion"
        own = "its brownian" if self.brownian is not None else "the world's brownian"
        return f"{own}, damping and mass"


def diffusion_table(model: "Model") -> dict[str, dict]:
    """Each type's free-particle D and the keys it comes from (run.json ``diffusion``, ``lqa check --explain``).

    >>> m = Model("", World(brownian=3, damping=0.5), (ParticleType("A", diffusion=0.25),), (), ())
    >>> diffusion_table(m)
    {'A': {'D': 0.25, 'from': 'diffusion'}}
    """
    return {t.name: {"D": t.diffusion_coefficient(model.world), "from": t.diffusion_from(model.world)}
            for t in model.types}


# ---- Initial bodies B --------------------------------------------------
@dataclass(frozen=True)
class Placement:
    """``place COUNT TYPE at (x, y)``, ``random``, ``random within R of (x, y)`` or ``random in REGION``."""

    count: int
    type: str
    at: tuple[float, float] | None = None  # None: random
    within: float | None = None  # radius of the random disc, None: whole arena
    center: tuple[float, float] = (0.0, 0.0)
    span: Span = NO_SPAN
    type_span: Span = NO_SPAN
    region: Region | None = None  # ``random in REGION`` (and ``within R of``, as a disc)


# ---- Regions: parts of the arena ----------------------------------------
@dataclass(frozen=True)
class Region:
    """A part of the arena: ``disc R at (x, y)`` or ``box W x H at (x, y)``.

    Sources create bodies in a region and rules can be limited to one
    (``0 -> A @ 0.1 in disc 5 at (0, 0)``); placements and geometry may use it too.

    >>> r = Region("disc", (1.0, 0.0), radius=2.0)
    >>> round(r.area, 4), r.contains(2.5, 0.0), r.contains(2.5, 0.0, margin=1.0), str(r)
    (12.5664, True, False, 'disc 2 at (1, 0)')
    >>> Region("box", size=(4.0, 2.0)).bounds
    (-2.0, -1.0, 2.0, 1.0)
    """

    kind: str  # "disc" or "box"
    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 0.0  # disc
    size: tuple[float, float] = (0.0, 0.0)  # box: width x height
    span: Span = NO_SPAN

    @property
    def area(self) -> float:
        return math.pi * self.radius**2 if self.kind == "disc" else self.size[0] * self.size[1]

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of the smallest box holding the region."""
        cx, cy = self.center
        hw, hh = (self.radius, self.radius) if self.kind == "disc" else (self.size[0] / 2, self.size[1] / 2)
        return (cx - hw, cy - hh, cx + hw, cy + hh)

    def contains(self, x, y, margin: float = 0.0):
        """Is (x, y) inside, with a disc of radius ``margin`` around it inside too? (Arrays work.)"""
        cx, cy = self.center
        if self.kind == "disc":
            return (x - cx) ** 2 + (y - cy) ** 2 <= (self.radius - margin) ** 2
        return (abs(x - cx) <= self.size[0] / 2 - margin) & (abs(y - cy) <= self.size[1] / 2 - margin)

    def sample(self, rng, n: int, margin: float = 0.0):
        """``n`` points uniform over the region shrunk by ``margin``, as two arrays (xs, ys)."""
        import numpy as np  # only where a region is sampled: the model itself needs no numpy

        cx, cy = self.center
        if self.kind == "disc":
            rad = max(self.radius - margin, 0.0) * np.sqrt(rng.random(n))
            ang = rng.uniform(0.0, 2 * math.pi, n)
            return cx + rad * np.cos(ang), cy + rad * np.sin(ang)
        hw, hh = max(self.size[0] / 2 - margin, 0.0), max(self.size[1] / 2 - margin, 0.0)
        return cx + rng.uniform(-hw, hw, n), cy + rng.uniform(-hh, hh, n)

    def __str__(self) -> str:
        at = f" at ({self.center[0]:g}, {self.center[1]:g})"
        if self.kind == "disc":
            return f"disc {self.radius:g}{at}"
        return f"box {self.size[0]:g} x {self.size[1]:g}{at}"


def arena_region(world: "World") -> Region:
    """The whole arena as a region: the box, or the disc inscribed in it for ``boundary circle``.

    >>> arena_region(World(size=(30.0, 20.0))).area
    600.0
    >>> str(arena_region(World(size=(20.0, 20.0), boundary="circle")))
    'disc 10 at (0, 0)'
    """
    if world.boundary == "circle":
        return Region("disc", (0.0, 0.0), radius=world.size[0] / 2)
    return Region("box", (0.0, 0.0), size=world.size)


# ---- Reaction rules R --------------------------------------------------
@lru_cache(maxsize=None)
def _neighbourhood_offsets(kind: str, radius: int) -> tuple[tuple[int, int], ...]:
    if kind == "anywhere":
        return ()
    r = radius
    cells = [(dr, dc) for dr in range(-r, r + 1) for dc in range(-r, r + 1) if (dr, dc) != (0, 0)]
    if kind == "vonneumann":
        cells = [(dr, dc) for dr, dc in cells if abs(dr) + abs(dc) <= r]
    # The reference's order: W, N, E, S, then the diagonals, then further out.
    first = [(0, -1), (-1, 0), (0, 1), (1, 0), (1, -1), (-1, -1), (-1, 1), (1, 1)]
    rank = {c: i for i, c in enumerate(first)}
    return tuple(sorted(cells, key=lambda c: (max(abs(c[0]), abs(c[1])), abs(c[0]) + abs(c[1]), rank.get(c, 99), c)))


@dataclass(frozen=True)
class Neighbourhood:
    """Cells around a cell on a lattice: ``moore R`` (|dx|, |dy| <= R), ``vonneumann R``
    (|dx| + |dy| <= R) or ``anywhere``. ``offsets`` are (row, column) steps, rows down.

    >>> len(Neighbourhood("moore").offsets()), len(Neighbourhood("vonneumann", 2).offsets())
    (8, 12)
    >>> Neighbourhood("vonneumann").offsets()
    ((0, -1), (-1, 0), (0, 1), (1, 0))
    """

    kind: str = "moore"
    radius: int = 1
    span: Span = field(default=NO_SPAN, compare=False)

    def offsets(self) -> tuple[tuple[int, int], ...]:
        """Every (dr, dc) != (0, 0) inside, nearest first (orthogonal before diagonal)."""
        return _neighbourhood_offsets(self.kind, self.radius)

    def __str__(self) -> str:
        return self.kind if self.kind == "anywhere" or self.radius == 1 else f"{self.kind} {self.radius}"


@dataclass(frozen=True)
class Linear:
    """An exponent ``const + sum(coef * var)``, such as ``n + 1``.

    >>> str(Linear(1, (("n", 1),)))
    'n + 1'
    """

    const: int = 1
    terms: tuple[tuple[str, int], ...] = ()

    def __add__(self, other: "Linear") -> "Linear":
        coefs = dict(self.terms)
        for var, c in other.terms:
            coefs[var] = coefs.get(var, 0) + c
        return Linear(self.const + other.const, tuple(sorted((v, c) for v, c in coefs.items() if c)))

    def scale(self, k: float) -> tuple[float, dict[str, float]]:
        return self.const * k, {v: c * k for v, c in self.terms}

    @property
    def is_constant(self) -> bool:
        return not self.terms

    def __str__(self) -> str:
        parts = [(f"{c}{v}" if c != 1 else v) for v, c in self.terms]
        if self.const or not parts:
            parts.append(str(self.const))
        return " + ".join(parts).replace("+ -", "- ")


@dataclass(frozen=True)
class Term:
    """``COUNT TYPE`` or ``TYPE^EXP``: count bodies of a type, or a bonded chain."""

    count: int
    type: str
    chain: Linear | None = None  # None: a single free body
    span: Span = NO_SPAN
    type_span: Span = NO_SPAN
    bond_next: bool = False  # 'A.B': this body is bonded to the next term's body

    def __str__(self) -> str:
        s = f"{self.count if self.count != 1 else ''}{self.type}"
        if self.chain is not None:
            e = str(self.chain)
            s += f"^{e}" if e.isalnum() else f"^({e})"
        return s


def complexes(side: tuple[Term, ...]) -> list[tuple[int, ...]]:
    """Term indices of one side grouped into complexes: terms joined by '.' are bonded.

    >>> complexes((Term(1, "A", bond_next=True), Term(1, "B"), Term(1, "C")))
    [(0, 1), (2,)]
    """
    groups: list[tuple[int, ...]] = []
    current: list[int] = []
    for i, t in enumerate(side):
        current.append(i)
        if not t.bond_next:
            groups.append(tuple(current))
            current = []
    if current:
        groups.append(tuple(current))
    return groups


def side_text(side: tuple[Term, ...]) -> str:
    """A side as written: '+' between complexes, '.' inside one."""
    return "".join(str(t) + ("." if t.bond_next else (" + " if i < len(side) - 1 else ""))
                   for i, t in enumerate(side))


@dataclass(frozen=True)
class Guard:
    """A condition such as ``ring >= 4`` that limits when a rule may fire."""

    name: str
    op: str
    value: float
    span: Span = NO_SPAN
    of: str | None = None  # 'bonds(A)', 'chain(A)': the reactant type the guard looks at
    of_span: Span = NO_SPAN

    @property
    def subject(self) -> str:
        """The guarded quantity as written: 'ring', 'bonds(A)'."""
        return f"{self.name}({self.of})" if self.of is not None else self.name


@dataclass(frozen=True)
class Rule:
    """``name: reactants -> products @ rate where guards``."""

    name: str
    reactants: tuple[Term, ...]
    products: tuple[Term, ...]
    rate: float | None = None
    guards: tuple[Guard, ...] = ()
    span: Span = NO_SPAN
    rate_span: Span | None = None
    open: bool = False  # marked 'open': the model says this rule may create or destroy mass
    region: Region | None = None  # 'in REGION': a source creates there; a spontaneous rule fires only there
    open_span: Span | None = None
    # Lattice options (world lattice): where partners are found, where new products go,
    # and which broken chain ends join up again after this rule fires.
    near: Neighbourhood | None = None  # 'in moore'
    put: tuple[Neighbourhood, ...] = ()  # 'put in moore, vonneumann 2, anywhere'
    rebond: Neighbourhood | None = None  # 'rebond moore'
    rebond_pairs: Neighbourhood | None = None  # 'rebond moore pairs vonneumann'
    rebond_guards: tuple[Guard, ...] = ()  # 'rebond moore where ring >= 4': rebonding's own guards
    # 'within R': a two-body rule's reaction radius, where its centres must be (world spheres; None: in contact).
    within: float | None = None
    # 'mass-action': the rate is the macroscopic k of dC/dt = k[A][B] (lqa/engines/doi.py), not per contact.
    mass_action: bool = False
    option_spans: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def display_name(self) -> str:
        """The rule's name, or its text for an unnamed rule."""
        return self.text() if self.name.startswith("rule#") else self.name

    @property
    def label(self) -> str:
        """How messages name the rule: its name, or its text if it has none."""
        return f"rule '{self.name}'" if self.name and not self.name.startswith("rule#") else f"the rule '{self.text()}'"

    @property
    def n_reactant_bodies(self) -> int:
        return sum(t.count for t in self.reactants)

    @property
    def is_spontaneous(self) -> bool:
        """One reactant body and no ``+``: happens on its own, at a rate."""
        return len(self.reactants) == 1 and self.n_reactant_bodies == 1 and self.reactants[0].chain is None

    @property
    def is_bonding(self) -> bool:
        """``X^n + X -> X^(n+1)``: two chains of one type join by a new bond."""
        r, p = self.reactants, self.products
        return (
            len(r) == 2 and len(p) == 1 and all(t.count == 1 for t in (*r, *p))
            and r[0].type == r[1].type == p[0].type
            and any(t.chain is not None for t in r) and p[0].chain is not None
            and not any(t.bond_next for t in (*r, *p))
        )

    @property
    def is_source(self) -> bool:
        """``0 -> A @ k``: no reactants; new bodies appear at k per unit area per second."""
        return not self.reactants and bool(self.products)

    @property
    def is_sink(self) -> bool:
        """``A -> 0 @ k``: one body that vanishes at k per second."""
        return self.is_spontaneous and not self.products

    @property
    def is_open(self) -> bool:
        """May change the mass in the arena: marked ``open``, or with nothing (``0``) on one side."""
        return self.open or not self.reactants or not self.products

    @property
    def writes_bonds(self) -> bool:
        """A '.' on either side: the rule names bonds, so its bodies correspond by position."""
        return any(t.bond_next for t in (*self.reactants, *self.products))

    @property
    def is_pair_rule(self) -> bool:
        """``A.B -> ...``: the reactants are one bonded pair, which reacts on its own."""
        return len(self.reactants) == 2 and self.reactants[0].bond_next and self.n_reactant_bodies == 2

    @property
    def mass_action_form(self) -> str | None:
        """The forms a mass-action constant has: ``"pair"`` for ``A + B -> ...`` or ``2A -> ...`` (two
        unbonded bodies), ``"split"`` for ``C -> A + B`` or ``C -> 2A`` (its reverse), else None."""
        def two(side):
            if len(side) == 1:
                return side[0].count == 2 and side[0].chain is None
            return len(side) == 2 and all(t.count == 1 and t.chain is None for t in side)

        if self.writes_bonds:
            return None
        if two(self.reactants):
            return "pair"
        if self.is_spontaneous and two(self.products):
            return "split"
        return None

    def text(self) -> str:
        s = (side_text(self.reactants) or "0") + " -> " + (side_text(self.products) or "0")
        if self.rate is not None:
            s += f" @ {self.rate:g}"
        if self.region is not None:
            s += f" in {self.region}"
        for g in self.guards:
            s += f" where {g.subject} {g.op} {g.value:g}"
        if self.open:
            s += " open"
        if self.mass_action:
            s += " mass-action"
        if self.within is not None:
            s += f" within {self.within:g}"
        if self.near is not None:
            s += f" in {self.near}"
        if self.put:
            s += " put in " + ", ".join(map(str, self.put))
        if self.rebond is not None:
            s += f" rebond {self.rebond}" + (f" pairs {self.rebond_pairs}" if self.rebond_pairs else "")
            if self.rebond_guards:
                s += " where " + ", ".join(f"{g.subject} {g.op} {g.value:g}" for g in self.rebond_guards)
        return s


# ---- Parameters and perturbations (experiments) ------------------------
@dataclass(frozen=True)
class Param:
    """``param decay = 0.0075``: a named number, used wherever a number goes.

    ``default`` is the value written in the file; ``value`` differs from it when
    an override (``--set decay=0.01``) replaced it.
    """

    name: str
    value: float
    default: float
    span: Span = NO_SPAN


@dataclass(frozen=True)
class Event:
    """``at T [every P]: ACTION``, a perturbation applied during a run.

    ``action`` is ``place`` (add ``count`` bodies of ``type`` at random, optionally
    within ``within`` of ``center``), ``remove`` (``count`` bodies, or ``count``
    percent when ``percent``; the ones nearest bodies of ``nearest`` if given),
    ``set`` (``name = value``) or ``step`` (``name += value``), where ``name`` is any
    name that ``--set`` accepts.
    """

    time: float
    action: str
    every: float | None = None
    type: str = ""
    count: float = 0.0
    percent: bool = False
    within: float | None = None
    center: tuple[float, float] = (0.0, 0.0)
    at: tuple[float, float] | None = None
    region: Region | None = None  # 'place N T random in box ...': refused by the checks (not taken yet)
    nearest: str | None = None
    name: str = ""
    value: float = 0.0
    text: str = ""
    span: Span = NO_SPAN
    type_span: Span = NO_SPAN
    nearest_span: Span = NO_SPAN
    name_span: Span = NO_SPAN


@dataclass(frozen=True)
class ObserveItem:
    """One entry of an ``observe { ... }`` block (or of ``--observe``): ``clusters``, ``bonds(H-T)``, ``rdf(A,B)``.

    ``args`` are the names in the parentheses: types, a type pair (``H-T`` gives
    ``("H", "T")`` with ``pair`` true) or a rule's name; ``arg_spans`` locate each.
    """

    name: str
    args: tuple[str, ...] = ()
    pair: bool = False  # written 'A-B' (a bond's two ends), not 'A,B'
    span: Span | None = field(default=None, compare=False, hash=False)
    arg_spans: tuple[Span, ...] = field(default=(), compare=False, hash=False)

    @property
    def column(self) -> str:
        """Its name as written in counts.csv and run.json: ``clusters``, ``bonds(H-T)``, ``rdf(A,B)``."""
        if not self.args:
            return self.name
        return f"{self.name}({('-' if self.pair else ',').join(self.args)})"


@dataclass(frozen=True)
class Model:
    """A whole liquid automaton: L = (W, P, B, J, R), plus its name and source."""

    title: str
    world: World
    types: tuple[ParticleType, ...]
    placements: tuple[Placement, ...]
    rules: tuple[Rule, ...]
    path: str = "<model>"
    obstacles: tuple[Obstacle, ...] = ()  # static walls and obstacles inside the arena (lqa.lang.geometry)
    params: tuple[Param, ...] = ()
    events: tuple[Event, ...] = ()
    observe: tuple[ObserveItem, ...] = ()  # the observe block: what the run computes and writes besides the counts
    # Where each parameter was used, (name, span): lets errors point at the 'param' line too.
    param_uses: tuple[tuple[str, Span], ...] = field(default=(), compare=False, hash=False)
    text: str = field(default="", compare=False, hash=False, repr=False)  # the source, to re-parse with overrides

    def type_index(self, name: str) -> int:
        for i, t in enumerate(self.types):
            if t.name == name:
                return i
        raise KeyError(name)

    def type(self, name: str) -> ParticleType:
        return self.types[self.type_index(name)]

    @property
    def catalysts(self) -> tuple[str, ...]:
        """Types that appear unchanged on both sides of some contact rule (K in K + 2S -> K + L)."""
        names: list[str] = []
        for r in self.rules:
            if r.is_bonding or r.n_reactant_bodies < 2:
                continue
            # A body in a bonded complex (A + B -> A.B) is a reactant that bonds, not a catalyst.
            left = {t.type for t in _lone_bodies(r.reactants)}
            right = {t.type for t in _lone_bodies(r.products)}
            names += [n for n in left & right if n not in names]
        return tuple(n for n in (t.name for t in self.types) if n in names)


def _lone_bodies(side: tuple[Term, ...]) -> list[Term]:
    """Terms that are single free bodies: no chain, no '.' to a neighbour."""
    return [side[g[0]] for g in complexes(side) if len(g) == 1 and side[g[0]].chain is None]
