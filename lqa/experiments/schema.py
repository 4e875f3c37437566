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

from lqa.source import LqaError, ModelErrors, Source, Span
from lqa.overrides import parse_value

# key -> what it holds, for messages and the docs
KEYS = {
    "model": "the model file (relative to the current folder, or else to the experiment file's folder)",
    "time": "simulated seconds per run (default 100)",
    "every": "seconds between rows of counts.csv (default 1)",
    "seeds": "a list of seeds, or a number N for seeds 1..N (default: the model's seed)",
    "window": "[START, END]: the part of each run the summary averages over (default the whole run)",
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


def read_experiment(path: str | Path) -> Experiment:
    """Read and check an experiment file; raises :class:`ExperimentErrors` located in it."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ExperimentErrors(Source(str(path), ""), [LqaError(
            f"cannot read the experiment: {err.strerror if isinstance(err, OSError) else err}")]) from None
    src = Source(str(path), text)
    try:
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        span = Span(mark.line + 1, mark.column + 1) if mark is not None else None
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
    else:
        e.model = data["model"]
    if "time" in data:
        e.time = number(data["time"], ("time",), positive=True) or e.time
    if "every" in data:
        e.every = number(data["every"], ("every",), positive=True) or e.every
    seeds = data.get("seeds")
    if seeds is not None:
        if isinstance(seeds, int) and not isinstance(seeds, bool):
            if seeds < 1:
                err(f"'seeds: N' runs seeds 1..N and needs N >= 1, not {seeds}", ("seeds",))
            e.seeds = list(range(1, seeds + 1))
        elif isinstance(seeds, list) and seeds:
            for i, s in enumerate(seeds):
                v = number(s, ("seeds", i), whole=True, minimum=0)
                if v is not None:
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
            if all(v is not None for v in got):
                target[str(name)] = got
        if key == "zip" and len({len(v) for v in e.zip.values()}) > 1:
            lengths = ", ".join(f"{n}: {len(v)}" for n, v in e.zip.items())
            err(f"the lists of 'zip' are taken together and must be of one length ({lengths})", ("zip", "key"))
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
    if "events" in data:
        evs = data["events"]
        if not isinstance(evs, list) or not all(isinstance(x, str) for x in evs):
            err("'events' is a list of strings such as 'at 150: remove 50% L'", ("events",))
        else:
            e.events = list(evs)
    if "out" in data:
        if not isinstance(data["out"], str) or not data["out"]:
            err("'out' is a folder path", ("out",))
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
    for key in ("dt", "iterations"):
        if key in data:
            v = number(data[key], (key,), positive=True, whole=key == "iterations")
            if v is not None:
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
