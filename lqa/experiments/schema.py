"""An experiment file (YAML) to an :class:`Experiment`: the model, the points to run and the seeds.

Errors are located in the YAML file, ``FILE:LINE:COL: message`` with the line
and a caret, from the marks yaml keeps on every node; every error of the file
is reported at once.

>>> e = parse_experiment({"model": "models/decay.lqa", "time": 5, "seeds": 2,
...                       "grid": {"decay.rate": [0.1, 0.2]}, "zip": {"world.brownian": [1, 2], "A.mass": [1, 1]}})
>>> e.seeds, [p for p in e.points()][:2]
([1, 2], [{'decay.rate': 0.1, 'world.brownian': 1.0, 'A.mass': 1.0}, {'decay.rate': 0.1, 'world.brownian': 2.0, 'A.mass': 1.0}])
"""
from __future__ import annotations

import difflib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from lqa.lang.limits import LIMITS, MAX_SWEEP_POINTS, MAX_SWEEP_RUNS, MAX_SWEEP_SEEDS, MAX_TIME, MAX_WORKERS
from lqa.lang.overrides import parse_value
from lqa.lang.paths import path_problem
from lqa.lang.source import LqaError, ModelErrors, Source, Span
from lqa.experiments.summary import SUMMARY_FUNCTIONS, Summary, parse_summary

# key -> what it holds, for messages and the docs
KEYS = {
    "model": "the model file (relative to the current folder, or else to the experiment file's folder)",
    "time": "simulated seconds per run (default 100)",
    "every": "seconds between rows of counts.csv (default 1)",
    "seeds": "a list of seeds, or a number N for seeds 1..N (default: the model's seed)",
    "window": "[START, END]: the part of each run the summary averages over (default the whole run)",
    "summary": "a list of time-course summaries per run and type: peak(I), peak_time(I), final(R), time_to(I >= 50)",
    "scale": "log or linear: the x axis of the sweep figures, for every swept name or as NAME: log "
             "(default: log where the values are log-spaced)",
    "grid": "NAME: [values]: every combination of the lists is a point",
    "zip": "NAME: [values]: lists taken together, one point per position (all of one length)",
    "set": "NAME: value: overrides for every point",
    "events": "a list of event strings ('at 100: remove 50% L'), added to every run",
    "out": "the folder the runs and summary.csv go to (default runs/EXPERIMENT-NAME)",
    "scheduler": "the address of a Dask scheduler (tcp://host:8786); default: local worker processes",
    "workers": "local worker processes (default: one per core)",
    "dt": "time step in seconds for every run (default: the model's)",
    "max_move": "sub-stepping limit as for lqa run --max-move (default auto)",
    "iterations": "pymunk solver iterations (default: the model's)",
}


class ExperimentErrors(ModelErrors):
    """The errors of an experiment file, located in it."""


@dataclass
class Experiment:
    """What a sweep runs: a model, points (override sets), seeds, and how to run and summarise."""

    path: str
    model: str
    time: float = 100.0
    every: float = 1.0
    seeds: list[int] = field(default_factory=list)
    window: tuple[float, float] | None = None
    grid: dict[str, list[float]] = field(default_factory=dict)
    zip: dict[str, list[float]] = field(default_factory=dict)
    set: dict[str, float] = field(default_factory=dict)
    events: list[str] = field(default_factory=list)
    summary: list[Summary] = field(default_factory=list)  # peak(I), final(R), ... per run
    scale: dict[str, str] = field(default_factory=dict)  # swept name -> "log" or "linear", where given
    out: str = ""
    scheduler: str | None = None
    workers: int | None = None
    options: dict[str, Any] = field(default_factory=dict)
    # where each key and item sits in the file, for errors found later (a bad name, a bad event)
    marks: dict[tuple, Span] = field(default_factory=dict, repr=False)
    text: str = field(default="", repr=False)

    @property
    def swept(self) -> list[str]:
        """The names that vary between points, grid first."""
        return list(self.grid) + list(self.zip)

    def points(self) -> list[dict[str, float]]:
        """Every point: each combination of the grid, each with each row of the zip."""
        grid = [dict(zip(self.grid, combo)) for combo in itertools.product(*self.grid.values())] or [{}]
        n = len(next(iter(self.zip.values()))) if self.zip else 0
        rows = [{k: v[i] for k, v in self.zip.items()} for i in range(n)] or [{}]
        return [{**g, **z} for g in grid for z in rows]

    @property
    def summary_window(self) -> tuple[float, float]:
        return self.window if self.window is not None else (0.0, self.time)

    def error(self, message: str, where: tuple, hint: str | None = None) -> ExperimentErrors:
        """An error located at a key or item of the file (``where`` is its path of keys)."""
        return ExperimentErrors(Source(self.path, self.text), [LqaError(message, self.marks.get(where), hint)])


def _span(node: yaml.Node) -> Span:
    a, b = node.start_mark, node.end_mark
    return Span(a.line + 1, a.column + 1, b.line + 1, b.column + 1 if b.line == a.line else a.column + 2)


def _marks(node: yaml.Node, path: tuple, out: dict) -> None:
    """The span of every key (path + ("key",)) and value (path) in the document."""
    out[path] = _span(node)
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = k.value if isinstance(k, yaml.ScalarNode) else str(k)
            out[path + (key, "key")] = _span(k)
            _marks(v, path + (key,), out)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            _marks(item, path + (i,), out)


def _shape_problem(text: str) -> tuple[str, Span] | None:
    """Nesting deeper than MAX_YAML_DEPTH, more than MAX_YAML_NODES values once aliases are expanded (a
    "billion laughs" file), or an alias inside what it names: found from yaml's events, which it reads
    without recursion, before the recursive composer and the schema see the document."""
    from lqa.lang.limits import MAX_YAML_DEPTH, MAX_YAML_NODES

    sizes: dict[str, int] = {}  # anchor -> values under it, aliases expanded
    opened: list[tuple[str | None, int]] = []  # the lists and mappings not closed yet: (anchor, total before)
    total = 0
    for ev in yaml.parse(text, Loader=yaml.SafeLoader):
        at = Span(ev.start_mark.line + 1, ev.start_mark.column + 1)
        if isinstance(ev, yaml.AliasEvent):
            if any(anchor == ev.anchor for anchor, _ in opened):
                return f"the alias *{ev.anchor} stands for a list or mapping that holds it (a recursive alias)", at
            total += sizes.get(ev.anchor, 1)
        elif isinstance(ev, (yaml.ScalarEvent, yaml.CollectionStartEvent)):
            total += 1
            if isinstance(ev, yaml.ScalarEvent) and ev.anchor:
                sizes[ev.anchor] = 1
            if isinstance(ev, yaml.CollectionStartEvent):
                opened.append((ev.anchor, total - 1))
                if len(opened) > MAX_YAML_DEPTH:
                    return (f"lists and mappings are nested more than {MAX_YAML_DEPTH} deep here; an experiment "
                            f"needs 3 (grid: NAME: [values])"), at
        elif isinstance(ev, yaml.CollectionEndEvent):
            anchor, before = opened.pop()
            if anchor:
                sizes[anchor] = total - before
        if total > MAX_YAML_NODES:
            return (f"the file holds more than {MAX_YAML_NODES} values once its aliases are expanded; "
                    f"an experiment needs far fewer"), at
    return None


def read_experiment(path: str | Path) -> Experiment:
    """Read and check an experiment file; raises :class:`ExperimentErrors` located in it."""
    from lqa.lang.limits import MAX_YAML_BYTES
    from lqa.lang.paths import path_problem

    p = Path(path)
    problem = path_problem(str(path))
    if problem:
        raise ExperimentErrors(Source(str(path), ""), [LqaError(f"cannot read the experiment: {problem}")])
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_YAML_BYTES + 1)
        if len(raw) > MAX_YAML_BYTES:
            raise ExperimentErrors(Source(str(path), ""), [LqaError(
                f"the experiment file is larger than {MAX_YAML_BYTES} bytes; an experiment needs far fewer")])
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:  # located at the byte, as a model that is not UTF-8 is
        from lqa.lang.loader import _not_utf8

        src, errors = _not_utf8(str(path), raw, err.start)
        errors[0].message = errors[0].message.replace("the model is", "the experiment file is")
        raise ExperimentErrors(src, errors) from None
    except OSError as err:
        shown = str(path) if str(path) == str(path).strip() else repr(str(path))  # ' ' must show as a name
        raise ExperimentErrors(Source(shown, ""), [LqaError(
            f"cannot read the experiment: {err.strerror if isinstance(err, OSError) else err}")]) from None
    src = Source(str(path), text)
    try:
        shape = _shape_problem(text)
        if shape is not None:
            raise ExperimentErrors(src, [LqaError(shape[0], shape[1])])
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        span = Span(mark.line + 1, mark.column + 1) if mark is not None else None
        if mark is None and isinstance(getattr(err, "position", None), int):  # a ReaderError: a character, by index
            before = text[:err.position]
            span = Span(before.count("\n") + 1, err.position - (before.rfind("\n") + 1) + 1)
        raise ExperimentErrors(src, [LqaError(f"not valid YAML: {getattr(err, 'problem', None) or err}", span)]) from None
    marks: dict = {}
    if node is not None:
        _marks(node, (), marks)
    return parse_experiment(data, str(path), text, marks)


def _close(word: str, choices) -> str | None:
    c = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.5)
    return f"did you mean '{c[0]}'?" if c else None


def parse_experiment(data: Any, path: str = "<experiment>", text: str = "", marks: dict | None = None) -> Experiment:
    """The schema checks on loaded YAML (or a dict written in Python); every error at once."""
    marks = marks or {}
    errors: list[LqaError] = []
    at = lambda *where: marks.get(where) or marks.get(where[:-1] if where and where[-1] == "key" else where)  # noqa: E731

    def err(message: str, where: tuple, hint: str | None = None) -> None:
        errors.append(LqaError(message, at(*where), hint))

    def number(value, where, positive=False, whole=False, minimum=None):
        label = where[1] if where[0] in ("grid", "zip", "set") else where[0]
        if isinstance(value, str):  # '1/60' and '1e-3' as the language and --set write them
            try:
                value = parse_value(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            err(f"'{label}' needs a number, not {value!r}", where)
            return None
        if positive and value <= 0:
            err(f"'{label}' must be positive, not {value:g}", where)
            return None
        if whole and value != int(value):
            err(f"'{label}' takes a whole number, not {value:g}", where)
            return None
        if minimum is not None and value < minimum:
            err(f"'{label}' must be at least {minimum}, not {value:g}", where)
            return None
        return int(value) if whole else float(value)

    if not isinstance(data, dict):
        errors.append(LqaError("an experiment file is a YAML mapping: 'model: FILE', 'time: T', 'grid: ...'",
                               marks.get(()) or Span(1, 1)))
        raise ExperimentErrors(Source(path, text), errors)
    for key in data:
        if key not in KEYS:
            err(f"unknown key '{key}'", (key, "key"), _close(str(key), KEYS) or "keys: " + ", ".join(KEYS))
    e = Experiment(path=path, model="", marks=marks, text=text)
    if "model" not in data:
        errors.append(LqaError("an experiment needs 'model: FILE.lqa'", marks.get(()) or Span(1, 1)))
    elif not isinstance(data["model"], str):
        err("'model' is the path of a .lqa file", ("model",))
    elif path_problem(data["model"]):
        err(f"'model': {path_problem(data['model'])}", ("model",))
    else:
        e.model = data["model"]
    for key in ("time", "every"):  # as lqa run's --time and --every
        if key in data:
            v = number(data[key], (key,), positive=True)
            if v is not None and v > MAX_TIME:
                err(f"'{key}' must be at most {MAX_TIME:g} s, not {v:g}", (key,))
            elif v is not None:
                setattr(e, key, v)
    seeds = data.get("seeds")
    if seeds is not None:
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                err(f"'seeds: N' runs seeds 1..N and needs N >= 1, not {seeds}", ("seeds",))
            elif seeds > MAX_SWEEP_SEEDS:
                err(f"'seeds: N' runs seeds 1..N, and a sweep takes at most {MAX_SWEEP_SEEDS} seeds, not {seeds}",
                    ("seeds",))
            else:
                e.seeds = list(range(1, seeds + 1))
        elif isinstance(seeds, list) and seeds:
            if len(seeds) > MAX_SWEEP_SEEDS:
                err(f"a sweep takes at most {MAX_SWEEP_SEEDS} seeds, not {len(seeds)}", ("seeds",))
                seeds = []
            for i, s in enumerate(seeds):
                v = number(s, ("seeds", i), whole=True, minimum=0)
                problem = LIMITS["seed"].problem(v) if v is not None else None
                if problem:
                    err(f"a seed {problem}", ("seeds", i))
                elif v is not None:
                    e.seeds.append(v)
            if len(set(e.seeds)) != len(e.seeds):
                err("a seed is listed twice", ("seeds",))
        else:
            err("'seeds' is a list of seeds ([1, 2, 3]) or a number N for seeds 1..N", ("seeds",))
    if "window" in data:
        w = data["window"]
        if not (isinstance(w, list) and len(w) == 2):
            err("'window' is [START, END] in seconds", ("window",))
        else:
            a, b = number(w[0], ("window", 0), minimum=0), number(w[1], ("window", 1))
            if a is not None and b is not None:
                if b <= a:
                    err(f"the window ends ({b:g}) before it starts ({a:g})", ("window",))
                elif a >= e.time:
                    err(f"the window starts at {a:g} s, after the runs end (time: {e.time:g})", ("window",))
                else:
                    e.window = (a, b)
    for key in ("grid", "zip"):
        block = data.get(key)
        if block is None:
            continue
        if not isinstance(block, dict) or not block:
            err(f"'{key}' maps names to lists of values: '{key}: {{world.brownian: [10, 15]}}'", (key,))
            continue
        target = e.grid if key == "grid" else e.zip
        for name, values in block.items():
            if not isinstance(values, list) or not values:
                err(f"'{name}' needs a list of values, such as [0.005, 0.01]", (key, name))
                continue
            got = [number(v, (key, name, i)) for i, v in enumerate(values)]
            first: dict[float, int] = {}
            for i, v in enumerate(got):
                if v is not None and v in first and key == "grid":  # one point, run and counted once
                    j = first[v]
                    err(f"'{name}' lists {v:g} twice (item {j + 1} is {values[j]!r}, item {i + 1} is "
                        f"{values[i]!r}): each value is one point", (key, name, i))
                    got[i] = None
                elif v is not None:
                    first.setdefault(v, i)
            if all(v is not None for v in got):
                target[str(name)] = got
        if key == "zip" and len({len(v) for v in e.zip.values()}) > 1:
            lengths = ", ".join(f"{n}: {len(v)}" for n, v in e.zip.items())
            err(f"the lists of 'zip' are taken together and must be of one length ({lengths})", ("zip", "key"))
        elif key == "zip" and e.zip:
            rows: dict[tuple, int] = {}
            for i, row in enumerate(zip(*e.zip.values())):
                if row in rows:
                    err(f"rows {rows[row] + 1} and {i + 1} of 'zip' are the same point "
                        f"({', '.join(f'{n} = {v:g}' for n, v in zip(e.zip, row))}): each point is run once",
                        ("zip", next(iter(e.zip)), i))
                rows.setdefault(row, i)
    if "set" in data:
        block = data["set"]
        if not isinstance(block, dict):
            err("'set' maps names to values: 'set: {world.brownian: 10}'", ("set",))
        else:
            for name, v in block.items():
                got = number(v, ("set", name))
                if got is not None:
                    e.set[str(name)] = got
    for name in e.grid:
        if name in e.zip:
            err(f"'{name}' is in both 'grid' and 'zip'", ("zip", name, "key"))
    for name in e.set:
        if name in e.grid or name in e.zip:
            err(f"'{name}' is swept and also fixed by 'set'", ("set", name, "key"))
    n_points = math.prod(len(v) for v in e.grid.values()) * (len(next(iter(e.zip.values()))) if e.zip else 1)
    if n_points > MAX_SWEEP_POINTS:
        err(f"the grid and zip make {n_points} points; a sweep runs at most {MAX_SWEEP_POINTS}",
            ("grid" if e.grid else "zip", "key"))
    elif n_points * max(len(e.seeds), 1) > MAX_SWEEP_RUNS:
        err(f"{n_points} points x {len(e.seeds)} seeds make {n_points * len(e.seeds)} runs; a sweep makes at most "
            f"{MAX_SWEEP_RUNS}", ("seeds",))
    if "events" in data:
        evs = data["events"]
        if not isinstance(evs, list) or not all(isinstance(x, str) for x in evs):
            err("'events' is a list of strings such as 'at 150: remove 50% L'", ("events",))
        else:
            for i, x in enumerate(evs):
                if any(c in x for c in "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"):  # what splits lines
                    err("an event is one line, 'at T: ACTION'; this string holds a line break", ("events", i))
            e.events = list(evs)
    if "summary" in data:
        items = data["summary"]
        items = [items] if isinstance(items, str) else items
        if not isinstance(items, list) or not items:
            err("'summary' is a list such as [peak(I), peak_time(I), final(R), time_to(I >= 50)]", ("summary",))
        else:
            seen: dict[str, int] = {}
            for i, item in enumerate(items):
                where = ("summary", i) if isinstance(data["summary"], list) else ("summary",)
                try:
                    got = parse_summary(item if isinstance(item, str) else repr(item))
                except ValueError as problem:
                    word = str(item).split("(")[0].strip()
                    err(str(problem), where, _close(word, SUMMARY_FUNCTIONS)
                        if isinstance(item, str) and "(" in item and word not in SUMMARY_FUNCTIONS else None)
                    continue
                if got.text in seen:
                    err(f"'{got.text}' is listed twice (items {seen[got.text] + 1} and {i + 1})", where)
                    continue
                seen[got.text] = i
                e.summary.append(got)
    if "scale" in data:
        sc = data["scale"]
        if isinstance(sc, str):
            if sc not in ("log", "linear"):
                err(f"'scale' is log or linear, not {sc!r}", ("scale",))
            else:
                e.scale = {n: sc for n in e.swept}
        elif isinstance(sc, dict) and sc:
            for name, v in sc.items():
                if str(name) not in e.swept:
                    err(f"'scale' names '{name}', which is not swept", ("scale", name, "key"),
                        _close(str(name), e.swept) or ("swept: " + ", ".join(e.swept) if e.swept else None))
                elif v not in ("log", "linear"):
                    err(f"the scale of '{name}' is log or linear, not {v!r}", ("scale", name))
                else:
                    e.scale[str(name)] = v
        else:
            err("'scale' is log or linear, or maps swept names to it: 'scale: {infection.rate: log}'", ("scale",))
        for name, v in e.scale.items():
            values = e.grid.get(name) or e.zip.get(name) or []
            if v == "log" and any(x <= 0 for x in values):
                err(f"'{name}' takes values <= 0, which a log scale cannot show", ("scale",) if isinstance(sc, str)
                    else ("scale", name))
    if "out" in data:
        if not isinstance(data["out"], str) or not data["out"]:
            err("'out' is a folder path", ("out",))
        elif path_problem(data["out"]):
            err(f"'out': {path_problem(data['out'])}", ("out",))
        else:
            e.out = data["out"]
    if not e.out:
        e.out = str(Path("runs") / (Path(path).stem if path and not path.startswith("<") else "sweep"))
    if "scheduler" in data and data["scheduler"] is not None:
        if not isinstance(data["scheduler"], str):
            err("'scheduler' is the address of a Dask scheduler, such as tcp://127.0.0.1:8786", ("scheduler",))
        else:
            e.scheduler = data["scheduler"]
    if "workers" in data:
        e.workers = number(data["workers"], ("workers",), whole=True, minimum=1)
        if e.workers is not None and e.workers > MAX_WORKERS:
            err(f"'workers' starts that many local processes, and a sweep takes at most {MAX_WORKERS}, "
                f"not {e.workers}", ("workers",))
    for key in ("dt", "iterations"):  # the ranges of lqa run's --dt and --iterations
        if key in data:
            v = number(data[key], (key,), positive=True, whole=key == "iterations")
            problem = LIMITS[key].problem(v) if v is not None else None
            if problem:
                err(f"'{key}' {problem}", (key,))
            elif v is not None:
                e.options[key] = v
    if "max_move" in data:
        v = data["max_move"]
        if v == "auto":
            e.options["max_move"] = "auto"
        else:
            got = number(v, ("max_move",), minimum=0)
            if got is not None:
                e.options["max_move"] = got or None
    if errors:
        raise ExperimentErrors(Source(path, text), errors)
    return e
