"""Perturbations during a run: ``at T [every P]: ACTION``, applied through the engine interface.

What is engine-neutral lives here, once for every engine: when each event
fires, what a name such as ``decay`` or ``place.S`` means (the vocabulary of
:mod:`lqa.lang.overrides`), the checks a changed model must pass, the mass books
(``mass_added``, ``mass_removed``), events.csv, and the recovery time after a
damage event. An engine only implements ``add_bodies``, ``remove_bodies`` and
``set_value`` (see :class:`lqa.engines.base.Engine`).

>>> from lqa import load_text
>>> from lqa.engines import make_engine
>>> m = load_text("world { size 10 x 10 }\\ntype A { mass 2 }\\nplace 10 A random\\nat 0.5: place 5 A random\\n"
...               "at 1: remove 40% A\\n")
>>> sim = make_engine(m, seed=1)
>>> books = EventRunner(m, sim, time=2)
>>> while sim.t < 2:
...     books.apply_due(); sim.step()
>>> [(r["t"], r["added"], r["removed"]) for r in books.rows], sim.counts()["A"]
([(0.5, 5, 0), (1.0, 0, 6)], 9)
>>> sim.invariants.mass_added, sim.invariants.mass_removed
(10.0, 12.0)
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lqa.lang.model import Event, Model
from lqa.lang.source import LqaError, Span
from lqa.lang.suggest import unknown_type

EVENTS_CSV = "events.csv"
EVENT_COLUMNS = ("t", "event", "added", "removed", "refused", "mass_added", "mass_removed", "mass")
# Names that --set accepts but that cannot change while a run goes on (the time grid, the random stream,
# the shapes that pymunk has built).
FIXED_DURING_RUN = {"world.dt", "world.seed"}
FIXED_TYPE_KEYS = {"size", "sensor"}


class EventError(Exception):
    """An event that cannot be applied: the run stops as failed, saying which event and why."""


def fixed_during_run(model: Model, name: str) -> str | None:
    """Why ``name`` cannot be an event's target, or None if it can."""
    from lqa.lang.overrides import resolve

    t = resolve(model, name)
    if name in FIXED_DURING_RUN or (t.kind == "type" and t.key in FIXED_TYPE_KEYS):
        return f"'{name}' is fixed once a run has started; set it before the run with --set {name}=VALUE"
    return None


# ---- lqa check of the events: called by the loader after lqa.lang.check.check -------------------
def _blank_spans(text: str, spans) -> str:
    """``text`` with each span's characters turned to spaces (newlines kept), so positions stay right.

    >>> from lqa.lang.source import Span
    >>> _blank_spans("ab\\ncd\\nef\\n", [Span(2, 1, 2, 2), Span(3, 1, 3, 3)])
    'ab\\n d\\n\\n'
    """
    starts = [0]
    for i, c in enumerate(text):
        if c == "\n":
            starts.append(i + 1)
    chars = list(text)
    for sp in spans:
        if not sp or not sp.line or sp.line > len(starts):
            continue
        a = starts[sp.line - 1] + sp.column - 1
        end_line = sp.end_line or sp.line
        b = (starts[end_line - 1] + sp.end_column - 1) if end_line <= len(starts) and sp.end_column else len(text)
        for i in range(a, min(b, len(chars))):
            if chars[i] != "\n":
                chars[i] = " "
    # A line left blank is emptied: the text of 5000 events read again is 5000 newlines, not 5000 lines of spaces.
    return "\n".join(line if line.strip() else "" for line in "".join(chars).split("\n"))


def events_view(model: Model, text: str | None = None) -> Model:
    """The model that an event's ``NAME = V`` is checked against: without its events and placements.

    Their statements are blanked in the text too (``text``, when given, is that blanked text, made
    once), so a parameter's re-parse reads neither. A value an event sets cannot change how the bodies
    were laid out (sizes, the arena and dt are fixed during a run), so the check of one event costs the
    types and rules only: not a parse of every other event (``lqa check`` was quadratic in the events)
    nor a new layout of the bodies.
    """
    from dataclasses import replace as _replace

    if text is None:
        text = _blank_spans(model.text, [ev.span for ev in model.events] + [p.span for p in model.placements])
        text = text.rstrip() + "\n"  # events at the end of a file leave nothing to read again
    return _replace(model, text=text, events=(), placements=())


def set_value_problem(model: Model, name: str, value: float, view: Model | None = None) -> str | None:
    """Why ``NAME = value`` cannot be set on ``model``, or None: the one check of an event's value and of
    ``--set NAME=VALUE`` (the value's own type and range in :func:`lqa.lang.overrides.apply_overrides`,
    then the checks of the model it makes). ``view`` is :func:`events_view` of the model, if made already.
    """
    from lqa.lang.limits import LIMITS
    from lqa.lang.overrides import OverrideError, apply_overrides, resolve
    from lqa.lang.source import ModelErrors

    try:
        if resolve(model, name).kind == "place":  # a count of bodies, reached by adding or removing them
            apply_overrides(model, {name: value}, check_result=False)  # a whole number, as --set wants
            problem = LIMITS["count"].problem(value)
            return f"{name} {problem}" if problem else None
        apply_overrides(view if view is not None else events_view(model), {name: value})
    except OverrideError as err:
        return str(err)
    except ModelErrors as err:
        first = err.errors[0]
        where = f" (line {first.span.line})" if first.span else ""
        return f"after this event the model is not valid: {first.message}{where}"
    return None


def _every_span(model: Model, ev) -> Span:
    """Where the period of ``at T every P:`` is written (the event's span if it cannot be found)."""
    from lqa.lang.source import Source

    line = Source(model.path, model.text).line(ev.span.line) if ev.span.line else ""
    col = line.find("every", max(ev.span.column - 1, 0))
    if col < 0:
        return ev.span
    rest = line[col + 5:]
    start = col + 5 + (len(rest) - len(rest.lstrip()))
    end = line.find(":", start)
    return Span(ev.span.line, start + 1, ev.span.line, (end if end > start else len(line)) + 1)


def check_events(model: Model) -> list[LqaError]:
    """``at T: ...`` statements: times, known types and names, amounts that make sense."""
    from lqa.lang.limits import LIMITS, MAX_EVENTS
    from lqa.lang.overrides import OverrideError, resolve

    errs: list[LqaError] = []
    names = {t.name for t in model.types}
    if len(model.events) > MAX_EVENTS:
        errs.append(LqaError(f"a model holds at most {MAX_EVENTS} events, not {len(model.events)}",
                             model.events[MAX_EVENTS].span, "use 'every' for an event that repeats"))
    view: Model | None = None  # made once, for every NAME = V
    seen: dict[tuple[str, float], str | None] = {}  # the same value set twice is checked once
    for ev in model.events:
        if ev.time < 0:
            errs.append(LqaError(f"an event time cannot be negative, not {ev.time:g}", ev.span))
        if ev.every is not None and ev.every <= 0:
            errs.append(LqaError(f"'every' needs a positive period in seconds, not {ev.every:g}", ev.span))
        elif ev.every is not None and LIMITS["every"].problem(ev.every):
            errs.append(LqaError(f"the period of 'every' {LIMITS['every'].problem(ev.every)}", _every_span(model, ev),
                                 "an event fires at most once a step"))
        if ev.action in ("place", "remove"):
            if ev.type not in names:
                errs.append(unknown_type(model, ev.type, ev.type_span))
            if ev.nearest is not None and ev.nearest not in names:
                errs.append(unknown_type(model, ev.nearest, ev.nearest_span))
            if ev.percent and not 0 <= ev.count <= 100:
                errs.append(LqaError(f"a percentage lies between 0 and 100, not {ev.count:g}", ev.span))
            elif not ev.percent and (ev.count < 0 or ev.count != int(ev.count)):
                errs.append(LqaError(f"a count of bodies is a whole number of 0 or more, not {ev.count:g}", ev.span,
                                     "for a share of them write a percentage: 'remove 50% L'"))
            if ev.at is not None:
                errs.append(LqaError("an event places its bodies at random: write 'random' or "
                                     "'random within R of (x, y)'", ev.span))
            if ev.region is not None:  # it parsed, but was dropped: the bodies went anywhere in the arena
                errs.append(LqaError("an event places its bodies at random in the arena, or 'random within R of "
                                     "(x, y)'; a region ('in box ...', 'in disc ...') is not taken by events",
                                     ev.region.span or ev.span, "write 'random within R of (x, y)'"))
            if ev.within is not None and ev.within <= 0:
                errs.append(LqaError("'random within R' needs a positive radius", ev.span))
        else:
            try:
                resolve(model, ev.name)
            except OverrideError as err:
                errs.append(LqaError(err.message, ev.name_span, err.hint))
                continue
            why = fixed_during_run(model, ev.name)
            if why:
                errs.append(LqaError(why, ev.name_span))
            elif ev.action == "step" and resolve(model, ev.name).kind == "place" and not float(ev.value).is_integer():
                # a count of bodies stepped by a fraction is never a count: refused here, not mid-run
                whole = round(ev.value) if math.isfinite(ev.value) else 1
                errs.append(LqaError(f"{ev.name} counts bodies: step it by a whole number, not {ev.value:g}", ev.span,
                                     f"'{ev.name} += {whole}' adds {whole} bodies"))
            elif ev.action == "set":
                if view is None:
                    view = events_view(model)
                key = (ev.name, ev.value)
                if key not in seen:
                    seen[key] = set_value_problem(model, ev.name, ev.value, view)
                if seen[key]:
                    errs.append(LqaError(seen[key], ev.span))
    return errs


@dataclass(frozen=True)
class Occurrence:
    """One firing of an event: at which step (and time), in which order."""

    step: int
    t: float
    order: int
    event: Event


def firings(events: tuple[Event, ...], time: float) -> int:
    """How many times the events fire in a run of ``time``: counted, not listed.

    >>> from lqa.lang.model import Event
    >>> firings((Event(1.0, "set", every=0.5), Event(3.0, "set")), 2.0)
    3
    """
    n = 0
    for ev in events:
        if ev.time > time + 1e-9:
            continue
        n += 1 + (int(math.floor((time + 1e-9 - ev.time) / ev.every)) if ev.every else 0)
    return n


def firings_problem(model: Model, time: float) -> str | None:
    """Why a run of ``time`` cannot plan the model's events (more firings than a run takes), or None."""
    from lqa.lang.limits import MAX_EVENT_FIRINGS

    n = firings(model.events, time)
    if n <= MAX_EVENT_FIRINGS:
        return None
    busiest = max(model.events, key=lambda ev: firings((ev,), time))
    where = f"{model.path}:{busiest.span.line}: " if busiest.span.line else ""
    return (f"{where}the events fire {n} times in a run of {time:g}, more than the {MAX_EVENT_FIRINGS} a run "
            f"takes ('{busiest.text}' fires {firings((busiest,), time)} times): give 'every' a longer period "
            "or the run a shorter --time")


def occurrences(events: tuple[Event, ...], dt: float, time: float) -> list[Occurrence]:
    """Every firing of the events up to ``time``, on the step grid, in order (ties: file order).


    >>> from lqa.lang.model import Event
    >>> [o.t for o in occurrences((Event(1.0, "set", every=0.5),), 0.25, 2.0)]
    [1.0, 1.5, 2.0]
    """
    out = []
    for i, ev in enumerate(events):
        k = 0
        while True:
            when = ev.time + (k * ev.every if ev.every else 0.0)
            if when > time + 1e-9:
                break
            step = int(math.ceil(when / dt - 1e-9))
            out.append(Occurrence(step, step * dt, i, ev))
            if not ev.every:
                break
            k += 1
    return sorted(out, key=lambda o: (o.step, o.order, o.t))


class EventRunner:
    """Applies a model's events to an engine at their times, and keeps the books."""

    def __init__(self, model: Model, engine, time: float):
        self.model = model  # what the values are now: changed by each NAME = V event
        self.engine = engine
        self.horizon = time
        problem = firings_problem(model, time)  # a run's plan is listed whole: bounded before it is made
        if problem:
            raise EventError(problem)
        self.queue = occurrences(model.events, engine.dt, time)
        self._next = 0
        self._last: tuple[int, int] = (-1, -1)  # (step, order) of the last applied occurrence
        self.rows: list[dict] = []
        # Values events set by name (decay.rate = 1e-12): a parameter event re-reads the model's text,
        # which knows nothing of them, so they are laid on again unless the parameter now sets them.
        self._named: dict[str, float] = {}
        # What a NAME = V makes from the values set so far, checked once: 'at 0 every 0.01: k = 2' checks
        # its model at the first firing only. The checks read the model without events and placements.
        self._view_text = events_view(model).text
        self._made: dict[tuple, tuple[Model, list, dict]] = {}

    def extend(self, time: float) -> None:
        """Plan the occurrences up to ``time`` too (a simulation stepped from Python has no end)."""
        if time <= self.horizon:
            return
        self.horizon = max(time, 2 * self.horizon + 10.0)
        later = [o for o in occurrences(self.model.events, self.engine.dt, self.horizon)
                 if (o.step, o.order) > self._last]
        self.queue, self._next = later, 0

    def apply_due(self) -> None:
        """Apply every event whose step has come (call between steps, before sampling)."""
        while self._next < len(self.queue) and self.queue[self._next].step <= self.engine.steps:
            occ = self.queue[self._next]
            self._next += 1
            self._last = (occ.step, occ.order)
            try:
                self.apply(occ.event)
            except EventError as err:
                raise EventError(f"event '{occ.event.text}' at t = {self.engine.t:g}: {err}") from None

    def apply(self, ev: Event) -> dict:
        """Apply one event now; returns its events.csv row."""
        eng, inv = self.engine, self.engine.invariants
        before = eng.counts()
        mass0 = eng.total_mass()
        added_mass = removed_mass = 0.0
        if ev.action == "place":
            added_mass = self._add(ev.type, int(ev.count), ev.within, ev.center)
        elif ev.action == "remove":
            n = int(round(before[ev.type] * ev.count / 100)) if ev.percent else int(ev.count)
            removed_mass = self._remove(ev.type, n, ev.nearest)
        else:
            added_mass, removed_mass = self._set(ev)
        inv.mass_added += added_mass
        inv.mass_removed += removed_mass
        after = eng.counts()
        added = sum(max(0, after[k] - before[k]) for k in after if k != "bonds")
        removed = sum(max(0, before[k] - after[k]) for k in after if k != "bonds")
        # 'place N X' in a crowded arena may find room for fewer than N: the rest are refused
        refused = max(0, int(ev.count) - added) if ev.action == "place" else 0
        row = {"t": eng.t, "event": ev.text, "added": added, "removed": removed, "refused": refused,
               "mass_added": added_mass,
               "mass_removed": removed_mass, "mass": eng.total_mass()}
        self.rows.append(row)
        # The books must close at once: mass now = before + added - removed.
        if not math.isclose(row["mass"], mass0 + added_mass - removed_mass, rel_tol=1e-9, abs_tol=1e-9):
            raise EventError(f"the engine's mass moved by {row['mass'] - mass0:g} but the event accounts "
                             f"{added_mass - removed_mass:g}")
        return row

    def _add(self, type_name: str, count: int, within, center) -> float:
        return float(self.engine.add_bodies(type_name, count, within=within, center=center)) if count else 0.0

    def _remove(self, type_name: str, count: int, nearest) -> float:
        n = min(count, self.engine.counts()[type_name])
        return float(self.engine.remove_bodies(type_name, n, nearest=nearest)) if n > 0 else 0.0

    def _view(self, model: Model) -> Model:
        return events_view(model, self._view_text)

    def _make(self, target, name: str, value: float) -> tuple[Model, list, dict]:
        """The model after ``name = value``, checked as --set checks it, the values to tell the engine, and
        the values set by name after it. Raises OverrideError or ModelErrors."""
        from dataclasses import replace as _replace

        from lqa.lang.check import check
        from lqa.lang.overrides import apply_overrides, get_value
        from lqa.lang.source import ModelErrors, Source

        named = dict(self._named)
        view = self._view(self.model)
        if target.kind == "param":
            # What the parameter sets: the values that differ between the text read with its old
            # value and with its new one. The values set by name before keep theirs otherwise.
            before = apply_overrides(view, {name: get_value(self.model, name)}, check_result=False)
            after = apply_overrides(view, {name: value}, check_result=False)
            changes = _changed_values(before, after)
            for n, _ in changes:
                named.pop(n, None)
            new = after
        else:
            new = apply_overrides(view, {name: value}, check_result=False)
            changes = [(name, value)]
            named[name] = value
        if named:
            new = apply_overrides(new, named, check_result=False)
        errors = check(new)  # types and rules: the bodies are laid out already
        if errors:
            raise ModelErrors(Source(self.model.path, self.model.text), errors)
        # The text, events and placements the run started with: the next parameter event reads them.
        new = _replace(new, text=self.model.text, events=self.model.events, placements=self.model.placements)
        return new, changes, named

    def _set(self, ev: Event) -> tuple[float, float]:
        """``NAME = V`` / ``NAME += V``: resolve the name, check the changed model, tell the engine."""
        from lqa.lang.overrides import OverrideError, apply_overrides, get_value, resolve
        from lqa.lang.source import ModelErrors

        try:
            target = resolve(self.model, ev.name)
            if target.kind == "place":  # the count of a type's bodies: add or remove to reach it
                have = self.engine.counts()[target.owner]
                want = have + ev.value if ev.action == "step" else ev.value
                if want < 0 or want != int(want):
                    raise EventError(f"{ev.name} would become {want:g}, not a count of bodies")
                diff = int(want) - have
                if diff > 0:
                    return self._add(target.owner, diff, None, (0.0, 0.0)), 0.0
                return 0.0, self._remove(target.owner, -diff, None)
            now = get_value(self.model, ev.name)
            value = now + ev.value if ev.action == "step" else ev.value
            if value == now:  # already so (a set-event firing again, += 0): nothing to check or tell the engine
                return 0.0, 0.0
            state = (tuple((p.name, p.value) for p in self.model.params), tuple(sorted(self._named.items())),
                     ev.name, value)
            if state not in self._made:
                self._made[state] = self._make(target, ev.name, value)
            new, changes, self._named = self._made[state]
            self._named = dict(self._named)
        except OverrideError as err:
            raise EventError(str(err)) from None
        except ModelErrors as err:
            e = err.errors[0]
            raise EventError(e.message + (f" ({e.hint})" if e.hint else "")) from None
        # A parameter stands for every value it sets: the engine is told each of those that changed.
        mass0 = self.engine.total_mass()
        for name, v in changes:
            try:
                why = fixed_during_run(new, name)
                if why:
                    raise ValueError(why)
                self.engine.set_value(name, v)
            except (ValueError, NotImplementedError) as err:
                raise EventError(str(err)) from None
        self.model = new
        dm = self.engine.total_mass() - mass0  # S.mass = V changes the mass of every S body
        return (dm, 0.0) if dm >= 0 else (0.0, -dm)


def _changed_values(old: Model, new: Model) -> list[tuple[str, float]]:
    """The names (other than parameters) whose values differ between two models."""
    from lqa.lang.overrides import get_value, valid_names

    params = {p.name for p in old.params}
    out = []
    unnamed = [f"{r.name}.rate" for r in old.rules if r.name.startswith("rule#")]
    for name in valid_names(old) + unnamed:
        if name in params or name.startswith("place."):
            continue
        a, b = get_value(old, name), get_value(new, name)
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            out.append((name, b))
    return out


def write_events_csv(folder: Path, rows: list[dict]) -> None:
    """events.csv beside counts.csv: a row per applied event."""
    with open(Path(folder) / EVENTS_CSV, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(EVENT_COLUMNS)
        for r in rows:
            w.writerow([f"{round(r['t'], 9):.12g}", r["event"], r["added"], r["removed"], r["refused"],
                        f"{r['mass_added']:.12g}", f"{r['mass_removed']:.12g}", f"{r['mass']:.12g}"])


def recovery(rows: list[dict], t: list[float], enclosed: list[float]) -> list[dict]:
    """For each damage event (a ``remove``): was the catalyst enclosed just before, did the event break the
    enclosure, and how long until it was enclosed again: ``recovery_time`` is 0 if it held, None if it
    was not enclosed before or never was again.

    >>> rows = [{"t": 2.0, "event": "at 2: remove 3 L nearest K"}]
    >>> recovery(rows, [0, 1, 2, 3, 4, 5], [0, 1, 0, 0, 1, 1])[0]["recovery_time"]
    2.0
    """
    tt = np.asarray(t, dtype=float)
    on = np.nan_to_num(np.asarray(enclosed, dtype=float)) > 0
    out = []
    for r in rows:
        if not r["event"].split(":", 1)[-1].strip().startswith("remove"):
            continue
        te = r["t"]
        before = np.flatnonzero(tt < te - 1e-9)
        at = np.flatnonzero(tt >= te - 1e-9)
        was = bool(on[before[-1]]) if before.size else False
        # A break: enclosed at the last sample before the damage, not at the first one after it.
        broken = bool(was and at.size and not on[at[0]])
        rec: float | None = None if not was else 0.0
        if broken:
            again = at[on[at]]
            rec = float(tt[again[0]] - te) if again.size else None
        out.append({"t": te, "event": r["event"], "enclosed_before": was, "broken": broken, "recovery_time": rec})
    return out
