"""``world spheres``: discs (2D) or spheres (3D) that diffuse, repel softly and react, in compiled code.

Bodies are centres with their type's radius; a step (``dt``) is one call of the compiled
:func:`lqa.engines.spheres_kernels.advance`, which runs its sub-steps for all bodies (motion,
soft repulsion, walls or periodic sides, noise) and returns the contacts that rules watch,
as pairs that began and ended since the last step. Only those reach Python: the rule layer
is :class:`~lqa.engines.contact.ContactChemistry`, the same matching and scheduling as the
liquid engine's (rates per contact per second, memoryless waiting times, spontaneous rules,
sources, events), so the same rule text means the same chemistry. docs/spheres.md gives the
physics and its equations.

>>> from lqa import load_text
>>> m = load_text("world spheres { size 10 x 10; boundary periodic; seed 2 }\\n"
...               "type A { shape circle 0.5; diffusion 0.05 }\\ntype B { shape circle 0.5; diffusion 0.05 }\\n"
...               "place 40 A random\\nA -> B @ 1\\n")
>>> sim = SpheresEngine(m)
>>> sim.run_until(1.0)
>>> sim.counts()["A"] + sim.counts()["B"], sim.frame().positions.shape
(40, (40, 2))
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lqa.chem import bonds as bondgraph
from lqa.chem.compile import Program, Transform, compile_rules
from lqa.engines.base import Engine, Invariants, RunawayLimit
from lqa.engines.contact import ContactChemistry
from lqa.chem.rulekinds import kind_of
from lqa.lang.limits import MAX_BODIES
from lqa.lang.model import Model, ParticleType, Region, diffusion_table
from lqa.lang.source import LqaError
from lqa.lang.suggest import did_you_mean
from lqa.runtime.frame import Frame

BOUNDARIES = ("walls", "periodic")
DYNAMICS = ("brownian", "langevin")
STEP_FRACTION = 0.1  # the rms move of a body per sub-step, at most this many of the smallest radius
RELAX = 0.25  # the repulsion and bonds remove at most this fraction of a deviation per sub-step (and body)
LANGEVIN_OMEGA_DT = 0.3  # Langevin: the repulsion's frequency times the sub-step, at most this
TETHER_RELAX = 0.05  # Brownian: μ F h of a tether at most this (its stationary variance then within 2.6 % of kT/F)
STIFF_KT = 200.0  # the chosen repulsion: K σ² / kT for every pair of kinds (overlaps of ~0.07 σ)
WEIGHT_STIFF = 20.0  # under gravity the chosen K is at least this n m g / σ: a column of n sinks σ/20 at its foot
MAX_SUBSTEPS = 4096
RESORT_EVERY = 50  # steps between reorderings of the body arrays by cell (from RESORT_FROM bodies)
RESORT_FROM = 2000
PARALLEL_FROM = 4 * 2048  # bodies from which --threads N runs the kernels on N threads (four chunks of work)
RSA_TRIES = 1000  # 3D placement: uniform draws per body before it counts as not fitting
RSA_LIMIT = 0.25  # 3D placement: the volume fraction random addition reaches readily (jamming is 0.38)
RSA_LIMIT_2D = 0.4  # 2D: the area fraction compiled random addition takes (jamming is 0.547); denser: the liquid's


class Body:
    """What the rule layer knows of a body (lqa.engines.contact.Particle) and its row in the arrays."""

    __slots__ = ("uid", "kind", "alive", "version", "touching", "bonds", "row")

    def __init__(self, uid: int, kind: int, row: int):
        self.uid, self.kind, self.row = uid, kind, row
        self.alive, self.version = True, 0
        # a dict, not a set: the rule layer picks partners in its order, and a set of objects iterates in
        # the order of their addresses, which differ from process to process (runs were not reproducible)
        self.touching: dict[Body, None] = {}
        self.bonds: dict = {}  # partner -> (rest length, stiffness): harmonic springs (2D)

    def __repr__(self) -> str:
        return f"Body({self.uid}, kind={self.kind})"


def _liquid_header() -> str:
    return "world { ... }"


def per_kind(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each kind's D, mass and mobility μ = 1/(m γ) (a model without types: one of D 0 and mass 1).

    >>> from lqa import load_text
    >>> D, mass, mu = per_kind(load_text("world spheres { damping 0.5 }\\ntype A { mass 2; diffusion 0.05 }\\n"))
    >>> float(D[0]), float(mass[0]), round(float(mu[0]), 4)
    (0.05, 2.0, 0.7213)
    """
    w = model.world
    D = np.array([t.diffusion_coefficient(w) for t in model.types] or [0.0], dtype=float)
    mass = np.array([t.mass for t in model.types] or [1.0], dtype=float)
    return D, mass, 1.0 / (mass * float(w.gamma))


def substeps(model: Model, dt: float) -> tuple[int, np.ndarray]:
    """The sub-steps a step of ``dt`` needs and the repulsion's stiffness per pair of kinds
    (docs/spheres.md, "Soft repulsion" and "Sub-steps").

    Brownian: 2 D_max h ≤ (0.1 r_min)², and every repelling pair's relative coordinate relaxes at
    most half a deviation per sub-step, K_ij (μ_i + μ_j) h ≤ 2 RELAX (and every bond spring likewise).
    Langevin: √(kT/m) h ≤ 0.1 r_min and √(K_ij (1/m_i + 1/m_j)) h ≤ 0.3. The stiffnesses are
    :func:`pair_stiffness`. Gravity and tethers add their own rules (:func:`field_substeps`).

    >>> from lqa import load_text
    >>> n, K = substeps(load_text("world spheres { }\\ntype A { diffusion 0.05 }\\n"), 1 / 60)
    >>> n, K.shape
    (1, (1, 1))
    """
    w = model.world
    gamma = float(w.gamma)
    types = model.types
    D, mass, mobility = per_kind(model)
    kT = mass * gamma * D
    r_min = float(min((t.shape.size for t in types), default=0.5))
    stiffness = pair_stiffness(model)
    # the pairs the sub-steps keep stable: those that repel, and every kind with itself (against an obstacle)
    pairs = np.ones(stiffness.shape, dtype=bool)
    for a, b in unrepelled_kinds(model):
        if a != b:
            pairs[a, b] = pairs[b, a] = False
    nsub = max(1, int(w.substeps))
    if w.dynamics == "langevin":
        speed = float(np.sqrt(kT / mass).max())  # thermal speed per axis
        if speed > 0:
            nsub = max(nsub, math.ceil(speed * dt / (STEP_FRACTION * r_min)))
        omega2 = stiffness * np.add.outer(1 / mass, 1 / mass)  # the pair's K over its reduced mass
        nsub = max(nsub, math.ceil(math.sqrt(float(omega2[pairs].max())) * dt / LANGEVIN_OMEGA_DT))
    else:
        d_max = float(D.max())
        if d_max > 0:
            nsub = max(nsub, math.ceil(2 * d_max * dt / (STEP_FRACTION * r_min) ** 2))
        # The stiffness is physics (K σ²/kT), not numerics: a K that followed the sub-step would change how
        # long bodies overlap, so how long they are in contact, with dt. The sub-steps follow K instead.
        relax = stiffness * np.add.outer(mobility, mobility) / 2  # (the pair's relaxation rate) / 2
        nsub = max(nsub, math.ceil(float(relax[pairs].max()) * dt / RELAX))
    from lqa.engines.spheres_bonds import angle_substeps

    nsub = max(nsub, angle_substeps(model, dt, mobility, w.dynamics == "langevin", LANGEVIN_OMEGA_DT))
    nsub = max(nsub, field_substeps(model, dt, gamma, mobility, mass, r_min))
    for k, t in enumerate(types):  # bonds: a spring of two bodies of this type must be stable too
        if t.valence > 0 and t.bond.kind == "spring":
            spring = t.mass / 2 * (2 * math.pi * t.bond.frequency) ** 2  # the pair's reduced mass
            if w.dynamics == "langevin":
                nsub = max(nsub, math.ceil(math.sqrt(2 * spring / (t.mass / 2)) * dt / LANGEVIN_OMEGA_DT))
            else:
                nsub = max(nsub, math.ceil(2 * mobility[k] * spring * dt / (2 * RELAX)))
    return nsub, stiffness


def unrepelled_kinds(model: Model) -> list[tuple[int, int]]:
    """The kinds (a, b) of each pair that does not repel (:meth:`SpheresEngine._unrepelled`; one kind twice
    for '2A')."""
    index = model.type_index
    return [(index(min(pair)), index(max(pair))) for pair in SpheresEngine._unrepelled(model)]


def repulsion_by_pair(model: Model, stiffness: np.ndarray) -> dict[str, float]:
    """The stiffness of each pair of kinds, keyed "A+B" (run.json's ``repulsion``, ``lqa check --explain``).

    >>> from lqa import load_text
    >>> m = load_text("world spheres { }\\ntype A { diffusion 0.05 }\\n")
    >>> repulsion_by_pair(m, pair_stiffness(m))
    {'A+A': 6.931471805599452}
    """
    names = [t.name for t in model.types]
    return {f"{a}+{b}": float(stiffness[i, j]) for i, a in enumerate(names) for j, b in enumerate(names) if j >= i}


def field_substeps(model: Model, dt: float, gamma: float, mobility: np.ndarray, mass: np.ndarray, r_min: float) -> int:
    """Sub-steps that gravity and tethers need (docs/spheres.md, "Fields and constraints").

    Gravity: the terminal drift per sub-step, |g|/γ · h, at most 0.1 r_min (both dynamics; in Langevin
    a body gains at most g h of speed a sub-step and moves at most g/γ h once at its terminal speed).
    A tether F: Brownian μ F h ≤ TETHER_RELAX (Euler–Maruyama's stationary variance of the tethered
    coordinate is kT/F / (1 − μFh/2), 2.6 % high at the bound); Langevin √(F/m) h ≤ 0.3.

    >>> from lqa import load_text
    >>> m = load_text("world spheres { damping 0.5 }\\ntype A { diffusion 0.05; tether 10 }\\n")
    >>> field_substeps(m, 1 / 60, math.log(2), np.array([1 / math.log(2)]), np.array([1.0]), 0.5)
    5
    """
    w = model.world
    nsub = 1
    g = math.sqrt(sum(x * x for x in w.gravity))
    if g > 0 and gamma > 0:
        nsub = max(nsub, math.ceil(g / gamma * dt / (STEP_FRACTION * r_min)))
    for k, t in enumerate(model.types):
        if t.tether > 0:
            if w.dynamics == "langevin":
                nsub = max(nsub, math.ceil(math.sqrt(t.tether / float(mass[k])) * dt / LANGEVIN_OMEGA_DT))
            else:
                nsub = max(nsub, math.ceil(float(mobility[k]) * t.tether * dt / TETHER_RELAX))
    return nsub


def pair_stiffness(model: Model) -> np.ndarray:
    """The repulsion's stiffness K_ij for each pair of kinds: the world's ``repulsion K`` for every pair,
    or the chosen one, K_ij = 200 kT_ij/σ_ij² (thermal overlaps near 0.07 σ_ij for every pair).

    σ_ij = r_i + r_j, and kT_ij = (D_i + D_j)/(μ_i + μ_j) is the temperature of the pair's relative
    coordinate (it diffuses with D_i + D_j and drifts by (μ_i + μ_j) F), kT_i for two bodies of one
    kind. A pair of bodies with no motion of their own (D = 0) takes the hottest pair's kT. Under
    gravity every K is at least 20 n m_max |g| / σ_min: the foot of the tallest column the box holds
    along g (n = H/σ_min bodies, H the box's extent along g) carries n m_max |g|, and that K keeps its
    overlap within σ_min/20.

    >>> from lqa import load_text
    >>> m = load_text("world spheres { size 10 x 12; gravity 0 -10 }\\ntype A { shape circle 0.5; diffusion 0.01 }\\n")
    >>> float(pair_stiffness(m)[0, 0])   # 20 * 12 columns * 10 / 1
    2400.0
    >>> m = load_text("world spheres { }\\ntype A { diffusion 0.05 }\\ntype C { mass 2; diffusion 0.05 }\\n")
    >>> K = pair_stiffness(m); [round(float(K[i, j] / K[0, 0]), 3) for i, j in ((0, 1), (1, 1))]
    [1.333, 2.0]
    """
    w = model.world
    types = model.types
    nk = max(len(types), 1)
    if w.repulsion:
        return np.full((nk, nk), float(w.repulsion))
    gamma = float(w.gamma)
    D, mass, mobility = per_kind(model)
    r = np.array([t.shape.size for t in types] or [0.5], dtype=float)
    own = mass * gamma * D  # each kind's kT; a pair of one temperature is at it (to the bit, as before pairs)
    kT = np.where(own[:, None] == own[None, :], own[:, None],
                  np.add.outer(D, D) / np.add.outer(mobility, mobility))
    kT = np.where(kT > 0, kT, max(float(kT.max()), 1e-12))
    K = STIFF_KT * kT / np.add.outer(r, r) ** 2
    g = np.array(w.gravity, dtype=float)
    norm = float(np.linalg.norm(g))
    if norm > 0 and len(w.gravity) == w.dims:
        box = np.array([*w.size, w.depth][:w.dims], dtype=float)
        height = float(np.abs(g / norm) @ box)
        sigma_min = 2 * float(r.min())
        K = np.maximum(K, WEIGHT_STIFF * max(1.0, height / sigma_min) * float(mass.max()) * norm / sigma_min)
    return K


class SpheresEngine(ContactChemistry, Engine):
    """Discs or spheres in a box: compiled Brownian or Langevin dynamics, soft repulsion, contact rules."""

    kind = "spheres"
    summary = "discs (2D) or spheres (3D), compiled: Brownian or Langevin dynamics, soft repulsion"
    time_unit = "s"
    default_time = 100.0
    rule_kinds = frozenset({"contact", "spontaneous", "source", "bonding", "graph"})
    features = frozenset({"sources", "sinks", "open rules", "regions", "obstacles", "3d obstacles"})
    painter = "lqa.drawing.spheres_draw:SpheresPainter"  # 3D: a projection drawn back to front
    world_keys = frozenset({"size", "boundary", "brownian", "damping", "gravity", "dt", "seed", "dims", "dynamics",
                            "repulsion", "substeps"})
    type_keys = frozenset({"shape", "mass", "brownian", "diffusion", "tether", "sensor", "color", "valence", "bond",
                           "angle"})
    shapes = frozenset({"circle", "sphere"})
    rule_options = frozenset({"within", "mass-action"})  # reaction radii and Doi rates (lqa/engines/doi.py)
    run_options = frozenset({"dt", "threads"})  # threads: the kernels' (the same results for any number)
    max_threads = 64  # lqa.lang.limits.MAX_THREADS; numba runs at most its NUMBA_NUM_THREADS (the cores)
    observables = frozenset({"rings", "enclosed",  # of the bond graph (enclosed in 3D: lqa/chem/closure3d.py)
                             # and those the run computes from its frames (ids, positions, box) and firings
                             "clusters", "bonds", "bound", "free", "msd", "D", "rdf", "density", "rate"})
    _IGNORED: ClassVar[dict] = {"iterations": (None,), "max_move": (None, "auto"), "kick": (None,)}

    # ---- lqa check -----------------------------------------------------------------------------
    @classmethod
    def check_model(cls, model: Model) -> list[LqaError]:
        """The box, its dimensions, boundary and dynamics; shapes that fit the dimensions; no 2D-only forms in 3D."""
        w, errs = model.world, []
        sp = w.spans.get
        if w.dims not in (2, 3):
            errs.append(LqaError(f"dims is 2 (discs) or 3 (spheres), not {w.dims}", sp("dims")))
            return errs
        if w.boundary not in BOUNDARIES:
            errs.append(LqaError(f"world spheres has the boundaries {' and '.join(BOUNDARIES)}, not '{w.boundary}'",
                                 sp("boundary"), did_you_mean(w.boundary, BOUNDARIES) or
                                 f"a circular arena is the liquid engine's ('{_liquid_header()}')"))
        if w.dynamics not in DYNAMICS:
            errs.append(LqaError(f"the dynamics are {' or '.join(DYNAMICS)}, not '{w.dynamics}'", sp("dynamics"),
                                 did_you_mean(w.dynamics, DYNAMICS)))
        if w.size[0] <= 0 or w.size[1] <= 0 or (w.dims == 3 and w.depth <= 0):
            errs.append(LqaError("the box must have a positive size" + ("" if "size" in w.spans else
                                 ": a box in 3D has three lengths, 'size X x Y x Z'"),
                                 sp("size") or sp("dims") or sp("kind")))
        elif (0 < w.dt <= 1 and 0 < w.damping < 1 and w.dynamics in DYNAMICS and model.types
              and all(t.mass > 0 and t.shape.size > 0 and t.diffusion_coefficient(w) >= 0 for t in model.types)):
            # (a mass, size or D out of range has its own message from the generic check)
            n, _ = substeps(model, w.dt)
            if n > MAX_SUBSTEPS:
                fast = max(model.types, key=lambda t: t.diffusion_coefficient(w))
                where = fast.spans.get("diffusion") or fast.spans.get("brownian") or w.spans.get("brownian")
                errs.append(LqaError(f"a step of {w.dt:g} s would need {n} sub-steps (at most {MAX_SUBSTEPS}): "
                                     f"type {fast.name} diffuses too fast for its size (D = "
                                     f"{fast.diffusion_coefficient(w):.3g}), or a spring or the repulsion is too stiff",
                                     where or sp("dt") or sp("kind"), "use a smaller dt, a smaller D, larger bodies "
                                     "or a softer repulsion"))
        if w.dims == 3 and "size" in w.spans and not w.depth:
            errs.append(LqaError("a box in 3D has three lengths: 'size X x Y x Z'", sp("size")))
        if w.dims == 2 and w.depth:
            errs.append(LqaError("'size X x Y x Z' is a 3D box: add 'dims 3', or give two lengths", sp("size")))
        if not 0 < w.dt <= 1:
            errs.append(LqaError(f"dt must be a time step in seconds, above 0 and at most 1, not {w.dt:g}", sp("dt")))
        if not 0 < w.damping < 1:
            errs.append(LqaError(f"world spheres needs damping between 0 and 1 (the friction γ = -ln damping), "
                                 f"not {w.damping:g}", sp("damping")))
        want = "sphere" if w.dims == 3 else "circle"
        for t in model.types:
            if t.shape.kind in cls.shapes and t.shape.kind != want:
                errs.append(LqaError(f"type {t.name} is a {t.shape.kind} in a {w.dims}D world", t.spans.get("shape", t.span),
                                     f"write 'shape {want} {t.shape.size:g}'"))
        if "gravity" in w.spans and w.dims == 3 and len(w.gravity) != 3:  # (three in 2D: lqa.lang.check)
            errs.append(LqaError("gravity in a 3D world has three components: 'gravity GX GY GZ'", sp("gravity")))
        from lqa.engines.spheres_obstacles import check_obstacles

        errs += check_obstacles(model)
        if w.dims == 3:
            flat = "is a 2D form; world spheres in 3D places bodies 'random' in the whole box"
            for p in model.placements:
                if p.at is not None or p.within is not None or p.region is not None:
                    errs.append(LqaError(f"'place {p.count} {p.type} ...' {flat}", p.span,
                                         f"write 'place {p.count} {p.type} random'"))
            for r in model.rules:
                if r.region is not None:
                    errs.append(LqaError(f"{r.label}: a rule's region is 2D; world spheres in 3D has none", r.span))
            for ev in model.events:
                if (ev.action == "place" and ev.within is not None) or (ev.action == "remove" and ev.nearest):
                    errs.append(LqaError(f"'{ev.text}' is a 2D form here: place and remove at random in 3D", ev.span))
        return errs + cls._check_reactions(model)

    @classmethod
    def _check_reactions(cls, model: Model) -> list[LqaError]:
        """Reaction radii: one per pair of types, and not inside a pair that repels; mass-action constants."""
        from lqa.engines import doi

        errs: list[LqaError] = []
        names = {t.name for t in model.types}
        seen: dict[frozenset, tuple] = {}
        for r in model.rules:
            if r.n_reactant_bodies != 2 or r.is_pair_rule or not all(t.type in names for t in r.reactants):
                continue
            a, b = (t.type for t in r.reactants) if len(r.reactants) == 2 else (r.reactants[0].type,) * 2
            pair = frozenset((a, b))
            span = r.option_spans.get("within", r.span)
            if pair in seen and seen[pair][0] != r.within:
                first, line = seen[pair]
                errs.append(LqaError(f"{r.label} meets its {' and '.join(sorted(pair))} "
                                     f"{'within ' + format(r.within, 'g') if r.within is not None else 'in contact'}, "
                                     f"but the rule at line {line} "
                                     f"{'within ' + format(first, 'g') if first is not None else 'in contact'}: "
                                     "world spheres has one reaction distance for a pair of types", span,
                                     "give the rules of this pair the same 'within R'"))
            seen.setdefault(pair, (r.within, r.span.line))
        apart = cls._unrepelled(model)
        for r in model.rules:
            if r.within is None or r.n_reactant_bodies != 2 or not all(t.type in names for t in r.reactants):
                continue
            a, b = (t.type for t in r.reactants) if len(r.reactants) == 2 else (r.reactants[0].type,) * 2
            sigma = model.type(a).shape.size + model.type(b).shape.size
            if r.within < sigma and frozenset((a, b)) not in apart:
                errs.append(LqaError(f"'within {r.within:g}' is inside the sum of the radii of {a} and {b} "
                                     f"({sigma:g}), where the two repel: they would meet there only by overlapping",
                                     r.option_spans.get("within"), f"use 'within R' with R at least {sigma:g}, "
                                     "or a mass-action rule (its reactants do not repel each other)"))
        return errs + doi.problems(model)

    @staticmethod
    def _unrepelled(model: Model) -> set[frozenset]:
        """Pairs of types that do not repel: the reactants of a mass-action rule (the Doi model's bodies do
        not interact; docs/spheres.md, "Reaction radii and mass-action constants")."""
        return {frozenset(t.type for t in r.reactants) for r in model.rules
                if r.mass_action and r.mass_action_form == "pair"}

    @classmethod
    def explain(cls, model: Model) -> list[str]:
        """The sub-steps a step takes and the repulsion of each pair of kinds (docs/spheres.md, "Soft repulsion").

        >>> from lqa import load_text
        >>> SpheresEngine.explain(load_text("world spheres { }\\ntype A { diffusion 0.05 }\\ntype C { mass 2; diffusion 0.05 }\\n"))
        ['world spheres: 1 sub-step a step of 0.0166667 s', 'repulsion (force per unit overlap): A+A 6.931, A+C 9.242, C+C 13.86 (chosen: 200 kT/sigma^2 of each pair)']
        """
        nsub, K = substeps(model, model.world.dt)
        pairs = ", ".join(f"{pair} {k:.4g}" for pair, k in repulsion_by_pair(model, K).items())
        how = "the world's repulsion" if model.world.repulsion else "chosen: 200 kT/sigma^2 of each pair"
        return [f"world spheres: {nsub} sub-step{'s' if nsub != 1 else ''} a step of {model.world.dt:g} s",
                f"repulsion (force per unit overlap): {pairs} ({how})"]

    @classmethod
    def placement_problem(cls, model: Model):
        """2D: the area compiled random addition fills, or else the liquid engine's placement (the same
        spots for the same seed); 3D: a volume it can fill."""
        if model.world.dims != 3:
            if cls._plain_2d(model):
                return None
            from lqa.chem.placement import capacity_problem

            return capacity_problem(model)
        w = model.world
        from lqa.engines.spheres_obstacles import free_volume

        volume = free_volume(model)  # the box less its 3D obstacles
        taken = sum(p.count * 4 / 3 * math.pi * model.type(p.type).shape.size ** 3 for p in model.placements
                    if p.type in {t.name for t in model.types})
        if volume > 0 and taken > RSA_LIMIT * volume:
            span = model.placements[-1].span if model.placements else None
            return LqaError(f"the spheres placed fill {taken / volume:.0%} of the box; random placement reaches "
                            f"{RSA_LIMIT:.0%}", span, "make the box larger or place fewer or smaller spheres")
        return None

    @staticmethod
    def _plain_2d(model: Model) -> bool:
        """2D bodies all placed 'random' in the whole box, no obstacles, at most RSA_LIMIT_2D of its area:
        compiled random sequential addition places them (10^6 in about a second, no Python per body)."""
        w = model.world
        names = {t.name for t in model.types}
        if model.obstacles or any(p.at is not None or p.within is not None or p.region is not None or p.type not in names
                                  for p in model.placements):
            return False
        taken = sum(p.count * math.pi * model.type(p.type).shape.size ** 2 for p in model.placements)
        return taken <= RSA_LIMIT_2D * w.size[0] * w.size[1]

    @classmethod
    def failure_hint(cls, invariant: str, model: Model, frame) -> str:
        return {"nonfinite": "a position became infinite or NaN: this is a bug in world spheres; please report it",
                "escaped": "a body is outside the box: this is a bug in world spheres; please report it",
                "mass_balance": "the mass differs from the books: this is a bug; please report the model"}.get(
                    invariant, f"invariant '{invariant}' failed")

    # ---- the engine ----------------------------------------------------------------------------
    def __init__(self, model: Model, seed: int | None = None, dt: float | None = None, compiled: bool | None = None,
                 threads: int | None = None, **options):
        """``compiled``: None (the compiled chemistry wherever it takes every rule), or False (the rule
        layer always: the reference it is tested against). ``threads``: the kernels' threads (1 by
        default); counts.csv is byte-identical for any number (docs/spheres.md, "Threads")."""
        from lqa.engines import spheres_kernels as K

        bad = {k: v for k, v in options.items() if v not in self._IGNORED.get(k, ())}
        if bad:
            raise TypeError(f"world spheres takes no options {sorted(bad)}")
        self.threads = max(1, int(threads or 1))
        if self.threads > 1:
            import numba

            self.threads = min(self.threads, numba.config.NUMBA_NUM_THREADS)
        self._K = K
        self.model = model
        w = model.world
        self.seed = w.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.dt = float(w.dt if dt is None else dt)
        self.t, self.steps = 0.0, 0
        self.dims = int(w.dims)
        self.periodic = w.boundary == "periodic"
        self.langevin = w.dynamics == "langevin"
        self.box = np.array([*w.size, w.depth][:self.dims], dtype=float)
        self.plan: Program = compile_rules(model)
        self._mass_action: dict = {}  # rule index -> lqa.engines.doi.Conversion (λ, μ, ρ)
        self._spread: dict[int, float] = {}  # a mass-action split: its products uniformly within this ρ
        self._doi_rates()
        self.types: tuple[ParticleType, ...] = model.types
        nk = len(self.types)
        self.events = np.zeros(len(model.rules), dtype=np.int64)
        self.invariants = Invariants()
        self.count_by_kind = np.zeros(nk, dtype=np.int64)
        self._open_rules = {i for i, r in enumerate(model.rules) if r.is_open and not r.is_source}
        self.refused_by_rule = np.zeros(len(model.rules), dtype=np.int64)
        self._state = K.seed_state(self.seed)  # the chemistry's and the placement's stream (one thread)
        self._key = K.stream_key(self.seed)  # the motion's noise: keyed by (seed, body, sub-step), any thread
        self._tick = 0  # sub-steps run so far: the noise's counter
        watched = self.plan.watched_pairs
        self._watched = np.zeros((nk, nk) if watched else (0, 0), dtype=np.bool_)
        for a, b in watched:
            self._watched[a, b] = self._watched[b, a] = True
        self._radius = np.array([t.shape.size for t in self.types] or [0.5], dtype=float)
        # A sensor R reaches past the outline: a contact for rules, never a collision (as in the liquid).
        self._reach = np.array([max(t.sensor, t.shape.size) for t in self.types] or [0.5], dtype=float)
        r, reach = self._radius, self._reach
        self._sig2 = np.add.outer(r, r) ** 2  # repulsion closer than σ = r_i + r_j
        self._touch2 = np.maximum(np.add.outer(reach, r), np.add.outer(r, reach)) ** 2  # a contact for rules
        self._reaction_distances()
        self._physics()
        cap = 64
        self._pos = np.zeros((cap, self.dims))
        self._vel = np.zeros((cap, self.dims))
        self._force = np.zeros((cap, self.dims))
        self._image = np.zeros((cap, self.dims), dtype=np.int64)
        self._kind = np.zeros(cap, dtype=np.int64)
        self._uid = np.zeros(cap, dtype=np.int64)
        # each row's tether point (where the body was placed or made, or last changed type); no rows untethered
        self._anchor = np.zeros((cap if self._tether.size else 0, self.dims))
        self._rows: list[Body] = []  # the rule layer's bodies, by row (empty with the compiled chemistry)
        self._n = 0  # bodies (rows in use)
        self._by_uid: dict[int, Body] = {}
        self._next_uid = 0
        self._fresh = True  # forces must be computed before the next move
        self._keys = np.zeros(1024, dtype=np.int64)
        self._contacts = np.zeros(0, dtype=np.int64)  # sorted keys of the watched contacts at the last step
        self._deepest = 0.0
        self.n_bonds = 0
        self._bonds_dirty = True  # the kernel's bond rows must be rebuilt (bonds or rows changed)
        self._bond_arrays = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))
        # pin and slide bonds, constraints (rows i, j; the length's bounds), SHAKE's directions, its statistics
        self._cons_arrays = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))
        self._cons_old = np.zeros((0, self.dims))
        self.constraint_stat = np.zeros(2)  # the largest relative violation left after a projection, most sweeps
        self._project_due = False
        self._guard_blocked: dict[tuple[int, int], tuple] = {}
        self._angle_blocked: dict[tuple[int, int], tuple] = {}
        self._graph_version = 0
        self._closure_cache: tuple | None = None
        from lqa.engines import spheres_obstacles as K_obs
        from lqa.engines.spheres_bonds import AngleTriples, no_triples

        self._K_obs = K_obs
        self._obstacles = K_obs.obstacle_table(model.obstacles, self.dims)  # soft surfaces (spheres_obstacles.py)
        self._angles, self._triples = AngleTriples(self.types), no_triples()
        self._grid()
        self._init_chemistry()
        self._fast = compiled is not False and self._compiled_chemistry()
        self.last_contacts = 0  # watched contacts at the end of the last step (before its firings)
        kinds, xs = self._initial_positions()
        if self._fast and kinds.size:  # no Body objects: the rows at once, in arrays of just the size needed
            self._grow(kinds.size + 64, exact=True)
            n = kinds.size
            self._pos[:n], self._kind[:n] = xs, kinds
            if self._anchor.shape[0]:
                self._anchor[:n] = xs
            self._uid[:n] = np.arange(1, n + 1)
            self._n = self._next_uid = n
            self.count_by_kind = np.bincount(kinds, minlength=nk).astype(np.int64)
        else:
            for k, x in zip(kinds, xs):
                self._new_body(int(k), x)
        del kinds, xs
        self._thermalize()
        self._workspace()
        if self._n >= RESORT_FROM:  # placed in random order: near in space, near in memory from the start
            self._sort_rows(self._n)
        self.invariants.mass_start = self.total_mass()

    def _doi_rates(self) -> None:
        """Mass-action rules fire their Doi rates: λ per pair within ρ, μ per split (lqa/engines/doi.py)."""
        from lqa.engines import doi

        self._mass_action = doi.conversions(self.model)
        if self._mass_action:
            self.plan = self.plan.with_rates({i: c.rate for i, c in self._mass_action.items()})
        self._spread = {i: c.rho for i, c in self._mass_action.items() if c.split}

    def _reaction_distances(self) -> None:
        """A rule's ``within R`` is its pair's contact distance; a mass-action rule's reactants do not repel.

        The kernel looks at a pair only inside touch² and repels it inside σ² ≤ touch², so a pair that
        does not repel has σ = 0 and any R works; a pair that repels has R ≥ σ (lqa check says so).
        """
        index = self.model.type_index
        for rule in self.model.rules:
            if rule.within is not None and rule.n_reactant_bodies == 2 and not rule.is_pair_rule:
                names = [t.type for t in rule.reactants] * (2 if len(rule.reactants) == 1 else 1)
                a, b = index(names[0]), index(names[1])
                self._touch2[a, b] = self._touch2[b, a] = float(rule.within) ** 2
        for a, b in unrepelled_kinds(self.model):
            self._sig2[a, b] = self._sig2[b, a] = 0.0

    def _compiled_chemistry(self) -> bool:
        """Tables for :func:`~lqa.engines.spheres_kernels.react`, if every rule is one it fires; else False.

        It fires rated rules of one body (``A -> ...``) or of two touching bodies (``A + B -> ... @ k``)
        that make at most two bodies, outside regions, and sources (in Python: a few a step). Rules
        that fire on contact (no rate), of three or more bodies, or models with events, run in the
        rule layer (ContactChemistry) instead.
        """
        plan, nk = self.plan, len(self.types)
        if self.model.events or any(len(p.transform.slots) != 2 or p.rate is None for p in plan.contact):
            return False
        rules = [*plan.contact, *plan.spontaneous]
        if any(len(p.transform.create) > 2 for p in rules) or any(p.rule.region is not None for p in plan.spontaneous):
            return False
        if plan.bonds or plan.graph:
            return False
        nr = len(rules)
        self._r_index = np.array([p.index for p in rules], dtype=np.int64)
        self._r_slots = np.full((max(nr, 1), 2), -1, dtype=np.int64)
        self._r_after = np.full((max(nr, 1), 2), -1, dtype=np.int64)
        self._r_create = np.full((max(nr, 1), 2), -1, dtype=np.int64)
        self._r_dm = np.zeros(max(nr, 1))
        self._r_spread = np.array([self._spread.get(p.index, 0.0) for p in rules] or [0.0])  # 0: touching
        self._r_dcount = np.zeros((max(nr, 1), nk), dtype=np.int64)  # a firing's change of each kind's count
        for r, p in enumerate(rules):
            tr = p.transform
            for s, k in enumerate(tr.slots):
                self._r_slots[r, s] = k
            for s, k in tr.convert:
                self._r_after[r, s] = k
                self._r_dcount[r, tr.slots[s]] -= 1
                self._r_dcount[r, k] += 1
            for s in tr.destroy:
                self._r_after[r, s] = -2
                self._r_dcount[r, tr.slots[s]] -= 1
            for q, k in enumerate(tr.create):
                self._r_create[r, q] = k
                self._r_dcount[r, k] += 1
            if p.index in self._open_rules:
                before = sum(self.types[k].mass for s, k in enumerate(tr.slots) if s not in tr.keep)
                after = sum(self.types[k].mass for _, k in tr.convert) + sum(self.types[k].mass for k in tr.create)
                self._r_dm[r] = after - before
        width = max([1] + [sum(1 for p in plan.contact if {p.transform.slots[0], p.transform.slots[1]} == {a, b})
                           for a in range(nk) for b in range(nk)])
        self._pair_rules = np.full((nk, nk, width), -1, dtype=np.int64)
        fill = np.zeros((nk, nk), dtype=np.int64)
        for r, p in enumerate(rules[:len(plan.contact)]):
            a, b = p.transform.slots
            for x, y in {(a, b), (b, a)}:
                self._pair_rules[x, y, fill[x, y]] = r
                fill[x, y] += 1
        sw = max([0] + [len(v) for v in plan.spontaneous_by_kind.values()])
        self._spont_rules = np.full((nk, sw), -1, dtype=np.int64)
        for r, p in enumerate(rules):
            if r >= len(plan.contact):
                row = self._spont_rules[p.kind]
                row[int(np.count_nonzero(row >= 0))] = r
        # room react() may need for new bodies: two a pair firing, two a body with a spontaneous rule that makes some
        self._pair_creates = int(any(len(p.transform.create) for p in plan.contact))
        self._spont_creates = np.zeros(nk, dtype=np.int64)
        for p in plan.spontaneous:
            if p.transform.create:
                self._spont_creates[p.kind] = 1
        self._compiled_rates()
        return True

    def _compiled_rates(self) -> None:
        """The rates of the compiled rules (again after a change of a rule's rate)."""
        plan = self.plan
        rules = [*plan.contact, *plan.spontaneous]
        self._r_rate = np.array([float(p.rate) for p in rules] or [0.0])
        nk = len(self.types)
        self._spont_total = np.zeros(max(nk, 1))
        for p in plan.spontaneous:
            self._spont_total[p.kind] += float(p.rate)

    def _physics(self) -> None:
        """Per kind: D, mobility, noise, mass, Langevin coefficients; the sub-steps and the stiffness."""
        w = self.model.world
        self.gamma = float(w.gamma)
        self._D, self._mass, self._mobility = per_kind(self.model)  # μ = D / kT with kT = m γ D: the liquid's temperature
        self._kT = self._mass * self.gamma * self._D
        nsub, stiffness = substeps(self.model, self.dt)
        if nsub > MAX_SUBSTEPS:
            raise ValueError(f"world spheres would need {nsub} sub-steps per step of {self.dt:g} s "
                             f"(at most {MAX_SUBSTEPS}): use a smaller dt, smaller D or a softer repulsion")
        self.nsub = nsub
        self.dt_sub = self.dt / nsub
        self.stiffness = stiffness  # K_ij per pair of kinds (pair_stiffness)
        self._noise_amp = np.sqrt(2 * self._D * self.dt_sub)
        c1 = np.exp(-self.gamma * self.dt_sub) * np.ones_like(self._D)
        self._c1 = c1
        self._c2 = np.sqrt((1 - c1**2) * self._kT / self._mass)
        self._inv_mass = 1.0 / self._mass
        # Fields (docs/spheres.md, "Fields and constraints"): each kind's weight m g, and its tether's stiffness.
        g = np.array(list(w.gravity) + [0.0] * self.dims)[:self.dims] if len(w.gravity) == self.dims else np.zeros(self.dims)
        self._gforce = (self._mass[:, None] * g[None, :] if np.any(g != 0) else np.zeros((0, self.dims)))
        tether = np.array([t.tether for t in self.types] or [0.0], dtype=float)
        self._tether = tether if np.any(tether > 0) else np.zeros(0)

    def _grid(self) -> None:
        """Cells at least a largest diameter wide, and their half-shell neighbour table."""
        # at least every pair's reach (a 'within R' may reach further than radius plus reach)
        self._cutoff = max(float(self._radius.max() + self._reach.max()), float(np.sqrt(self._touch2.max())))
        bodies = max(getattr(self, "_n", 0), sum(p.count for p in self.model.placements))
        self._grid_bodies = bodies
        self._nc, self._table = self._K.cell_grid(self.box, self._cutoff, self.periodic, bodies)

    def _workspace(self) -> None:
        """Arrays the kernels sort bodies into (as large as the body arrays, grown with them): each row's
        cell, the cells' starts, the rows in cell order, positions and kinds in that order, each row's
        repulsion in fixed point (spheres_kernels._fixed_scale); and the contact keys, ``kcap`` for each
        chunk of bodies."""
        cap = self._pos.shape[0]
        ncells = int(np.prod(self._nc))
        self._ws = (np.zeros(cap, dtype=np.int32), np.zeros(ncells + 1, dtype=np.int32),
                    np.zeros(cap, dtype=np.int32), np.zeros((cap, self.dims)), np.zeros(cap, dtype=np.int32),
                    np.zeros((cap, self.dims), dtype=np.int64))
        chunks = cap // self._K.CHUNK + 2
        if not hasattr(self, "_kcap"):
            self._kcap = 256 if self._watched.size else 1
        self._keys = np.zeros(chunks * self._kcap, dtype=np.int64)
        self._kcount = np.zeros(chunks, dtype=np.int64)
        self._deep = np.zeros(chunks)
        # the pair list (spheres_verlet): its arrays follow the rows' (its state and room kept)
        self._vl = self._K.pair_list_workspace(cap, self.dims, True, getattr(self, "_vl", None))

    def _initial_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Random sequential addition in compiled code (3D, and 2D bodies placed 'random' in the box at up
        to RSA_LIMIT_2D of its area); other 2D placements: the liquid engine's (same spots, same seed)."""
        if self.dims == 2 and not self._plain_2d(self.model):
            from lqa.chem.placement import place_seeded

            kinds, xy, _ = place_seeded(self.model, self.seed, self.rng)
            return kinds, xy
        kinds = np.concatenate([np.full(p.count, self.model.type_index(p.type), dtype=np.int64)
                                for p in self.model.placements] or [np.zeros(0, dtype=np.int64)])
        out = np.zeros((kinds.size, self.dims))
        cells = np.maximum(1, np.floor(self.box / self._cutoff).astype(np.int64))
        while int(np.prod(cells)) > 8_000_000:
            cells = np.maximum(1, cells // 2)
        if self._obstacles[0].size:  # keep clear of obstacles: each body at a spot that clears them
            return kinds, self._K_obs.place_clear(self.box, self._radius, kinds, RSA_TRIES, self._state, cells,
                                                  *self._obstacles, self.periodic)
        placed = self._K.random_addition(self.box, self._radius, kinds, RSA_TRIES, self._state, out, cells)
        if placed < kinds.size:
            raise ValueError(f"only {placed} of {kinds.size} {'spheres' if self.dims == 3 else 'discs'} found room "
                             "in the box")
        return kinds, out

    # ---- bodies --------------------------------------------------------------------------------
    def _grow(self, at_least: int = 0, exact: bool = False) -> None:
        """Room for more rows: twice as many (or ``at_least``; just that if ``exact``)."""
        cap = at_least if exact else max(2 * self._pos.shape[0], at_least)
        for name in ("_pos", "_vel", "_force", "_image") + (("_anchor",) if self._anchor.shape[0] else ()):
            old = getattr(self, name)
            new = np.zeros((cap, self.dims), dtype=old.dtype)
            new[:old.shape[0]] = old
            setattr(self, name, new)
        for name in ("_kind", "_uid"):
            old = getattr(self, name)
            new = np.zeros(cap, dtype=old.dtype)
            new[:old.size] = old
            setattr(self, name, new)
        self._workspace()

    def _append_row(self, kind: int, x, v=None) -> int:
        """A new body's row in the arrays; returns its uid."""
        n = self._n
        if n >= MAX_BODIES:
            raise RunawayLimit(f"the rules made more than {MAX_BODIES} bodies, the most a run holds "
                               f"(lqa/lang/limits.py); the run stops here")
        if n >= self._pos.shape[0]:
            self._grow()
        self._next_uid += 1
        self._pos[n] = x
        self._vel[n] = 0.0 if v is None else v
        self._force[n] = 0.0
        self._image[n] = 0
        if self._anchor.shape[0]:
            self._anchor[n] = x
        self._kind[n] = kind
        self._uid[n] = self._next_uid
        self._n = n + 1
        self.count_by_kind[kind] += 1
        self._fresh = True
        return self._next_uid

    def _row_arrays(self) -> tuple[str, ...]:
        """The per-row arrays that move with a body (the anchors only where some type is tethered)."""
        return ("_pos", "_vel", "_force", "_image", "_kind", "_uid") + (("_anchor",) if self._anchor.shape[0] else ())

    def _new_body(self, kind: int, x, v=None):
        if self._fast:
            self._append_row(kind, x, v)
            return None
        n = self._n
        if n > 4 * max(self._grid_bodies, 16) and hasattr(self, "_ws"):  # grown well past the grid: finer cells
            self._grid()
            self._workspace()
        b = Body(self._append_row(kind, x, v), kind, n)
        self._rows.append(b)
        self._by_uid[b.uid] = b
        self._schedule_spontaneous(b)
        return b

    def _thermalize(self) -> None:
        """Langevin: start every body at its type's temperature (velocities of variance kT/m per axis)."""
        if not self.langevin:
            return
        n = self._n
        sd = np.sqrt(self._kT / self._mass)[self._kind[:n]]
        self._vel[:n] = self.rng.standard_normal((n, self.dims)) * sd[:, None]

    def _destroy(self, b: Body) -> None:
        """Remove a body: its bonds and contacts end, the last row moves into its place."""
        for q in list(b.bonds):
            self._unbond(b, q)
        if self.n_bonds:
            self._bonds_dirty = True  # a row moves
        for q in list(b.touching):
            q.touching.pop(b, None)
            if self._rate_armed:
                self._rearm(q)
        b.touching.clear()
        b.alive = False
        b.version += 1
        row, last = b.row, len(self._rows) - 1
        if row != last:
            moved = self._rows[last]
            for name in self._row_arrays():
                arr = getattr(self, name)
                arr[row] = arr[last]
            moved.row = row
            self._rows[row] = moved
        self._rows.pop()
        self._n -= 1
        del self._by_uid[b.uid]
        self.count_by_kind[b.kind] -= 1
        self._fresh = True

    def _convert(self, b: Body, kind: int, keep_bonds: bool = False) -> None:
        """A body changes type in place: its radius and motion are its new type's from the next step.
        It loses its bonds, except in rules that write bonds (``keep_bonds``), as in the liquid."""
        if not keep_bonds:
            for q in list(b.bonds):
                self._unbond(b, q)
        self._graph_version += 1
        self.count_by_kind[b.kind] -= 1
        self.count_by_kind[kind] += 1
        b.kind = kind
        b.version += 1
        self._kind[b.row] = kind
        if not self.periodic:  # a larger type inside the walls from the start (the walls hold centres a radius in)
            lim = np.maximum(self.box / 2 - self._radius[kind], 0.0)
            self._pos[b.row] = np.clip(self._pos[b.row], -lim, lim)
        if self._anchor.shape[0]:  # a new type: a new tether, to where it is now (the liquid's meaning)
            self._anchor[b.row] = self._pos[b.row]
        self._fresh = True
        self._bonds_dirty |= self._angles.any and bool(b.bonds)  # its angle springs follow its new type
        self._schedule_spontaneous(b)
        if b.bonds and self.plan.pair_rules:
            for q in b.bonds:  # the old kinds' pair events are stale (version); the new kinds' start now
                self._schedule_pair(b, q)

    def _position(self, p: Body) -> tuple[float, ...]:
        return tuple(self._pos[p.row].tolist())

    # ---- what ContactChemistry asks of its host ------------------------------------------------
    def _transform(self, index: int, tr: Transform, bodies: list[Body], keep_bonds: bool = False,
                   thermal_start: bool = True) -> list[Body]:
        """Destroy, convert and create; products made from nothing are placed touching the site of the
        changed bodies (their mass-weighted centre, by the minimum image) in a random direction, and
        the repulsion resolves what they overlap. Returns the bodies created."""
        changed = [bodies[s] for s in range(len(bodies)) if s not in tr.keep]
        anchor = self._pos[bodies[0].row].copy()
        mass = 0.0
        site = np.zeros(self.dims)
        momentum = np.zeros(self.dims)
        for p in changed:
            m = self._mass[p.kind]
            x = self._pos[p.row] - anchor
            if self.periodic:
                x -= self.box * np.rint(x / self.box)
            site += m * x
            momentum += m * self._vel[p.row]
            mass += m
        site = anchor + (site / mass if mass else 0.0)
        new_mass = sum(self.types[k].mass for _, k in tr.convert) + sum(self.types[k].mass for k in tr.create)
        v = momentum / new_mass if new_mass else np.zeros(self.dims)
        if index in self._open_rules:
            self.invariants.account(new_mass - mass)
        for s in tr.destroy:
            self._destroy(bodies[s])
        near = 0.0
        for s, k in tr.convert:
            p = bodies[s]
            self._convert(p, k, keep_bonds=keep_bonds)
            self._vel[p.row] = v
            near = max(near, float(self._radius[k]))
        created = []
        spread = self._spread.get(index)
        for k in tr.create:
            r = float(self._radius[k])
            if spread:  # a mass-action split: uniformly within ρ of the site (detailed balance of the Doi model)
                dist = spread * self.rng.uniform() ** (1.0 / self.dims)
            else:
                dist = (near + r) if near else 0.0
            x = self._inside(site + self._direction() * dist, r)
            vel = v if mass or not thermal_start else self._thermal_velocity(k)
            created.append(self._new_body(k, x, vel))
            near = max(near, r)
        return created

    def _direction(self) -> np.ndarray:
        u = self.rng.standard_normal(self.dims)
        return u / max(float(np.linalg.norm(u)), 1e-12)

    def _inside(self, x: np.ndarray, r: float) -> np.ndarray:
        """A point wrapped into a periodic box, or pulled a radius inside the walls."""
        if self.periodic:
            return (x + self.box / 2) % self.box - self.box / 2
        lim = np.maximum(self.box / 2 - r, 0.0)
        return np.clip(x, -lim, lim)

    def _thermal_velocity(self, kind: int) -> np.ndarray:
        if not self.langevin:
            return np.zeros(self.dims)
        return self.rng.standard_normal(self.dims) * math.sqrt(self._kT[kind] / self._mass[kind])

    def _angles_ok(self, a: Body, b: Body, min_angle: float) -> bool:
        if not a.bonds:
            return True
        return bondgraph.angle_ok(self._near_image(a, a), self._near_image(b, a),
                                  (self._near_image(q, a) for q in a.bonds), min_angle)

    def _near_image(self, p: Body, ref: Body) -> tuple[float, ...]:
        """p's position as seen from ref (the minimum image on periodic sides)."""
        x = self._pos[p.row]
        if self.periodic:
            r = self._pos[ref.row]
            x = r + (x - r - self.box * np.rint((x - r) / self.box))
        return tuple(x.tolist())

    def _bond(self, a: Body, b: Body, spec_kind: int | None = None) -> None:
        """A bond a-b as the bond spec of ``spec_kind``'s type says (a's unless the rule says): a harmonic
        spring of rest length the sum of the radii (the distance at which they touch) and stiffness
        m_red (2π HZ)²; or a constraint on the distance (``bond pin``: fixed at the distance it has now;
        ``bond slide MIN MAX``: kept within [MIN, MAX]). The payload is (rest, k, lo, hi), k = 0 for a
        constraint, whose length lies in [lo, hi]."""
        spec = self.types[a.kind if spec_kind is None else spec_kind].bond
        now = float(np.linalg.norm(np.array(self._near_image(b, a)) - self._pos[a.row]))
        if spec.kind == "pin":
            bond = (now, 0.0, now, now)
        elif spec.kind == "slide":
            bond = (min(max(now, spec.min), spec.max), 0.0, float(spec.min), float(spec.max))
            if not spec.min <= now <= spec.max:
                self._project_due = True  # at the step's end (_project_now)
        else:
            ma, mb = self._mass[a.kind], self._mass[b.kind]
            k = ma * mb / (ma + mb) * (2 * math.pi * spec.frequency) ** 2
            rest = float(self._radius[a.kind] + self._radius[b.kind])
            if b not in a.touching:  # bonded without touching (a product, a rule over a bond): the distance it has
                rest = max(rest, now)
            bond = (rest, k, 0.0, 0.0)
        a.bonds[b] = bond
        b.bonds[a] = bond
        self.n_bonds += 1
        self._bonds_dirty = True
        self._graph_version += 1
        if self.plan.pair_rules:
            self._schedule_pair(a, b)

    def _project_now(self) -> None:
        """Slide bonds formed outside their range this step: every constraint projected at once (the
        kernel's SHAKE from the bonds' present directions, no velocity change), so that each holds from
        the step end it formed at, not from the next sub-step; ends of other bonds that the move disturbs
        are set right in the same sweeps."""
        self._project_due = False
        if self._bonds_dirty:
            self._bond_rows()
        ci, cj, lo, hi = self._cons_arrays
        if not ci.size:
            return
        from lqa.engines import spheres_bonds as B

        old = np.zeros((ci.size, self.dims))
        B.bond_directions(self._pos, ci, cj, self.box, self.periodic, old)
        B.constrain_positions(self._pos, self._vel, self._image, self._kind, self._radius, ci, cj, lo, hi, old,
                              self._inv_mass if self.langevin else self._mobility, self.box, self.periodic, False,
                              self.dt_sub, self.constraint_stat)
        self._fresh = True

    def _unbond(self, a: Body, b: Body) -> None:
        a.bonds.pop(b)
        del b.bonds[a]
        self.n_bonds -= 1
        self._bonds_dirty = True
        self._graph_version += 1
        for p in (a, b):  # freed valence can let touching pairs bond, and blocked guards may pass now
            for q in p.touching:
                self._candidates.append((p, q))
        if self._guard_blocked:
            self._candidates.extend(self._guard_blocked.values())
            self._guard_blocked.clear()

    def _bond_rows(self) -> None:
        """The kernel's bond arrays from the bodies' bonds: springs (rows, rest lengths, stiffnesses) and
        constraints (rows, the length's bounds)."""
        bi, bj, rest, kb = [], [], [], []
        ci, cj, lo, hi = [], [], [], []
        for p in self._rows:
            for q, (r0, k, a, b) in p.bonds.items():
                if p.uid < q.uid:
                    if k > 0:
                        bi.append(p.row)
                        bj.append(q.row)
                        rest.append(r0)
                        kb.append(k)
                    else:
                        ci.append(p.row)
                        cj.append(q.row)
                        lo.append(a)
                        hi.append(b)
        self._bond_arrays = (np.array(bi, dtype=np.int64), np.array(bj, dtype=np.int64), np.array(rest, dtype=float),
                             np.array(kb, dtype=float))
        self._cons_arrays = (np.array(ci, dtype=np.int64), np.array(cj, dtype=np.int64), np.array(lo, dtype=float),
                             np.array(hi, dtype=float))
        self._triples = self._angles.rows(self._rows, self._pos, self.box, self.periodic)  # angle springs
        self._bonds_dirty = False

    # ---- sources -------------------------------------------------------------------------------
    def _random_spot(self, region: Region | None, r: float) -> np.ndarray:
        for _ in range(100 if self._obstacles[0].size else 0):  # a spot clear of the obstacles
            x = self._random_spot_anywhere(region, r)
            if self._K_obs.clear_of(x[None, :], [r], *self._obstacles, self.box, self.periodic)[0]:
                return x
        return self._random_spot_anywhere(region, r)

    def _random_spot_anywhere(self, region: Region | None, r: float) -> np.ndarray:
        if self.dims == 3 or region is None:
            lim = np.maximum(self.box / 2 - (0.0 if self.periodic else r), 0.0)
            return self.rng.uniform(-lim, lim)
        xs, ys = region.sample(self.rng, 1, margin=0.0 if self.periodic else r)
        return self._inside(np.array([float(xs[0]), float(ys[0])]), r)

    def _source_size(self, region: Region) -> float:
        return float(np.prod(self.box)) if self.dims == 3 else float(region.area)

    def _feed(self) -> None:
        """Sources fire a Poisson(k · area · dt) number of times (k · volume · dt in 3D): exact for any dt."""
        for sp in self.plan.sources:
            n = int(self.rng.poisson(sp.rate * self._source_size(sp.region) * self.dt))
            if n and self._fast and not self._obstacles[0].size:
                self._feed_rows(sp, n)
                continue
            for _ in range(n):
                for k in sp.create:
                    self._new_body(k, self._random_spot(sp.region, float(self._radius[k])), self._thermal_velocity(k))
                    self.invariants.account(self.types[k].mass)
                self.events[sp.index] += 1

    def _feed_rows(self, sp, n: int) -> None:
        """``n`` firings of source ``sp`` as whole arrays: with the compiled chemistry there are no Body
        objects to make, so nothing runs per body in Python (a 10^6-body chemostat adds 10^4 bodies a
        step). Each made body gets its own uniform spot, as in the loop of :meth:`_feed`."""
        if self._n + n * len(sp.create) > MAX_BODIES:
            raise RunawayLimit(f"the rules made more than {MAX_BODIES} bodies, the most a run holds "
                               f"(lqa/lang/limits.py); the run stops here")
        for k in sp.create:
            r = float(self._radius[k])
            if self.dims == 3 or sp.region is None:
                lim = np.maximum(self.box / 2 - (0.0 if self.periodic else r), 0.0)
                x = self.rng.uniform(-lim, lim, (n, self.dims))
            else:
                xs, ys = sp.region.sample(self.rng, n, margin=0.0 if self.periodic else r)
                x = self._inside(np.stack([xs, ys], axis=1), r)
            a, b = self._n, self._n + n
            if b > self._pos.shape[0]:
                self._grow(b)
            self._pos[a:b] = x
            if self._anchor.shape[0]:
                self._anchor[a:b] = x
            self._vel[a:b] = (self.rng.standard_normal((n, self.dims)) * math.sqrt(self._kT[k] / self._mass[k])
                              if self.langevin else 0.0)
            self._force[a:b] = 0.0
            self._image[a:b] = 0
            self._kind[a:b] = k
            self._uid[a:b] = np.arange(self._next_uid + 1, self._next_uid + n + 1)
            self._next_uid += n
            self._n = b
            self.count_by_kind[k] += n
            self._fresh = True
            self.invariants.account(self.types[k].mass * n)
        self.events[sp.index] += n

    # ---- stepping ------------------------------------------------------------------------------
    def _kernel_args(self):
        if self._bonds_dirty:
            self._bond_rows()
        ci = self._cons_arrays[0]
        if self._cons_old.shape[0] != ci.size:
            self._cons_old = np.zeros((ci.size, self.dims))
        return (*self._ws, *self._vl, *self._bond_arrays, *self._triples, *self._obstacles, self._anchor, self._tether,
                self._gforce, *self._cons_arrays, self._cons_old, self.constraint_stat)

    def _advance(self, by_row: bool) -> int:
        """The compiled sub-steps of one step (on ``threads`` threads); returns the watched contacts at
        its end, whose keys are ``_keys[:found]``, in an order that does not depend on the threads."""
        K = self._K
        n = self._n
        par = self.threads > 1 and n >= PARALLEL_FROM  # below it, the threads' start costs more than they save
        if par:
            import numba

            numba.set_num_threads(self.threads)  # per calling thread: another engine may use another count
        found, over, deepest = K.advance(
            self._pos, self._vel, self._force, self._image, self._kind, self._uid, n, self._radius, self._sig2,
            self._touch2, self._mobility, self._noise_amp, self._inv_mass, self._c1, self._c2, self.box,
            self.periodic, self.langevin, self.nsub, self.dt_sub, self.stiffness, self._nc, self._watched,
            self._keys, self._kcap, self._kcount, self._deep, self._fresh, self._key, self._tick,
            *self._kernel_args(), by_row, par)
        self._tick += self.nsub
        self._fresh = False
        if over:  # a chunk of bodies had more contacts than its room: more room, and counted again (no motion)
            self._kcap = 2 * int(self._kcount.max())
            self._workspace()
            found, over, _ = K.contacts_now(self._pos, self._kind, self._uid, n, self._sig2, self._touch2, self.box,
                                            self.periodic, self._nc, self._watched, self._keys, self._kcap,
                                            self._kcount, self._deep, self._force, *self._ws, *self._vl, by_row, par)
            self._fresh = True  # contacts_now left the forces without bonds and obstacles
        self._deepest = max(self._deepest, float(deepest))
        self._vl = K.grow_pair_list(self._vl)  # room for the pairs a build found it lacked (built next sub-step)
        return int(found)

    def step(self) -> None:
        """One dt: the compiled sub-steps, then the contacts that began and ended, then the reactions."""
        if self._fast:
            self._step_compiled()
            return
        n = self._n
        found = self._advance(by_row=False)
        if n >= RESORT_FROM and self.steps % RESORT_EVERY == 0:
            self._sort_rows(n)
        self.steps += 1
        self.t = self.steps * self.dt
        # What fell due during the step fires first, on the contacts that held through it: a contact seen
        # at k step ends is then exposed to its rated rules for k steps, the time counted at step ends.
        if self._schedule and self._schedule[0][0] <= self.t:
            self._fire_due()
        if self._watched.size:
            self._contacts_changed(np.sort(self._keys[:found]))
        if self._retry:
            self._candidates.extend(self._retry)
            self._retry = []
        if self._angle_blocked and self.steps % 15 == 0:  # geometry changes without a contact event
            self._candidates.extend(self._angle_blocked.values())
            self._angle_blocked.clear()
        if self._candidates:
            self._react_contacts()
        if self.plan.sources:
            self._feed()
        if self._project_due:
            self._project_now()

    def _step_compiled(self) -> None:
        """One dt with the compiled chemistry: motion and contacts, then every firing, in compiled code."""
        K = self._K
        n = self._n
        found = self._advance(by_row=True)
        room = n + 2 * min(found, n) * self._pair_creates + 2 * int(self.count_by_kind @ self._spont_creates)
        if self._pos.shape[0] < room + 8:  # react() makes at most two bodies a firing, one firing a body
            self._grow(room + 8)
        self.last_contacts = int(found)
        fired = np.zeros(self._r_rate.size, dtype=np.int64)
        if found or self._spont_rules.shape[1]:
            vth = np.sqrt(self._kT / self._mass)
            self._n, self._next_uid = K.react(
                self._pos, self._vel, self._force, self._image, self._kind, self._uid, n, self._next_uid, self._keys,
                found, self.dt, self._radius, self._mass, vth, self.box, self.periodic, self.langevin,
                self._pair_rules, self._spont_rules, self._spont_total, self._r_slots, self._r_after,
                self._r_create, self._r_rate, fired, self._state, self._r_spread, self._anchor)
            if fired.any():
                np.add.at(self.events, self._r_index, fired[:self._r_index.size])
                dm = float(fired[:self._r_index.size] @ self._r_dm[:self._r_index.size])
                if dm:
                    self.invariants.account(dm)
                self.count_by_kind = self.count_by_kind + fired @ self._r_dcount  # (not a count of 10^5 kinds)
                # Forces are not computed again for the firings: react() moved every row's force with its
                # body, new bodies start at 0, and the first sub-step of the next step computes them all
                # (an O(h) lag for the bodies a firing changed, and a pass a step saved).
        self.steps += 1
        self.t = self.steps * self.dt
        if self._n >= RESORT_FROM and self.steps % RESORT_EVERY == 0:
            self._sort_rows(self._n)
        if self.plan.sources:
            self._feed()

    def _sort_rows(self, n: int) -> None:
        """Bodies reordered by cell in memory (the kernels' copy into cell order then reads in sequence)."""
        order = self._K.sort_by_cell(self._pos, self._vel, self._force, self._image, self._kind, self._uid, n,
                                     self.box, self._nc, self._ws[0], self._ws[1], self._ws[2]).astype(np.int64)
        self._K.pair_list_stale(self._vl)
        if self._anchor.shape[0]:  # the anchors follow their rows (sort_by_cell moved the others)
            self._anchor[:n] = self._anchor[order]
        if self._fast:
            return
        rows = self._rows
        self._rows = rows = [rows[i] for i in order.tolist()]
        for r, b in enumerate(rows):
            b.row = r
        self._bonds_dirty = True

    def _contacts_changed(self, now: np.ndarray) -> None:
        """The contacts that began (candidates for rules) and ended (rated rules redrawn) since the last step."""
        begun, ended = self._K.diff_sorted(self._contacts, now)
        self._contacts = now
        by_uid = self._by_uid
        for key in ended.tolist():
            a, b = by_uid.get(key >> 32), by_uid.get(key & 0xFFFFFFFF)
            if a is None or b is None:
                continue  # one of them is gone: its contacts ended when it went
            a.touching.pop(b, None)
            b.touching.pop(a, None)
            if self._rate_armed:
                self._rearm(a)
                self._rearm(b)
        for key in begun.tolist():
            a, b = by_uid.get(key >> 32), by_uid.get(key & 0xFFFFFFFF)
            if a is None or b is None:
                continue  # destroyed by a firing of this step, after the kernel saw the contact
            a.touching[b] = None
            b.touching[a] = None
            self._candidates.append((a, b))

    # ---- what a run reads ----------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        out = {t.name: int(c) for t, c in zip(self.types, self.count_by_kind)}
        out["bonds"] = self.n_bonds
        return out

    def observe(self, names=None) -> dict[str, float]:
        """No columns of its own yet; the invariants: finite positions, every body inside, the deepest overlap."""
        n = self._n
        pos = self._pos[:n]
        inv = self.invariants
        nonfinite = int(n - np.count_nonzero(np.isfinite(pos).all(axis=1)))
        r = self._radius[self._kind[:n]]
        lim = (self.box / 2)[None, :] - (0.0 if self.periodic else r[:, None])
        escaped = int(np.count_nonzero((np.abs(pos) > lim + 1e-9).any(axis=1)))
        if self._obstacles[0].size:  # a centre inside an obstacle has escaped too
            escaped += int(np.count_nonzero(self._K_obs.signed_distance(pos, *self._obstacles, self.box, self.periodic) < 0))
        inv.nonfinite = max(inv.nonfinite, nonfinite)
        inv.escaped = max(inv.escaped, escaped)
        if (nonfinite or escaped) and inv.first_failure is None:
            inv.first_failure = "nonfinite" if nonfinite else "escaped"
            inv.first_failure_t = self.t
        inv.max_overlap = max(inv.max_overlap or 0.0, self._deepest)
        self._deepest = 0.0
        row: dict[str, float] = {}
        want = self.observables if names is None else frozenset(names)
        if want & {"rings", "enclosed"}:
            rings, enclosed = self._closure()
            row.update({k: v for k, v in (("rings", rings), ("enclosed", enclosed)) if k in want})
        if self.n_bonds:
            if self._bonds_dirty:
                self._bond_rows()
            inv.max_bond_stretch = max(inv.max_bond_stretch, self.bond_stretch())
        return row

    def bond_stretch(self) -> float:
        """The largest |length / rest − 1| over spring bonds, and over constraints the largest distance
        outside [lo, hi] as a fraction of the bound (0 when every pin and slide holds exactly)."""
        if self._bonds_dirty:
            self._bond_rows()
        worst = 0.0
        for i, j, a, b in (self._bond_arrays, self._cons_arrays):
            if not i.size:
                continue
            dx = self._pos[i] - self._pos[j]
            if self.periodic:
                dx -= self.box * np.rint(dx / self.box)
            r = np.linalg.norm(dx, axis=1)
            if b is self._bond_arrays[3]:  # springs: a, b are the rest lengths and stiffnesses
                worst = max(worst, float(np.abs(r / a - 1).max()))
            else:
                out = np.maximum(a - r, 0) / np.maximum(a, 1e-300) + np.maximum(r - b, 0) / np.maximum(b, 1e-300)
                worst = max(worst, float(out.max()))
        return worst

    def constraint_lengths(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Each pin or slide bond's length now (minimum image) with its bounds lo and hi (for tests)."""
        if self._bonds_dirty:
            self._bond_rows()
        ci, cj, lo, hi = self._cons_arrays
        dx = self._pos[ci] - self._pos[cj]
        if self.periodic:
            dx -= self.box * np.rint(dx / self.box)
        return np.linalg.norm(dx, axis=1), lo.copy(), hi.copy()

    def _closure(self) -> tuple[int, int]:
        """Independent rings of bonds and the catalysts inside one (2D, as the liquid engine counts them)."""
        if self.n_bonds < 3:
            return 0, 0
        from lqa.chem.observe import ring_cycles, rings_and_enclosed

        cache = self._closure_cache
        if cache is None or cache[0] != self._graph_version:
            bonded, edges = bondgraph.edge_list(self._rows)
            catalyst_kinds = {self.model.type_index(n) for n in self.model.catalysts}
            cats = [p for p in self._rows if p.kind in catalyst_kinds and not p.bonds]
            mask = np.zeros(len(bonded) + len(cats), dtype=bool)
            mask[len(bonded):] = True
            cache = self._closure_cache = (self._graph_version, bonded + cats, edges, mask,
                                           ring_cycles(edges) if edges.size else [])
        _, bodies, edges, mask, cycles = cache
        pts = self._pos[[p.row for p in bodies]]
        if self.dims == 3:  # no polygons in space: can a substrate get out? (lqa/chem/closure3d.py)
            from lqa.engines.spheres_bonds import closure_in_space

            return len(cycles), closure_in_space(self.model, bodies, pts, edges, mask, self._radius, self.box,
                                                 self.periodic)
        return rings_and_enclosed(pts.reshape(-1, 2), edges, mask, cycles)

    def deepest_overlap(self) -> float:
        """The deepest overlap of two bodies now (σ − r at its largest), by the compiled pair search."""
        n = self._n
        _, _, deepest = self._K.contacts_now(self._pos, self._kind, self._uid, n, self._sig2, self._touch2, self.box,
                                             self.periodic, self._nc, np.zeros((0, 0), dtype=np.bool_), self._keys,
                                             self._kcap, self._kcount, self._deep, self._force, *self._ws, *self._vl)
        self._fresh = True
        return float(deepest)

    def frame(self) -> Frame:
        n = self._n
        bonds = np.zeros((0, 2), dtype=np.int64)
        if self.n_bonds:
            if self._bonds_dirty:
                self._bond_rows()
            bonds = np.concatenate([np.stack(self._bond_arrays[:2], axis=1), np.stack(self._cons_arrays[:2], axis=1)])
        return Frame(self.t, self._pos[:n].copy(), np.zeros(n), self._kind[:n].copy(), bonds,
                     self._uid[:n].copy(), box=tuple(self.box.tolist()))

    def unwrapped(self) -> tuple[np.ndarray, np.ndarray]:
        """Body uids and positions with the periodic images added back: paths as if the box had no sides."""
        n = self._n
        return self._uid[:n].copy(), self._pos[:n] + self._image[:n] * self.box

    def total_mass(self) -> float:
        return math.fsum(c * m for c, m in zip(self.count_by_kind.tolist(), self._mass.tolist()))

    def meta(self) -> dict:
        return {"dims": self.dims, "boundary": self.model.world.boundary, "dynamics": self.model.world.dynamics,
                "substeps": self.nsub, "repulsion": repulsion_by_pair(self.model, self.stiffness), "cells": self._nc.tolist(),
                "diffusion": diffusion_table(self.model),
                **({"mass_action": [c.as_json(self.model) for c in self._mass_action.values()]}
                   if self._mass_action else {})}

    # ---- perturbations -------------------------------------------------------------------------
    def add_bodies(self, type_name: str, count: int, within: float | None = None,
                   center: tuple[float, float] = (0.0, 0.0)) -> float:
        """``count`` bodies at uniform random spots of the box (or of the disc ``within`` of ``center``, 2D)."""
        kind = self.model.type_index(type_name)
        r = float(self._radius[kind])
        region = Region("disc", tuple(center), radius=within) if within is not None else None
        for _ in range(int(count)):
            self._new_body(kind, self._random_spot(region, r), self._thermal_velocity(kind))
        return int(count) * self.types[kind].mass

    def remove_bodies(self, type_name: str, count: int, nearest: str | None = None) -> float:
        """``count`` bodies of a type, at random or those nearest a type's bodies (minimum image)."""
        kind = self.model.type_index(type_name)
        if self._fast:
            return self._remove_rows(kind, int(count), nearest)
        pool = [b for b in self._rows if b.kind == kind]
        pool.sort(key=lambda b: b.uid)  # rows move when bodies go: choose by age, not row
        count = min(int(count), len(pool))
        if count <= 0:
            return 0.0
        if nearest is None:
            chosen = [pool[i] for i in sorted(self.rng.choice(len(pool), size=count, replace=False).tolist())]
        else:
            near = self.model.type_index(nearest)
            targets = self._pos[[b.row for b in self._rows if b.kind == near]]
            if targets.size == 0:
                return 0.0
            pos = self._pos[[b.row for b in pool]]
            diff = pos[:, None, :] - targets[None, :, :]
            if self.periodic:
                diff -= self.box * np.rint(diff / self.box)
            d = np.sqrt((diff ** 2).sum(axis=2)).min(axis=1)
            chosen = [pool[i] for i in np.argsort(d, kind="stable")[:count].tolist()]
        for b in chosen:
            self._destroy(b)
        return count * self.types[kind].mass

    def _remove_rows(self, kind: int, count: int, nearest: str | None) -> float:
        """remove_bodies with the compiled chemistry: rows chosen as the rule layer chooses bodies (by age)."""
        n = self._n
        rows = np.flatnonzero(self._kind[:n] == kind)
        rows = rows[np.argsort(self._uid[rows], kind="stable")]
        count = min(count, rows.size)
        if count <= 0:
            return 0.0
        if nearest is None:
            chosen = rows[np.sort(self.rng.choice(rows.size, size=count, replace=False))]
        else:
            targets = self._pos[:n][self._kind[:n] == self.model.type_index(nearest)]
            if targets.size == 0:
                return 0.0
            diff = self._pos[rows][:, None, :] - targets[None, :, :]
            if self.periodic:
                diff -= self.box * np.rint(diff / self.box)
            chosen = rows[np.argsort(np.sqrt((diff ** 2).sum(axis=2)).min(axis=1), kind="stable")[:count]]
        keep = np.ones(n, dtype=bool)
        keep[chosen] = False
        m = int(keep.sum())
        for name in self._row_arrays():
            arr = getattr(self, name)
            arr[:m] = arr[:n][keep]
        self._n = m
        self.count_by_kind[kind] -= count
        self._fresh = True
        return count * self.types[kind].mass

    def set_value(self, name: str, value: float) -> None:
        """A rule's rate (every waiting time redrawn), or a world or type key of the motion, from now on."""
        from lqa.lang.overrides import apply_overrides, resolve

        target = resolve(self.model, name)
        if target.kind in ("param", "place") or name in ("world.dt", "world.seed") or (
                target.kind == "type" and target.key == "size"):
            raise ValueError(f"'{name}' cannot change during a run on world spheres")
        self.model = apply_overrides(self.model, {name: value}, check_result=False)
        self.types = self.model.types
        if target.kind == "rule":
            index = next(i for i, r in enumerate(self.model.rules) if r.name == target.owner)
            self._replan({index: self.model.rules[index].rate})
            return
        self._physics()  # D, mobility, noise, mass, fields and the sub-steps they need
        if target.kind == "type" and target.key == "tether" and self._tether.size:
            n = self._n
            if not self._anchor.shape[0]:  # the first tether: anchors for every row
                self._anchor = np.zeros((self._pos.shape[0], self.dims))
                self._anchor[:n] = self._pos[:n]
            kind = self.model.type_index(target.owner)
            mine = self._kind[:n] == kind
            self._anchor[:n][mine] = self._pos[:n][mine]  # anchored where the bodies are now, as the liquid does
        if self._mass_action:
            self._replan({})  # λ and μ follow D
    def _replan(self, rates: dict[int, float]) -> None:
        self.plan = self.plan.with_rates(rates)
        self._doi_rates()  # a mass-action rule's new k (or a new D) is a new λ, and its split's μ
        self._index_plan()
        if self._fast:
            self._compiled_rates()
            return
        self._rate_armed.clear()
        self._armed_by_uid.clear()
        for b in self._rows:
            b.version += 1
        for b in self._rows:
            self._schedule_spontaneous(b)
            self._rearm(b)
