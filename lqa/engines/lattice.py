"""Varela's tessellation automaton from the model's own rules: the lattice engine (``world lattice``).

The world is a W x H grid with walls. A cell holds at most one body or is a
*hole*. Time is discrete: one step is 1 time unit, and each step runs four
phases in this order (the order of Varela's automaton and of the reference
program ``VarelaCA/ca.py``):

1. **Holes pull.** Every hole picks one of its 4 orthogonal neighbours at
   random. A free body of a type that moves (``moves holes`` or ``moves step``)
   is pulled into the hole. A bonded body, or one of a ``moves fixed`` type,
   stays; if its type ``passes`` the type of the body directly behind it (two
   cells from the hole, in the same direction), that body is pulled through it.
2. **Steppers step.** Every free body of a ``moves step`` type takes one random
   orthogonal step: into a hole, or into a body of a type it ``displaces``,
   which goes to a hole among its 8 neighbours, else through a neighbouring
   permeable (``passes``) bonded body into the hole behind it, else swaps
   places with the stepper.
3. **Contact rules** (``K + 2S -> K + L``), in the order written: each hub (the
   first reactant) finds its partners among the free bodies of its
   neighbourhood (``in moore`` by default, ``in vonneumann 2`` is Varela's
   production neighbourhood); two or more partners must form a group of
   orthogonal neighbours. At most one firing per hub, rule and step.
4. **Spontaneous rules** (``L -> 2S @ k``): each body fires with probability
   ``p = 1 - exp(-k)`` per step (the chance that an Exp(k) waiting time ends
   within one step; Varela's 0.01 per step is ``k = -ln 0.99 = 0.0100503``).

Bodies made by a rule beyond those converted in place go to a hole chosen by
``put in moore, vonneumann 2, anywhere`` (the first neighbourhood with a hole
wins; default ``moore, anywhere``). A rule with ``rebond moore`` joins the
chain ends around each bonded body it removes, as Varela's rebonding does,
under its own guards (``rebond moore where ring >= 4``; none by default, as in
the reference, so rebonding may close a three-link ring).

**Bonds** (``L^n + L -> L^(n+1) where ring >= 4, angle >= 90``) join Moore
neighbours (``in moore``, the default, or ``in vonneumann``). A bond forms when
a body arrives in a cell (moved, or made by a rule), the lattice's moment at
which a contact begins: it bonds to neighbouring chain ends first, else to free
neighbours, up to its valence, under the ring and angle guards of
:mod:`lqa.chem.bonds`. Bonded bodies never move.

**Update order.** The reference visits each phase's actors one by one in row
order. Here the holes and the steppers act in a random order instead, a fresh
uniform permutation each step: row order gives bodies that many holes pull, or
that step into holes just left, a preferred direction (up and left), which on a
grid with many holes is a drift (issue 18); a random order has none, by the
grid's mirror symmetry. Phase 1 is one vectorised batch: every hole chooses on
the state at the start of the phase; when two holes pull the same body the
first in the step's order wins (the second then finds a hole, as in the
reference); the bonds of the moved bodies are then made in that order. In the
reference a hole can also pull a body out of a hole filled earlier in the same
sweep, and a bond made by an earlier arrival can freeze a link a later hole
would pull; here neither happens within one sweep. Steppers step one by one, at
most once a phase. Phases 3 and 4 run actor by actor in row order as the
reference does, over actor lists found with numpy. docs/lattice.md shows the
statistics agree with the reference's.

**Speed.** On a small grid a step's cost is Python's per call, not the cells'
(issue 18): the state is two flat buffers that Python reads at list speed and
numpy sees as ``kind`` and ``bmask``; batches of up to :attr:`LatticeEngine.small_batch`
actors go through Python twins of the numpy code, which draw the same random
numbers in the same calls and make the same choices, so a seed gives the same
run either way (tests/test_lattice_speedpath.py); docs/lattice.md, "Speed".

>>> from lqa import load_text
>>> m = load_text('''world lattice { size 4 x 4; seed 3 }
... type A { mass 1 }
... type B { mass 1 }
... place 5 A random
... A -> B @ 1
... ''')
>>> sim = LatticeEngine(m)
>>> sim.run_until(10)
>>> sim.t, sim.time_unit, sum(sim.counts()[n] for n in "AB")
(10.0, 'steps', 5)
"""
from __future__ import annotations

import ctypes
import math
from array import array
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lqa.chem import bonds as bondlib
from lqa.chem.compile import BondPlan, ContactPlan, SpontaneousPlan, Transform, bond_limits, compile_rules
from lqa.engines.base import Engine, Invariants
from lqa.runtime.frame import Frame
from lqa.lang.limits import LIMITS, MAX_GRID_CELLS, MAX_NEIGHBOUR_TABLE
from lqa.lang.model import Model, Neighbourhood
from lqa.chem.observe import points_in_polygon, ring_cycles
from lqa.lang.source import LqaError
from lqa.lang.suggest import did_you_mean

# The 8 Moore directions as (row, column) steps, rows down, in the reference's order
# W, N, E, S, SW, NW, NE, SE; a cell's bonds are a bit mask over these.
MOORE = ((0, -1), (-1, 0), (0, 1), (1, 0), (1, -1), (-1, -1), (-1, 1), (1, 1))
ORTHOGONAL = MOORE[:4]
DIRECTION = {d: j for j, d in enumerate(MOORE)}
OPPOSITE = (2, 3, 0, 1, 6, 7, 4, 5)
HALF = (2, 3, 4, 7)  # E, S, SW, SE: each bond is listed once, from the end that sees the other here
HALF_SET = frozenset(HALF)
POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.int8)
POP = [bin(i).count("1") for i in range(256)]  # the same as plain ints: indexing a list is faster than numpy
BITS = tuple(tuple(j for j in range(8) if m >> j & 1) for m in range(256))  # the set bits of each mask
DEFAULT_NEAR = Neighbourhood("moore", 1)
DEFAULT_PUT = (Neighbourhood("moore", 1), Neighbourhood("anywhere"))

UPDATE_ORDER = ("holes: one batch on the state at the start of the phase, first hole in a random order "
                "(a uniform permutation each step) wins a contested body, bonds of the moved bodies in that "
                "order; steppers: one by one in a random order, at most one step each; contact hubs and "
                "spontaneous bodies: one by one in row order")


class _HalfWord(ctypes.Structure):
    """The head of numpy's ``pcg64_state``: after the pointer to the generator, the buffered 32-bit half
    of its last 64-bit word (numpy draws bounded integers below 2**32 from 32-bit halves)."""

    _fields_ = [("pcg_state", ctypes.c_void_p), ("has_uint32", ctypes.c_int), ("uinteger", ctypes.c_uint32)]


def _half_word(rng: np.random.Generator) -> _HalfWord | None:
    """The buffer of ``rng``'s bit generator, if it is numpy's PCG64 (what ``default_rng`` makes)."""
    bg = rng.bit_generator
    if type(bg) is not np.random.PCG64:
        return None
    return ctypes.cast(bg.ctypes.state, ctypes.POINTER(_HalfWord)).contents


def _directions_raw(rng: np.random.Generator, buf: _HalfWord, n: int) -> list[int]:
    """``rng.integers(0, 4, n).tolist()``, the same numbers and the same generator state after, at a
    quarter of its cost for a few values (the call's set-up, not the numbers, is what costs).

    numpy takes each value below 4 from a 32-bit half-word as its top two bits (Lemire's method, which
    never rejects when the range divides 2**32), the halves coming low first from 64-bit words, and
    a half left over is kept in the generator for its next bounded draw. :func:`_directions_ok`
    checks all of this against ``rng.integers`` before the engine uses it.
    """
    out: list[int] = []
    if n and buf.has_uint32:
        buf.has_uint32 = 0
        out.append(buf.uinteger >> 30)
        n -= 1
    if n > 0:
        w = 0
        for w in rng.bit_generator.random_raw((n + 1) >> 1).tolist():
            out.append((w >> 30) & 3)
            out.append(w >> 62)
        if n & 1:  # the high half of the last word stays in the generator, for its next bounded draw
            out.pop()
        buf.has_uint32, buf.uinteger = n & 1, w >> 32  # as numpy leaves them (the half is kept even if used)
    return out


_DIRECTIONS_OK: bool | None = None


def _directions_ok() -> bool:
    """Does :func:`_directions_raw` give exactly ``rng.integers(0, 4, n)`` on this numpy? Checked once
    per process, with other bounded draws between (they share the half-word buffer)."""
    global _DIRECTIONS_OK
    if _DIRECTIONS_OK is None:
        try:
            ok = True
            for seed in range(4):
                a, b = np.random.default_rng(seed), np.random.default_rng(seed)
                buf = _half_word(b)
                for n in (1, 2, 3, 5, 9, 4, 7, 1, 1, 2, 0, 6, 33):
                    ok &= a.integers(0, 4, n).tolist() == _directions_raw(b, buf, n)
                    ok &= int(a.integers(7)) == int(b.integers(7)) and a.random() == b.random()
                ok &= a.bit_generator.state == b.bit_generator.state
        except (AttributeError, TypeError, ValueError, ImportError):
            ok = False
        _DIRECTIONS_OK = bool(ok)
    return _DIRECTIONS_OK


def probability(rate: float) -> float:
    """The chance per step that a rule of rate ``k`` fires: ``1 - exp(-k)`` (one step is 1 time unit).

    >>> round(probability(-math.log(0.99)), 12)
    0.01
    """
    return -math.expm1(-rate)


@dataclass
class LatticeInvariants(Invariants):
    """The shared invariants plus the lattice's own: holes, and types that track them."""

    holes_start: int = 0
    holes_end: int = 0
    # Types whose count equalled the number of holes at every sample (Varela: L, since 2 S -> L + hole).
    holes_equal: list = field(default_factory=list)
    mass_drift_max: float = 0.0  # largest |mass - expected mass| seen at a sample


class _Node:
    """A cell seen as a node of the bond graph, so :mod:`lqa.chem.bonds`' guards can walk it."""

    __slots__ = ("engine", "i")

    def __init__(self, engine: "LatticeEngine", i: int):
        self.engine, self.i = engine, i

    @property
    def bonds(self) -> dict:
        e = self.engine
        return {e._node(j): None for j in e.partners(self.i)}


class _Around(dict):
    """Cell -> the cells at some offsets from it that lie inside the walls, in the offsets' order.

    Filled as cells are asked for: a whole table of a 200 x 200 grid would cost more to build than
    many steps, and a cell asked for again is a dict hit.
    """

    __slots__ = ("columns",)

    def __init__(self, columns: list[list[int]]):
        super().__init__()
        self.columns = columns  # one neighbour table (flat index, -1 beyond the walls) per offset

    def __missing__(self, i: int) -> list[int]:
        got = self[i] = [q for q in (t[i] for t in self.columns) if q >= 0]
        return got


class LatticeEngine(Engine):
    """Runs a ``world lattice`` model on numpy arrays: a kind and a bond mask per cell."""

    kind = "lattice"
    summary = "cells of a square grid, updated in whole steps (Varela's tessellation automaton)"
    time_unit = "steps"
    default_time = 200.0  # steps: enough for Varela's automaton to settle
    rule_kinds = frozenset({"contact", "bonding", "spontaneous", "source"})
    features = frozenset({"sources", "sinks", "open rules", "regions"})
    world_keys = frozenset({"size", "boundary", "seed"})
    type_keys = frozenset({"mass", "valence", "color", "passes", "moves", "displaces"})
    rule_options = frozenset({"near", "put", "rebond"})
    painter = "lqa.drawing.lattice_draw:LatticePainter"  # the paper's Figure 2 style
    run_options = frozenset()
    # No motion, so no kinetic energy; cells have no identity, so no msd/D; g(r) of cells is not a gas's.
    observables = frozenset({"rings", "enclosed", "clusters", "bonds", "bound", "free", "density", "rate"})
    # Batches of at most this many actors (holes, hubs, arrivals, bonded cells) are worked one by one in
    # Python, larger ones with numpy; both give the same result for the same random numbers
    # (tests/test_lattice_speedpath.py), so this is only a question of speed: below about 100 actors
    # numpy's fixed cost per call is more than Python's cost per actor.
    small_batch = 128

    @classmethod
    def check_model(cls, model: Model) -> list:
        return check_lattice(model)

    @classmethod
    def time_step(cls, model: Model, dt: float | None = None) -> float:
        return 1.0  # whole steps

    @classmethod
    def placement_problem(cls, model: Model):
        try:
            place_cells(model, np.random.default_rng(model.world.seed))
        except LatticePlacementError as err:
            return err
        return None

    @classmethod
    def failure_hint(cls, invariant: str, model: Model, frame) -> str:
        if invariant == "mass_balance":
            return ("the cells' mass left the books of the rules and events that changed it: a bug in lqa; "
                    "please report it with the model")
        if invariant == "bonds":
            return "a bond lost one of its ends or exceeds a valence: a bug in lqa; please report it with the model"
        return ""

    def __init__(self, model: Model, seed: int | None = None, dt: float | None = None, **options):
        if dt is not None and float(dt) != 1.0:
            raise ValueError(f"a lattice advances in whole steps (dt is 1), not dt = {dt:g}")
        if options:
            raise TypeError(f"the lattice engine takes no options {sorted(options)}")
        self.model = model
        self.seed = model.world.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.dt, self.t, self.steps = 1.0, 0.0, 0
        self.W, self.H = int(model.world.size[0]), int(model.world.size[1])
        self.N = self.W * self.H
        self.plan = compile_rules(model)
        types = model.types
        n = len(types)
        self._ntypes = n
        # Per-type lookups with one more entry at index n for holes (kind -1 is mapped there).
        self.mass = np.array([t.mass for t in types] + [0.0])
        self._movable = np.array([t.moves != "fixed" for t in types] + [False])
        self._stepper = np.array([t.moves == "step" for t in types] + [False])
        self._valence = np.array([t.valence for t in types] + [0], dtype=np.int64)
        names = {t.name: i for i, t in enumerate(types)}
        self._passes = np.zeros((n + 1, n + 1), dtype=bool)
        self._displaces = np.zeros((n + 1, n + 1), dtype=bool)
        for i, t in enumerate(types):
            for other in t.passes:
                self._passes[i, names[other]] = True
            for other in t.displaces:
                self._displaces[i, names[other]] = True
        self._bond_plan: dict[int, BondPlan] = dict(self.plan.bond_rules)
        self._bonding = np.array([k in self._bond_plan for k in range(n)] + [False])
        self._bond_offsets = {k: (bp.rule.near or DEFAULT_NEAR).offsets() for k, bp in self._bond_plan.items()}
        self._rates = self.plan.rates()  # rule index -> rate per step
        self._tables: dict[tuple[int, int], np.ndarray] = {}
        self._touched: set[int] | None = None  # cells changed during a batched contact pass
        self._nodes: dict[int, _Node] = {}
        rows, cols = np.divmod(np.arange(self.N), self.W)
        self._rows, self._cols = rows, cols

        # The state lives in two flat buffers seen both ways: ``_k``/``_b`` (array.array, read and written
        # one cell at a time from Python at list speed) and ``kind``/``bmask`` (numpy views of the same
        # memory, for the whole-grid scans). At 10 x 10 a step's cost is Python overhead per actor, and
        # a numpy scalar read costs three list reads.
        self._k = array("q", [-1]) * self.N
        self._b = array("B", bytes(self.N))
        self.kind = np.frombuffer(self._k, dtype=np.int64)
        self.bmask = np.frombuffer(self._b, dtype=np.uint8)
        # Per-type facts as plain lists (index -1, a hole, reads the extra last entry as for the arrays).
        self._movable_l = self._movable.tolist()
        self._stepper_l = self._stepper.tolist()
        self._valence_l = self._valence.tolist()
        self._bonding_l = self._bonding.tolist()
        self._passes_l = self._passes.tolist()
        self._displaces_l = self._displaces.tolist()
        self._has_steppers = bool(self._stepper.any())
        self._sources = tuple(getattr(self.plan, "sources", ()))
        self._bond_union = tuple(sorted(set().union(*self._bond_offsets.values()))) if self._bond_plan else ()
        self._lists: dict = {}  # offset (or tuple of offsets) -> plain-list neighbour tables
        self._orth_l = [self.table_list(o) for o in ORTHOGONAL]
        self._orth2_l = [self.table_list((2 * o[0], 2 * o[1])) for o in ORTHOGONAL]
        self._moore_l = [self.table_list(o) for o in MOORE]
        self._bond_union_l = [self.table_list(o) for o in self._bond_union]
        self._bond_around = {k: self._around_table(offs) for k, offs in self._bond_offsets.items()}
        self._contact_specs: dict[int, tuple] = {}  # rule index -> what a contact pass needs, worked out once
        self._buffer = (self.rng, _half_word(self.rng)) if _directions_ok() else None
        self._basis: tuple | None = None  # (bond mask bytes, cell -> cluster, clusters, rings): _ring_basis
        self._rings_seen: tuple | None = None  # (bond mask bytes, catalyst cells, (rings, enclosed))
        self._census_seen: tuple | None = None  # (kind bytes, [holes, bodies of each type])
        for cell, k in place_cells(model, self.rng):
            self.kind[cell] = k
        self.events = np.zeros(len(model.rules), dtype=np.int64)
        self.invariants = LatticeInvariants()
        self.invariants.mass_start = self.total_mass()
        self.invariants.holes_start = self.holes()
        self._holes_equal = [t.name for t in types]
        self._catalyst = np.array([t.name in model.catalysts for t in types], dtype=bool)
        self._catalyst_cell = np.append(self._catalyst, False)  # indexed by a cell's kind; -1, a hole, is False

    # ---- geometry -------------------------------------------------------------------------
    def table(self, off: tuple[int, int]) -> np.ndarray:
        """Flat index of the cell ``off`` = (dr, dc) away from each cell; -1 beyond the walls."""
        t = self._tables.get(off)
        if t is None:
            rr, cc = self._rows + off[0], self._cols + off[1]
            ok = (rr >= 0) & (rr < self.H) & (cc >= 0) & (cc < self.W)
            t = np.where(ok, rr * self.W + cc, -1)
            self._tables[off] = t
        return t

    def table_list(self, off: tuple[int, int]) -> list[int]:
        """:meth:`table` as a plain list, for lookups one cell at a time."""
        t = self._lists.get(off)
        if t is None:
            t = self._lists[off] = self.table(off).tolist()
        return t

    def _around_table(self, offsets) -> "_Around":
        """Cell -> the cells at ``offsets`` inside the walls, in the offsets' order (each worked out once)."""
        key = ("around", tuple(offsets))
        t = self._lists.get(key)
        if t is None:
            t = self._lists[key] = _Around([self.table_list(o) for o in offsets])
        return t

    def _near(self, n: Neighbourhood) -> "_Around":
        """:meth:`_around_table` of a neighbourhood, found without building its offsets again."""
        t = self._lists.get((n.kind, n.radius))
        if t is None:
            t = self._lists[(n.kind, n.radius)] = self._around_table(n.offsets())
        return t

    def around(self, i: int, offsets) -> list[int]:
        """The cells at ``offsets`` from cell ``i`` that lie inside the walls."""
        return list(self._around_table(offsets)[i])

    def _step_to(self, i: int, off: tuple[int, int]) -> int:
        return self.table_list(off)[i]

    def centre(self, i: int) -> tuple[float, float]:
        """The world point (x right, y up, origin at the middle) of cell ``i``'s centre."""
        r, c = divmod(i, self.W)
        return (c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r)

    def _rc(self, i: int) -> tuple[int, int]:
        return divmod(i, self.W)

    # ---- bonds ----------------------------------------------------------------------------
    def partners(self, i: int) -> list[int]:
        """The cells bonded to cell ``i``."""
        moore = self._moore_l
        return [moore[j][i] for j in BITS[self._b[i]]]

    def nbonds(self, i: int) -> int:
        return POP[self._b[i]]

    def _node(self, i: int) -> _Node:
        node = self._nodes.get(i)
        if node is None:
            node = self._nodes[i] = _Node(self, i)
        return node

    def _bond(self, a: int, b: int) -> None:
        ra, ca = divmod(a, self.W)
        rb, cb = divmod(b, self.W)
        j = DIRECTION[(rb - ra, cb - ca)]
        if self._touched is not None:
            self._touched |= {a, b}
        self._b[a] |= 1 << j
        self._b[b] |= 1 << OPPOSITE[j]

    def _unbond_all(self, i: int) -> list[int]:
        """Break every bond of cell ``i``; returns the former partners."""
        out = self.partners(i)
        if self._touched is not None:
            self._touched |= {i, *out}
        B = self._b
        for j, other in zip(BITS[B[i]], out):
            B[other] &= ~(1 << OPPOSITE[j]) & 0xFF
        B[i] = 0
        return out

    def _angle_ok(self, at: int, new: int, min_angle: float, extra: tuple[int, ...] = ()) -> bool:
        """Would a bond at->new make at least ``min_angle`` with at's bonds (and those in ``extra``)?"""
        if not min_angle:
            return True
        others = [self._rc(o) for o in (*self.partners(at), *extra)]
        return bondlib.angle_ok(self._rc(at), self._rc(new), others, min_angle)

    def _ring_ok(self, a: int, b: int, min_ring: int) -> bool:
        if self._b[a] and self._b[b] and b in self.partners(a):
            return False  # never a second bond between the same two bodies
        return not bondlib.closes_small_ring(self._node(a), self._node(b), min_ring)

    def _free_valence(self, i: int) -> int:
        return self._valence_l[self._k[i]] - POP[self._b[i]]

    def arrive(self, i: int) -> None:
        """A body has just arrived in cell ``i`` (moved or made): bond it as Varela's rule 6 does.

        Neighbouring chain ends (bonded, with free valence, whose own angle guard
        allows it) come first: two of them if a pair fits the guards at ``i``
        (closing a ring if they belong to one chain), else one and then free
        neighbours; with no chain end, free neighbours. Up to ``i``'s valence.
        """
        K, B = self._k, self._b
        k = K[i]
        bp = self._bond_plan.get(k)
        if bp is None or B[i]:
            return
        rate = self._rates[bp.index]
        if rate is not None and self.rng.random() >= probability(rate):
            return
        valence = self._valence_l[k]
        near = [q for q in self._bond_around[k][i] if K[q] == k]
        ends = [q for q in near if B[q] and valence - POP[B[q]] > 0 and self._angle_ok(q, i, bp.min_angle)]
        free = [q for q in near if not B[q]]
        made = 0
        if len(ends) >= 2 and valence >= 2:
            order = self.rng.permutation(len(ends)).tolist()
            ends = [ends[o] for o in order]
            for x in range(len(ends)):
                for y in range(x + 1, len(ends)):
                    a, b = ends[x], ends[y]
                    if not self._angle_ok(i, b, bp.min_angle, extra=(a,)):
                        continue
                    # a ring through i closes over the path a..b: refuse it if too small
                    if bp.min_ring and bondlib.path_within(self._node(a), self._node(b), bp.min_ring - 3):
                        continue
                    self._bond(i, a)
                    self._bond(i, b)
                    self.events[bp.index] += 2
                    made = 2
                    break
                if made:
                    break
            if made:
                return
            # Varela's quirk: two chain ends but no pair fits -> bond to free neighbours only.
        elif len(ends) == 1:
            self._bond(i, ends[0])
            self.events[bp.index] += 1
            made = 1
        if not made:
            if not free:
                return
            f = free[int(self.rng.integers(len(free)))]
            self._bond(i, f)
            self.events[bp.index] += 1
            free = [q for q in free if q != f]
            made = 1
        while made < valence:
            ok = [q for q in free if not B[q] and self._angle_ok(i, q, bp.min_angle)]
            if not ok:
                return
            f = ok[int(self.rng.integers(len(ok)))]
            self._bond(i, f)
            self.events[bp.index] += 1
            free.remove(f)
            made += 1

    def _bond_arrivals(self, cells) -> None:
        """Bond each arrival in order; a numpy pass first drops those with no possible partner."""
        if not self._bond_plan:
            return
        K, B = self._k, self._b
        bonding = self._bonding_l
        if len(cells) <= 4:  # a few cells: no pre-filter
            for i in cells:
                i = int(i)
                if K[i] >= 0 and bonding[K[i]]:
                    self.arrive(i)
            return
        if len(cells) <= self.small_batch:  # the numpy pass below, one cell at a time (same cells, same order)
            cells = [int(i) for i in cells if K[i] >= 0 and bonding[K[i]]]
            tabs = self._bond_union_l
            valence = self._valence_l
            hope = []
            for i in cells:  # all judged on the state before the first arrival, as the numpy pass
                ki = K[i]
                for t in tabs:
                    q = t[i]
                    if q >= 0 and K[q] == ki and POP[B[q]] < valence[ki]:
                        hope.append(i)
                        break
            for i in hope:
                self.arrive(i)
            return
        cells = np.asarray(cells, dtype=np.int64)
        k = self.kind[cells]
        cells = cells[(k >= 0) & self._bonding[np.where(k < 0, self._ntypes, k)]]
        if not cells.size:
            return
        hope = np.zeros(cells.size, dtype=bool)
        kc = self.kind[cells]
        offs = set().union(*self._bond_offsets.values())
        for off in offs:
            nb = self.table(off)[cells]
            ok = nb >= 0
            nk = np.where(ok, self.kind[np.where(ok, nb, 0)], -1)
            nbb = POPCOUNT[self.bmask[np.where(ok, nb, 0)]]
            hope |= ok & (nk == kc) & (nbb < self._valence[np.where(nk < 0, self._ntypes, nk)])
        for i in cells[hope].tolist():
            self.arrive(i)

    def _rebond(self, site: int, kind: int, around: Neighbourhood, pairs: Neighbourhood | None,
                guards=()) -> None:
        """Varela's rule 7 after a bonded body left ``site``: join the chain ends around it, then
        the ends left over with free bodies, in as many disjoint neighbouring pairs as possible.

        No randomness (as the reference). The guards are rebond's own (``rebond moore where ring
        >= 4, angle >= 90``), not the bonding rule's: without them any ring but a double bond may
        close, three-link rings included, and any angle is allowed, as in the reference. Valence
        always holds.
        """
        bp = self._bond_plan[kind]
        min_ring, min_angle = bond_limits(guards)
        pair_offsets = set((pairs or bp.rule.near or DEFAULT_NEAR).offsets())
        K, B = self._k, self._b
        cells = [q for q in self._near(around)[site] if K[q] == kind]

        def ok(a: int, b: int) -> bool:
            return (self._ring_ok(a, b, min_ring) and self._angle_ok(a, b, min_angle)
                    and self._angle_ok(b, a, min_angle))

        def join(group: list[int]) -> set[int]:
            cand = []
            for x in range(len(group)):
                for y in range(x + 1, len(group)):
                    a, b = group[x], group[y]
                    (ra, ca), (rb, cb) = self._rc(a), self._rc(b)
                    if (rb - ra, cb - ca) in pair_offsets and ok(a, b):
                        cand.append((a, b))
            done: set[int] = set()
            for a, b in max_matching(cand):
                if self._free_valence(a) > 0 and self._free_valence(b) > 0 and ok(a, b):
                    self._bond(a, b)
                    self.events[bp.index] += 1
                    done |= {a, b}
            return done

        ends = [q for q in cells if B[q] and self._free_valence(q) > 0]
        joined = join(ends)
        rest = [q for q in cells if (q not in joined and self._free_valence(q) > 0)]
        join([q for q in rest if B[q]] + [q for q in rest if not B[q]])

    # ---- reactions ------------------------------------------------------------------------
    def _put_cells(self, site: int, n: int, tiers: tuple[Neighbourhood, ...]) -> list[int] | None:
        """``n`` holes for new bodies: uniformly from the first tier with room, then the next."""
        chosen: list[int] = []
        looked: set[int] = set()
        for tier in tiers:
            if tier.kind == "anywhere":
                pool = np.flatnonzero(self.kind < 0)
                if chosen:
                    pool = pool[~np.isin(pool, chosen)]
                need = min(n - len(chosen), pool.size)
                chosen += [int(q) for q in self.rng.choice(pool, size=need, replace=False)]
                holes = []
            else:
                K = self._k
                holes = [q for q in self._near(tier)[site] if q not in looked and K[q] < 0]
                looked |= set(holes)
                holes = [q for q in holes if q not in chosen]
            while holes and len(chosen) < n:
                q = holes.pop(int(self.rng.integers(len(holes))))
                chosen.append(q)
            if len(chosen) == n:
                return chosen
        return None

    def _apply(self, rule_index: int, tr: Transform, cells: list[int], site: int) -> bool:
        """Do what a firing does to its reactant cells; False (and nothing done) if new bodies find no hole."""
        rule = self.model.rules[rule_index]
        tiers = rule.put or DEFAULT_PUT
        if tr.create and not self._room(site, len(tr.create), tiers, [cells[s] for s in tr.destroy]):
            return False
        if self._touched is not None:
            self._touched |= set(cells)
        broken: list[tuple[int, int]] = []  # (cell, kind) of bonded bodies that left
        K, B = self._k, self._b
        for slot, new in tr.convert:
            c = cells[slot]
            if B[c]:
                broken.append((c, K[c]))
                self._unbond_all(c)
            K[c] = new
        for slot in tr.destroy:
            c = cells[slot]
            if B[c]:
                broken.append((c, K[c]))
                self._unbond_all(c)
            K[c] = -1
        if rule.rebond is not None:
            for c, k in broken:
                if k in self._bond_plan:
                    self._rebond(c, k, rule.rebond, rule.rebond_pairs, rule.rebond_guards)
        arrived = [cells[s] for s, _ in tr.convert]
        if tr.create:
            spots = self._put_cells(site, len(tr.create), tiers)
            if self._touched is not None:
                self._touched |= set(spots)
            for c, k in zip(spots, tr.create):
                K[c] = k
            arrived += spots
        self.events[rule_index] += 1
        if rule.is_open:  # a sink or an 'open' rule: the shared books follow it
            self.invariants.account(float(self.mass[list(tr.create) + [k for _, k in tr.convert]].sum()
                                         - self.mass[[tr.slots[s] for s, _ in tr.convert] + [tr.slots[s] for s in tr.destroy]].sum()))
        self._bond_arrivals(arrived)
        return True

    def _room(self, site: int, n: int, tiers, destroyed: list[int]) -> bool:
        free = set(destroyed)
        for tier in tiers:
            if tier.kind == "anywhere":
                return int(np.count_nonzero(self.kind < 0)) + len(destroyed) >= n
            K = self._k
            free |= {q for q in self._near(tier)[site] if K[q] < 0}
            if len(free) >= n:  # enough already: later tiers only add (and 'anywhere' counts every hole)
                return True
        return len(free) >= n

    def _group(self, hub: int, cp: ContactPlan, offsets) -> list[int] | None:
        """The hub's partners: free bodies of the rule's kinds in its neighbourhood; two or more must
        form a group of orthogonal neighbours. The first is drawn uniformly among the cells that can
        start a group, each next one uniformly among the group's orthogonal neighbours."""
        need = Counter(dict(cp.partners))
        kinds = set(need)
        K, B = self._k, self._b
        cand = [q for q in self._around_table(offsets)[hub] if K[q] in kinds and not B[q]]
        total = sum(need.values())
        if len(cand) < total:
            return None
        cset = set(cand)

        orth = self._around_table(ORTHOGONAL)

        def adjacent(q: int) -> list[int]:
            return [p for p in orth[q] if p in cset]

        def can_start(q: int) -> bool:  # some orthogonal neighbour is still wanted once q is taken
            kq = K[q]
            return any(need[K[p]] - (K[p] == kq) > 0 for p in adjacent(q))

        first = cand if total == 1 else [q for q in cand if can_start(q)]
        if not first:
            return None
        group = [first[int(self.rng.integers(len(first)))]]
        left = need.copy()
        left[K[group[0]]] -= 1
        while len(group) < total:
            frontier = sorted({p for q in group for p in adjacent(q) if p not in group and left[K[p]] > 0})
            if not frontier:
                return None
            p = frontier[int(self.rng.integers(len(frontier)))]
            group.append(p)
            left[K[p]] -= 1
        return self._to_slots(cp, group)

    def _stack(self, offsets) -> tuple[np.ndarray, np.ndarray]:
        """Neighbour tables for a tuple of offsets, stacked (M, N), and which offsets are orthogonal
        neighbours of each other (M, M)."""
        key = ("stack", offsets)
        got = self._tables.get(key)
        if got is None:
            o = np.array(offsets, dtype=np.int64).reshape(-1, 2)
            adj = np.abs(o[:, None, :] - o[None, :, :]).sum(axis=2) == 1
            got = self._tables[key] = (np.stack([self.table(off) for off in offsets]), adj)
        return got

    def _contact(self, cp: ContactPlan) -> None:
        """One pass of a contact rule over its hubs in row order.

        With one or two partners the choices are made for all hubs at once with
        numpy on the state at the start of the pass; a hub whose neighbourhood
        an earlier firing of the pass has changed chooses again on the current
        state. For rules whose firings only use partners up (Varela's production)
        this is distributed exactly as the one-by-one sweep; a hub that could
        fire only thanks to an earlier firing of the same pass waits a step.
        """
        hubs = (self.kind == cp.hub).nonzero()[0]
        if not hubs.size:
            return
        spec = self._contact_specs.get(cp.index)
        if spec is None:
            spec = self._contact_specs[cp.index] = self._contact_spec(cp)
        offsets, need = spec[0], spec[1]
        rate = self._rates[cp.index]
        p = probability(rate) if rate is not None else 1.0
        if len(need) <= 2 and hubs.size <= self.small_batch:
            self._contact_small(cp, spec, hubs.tolist(), p)
            return
        table, adj = self._stack(offsets)
        cells = table[:, hubs].T  # (hubs, M)
        inside = cells >= 0
        safe = np.where(inside, cells, 0)
        kc = np.where(inside & (self.bmask[safe] == 0), self.kind[safe], -1)  # -1: no free body there
        if len(need) == 1:
            start = kc == need[0]
            pair = None
        elif len(need) == 2:
            a, b = kc[:, :, None], kc[:, None, :]
            k1, k2 = need
            pair = adj[None] & (((a == k1) & (b == k2)) | ((a == k2) & (b == k1)))
            start = pair.any(axis=2)
        else:  # larger groups: one by one, after a count of the bodies in reach
            enough = np.isin(kc, need).sum(axis=1) >= len(need)
            for h in hubs[enough].tolist():
                if self.kind[h] == cp.hub and (p >= 1.0 or self.rng.random() < p):
                    group = self._group(h, cp, offsets)
                    if group is not None:
                        self._apply(cp.index, cp.transform, [h] + group, site=h)
            return
        can = np.flatnonzero(start.any(axis=1))
        if p < 1.0:
            can = can[self.rng.random(can.size) < p]
        if not can.size:
            return
        first = np.argmax(np.where(start[can], self.rng.random((can.size, len(offsets))), -1.0), axis=1)
        if pair is not None:
            second = np.argmax(np.where(pair[can, first], self.rng.random((can.size, len(offsets))), -1.0), axis=1)
        self._touched = set()
        try:
            for j, n in enumerate(can.tolist()):
                h = int(hubs[n])
                mine = cells[n][inside[n]].tolist()
                if self._touched and (h in self._touched or not self._touched.isdisjoint(mine)):
                    if self.kind[h] != cp.hub:
                        continue
                    group = self._group(h, cp, offsets)  # the state near h changed: choose again
                    if group is None:
                        continue
                else:
                    drawn = [int(cells[n, first[j]])] + ([int(cells[n, second[j]])] if pair is not None else [])
                    group = self._to_slots(cp, drawn)
                self._apply(cp.index, cp.transform, [h] + group, site=h)
        finally:
            self._touched = None

    def _contact_spec(self, cp: ContactPlan) -> tuple:
        """(offsets, partner kinds one per body, neighbour tables, for each offset the offsets one
        orthogonal step from it) of a contact rule."""
        offsets = (cp.rule.near or DEFAULT_NEAR).offsets()
        need = [k for k, n in cp.partners for _ in range(n)]
        adj = [[m for m, b in enumerate(offsets) if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1] for a in offsets]
        return offsets, need, [self.table_list(off) for off in offsets], adj

    def _contact_small(self, cp: ContactPlan, spec: tuple, hubs: list[int], p: float) -> None:
        """:meth:`_contact` with one or two partners for a few hubs, in Python: the same random numbers
        drawn in the same calls, and the same choices made from them.

        With two partners, an offset can start a group when it holds a free body of one partner kind
        and an orthogonally neighbouring offset holds one of the other (the numpy pass's ``pair``
        matrix, row by row, worked out only where it is needed).
        """
        offsets, need, tabs, adj = spec
        K, B = self._k, self._b
        k1, k2 = need[0], need[-1]
        single = len(need) == 1
        M = len(offsets)
        rows, kcs, starts = [], [], []
        for h in hubs:
            row = [t[h] for t in tabs]
            kc = [K[q] if q >= 0 and not B[q] else -1 for q in row]
            if single:
                start = [x == k1 for x in kc]
            else:
                start = []
                for x, near in zip(kc, adj):
                    if x == k1:  # the kind that completes a pair with x
                        want = k2
                    elif x == k2:
                        want = k1
                    else:
                        start.append(False)
                        continue
                    for m in near:
                        if kc[m] == want:
                            start.append(True)
                            break
                    else:
                        start.append(False)
            rows.append(row)
            kcs.append(kc)
            starts.append(start)
        can = [n for n, st in enumerate(starts) if True in st]
        if p < 1.0:
            draw = self.rng.random(len(can)).tolist()
            can = [n for n, u in zip(can, draw) if u < p]
        if not can:
            return
        u1 = self.rng.random((len(can), M)).tolist()
        first = [_masked_argmax(u, starts[n]) for n, u in zip(can, u1)]
        if not single:
            u2 = self.rng.random((len(can), M)).tolist()
            second = []
            for n, f, u in zip(can, first, u2):
                kc = kcs[n]
                want = k2 if kc[f] == k1 else k1
                ok = [False] * M
                for m in adj[f]:
                    ok[m] = kc[m] == want
                second.append(_masked_argmax(u, ok))
        self._touched = set()
        try:
            for j, n in enumerate(can):
                h = hubs[n]
                if self._touched and (h in self._touched or not self._touched.isdisjoint(rows[n])):
                    if K[h] != cp.hub:
                        continue
                    group = self._group(h, cp, offsets)  # the state near h changed: choose again
                    if group is None:
                        continue
                else:
                    drawn = [rows[n][first[j]]] if single else [rows[n][first[j]], rows[n][second[j]]]
                    group = self._to_slots(cp, drawn)
                self._apply(cp.index, cp.transform, [h] + group, site=h)
        finally:
            self._touched = None

    def _to_slots(self, cp: ContactPlan, drawn: list[int]) -> list[int]:
        """Partner cells in the order drawn, placed on the rule's slots by kind."""
        pool = list(drawn)
        slots = []
        K = self._k
        for k in cp.transform.slots[1:]:
            q = next(c for c in pool if K[c] == k)
            pool.remove(q)
            slots.append(q)
        return slots

    def _spontaneous(self, sp: SpontaneousPlan) -> None:
        cells = (self.kind == sp.kind).nonzero()[0]
        region = sp.rule.region
        if region is not None and cells.size:  # 'A -> B @ k in REGION': only bodies whose cell centre is inside
            r, c = np.divmod(cells, self.W)
            cells = cells[np.asarray(region.contains(c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r), dtype=bool)]
        if not cells.size:
            return
        fire = cells[self.rng.random(cells.size) < probability(self._rates[sp.index])]
        K = self._k
        for c in fire.tolist():
            if K[c] == sp.kind:
                self._apply(sp.index, sp.transform, [c], site=c)

    def _source(self, src) -> None:
        """``0 -> A @ k [in REGION]``: Poisson(k x cells of the region) firings a step, each making its
        bodies in random holes of the region (a cell is one unit of area); fewer if the holes run out."""
        r, c = self._rows, self._cols
        inside = np.asarray(src.region.contains(c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r), dtype=bool)
        n = int(self.rng.poisson(self._rates[src.index] * np.count_nonzero(inside)))
        if not n:
            return
        holes = np.flatnonzero(inside & (self.kind < 0))
        per = len(src.create)
        n = min(n, holes.size // max(per, 1))
        if not n:
            return
        cells = self.rng.choice(holes, size=n * per, replace=False)
        self.kind[cells] = np.tile(np.array(src.create, dtype=np.int64), n)
        self.events[src.index] += n
        self.invariants.account(float(self.mass[self.kind[cells]].sum()))
        self._bond_arrivals(np.sort(cells))

    # ---- motion ---------------------------------------------------------------------------
    def _kinds_of(self, cells: np.ndarray) -> np.ndarray:
        k = self.kind[cells]
        return np.where(k < 0, self._ntypes, k)

    def _holes_pull(self) -> None:
        """Phase 1, one numpy batch: each hole pulls a random orthogonal neighbour (or, through a
        permeable body that cannot move, the body behind it); contested bodies go to the first hole."""
        holes = (self.kind < 0).nonzero()[0]
        if not holes.size:
            return
        if holes.size <= self.small_batch:
            self._holes_pull_small(holes.tolist(), self._directions(holes.size))
            return
        d = self.rng.integers(0, 4, holes.size)
        if not hasattr(self, "_orth"):
            self._orth = np.stack([self.table(o) for o in ORTHOGONAL])
            self._orth2 = np.stack([self.table((2 * o[0], 2 * o[1])) for o in ORTHOGONAL])
        near = self._orth[d, holes]
        far = self._orth2[d, holes]
        inside = near >= 0
        safe = np.where(inside, near, 0)
        kn = np.where(inside, self._kinds_of(safe), self._ntypes)
        free_n = self.bmask[safe] == 0
        pull = inside & (kn < self._ntypes) & self._movable[kn] & free_n
        stuck = inside & (kn < self._ntypes) & ~pull
        far_in = stuck & (far >= 0)
        safe_f = np.where(far_in, far, 0)
        kf = np.where(far_in, self._kinds_of(safe_f), self._ntypes)
        through = far_in & (kf < self._ntypes) & self._passes[kn, kf] & self._movable[kf] & (self.bmask[safe_f] == 0)
        src = np.where(pull, near, np.where(through, far, -1))
        sel = src >= 0
        dst, src = holes[sel], src[sel]
        if not dst.size:
            return
        # The holes act in a random order (a uniform permutation each step): a body that several
        # holes pull goes to the first of them in that order, and the moved bodies bond in it. Row
        # order (the reference's) would send contested bodies up and left: a drift (issue 18).
        if dst.size > 1:
            order = self.rng.random(dst.size).argsort()  # a uniform permutation, cheaper than permutation()
            dst, src = dst[order], src[order]
            _, first = np.unique(src, return_index=True)
            first.sort()
            dst, src = dst[first], src[first]
        self.kind[dst] = self.kind[src]
        self.kind[src] = -1
        self._bond_arrivals(dst)

    def _directions(self, n: int) -> list[int]:
        """``n`` random directions (0 to 3): ``rng.integers(0, 4, n)``, drawn from the raw words when that
        is known to give the same numbers (a few values cost a quarter as much)."""
        b = self._buffer
        if b is not None and b[0] is self.rng:
            return _directions_raw(self.rng, b[1], n)
        return self.rng.integers(0, 4, n).tolist()

    def _holes_pull_small(self, holes: list[int], dirs: list[int]) -> None:
        """:meth:`_holes_pull` for a few holes, one by one in Python: the same moves for the same draws."""
        K, B = self._k, self._b
        orth, orth2 = self._orth_l, self._orth2_l
        movable, passes = self._movable_l, self._passes_l
        dst: list[int] = []
        src: list[int] = []
        for h, d in zip(holes, dirs):
            q = orth[d][h]
            if q < 0:
                continue
            kq = K[q]
            if kq < 0:
                continue
            if movable[kq] and not B[q]:
                dst.append(h)
                src.append(q)
                continue
            f = orth2[d][h]  # q stays: through it, if it passes the body behind it
            if f >= 0:
                kf = K[f]
                if kf >= 0 and passes[kq][kf] and movable[kf] and not B[f]:
                    dst.append(h)
                    src.append(f)
        if not dst:
            return
        if len(dst) > 1:  # the same random order as the batch, and the first hole wins a contested body
            order = self.rng.random(len(dst)).argsort().tolist()
            seen: set[int] = set()
            pairs = [(dst[o], src[o]) for o in order if not (src[o] in seen or seen.add(src[o]))]
        else:
            pairs = [(dst[0], src[0])]
        for h, q in pairs:
            K[h] = K[q]
            K[q] = -1
        self._bond_arrivals([h for h, _ in pairs])

    def _steppers_step(self) -> None:
        """Phase 2: free bodies of 'moves step' types each take one random orthogonal step, one by one
        in a random order (a uniform permutation each step; the reference's row order lets a body
        step into the holes that bodies before it in the order have just left, which favours steps
        up and left: a drift, issue 18). A body steps at most once a phase."""
        if not self._has_steppers:
            return
        # kind -1 (a hole) reads the last entry of _stepper, which is False
        cand = (self._stepper[self.kind] & (self.bmask == 0)).nonzero()[0]
        if not cand.size:
            return
        if cand.size > 1:
            cand = cand[self.rng.random(cand.size).argsort()]
        dirs = self._directions(cand.size) if cand.size <= self.small_batch else self.rng.integers(0, 4, cand.size).tolist()
        k, B = self._k, self._b
        orth, displaces, movable = self._orth_l, self._displaces_l, self._movable_l
        moved: list[int] = []
        arrived: set[int] = set()  # cells a body has stepped into this phase: it does not step again
        for i, d in zip(cand.tolist(), dirs):
            ki = k[i]
            if ki < 0 or B[i] or i in arrived:
                continue
            t = orth[d][i]
            if t < 0:
                continue
            kt = k[t]
            if kt < 0:
                k[t], k[i] = ki, -1
            elif displaces[ki][kt] and not B[t] and movable[kt]:
                to = self._displace_target(t, kt)
                if to is None:  # no room: the two swap places
                    k[t], k[i] = ki, kt
                else:
                    k[to], k[t], k[i] = kt, ki, -1
            else:
                continue
            moved.append(t)
            arrived.add(t)
        self._bond_arrivals([m for m in moved if not B[m]])

    def _displace_target(self, t: int, kt: int) -> int | None:
        """Where a body pushed out of cell ``t`` goes: a hole among its 8 neighbours, else the hole
        behind a neighbouring body that cannot move and lets it through (``passes``)."""
        K, B = self._k, self._b
        holes = [q for q in self._around_table(MOORE)[t] if K[q] < 0]
        if not holes:
            for d in range(4):
                u = self._orth_l[d][t]
                if u < 0:
                    continue
                ku = K[u]
                if ku < 0 or (self._movable_l[ku] and not B[u]) or not self._passes_l[ku][kt]:
                    continue
                beyond = self._orth2_l[d][t]
                if beyond >= 0 and K[beyond] < 0:
                    holes.append(beyond)
        if not holes:
            return None
        return holes[int(self.rng.integers(len(holes)))]

    # ---- the Engine interface -------------------------------------------------------------
    def step(self) -> None:
        """One step: holes pull, steppers step, contact rules, spontaneous rules."""
        self._holes_pull()
        self._steppers_step()
        for cp in self.plan.contact:
            self._contact(cp)
        for sp in self.plan.spontaneous:
            self._spontaneous(sp)
        for src in self._sources:
            self._source(src)
        self.steps += 1
        self.t = float(self.steps)

    def fire(self, rule: str, cells: list[int]) -> bool:
        """Fire a rule now on given reactant cells (hub first, then partners in rule order), as a step
        would; for hand-built states and perturbations. False if its new bodies find no hole."""
        for i, r in enumerate(self.model.rules):
            if rule in (r.name, r.display_name):
                plans = [p for p in (*self.plan.contact, *self.plan.spontaneous) if p.index == i]
                if not plans:
                    raise ValueError(f"{r.label} is a bonding rule: bonds form when bodies arrive")
                tr = plans[0].transform
                if len(cells) != len(tr.slots) or any(int(self.kind[c]) != k for c, k in zip(cells, tr.slots)):
                    raise ValueError(f"{r.label} needs cells holding {[self.model.types[k].name for k in tr.slots]}")
                return self._apply(i, tr, list(cells), site=cells[0])
        raise ValueError(f"no rule named '{rule}'")

    def set_cells(self, picture: str, legend: dict[str, str] | None = None) -> None:
        """Replace the whole grid by a picture: one text row per grid row (top first), one
        character per cell, '.' a hole, else a type name (or ``legend[char]``). No bonds.

        >>> from lqa import load_text
        >>> sim = LatticeEngine(load_text("world lattice { size 3 x 2 }\\ntype S\\ntype K\\n"))
        >>> sim.set_cells("S.K\\n.SS")
        >>> sim.counts()
        {'S': 3, 'K': 1, 'bonds': 0}
        """
        rows = [line.strip() for line in picture.strip().splitlines()]
        if len(rows) != self.H or any(len(r) != self.W for r in rows):
            raise ValueError(f"the picture must be {self.H} rows of {self.W} cells")
        names = {t.name: i for i, t in enumerate(self.model.types)}
        legend = legend or {}
        flat = "".join(rows)
        self.kind[:] = [-1 if ch == "." else names[legend.get(ch, ch)] for ch in flat]
        self.bmask[:] = 0
        inv = self.invariants  # a hand-set state is a new start: its books begin again
        inv.mass_start, inv.mass_in, inv.mass_out, inv.mass_added, inv.mass_removed = self.total_mass(), 0, 0, 0, 0

    def bond(self, a: int, b: int) -> None:
        """Bond two neighbouring cells directly (hand-built states; no guards)."""
        self._bond(a, b)

    def cell(self, row: int, col: int) -> int:
        """Flat index of (row, column), rows counted from the top as the reference does."""
        return row * self.W + col

    def _census(self) -> list[int]:
        """Holes, then the number of bodies of each type; kept until a cell changes kind (a sample asks
        for it three times: counts, the invariants and the mass)."""
        key = self.kind.tobytes()
        got = self._census_seen
        if got is None or got[0] != key:
            got = self._census_seen = (key, np.bincount(self.kind + 1, minlength=self._ntypes + 1).tolist())
        return got[1]

    def holes(self) -> int:
        return self._census()[0]

    def counts(self) -> dict[str, int]:
        n = self._census()
        out = {t.name: n[i + 1] for i, t in enumerate(self.model.types)}
        out["bonds"] = int(POPCOUNT[self.bmask].sum()) // 2
        return out

    def frame(self) -> Frame:
        occ = np.flatnonzero(self.kind >= 0)
        r, c = np.divmod(occ, self.W)
        pos = np.column_stack((c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r)).astype(float)
        index = np.full(self.N, -1, dtype=np.int64)
        index[occ] = np.arange(occ.size)
        pairs = []
        for j in HALF:
            a = np.flatnonzero(self.bmask & np.uint8(1 << j))
            if a.size:
                pairs.append(np.column_stack((index[a], index[self.table(MOORE[j])[a]])))
        bonds = np.vstack(pairs) if pairs else np.zeros((0, 2), dtype=np.int64)
        return Frame(t=self.t, positions=pos.reshape(-1, 2), angles=np.zeros(occ.size),
                     kinds=self.kind[occ].copy(), bonds=bonds.astype(np.int64))

    def total_mass(self) -> float:
        return float(np.dot(self._census()[1:], self.mass[:-1]))

    def observe(self, names=None) -> dict[str, float]:
        """Rings and enclosed catalysts (those of ``names``), and the lattice's invariant checks."""
        want = self.observables if names is None else frozenset(names)
        out: dict[str, float] = {}
        if want & {"rings", "enclosed"}:
            rings, enclosed = self._rings_enclosed()
            out.update({k: v for k, v in (("rings", rings), ("enclosed", enclosed)) if k in want})
        self._check_invariants()
        return out

    def _check_invariants(self) -> None:
        inv = self.invariants
        drift = abs(self.total_mass() - inv.expected_mass())
        inv.mass_drift_max = max(inv.mass_drift_max, drift)
        holes = self.holes()
        inv.holes_end = holes
        counts = self.counts()
        self._holes_equal = [n for n in self._holes_equal if counts[n] == holes]
        inv.holes_equal = list(self._holes_equal)
        # The mass itself is checked by the run loop against the shared books, as for every engine.
        if not self._bonds_consistent() and inv.first_failure is None:
            inv.first_failure, inv.first_failure_t = "bonds", self.t

    def _rings_enclosed(self) -> tuple[int, int]:
        """``lqa.chem.observe.rings_and_enclosed`` of :meth:`frame`, without the frame, and worked out
        again only where something changed.

        Bonded bodies never move, so the cycle basis changes only where a bond does: it is kept per bond
        cluster (:meth:`_ring_basis`). A catalyst is inside a ring only if it lies in the ring's bounding
        box (the ray casting of :func:`points_in_polygon` counts no crossing, or an even number, for a
        point outside it), so only those pairs are tested; the answer is kept until a bond or a
        catalyst moves. tests/test_lattice_speedpath.py checks it against the frame every step.
        """
        key = self._b.tobytes()
        cats = self._catalyst_cell[self.kind].nonzero()[0]
        ckey = cats.tobytes()
        seen = self._rings_seen
        if seen is not None and seen[0] == key and seen[1] == ckey:
            return seen[2]
        rings = self._ring_basis()
        if not rings:
            result = (0, 0)
        elif not cats.size:
            result = (len(rings), 0)
        else:
            r, c = np.divmod(cats, self.W)
            px, py = c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r
            box = np.array([ring[1] for ring in rings])  # (rings, 4): xmin, xmax, ymin, ymax
            near = ((px[:, None] >= box[None, :, 0]) & (px[:, None] <= box[None, :, 1])
                    & (py[:, None] >= box[None, :, 2]) & (py[:, None] <= box[None, :, 3]))
            inside = np.zeros(cats.size, dtype=bool)
            points = np.column_stack((px, py))
            for j in np.flatnonzero(near.any(axis=0)).tolist():
                todo = np.flatnonzero(near[:, j] & ~inside)
                if not todo.size:
                    continue
                cells, _, poly, members = rings[j]
                hit = points_in_polygon(points[todo], poly)
                for t, h in zip(todo.tolist(), hit.tolist()):
                    if h and int(cats[t]) not in members:  # a catalyst that is a corner of the ring is not in it
                        inside[t] = True
            result = (len(rings), int(np.count_nonzero(inside)))
        self._rings_seen = (key, ckey, result)
        return result

    def _ring_basis(self) -> list[tuple]:
        """The cycle basis of the frame's bond graph (:func:`ring_cycles`), one entry per ring: its cells
        in bond order, its bounding box, its polygon and its cells as a set.

        The graph's edges are the frame's: a bond listed from the end that sees the other in a
        direction of ``HALF``. ``ring_cycles`` builds its basis cluster by cluster (a breadth-first
        tree from each cluster's lowest node, the non-tree bonds in sorted order), so each cluster's
        rings depend on that cluster alone, and the frame's row-order numbering is the cells' order:
        after a change only the clusters that hold a changed cell or touch one are worked out again.
        """
        B, moore = self._b, self._moore_l
        key = B.tobytes()
        st = self._basis
        if st is not None and st[0] == key:
            return st[3]
        if st is None:
            comp_of, comps = {}, {}
            seeds = set(self.bmask.nonzero()[0].tolist())
        else:
            _, comp_of, comps, _ = st
            changed = (np.frombuffer(st[0], dtype=np.uint8) != self.bmask).nonzero()[0].tolist()
            seeds = set()
            for c in changed:  # a bond that changed joins c to one of its 8 neighbours
                for x in [c] + [m[c] for m in moore]:
                    if x < 0:
                        continue
                    seeds.add(x)
                    cid = comp_of.get(x)
                    if cid is not None:
                        cells = comps.pop(cid)[0]
                        seeds.update(cells)
                        for y in cells:
                            del comp_of[y]

        def linked(x: int) -> list[int]:  # the frame's edges at x, from either end
            out = []
            bx = B[x]
            for j in HALF:
                if bx >> j & 1 and moore[j][x] >= 0:
                    out.append(moore[j][x])
                y = moore[OPPOSITE[j]][x]
                if y >= 0 and B[y] >> j & 1:
                    out.append(y)
            return out

        next_id = max(comps, default=-1) + 1
        for s in sorted(seeds):
            if s in comp_of or not linked(s):
                continue
            cells, todo = [s], [s]
            comp_of[s] = next_id
            while todo:
                x = todo.pop()
                for y in linked(x):
                    if y not in comp_of:
                        comp_of[y] = next_id
                        cells.append(y)
                        todo.append(y)
            edges = [(x, moore[j][x]) for x in cells for j in BITS[B[x]] if j in HALF_SET and moore[j][x] >= 0]
            rings = []
            if len(edges) >= len(cells):  # a tree (edges = cells - 1) has no ring
                for cyc in ring_cycles(np.array(edges, dtype=np.int64)):
                    r, c = np.divmod(np.array(cyc), self.W)
                    poly = np.column_stack((c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r)).astype(float)
                    box = (poly[:, 0].min(), poly[:, 0].max(), poly[:, 1].min(), poly[:, 1].max())
                    rings.append((cyc, box, poly, set(cyc)))
            comps[next_id] = (cells, rings)
            next_id += 1
        every = [ring for _, rings in comps.values() for ring in rings]
        self._basis = (key, comp_of, comps, every)
        return every

    def _bonds_consistent(self) -> bool:
        """Every bond is held at both ends, joins two bodies of a bonding type, and no valence is exceeded."""
        bonded = self.bmask.nonzero()[0]
        if bonded.size <= self.small_batch:  # the same tests, one bonded cell at a time
            K, B, moore, valence = self._k, self._b, self._moore_l, self._valence_l
            for a in bonded.tolist():
                ka, m = K[a], B[a]
                if ka < 0 or POP[m] > valence[ka]:
                    return False
                for j in BITS[m]:
                    b = moore[j][a]
                    if b < 0 or not B[b] >> OPPOSITE[j] & 1 or K[b] != ka:
                        return False
            return True
        for j in range(8):
            a = np.flatnonzero(self.bmask & np.uint8(1 << j))
            if not a.size:
                continue
            b = self.table(MOORE[j])[a]
            if (b < 0).any() or not (self.bmask[b] & np.uint8(1 << OPPOSITE[j])).all():
                return False
            if (self.kind[a] != self.kind[b]).any() or (self.kind[a] < 0).any():
                return False
        bonded = np.flatnonzero(self.bmask)
        return bool((POPCOUNT[self.bmask[bonded]] <= self._valence[self.kind[bonded]]).all())

    def meta(self) -> dict:
        return {"grid": [self.W, self.H], "update_order": UPDATE_ORDER}

    # ---- perturbations --------------------------------------------------------------------
    def add_bodies(self, type_name: str, count: int, within: float | None = None,
                   center: tuple[float, float] = (0.0, 0.0)) -> float:
        """Put up to ``count`` new bodies into random holes (within ``within`` of ``center``), as many as
        there are holes; bonds form on arrival. Returns the mass added."""
        k = self.model.type_index(type_name)
        holes = np.flatnonzero(self.kind < 0)
        if within is not None:
            r, c = np.divmod(holes, self.W)
            x, y = c - self.W / 2 + 0.5, self.H / 2 - 0.5 - r
            holes = holes[(x - center[0]) ** 2 + (y - center[1]) ** 2 <= within ** 2]
        count = min(int(count), holes.size)
        cells = np.sort(self.rng.choice(holes, size=count, replace=False)) if count else holes[:0]
        self.kind[cells] = k
        self._bond_arrivals(cells)
        return float(count * self.mass[k])  # the caller (lqa.runtime.events) enters it in the books

    def remove_bodies(self, type_name: str, count: int, nearest: str | None = None) -> float:
        """Empty the cells of ``count`` bodies of a type (at random, or those nearest a type's bodies)."""
        k = self.model.type_index(type_name)
        cells = np.flatnonzero(self.kind == k)
        count = min(count, cells.size)
        if nearest is not None:
            targets = np.flatnonzero(self.kind == self.model.type_index(nearest))
            if targets.size and cells.size:
                rc = np.column_stack(np.divmod(cells, self.W)).astype(float)
                tc = np.column_stack(np.divmod(targets, self.W)).astype(float)
                d = np.min(((rc[:, None, :] - tc[None, :, :]) ** 2).sum(axis=2), axis=1)
                chosen = cells[np.argsort(d, kind="stable")[:count]]
            else:
                chosen = cells[:0]
        else:
            chosen = self.rng.choice(cells, size=count, replace=False) if count else cells[:0]
        for c in chosen.tolist():
            self._unbond_all(c)
            self.kind[c] = -1
        return float(len(chosen) * self.mass[k])  # the caller (lqa.runtime.events) enters it in the books

    def set_value(self, name: str, value: float) -> None:
        """``RULE.rate`` (per step rate k, p = 1 - exp(-k)) or ``TYPE.mass`` from now on."""
        target, _, key = name.rpartition(".")
        if key == "rate":
            for i, r in enumerate(self.model.rules):
                if r.name == target or r.display_name == target:
                    if value <= 0:
                        raise ValueError(f"a rate must be positive, not {value:g}")
                    self.plan = self.plan.with_rates({i: float(value)})  # the Program, as every engine
                    self._rates = self.plan.rates()
                    self._sources = tuple(getattr(self.plan, "sources", ()))
                    return
            raise ValueError(f"no rule named '{target}'")
        if key == "mass":
            k = self.model.type_index(target)
            self.mass[k] = float(value)  # the caller (lqa.runtime.events) enters the change in the books
            return
        raise ValueError(f"'{name}' cannot be changed on a lattice: the values are RULE.rate and TYPE.mass")


def _masked_argmax(values: list[float], mask: list[bool]) -> int:
    """``np.argmax(np.where(mask, values, -1.0))`` for plain lists (the first largest; values in [0, 1))."""
    best, top = 0, -1.0
    for j, (v, ok) in enumerate(zip(values, mask)):
        if ok and v > top:
            best, top = j, v
    return best


# ---- lqa check of the lattice's own forms ---------------------------------------------------
MOTIONS = ("holes", "step", "fixed")
NEIGHBOURHOODS = ("moore", "vonneumann", "anywhere")


def check_neighbourhood(n, allow_anywhere: bool = False, max_radius: int | None = None) -> list[LqaError]:
    """A neighbourhood names a known kind with a radius of at least 1."""
    kinds = NEIGHBOURHOODS if allow_anywhere else NEIGHBOURHOODS[:2]
    if n.kind not in kinds:
        return [LqaError(f"unknown neighbourhood '{n.kind}'; the neighbourhoods are {', '.join(kinds)}",
                         n.span, did_you_mean(n.kind, kinds))]
    if n.kind != "anywhere" and n.radius < 1:
        return [LqaError("a neighbourhood's radius must be at least 1", n.span)]
    if n.kind == "anywhere" and n.radius != 1:
        return [LqaError("'anywhere' takes no radius", n.span)]
    if max_radius is not None and n.radius > max_radius:
        return [LqaError(f"bonds join neighbouring cells: the neighbourhood must have radius {max_radius}, "
                         f"not {n.radius}", n.span)]
    return []


def max_matching(pairs: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The first largest set of pairs sharing no member, in the order the pairs are listed.

    The reference's rebonding wants this; its own test accepted overlapping
    pairs (a bug: it could give a body a bond too many and crash).

    >>> max_matching([(1, 2), (2, 3), (3, 4)])
    [(1, 2), (3, 4)]
    """
    best: list[tuple[int, int]] = []

    def go(i: int, used: frozenset, chosen: list) -> None:
        nonlocal best
        if len(chosen) + len(pairs) - i <= len(best):
            return
        if i == len(pairs):
            best = list(chosen)
            return
        a, b = pairs[i]
        if a not in used and b not in used:
            chosen.append((a, b))
            go(i + 1, used | {a, b}, chosen)
            chosen.pop()
        go(i + 1, used, chosen)

    go(0, frozenset(), [])
    return best


# ---- placing the initial bodies --------------------------------------------------------------
class LatticePlacementError(LqaError):
    """A placement that does not fit on the grid."""


def cell_of(model: Model, x: float, y: float) -> int:
    """The flat index (row-major, row 0 at the top) of the cell holding the world point (x, y).

    >>> from lqa import load_text
    >>> m = load_text("world lattice { size 10 x 10 }\\ntype K\\n")
    >>> divmod(cell_of(m, -0.5, 0.5), 10)   # the reference's (x=4, y=4), rows counted downwards
    (4, 4)
    """
    W, H = int(model.world.size[0]), int(model.world.size[1])
    c = min(max(int(math.floor(x + W / 2)), 0), W - 1)
    r = min(max(int(math.floor(H / 2 - y)), 0), H - 1)
    return r * W + c


def place_cells(model: Model, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(cell, type index) of every initial body: fixed points first, then random free cells."""
    W, H = int(model.world.size[0]), int(model.world.size[1])
    taken = np.zeros(W * H, dtype=bool)
    rows, cols = np.divmod(np.arange(W * H), W)
    xs, ys = cols - W / 2 + 0.5, H / 2 - 0.5 - rows
    out: list[tuple[int, int]] = []
    for p in sorted(model.placements, key=lambda p: p.at is None):
        k = model.type_index(p.type)
        if p.count <= 0:
            continue
        if p.at is not None:
            d = (xs - p.at[0]) ** 2 + (ys - p.at[1]) ** 2
            d[taken] = np.inf
            first = cell_of(model, *p.at)
            order = [first] if not taken[first] else []
            order += [int(c) for c in np.argsort(d, kind="stable") if int(c) != first][: p.count]
            cells = [c for c in order if not taken[c]][: p.count]
        else:
            free = ~taken
            region = getattr(p, "region", None)
            if region is not None:
                free &= np.asarray(region.contains(xs, ys), dtype=bool)
            elif p.within is not None:
                free &= (xs - p.center[0]) ** 2 + (ys - p.center[1]) ** 2 <= p.within ** 2
            pool = np.flatnonzero(free)
            cells = np.sort(rng.choice(pool, size=min(p.count, pool.size), replace=False)).tolist()
        if len(cells) < p.count:
            room = int(np.count_nonzero(~taken))
            raise LatticePlacementError(f"cannot place {p.count} {p.type} here: {len(cells)} free cells "
                                        f"({room} in the whole {W} x {H} grid)", p.span)
        taken[cells] = True
        out += [(c, k) for c in cells]
    return out


# ---- checks that only a lattice needs ----------------------------------------------------------
def _check_rebond_guards(guards) -> list[LqaError]:
    """``rebond ... where ring >= N, angle >= D``: the guards of a bond, nothing else."""
    from lqa.lang.suggest import did_you_mean as _did_you_mean
    from lqa.lang.limits import LIMITS

    errs: list[LqaError] = []
    for g in guards:
        if g.name not in ("ring", "angle") or g.of is not None:
            errs.append(LqaError(f"'rebond' takes the guards of a bond, 'ring' and 'angle', not '{g.subject}'",
                                 g.span, _did_you_mean(g.name, ("ring", "angle")) or "e.g. 'rebond moore where ring >= 4'"))
        elif LIMITS[g.name].problem(g.value) is not None:
            errs.append(LqaError(f"the {g.name} guard's value {LIMITS[g.name].problem(g.value)}", g.span))
        elif g.name == "ring" and g.op not in (">=", ">"):
            errs.append(LqaError("a ring guard reads 'ring >= N' (or 'ring > N') with a whole number N", g.span))
        elif g.name == "angle" and g.op != ">=":
            errs.append(LqaError("an angle guard reads 'angle >= DEGREES' with 0 <= DEGREES <= 180", g.span))
    return errs


def check_lattice(model: Model) -> list[LqaError]:
    """The lattice's own checks (its keys, rule kinds and options are declared on :class:`LatticeEngine`)."""
    from lqa.lang.suggest import did_you_mean as _did_you_mean
    from lqa.lang.suggest import unknown_type as _unknown_type

    errs: list[LqaError] = []
    w = model.world
    sw, sh = w.size
    if sw != int(sw) or sh != int(sh) or sw < 1 or sh < 1:
        errs.append(LqaError(f"a lattice's size is whole numbers of cells, at least 1 x 1, not {sw:g} x {sh:g}",
                             w.spans.get("size") or w.spans.get("kind")))
    elif sw * sh > MAX_GRID_CELLS:  # refused before placement allocates a cell array of W x H
        errs.append(LqaError(f"a lattice holds at most {MAX_GRID_CELLS} cells, not {sw:g} x {sh:g} = {sw * sh:g}",
                             w.spans.get("size") or w.spans.get("kind"), "make the grid smaller"))
    if w.boundary != "walls":
        errs.append(LqaError(f"a lattice has walls ('boundary walls'), not '{w.boundary}'", w.spans.get("boundary")))
    names = {t.name for t in model.types}
    for t in model.types:
        if t.moves not in MOTIONS:
            errs.append(LqaError(f"unknown motion '{t.moves}'; a type moves {', '.join(MOTIONS)}", t.spans.get("moves"),
                                 _did_you_mean(t.moves, MOTIONS)))
        if t.displaces and t.moves != "step":
            errs.append(LqaError(f"type {t.name} displaces bodies only when it steps: add 'moves step'",
                                 t.spans.get("displaces")))
        for name, span in zip(t.displaces, t.spans.get("displaces_names", ())):
            if name not in names:
                errs.append(_unknown_type(model, name, span))
    bonding = {r.products[0].type for r in model.rules if r.is_bonding}
    for r in model.rules:
        if r.near is not None:
            errs += check_neighbourhood(r.near, max_radius=1 if r.is_bonding else None)
            if 1 <= r.near.radius <= LIMITS["radius"].hi and sw * sh * len(r.near.offsets()) > MAX_NEIGHBOUR_TABLE:
                errs.append(LqaError(f"'in {r.near}' on a {sw:g} x {sh:g} grid needs a table of "
                                     f"{sw * sh * len(r.near.offsets()):g} neighbours; at most {MAX_NEIGHBOUR_TABLE}",
                                     r.near.span, "make the grid or the neighbourhood smaller"))
            if r.is_spontaneous:
                errs.append(LqaError("'in' says where a rule finds its partners; a spontaneous rule has none",
                                     r.option_spans.get("near")))
        for n in r.put:
            errs += check_neighbourhood(n, allow_anywhere=True)
        if r.put and r.is_bonding:
            errs.append(LqaError("'put in' places new bodies; a bonding rule makes none", r.option_spans.get("put")))
        elif r.put:
            made = sum(t.count for t in r.products) - r.n_reactant_bodies
            if made <= 0:
                errs.append(LqaError(f"'put in' places new bodies, but {r.label} makes no more bodies than it uses",
                                     r.option_spans.get("put")))
        if r.rebond is not None:
            errs += check_neighbourhood(r.rebond)
            if r.rebond_pairs is not None:
                errs += check_neighbourhood(r.rebond_pairs, max_radius=1)
            if r.is_bonding or not any(t.type in bonding for t in r.reactants):
                errs.append(LqaError("'rebond' joins the chain ends a rule leaves behind; this rule removes no "
                                     "body that bonds", r.option_spans.get("rebond"),
                                     "put it on the rule that breaks bonds, e.g. 'L -> 2S @ 0.01 rebond moore'"))
            errs += _check_rebond_guards(r.rebond_guards)
    return errs
