"""The same rules without space: a well-mixed reactor, by Gillespie's direct method (``world well-mixed``).

A well-mixed reactor holds counts, not bodies: ``n[T]`` bodies of each type T
and nothing about where they are. Every rule is a reaction channel with a
*propensity*, the probability per second that it fires next:

- spontaneous ``A -> B @ k`` (and sinks ``A -> 0 @ k``, open rules
  ``X -> 2X @ k open``): each body at k per second, so ``k · n_A``;
- contact ``A + B -> C @ k``: k per second for each set of distinct reactant
  bodies, so ``k · n_A · n_B``; ``2A -> B @ k`` gives ``k · n_A (n_A - 1) / 2``
  and ``K + 2S -> ... @ k`` gives ``k · n_K · C(n_S, 2)``. In general
  ``k · prod_T C(n_T, m_T)`` with m_T the bodies of type T the rule takes;
- sources ``0 -> A @ k``: k per unit area per second, as in space; the
  reactor's area is the world's ``size`` (w x h, 30 x 30 by default, as in
  the liquid), so ``k · w · h``. The same source line means the same inflow in
  all three engines.

The direct method (Gillespie 1977) draws the time to the next firing from
Exp(a0), a0 the sum of the propensities, and which rule fires with
probability a_r / a0. That is the exact law of the chemical master equation:
no time step enters the kinetics. A *step* here is a reporting interval
``dt`` (0.1 s unless ``--dt`` or the world's ``dt`` says otherwise): ``step()``
runs the reactions up to exactly ``t + dt``; a waiting time that would end
beyond it is dropped and redrawn from ``t + dt`` (the process is memoryless, so
this changes nothing in law), so samples, events and ``run_until`` fall on the
grid. Counts are sampled, and ``at T: ...`` events applied, between steps.

What has no meaning without space is refused by ``lqa check`` at its line: bonds
(bonding rules, rules that write ``A.B``, chains, body guards and ``where``
guards), contact rules without a rate (they fire "on contact", and there are
no contacts), geometry (obstacles, regions, shapes, ``in``/``put``/``rebond``,
``place ... at (x, y)``, ``random within``/``in``, ``remove ... nearest``).
Rule kinds, keys and options are refused by the generic check from this
class's declarations; :meth:`WellMixedEngine.check_model` adds the rest.

>>> from lqa.lang.parser import parse
>>> from lqa.lang.source import Source
>>> m = parse(Source("m", '''world well-mixed { seed 3 }
... type A { mass 1 }
... type B { mass 1 }
... place 100 A random
... A -> B @ 1
... '''))
>>> sim = WellMixedEngine(m)
>>> sim.run_until(2.0)
>>> round(sim.t, 9), sim.counts()["A"] + sim.counts()["B"], sim.time_unit
(2.0, 100, 's')
>>> sim.frame().positions.shape
(100, 2)
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from lqa.chem.compile import Transform, compile_rules
from lqa.engines.base import Engine, Invariants, RunawayLimit
from lqa.runtime.frame import Frame
from lqa.lang.limits import MAX_BODIES
from lqa.lang.model import Model, arena_region
from lqa.chem.rulekinds import kind_of
from lqa.lang.source import LqaError

DEFAULT_DT = 0.1  # seconds between the points at which a step ends (the kinetics do not depend on it)
MAX_FIRINGS_PER_STEP = 20_000_000  # a step that needs more firings than this is refused (minutes of work)
_BUFFER = 4096  # random numbers drawn at a time (the stream depends on the seed only)
METHOD = "Gillespie's direct method (exact stochastic simulation of the chemical master equation)"


class PopulationLimit(RunawayLimit):
    """More bodies than a run may hold (lqa.lang.limits.MAX_BODIES), or more firings in one step than a run can do."""


def _others(test, exclude: str = "well-mixed") -> str:
    """The engines (other than this one) that pass ``test``, for messages."""
    from lqa.engines import engines_that

    kinds = [k for k in engines_that(test) if k != exclude]
    return " or ".join(f"the {k} engine ('{_header(k)}')" for k in kinds) or "no engine"


def _header(kind: str) -> str:
    return "world { ... }" if kind == "liquid" else f"world {kind} {{ ... }}"


def _stoichiometry(tr: Transform, ntypes: int) -> tuple[tuple[tuple[int, int], ...], tuple[tuple[int, int], ...]]:
    """(type, bodies taken) of the reactants and (type, net change) of one firing, from a Transform.

    >>> _stoichiometry(Transform((0, 1, 1), keep=(0,), convert=((1, 2),), destroy=(2,), create=()), 3)
    (((0, 1), (1, 2)), ((1, -2), (2, 1)))
    """
    take = [0] * ntypes
    for k in tr.slots:
        take[k] += 1
    change = [0] * ntypes
    for slot, new in tr.convert:
        change[tr.slots[slot]] -= 1
        change[new] += 1
    for slot in tr.destroy:
        change[tr.slots[slot]] -= 1
    for k in tr.create:
        change[k] += 1
    return (tuple((k, m) for k, m in enumerate(take) if m),
            tuple((k, d) for k, d in enumerate(change) if d))


class WellMixedEngine(Engine):
    """Counts of each type in a well-mixed reactor, stepped by Gillespie's direct method."""

    kind = "well-mixed"
    summary = "counts in a well-mixed reactor, no space: Gillespie's exact stochastic simulation"
    time_unit = "s"
    default_time = 100.0
    rule_kinds = frozenset({"spontaneous", "contact", "source"})
    features = frozenset({"sources", "sinks", "open rules"})
    # size: the reactor's area, used by sources only (k per unit area per second); dt: the reporting step.
    world_keys = frozenset({"seed", "size", "dt"})
    type_keys = frozenset({"mass", "color"})
    rule_options = frozenset({"mass-action"})  # exact here: a pair at k / V per second (lqa/engines/doi.py)
    run_options = frozenset({"dt"})
    painter = "lqa.engines.well_mixed:WellMixedPainter"  # a bar a type: there are no positions to draw
    # Nothing moves (no kinetic energy) and nothing bonds (no rings): counts.csv holds the counts and bonds.
    observables = frozenset({"rate"})  # counts and firings only: nothing spatial, no bonds
    # Options lqa.runtime.runner may offer any engine at their do-nothing values; anything else is refused.
    _IGNORED: ClassVar[dict] = {"iterations": (None,), "max_move": (None, "auto"), "threads": (1, None)}

    # ---- lqa check -----------------------------------------------------------------------------
    @classmethod
    def check_model(cls, model: Model) -> list[LqaError]:
        """What the declarations cannot say: contact rules without a rate, and positions.

        Bonding and graph rules (bonds, chains, body guards), keys other than
        ``seed``/``size``/``dt`` and ``mass``/``color``, obstacles, rule options
        and regions are refused by
        :func:`lqa.lang.check.check` from :attr:`rule_kinds`, :attr:`world_keys`,
        :attr:`type_keys`, :attr:`rule_options` and :attr:`features`.
        """
        errs: list[LqaError] = []
        w = model.world
        if "size" in w.spans and (not w.size[0] > 0 or not w.size[1] > 0):
            errs.append(LqaError(f"the reactor's area (size w x h) must be positive, not {w.size[0]:g} x {w.size[1]:g}",
                                 w.spans["size"], "size sets the area over which a source's rate "
                                 "(per unit area per second) is counted"))
        if "dt" in w.spans and not w.dt > 0:
            errs.append(LqaError(f"dt, the reporting step, must be positive, not {w.dt:g}", w.spans["dt"]))
        for r in model.rules:
            rk = kind_of(r).name
            if rk not in cls.rule_kinds:
                continue  # the generic check refuses it, naming the engines that fire it
            if rk == "contact" and r.rate is None:
                errs.append(LqaError(
                    f"{r.label} has no rate: it fires the moment its bodies touch, and a well-mixed reactor "
                    "has no contacts", r.span,
                    f"give it a rate per set of reactant bodies per second (e.g. '{r.text()} @ 0.001'), or run "
                    f"the model in {_others(lambda e: 'contact' in e.rule_kinds)}"))
        where = "a well-mixed reactor has counts, not positions"
        for p in model.placements:
            if p.at is not None or p.within is not None or p.region is not None:
                form = ("at (x, y)" if p.at is not None else "random within R of a point" if p.within is not None
                        else "random in a region")
                errs.append(LqaError(f"'place {p.count} {p.type} {form}' says where bodies go; {where}", p.span,
                                     f"write 'place {p.count} {p.type} random'"))
        for ev in model.events:
            if ev.action == "place" and ev.within is not None:  # ('place N T at (x, y)' is refused for every engine)
                errs.append(LqaError(f"'{ev.text}' says where bodies go; {where}", ev.span,
                                     f"write 'place {int(ev.count)} {ev.type} random'"))
            if ev.action == "remove" and ev.nearest is not None:
                errs.append(LqaError(f"'nearest {ev.nearest}' picks bodies by distance; {where}",
                                     ev.nearest_span or ev.span, "remove them at random: drop 'nearest ...'"))
        return errs

    @classmethod
    def time_step(cls, model: Model, dt: float | None = None) -> float:
        """The reporting step: ``--dt``, else the world's ``dt`` if the model writes one, else 0.1 s."""
        if dt is not None:
            return float(dt)
        return float(model.world.dt) if "dt" in model.world.spans else DEFAULT_DT

    @classmethod
    def placement_problem(cls, model: Model):
        return None  # counts always fit (lqa.lang.limits bounds them)

    @classmethod
    def failure_hint(cls, invariant: str, model: Model, frame) -> str:
        return cls.explain_failure(invariant)

    @classmethod
    def explain_failure(cls, invariant: str, detail: str | None = None) -> str:
        why = {"mass_balance": "the counts' mass differs from the books (start + in - out + added - removed): "
                               "this is a bug in the well-mixed engine; please report the model"}
        text = why.get(invariant, f"invariant '{invariant}' failed")
        return f"{detail}; {text}" if detail else text

    # ---- the engine ----------------------------------------------------------------------------
    def __init__(self, model: Model, seed: int | None = None, dt: float | None = None, **options):
        bad = {k: v for k, v in options.items() if v not in self._IGNORED.get(k, ())}
        if bad:
            raise TypeError(f"the well-mixed engine takes no options {sorted(bad)}: it has no physics to tune")
        errs = [e for e in self.check_model(model)]
        errs += [LqaError(f"{r.label} is not a rule the well-mixed engine fires", r.span)
                 for r in model.rules if kind_of(r).name not in self.rule_kinds]
        if errs:
            raise ValueError("; ".join(e.message for e in errs))
        self.model = model
        self.seed = model.world.seed if seed is None else int(seed)
        self.rng = np.random.default_rng(self.seed)
        dt = self.time_step(model, dt)
        if not dt > 0:
            raise ValueError(f"dt must be positive, not {dt}")
        self.dt = float(dt)
        self.t, self.steps = 0.0, 0
        self._clock = 0.0  # the exact time the reactions have reached (t is steps * dt)
        types = model.types
        self._ntypes = len(types)
        self.mass = [float(t.mass) for t in types]
        self.area = float(arena_region(model.world).area)
        n = [0] * self._ntypes
        for p in model.placements:
            n[model.type_index(p.type)] += int(p.count)
        self.n = n

        # One channel per rule, indexed like model.rules: what it takes, what it changes, its rate.
        plan = compile_rules(model)
        nrules = len(model.rules)
        self._take: list[tuple[tuple[int, int], ...]] = [()] * nrules
        self._change: list[tuple[tuple[int, int], ...]] = [()] * nrules
        self._rate = [0.0] * nrules
        self._scale = [1.0] * nrules  # sources: the area (k per unit area per second)
        self._open = [False] * nrules
        for p in (*plan.spontaneous, *plan.contact):
            self._take[p.index], self._change[p.index] = _stoichiometry(p.transform, self._ntypes)
            self._rate[p.index] = float(p.rate)
        for s in plan.sources:
            change = [0] * self._ntypes
            for k in s.create:
                change[k] += 1
            self._change[s.index] = tuple((k, d) for k, d in enumerate(change) if d)
            self._rate[s.index] = float(s.rate)
            self._scale[s.index] = self.area
        from lqa.engines.doi import conversions

        self._mass_action = conversions(model)
        for i, c in self._mass_action.items():
            if not c.split:  # dC/dt = k[A][B] is k / V per pair of bodies per second
                self._scale[i] = 1.0 / c.volume
        for i, r in enumerate(model.rules):
            self._open[i] = bool(r.is_open)
        self._dn = [sum(d for _, d in ch) for ch in self._change]  # bodies a firing adds (or takes)
        # Which channels' propensities a change of each type touches.
        self._depends: list[list[int]] = [[] for _ in range(self._ntypes)]
        for i, take in enumerate(self._take):
            for k, _ in take:
                self._depends[k].append(i)
        self._affected = [sorted({j for k, _ in ch for j in self._depends[k]}) for ch in self._change]
        self._dm = [0.0] * nrules
        self._update_dm()
        self.a = [self._propensity(i) for i in range(nrules)]

        self.events = np.zeros(nrules, dtype=np.int64)
        self.invariants = Invariants()
        self.invariants.mass_start = self.total_mass()
        self._exp: list[float] = []
        self._uni: list[float] = []
        self._ie = self._iu = _BUFFER  # drawn on the first firing
        self.total_bodies = sum(n)

    # ---- kinetics ------------------------------------------------------------------------------
    def _update_dm(self) -> None:
        """The mass one firing of each open rule adds (> 0) or takes away (< 0), at today's masses."""
        m = self.mass
        self._dm = [sum(d * m[k] for k, d in ch) if op else 0.0 for ch, op in zip(self._change, self._open)]

    def _propensity(self, i: int) -> float:
        """k times the number of distinct sets of reactant bodies (times the area for a source)."""
        a = self._rate[i] * self._scale[i]
        n = self.n
        for k, m in self._take[i]:
            c = n[k]
            if c < m:
                return 0.0
            if m == 1:
                a *= c
            elif m == 2:
                a *= c * (c - 1) / 2
            else:
                try:
                    a *= float(math.comb(c, m))
                except OverflowError:
                    return math.inf
        return a

    def _refill(self) -> None:
        self._exp = self.rng.standard_exponential(_BUFFER).tolist()
        self._uni = self.rng.random(_BUFFER).tolist()
        self._ie = self._iu = 0

    def _advance(self, t_end: float) -> None:
        """Fire reactions, one at a time, up to the time ``t_end`` (exactly)."""
        a, n, events = self.a, self.n, self.events
        take, change, affected, rate, scale = self._take, self._change, self._affected, self._rate, self._scale
        dn, dm, is_open = self._dn, self._dm, self._open
        nrules = len(a)
        fired = [0] * nrules
        clock = self._clock
        total = self.total_bodies
        budget = MAX_FIRINGS_PER_STEP
        exp, uni, ie, iu = self._exp, self._uni, self._ie, self._iu
        try:
            while True:
                a0 = 0.0
                for x in a:
                    a0 += x
                if not a0 > 0.0:
                    break
                if math.isinf(a0):
                    raise PopulationLimit(f"a rule's propensity is infinite at t = {clock:g} s (a count of "
                                          "bodies to a high power): lower the counts or the rule's reactants")
                if ie >= _BUFFER or iu >= _BUFFER:
                    self._refill()
                    exp, uni, ie, iu = self._exp, self._uni, 0, 0
                tau = exp[ie] / a0
                ie += 1
                if clock + tau > t_end:
                    break  # memoryless: the wait restarts from t_end
                clock += tau
                target = uni[iu] * a0
                iu += 1
                r = 0
                acc = a[0]
                while acc <= target and r < nrules - 1:
                    r += 1
                    acc += a[r]
                while a[r] == 0.0:  # never fire a channel that cannot (rounding at the top end)
                    r -= 1
                for k, d in change[r]:
                    n[k] += d
                fired[r] += 1
                total += dn[r]
                if total > MAX_BODIES:
                    raise PopulationLimit(f"more than {MAX_BODIES} bodies at t = {clock:g} s: the population "
                                          "grows without bound; a run holds at most that many")
                for j in affected[r]:  # _propensity, inlined for the common one- and two-body cases
                    v = rate[j] * scale[j]
                    for k, m in take[j]:
                        c = n[k]
                        if c < m:
                            v = 0.0
                            break
                        if m == 1:
                            v *= c
                        elif m == 2:
                            v *= c * (c - 1) / 2
                        else:
                            v = self._propensity(j)
                            break
                    a[j] = v
                budget -= 1
                if not budget:
                    raise PopulationLimit(f"more than {MAX_FIRINGS_PER_STEP} firings in one step of "
                                          f"{self.dt:g} s (the rates sum to {a0:.3g} per second)")
        finally:
            self._ie, self._iu = ie, iu
            self.total_bodies = total
            for r, f in enumerate(fired):
                if f:
                    events[r] += f
                    if is_open[r]:
                        self.invariants.account(dm[r] * f)
        self._clock = t_end

    def step(self) -> None:
        """Run the reactions up to the end of the next reporting step, ``t + dt``."""
        t_end = (self.steps + 1) * self.dt
        self._advance(t_end)
        self.steps += 1
        self.t = t_end

    # ---- what a run reads ----------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        out = {t.name: int(c) for t, c in zip(self.model.types, self.n)}
        out["bonds"] = 0
        return out

    def observe(self, names=None) -> dict[str, float]:
        """Nothing to observe beyond the counts: no motion (ke), no bonds (rings, enclosed).

        Asked for one of those anyway (a caller that wants every column), it is 0.
        """
        return {name: 0 for name in (names or ())}

    def frame(self) -> Frame:
        """Every body at the origin (positions have no meaning here), its type, no bonds."""
        kinds = np.repeat(np.arange(self._ntypes, dtype=np.int64), np.asarray(self.n, dtype=np.int64))
        return Frame(t=self.t, positions=np.zeros((kinds.size, 2)), angles=np.zeros(kinds.size), kinds=kinds,
                     bonds=np.zeros((0, 2), dtype=np.int64))

    def total_mass(self) -> float:
        return float(sum(c * m for c, m in zip(self.n, self.mass)))

    def propensities(self) -> dict[str, float]:
        """Each rule's propensity now (firings per second), by rule name.

        >>> from lqa.lang.parser import parse
        >>> from lqa.lang.source import Source
        >>> m = parse(Source("m", "world well-mixed { size 10 x 5 }\\ntype K\\ntype S\\ntype L { mass 2 }\\n"
        ...                  "place 3 K random\\nplace 5 S random\\nmake: K + 2S -> K + L @ 2\\n"
        ...                  "feed: 0 -> S @ 0.1\\ndecay: L -> 2S @ 1\\n"))
        >>> WellMixedEngine(m).propensities()     # 2 x 3 x C(5, 2); 0.1 x 50; 1 x 0
        {'make': 60.0, 'feed': 5.0, 'decay': 0.0}
        """
        return {r.display_name: float(a) for r, a in zip(self.model.rules, self.a)}

    def meta(self) -> dict:
        return {"method": METHOD, "reactor_area": self.area,
                "propensities": "spontaneous k n_A; contact k prod C(n_T, m_T); source k area; "
                                "mass-action k n_A n_B / V",
                **({"mass_action": [c.as_json(self.model) for c in self._mass_action.values()]}
                   if self._mass_action else {})}

    # ---- perturbations -------------------------------------------------------------------------
    def _changed(self) -> None:
        self.total_bodies = sum(self.n)
        self.a = [self._propensity(i) for i in range(len(self.a))]

    def add_bodies(self, type_name: str, count: int, within: float | None = None,
                   center: tuple[float, float] = (0.0, 0.0)) -> float:
        """``count`` more bodies of a type (``place N T random``); returns the mass added."""
        if within is not None:
            raise ValueError("a well-mixed reactor has no positions: place bodies 'random'")
        k = self.model.type_index(type_name)
        count = max(0, int(count))
        if self.total_bodies + count > MAX_BODIES:
            raise ValueError(f"placing {count} {type_name} would make more than {MAX_BODIES} bodies")
        self.n[k] += count
        self._changed()
        return count * self.mass[k]

    def remove_bodies(self, type_name: str, count: int, nearest: str | None = None) -> float:
        """Up to ``count`` bodies of a type taken out (all alike: which ones is no question here)."""
        if nearest is not None:
            raise ValueError("a well-mixed reactor has no positions: 'nearest' has no meaning")
        k = self.model.type_index(type_name)
        count = min(max(0, int(count)), self.n[k])
        self.n[k] -= count
        self._changed()
        return count * self.mass[k]

    def set_value(self, name: str, value: float) -> None:
        """``RULE.rate`` (from now on: the process is memoryless) or ``TYPE.mass`` (of the bodies there too)."""
        target, _, key = name.rpartition(".")
        if key == "rate":
            for i, r in enumerate(self.model.rules):
                if r.name == target or r.display_name == target:
                    if not value >= 0 or math.isinf(value):
                        raise ValueError(f"a rate must be a finite number of at least 0, not {value:g}")
                    self._rate[i] = float(value)
                    self._changed()
                    return
            raise ValueError(f"no rule named '{target}'")
        if key == "mass" and target in {t.name for t in self.model.types}:
            if not value > 0:
                raise ValueError(f"a mass must be positive, not {value:g}")
            self.mass[self.model.type_index(target)] = float(value)
            self._update_dm()
            return
        raise ValueError(f"'{name}' cannot change in a well-mixed reactor: the values are RULE.rate and TYPE.mass")


# ---- pictures: a bar a type (positions have no meaning) ---------------------------------------
def _nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 5 x 10^k at or above ``x``.

    >>> _nice_ceiling(230), _nice_ceiling(400), _nice_ceiling(0)
    (500.0, 500.0, 10.0)
    """
    if x <= 10:
        return 10.0
    p = 10.0 ** math.floor(math.log10(x))
    return next(m * p for m in (1, 2, 5, 10) if m * p >= x)


def _make_painter_class():
    """:class:`WellMixedPainter`, built on first use so the engine never imports PIL for a run without pictures."""
    from PIL import ImageDraw

    from lqa.drawing.draw import TEXT_COLOR, Painter

    class WellMixedPainter(Painter):
        """Snapshots, movies and the live view of a well-mixed reactor: the liquid painter's strip
        (time, title, counts), and in the arena a bar for each type, as tall as its count, on a
        scale (1, 2 or 5 x 10^k) that grows with the largest count seen."""

        def __init__(self, model: Model, pixels: int = 600, resample: str = "lanczos") -> None:
            super().__init__(model, pixels=pixels, resample=resample)
            self._top = 10.0

        def palette_colors(self) -> list:
            return list(dict.fromkeys(super().palette_colors() + [TEXT_COLOR]))[:256]

        def _draw_bodies(self, frame: Frame):
            arena = self._arena_bg.copy()
            d = ImageDraw.Draw(arena)
            w, h = arena.size
            n = np.bincount(np.asarray(frame.kinds, dtype=np.int64), minlength=len(self.model.types))
            self._top = max(self._top, _nice_ceiling(float(n.max()) if n.size else 0.0))
            base, top = h * 0.92, h * 0.06
            slot = w / max(len(n), 1)
            ss = self._ss
            self._labels = []  # (x, y, text, anchor) in the arena's own pixels, drawn by render at 1x
            for i, c in enumerate(n.tolist()):
                x0, x1 = slot * (i + 0.2), slot * (i + 0.8)
                y = base - (base - top) * c / self._top
                d.rectangle((x0, y, x1, base), fill=self._fill[i], outline=self._edge[i], width=max(1, ss))
                cx = (x0 + x1) / 2 / ss
                self._labels += [(cx, y / ss - 3, str(c), "md"), (cx, base / ss + 3, self.model.types[i].name, "ma")]
            d.line((0, base, w, base), fill=TEXT_COLOR, width=max(1, ss))
            self._labels.append((4, top / ss, f"scale {self._top:g}", "lm"))
            return arena

        def render(self, frame: Frame, counts=None):
            im = super().render(frame, counts)
            d = ImageDraw.Draw(im)
            x0, y0 = self.arena_box[:2]
            for x, y, text, anchor in self._labels:
                d.text((x0 + x, y0 + y), text, font=self.font, fill=TEXT_COLOR, anchor=anchor)
            return im

    return WellMixedPainter


def __getattr__(name: str):
    if name == "WellMixedPainter":
        cls = _make_painter_class()
        globals()[name] = cls
        return cls
    raise AttributeError(name)
