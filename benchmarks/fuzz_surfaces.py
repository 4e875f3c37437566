"""Fuzz every surface of lqa: model text, the command line, experiment YAML, damaged folders, signals.

Written independently of ``benchmarks/fuzz.py`` (which fuzzes model text in-process). Here every input
is one ``lqa`` command in a fresh folder, run as a process of its own with a time limit and a memory
limit, and judged by what a user sees:

- exit 0 (for ``run``: run.json says ``completed``; for ``sweep``: every summary.csv row points at a
  folder of its own that holds that run), or
- exit 1 or 2 with a message (``FILE:LINE:COL: ...`` for a file's content, ``lqa CMD: ...`` or argparse's
  usage line for the command line) and no ``Traceback`` on stderr, or
- a run that stops ``unstable`` or at a ``limit``, its reason in run.json,
- for signals: exit 130 / 143 / 129 for SIGINT / SIGTERM / SIGHUP and no process of it left behind.

Anything else is a finding: a traceback, an unlocated message, a run that ``failed``, a hang (no end
within ``--timeout``; such an input is retried once with three times the time before it counts), lost
data (two summary rows on one folder, a row whose folder does not hold its run), a worker left alive.
Findings are de-duplicated by a signature (the exception's type and last frame, or the surface and the
message with its numbers blanked) and written to ``--out/findings/NNN-slug/`` with the input files, the
command (``repro.sh``), its stdout and stderr. ``--out/summary.json`` has the counts per surface.

    python benchmarks/fuzz_surfaces.py --minutes 20 --seed 1 --out /tmp/fuzz20
    python benchmarks/fuzz_surfaces.py --minutes 3 --surface model,yaml --out /tmp/f3

Inputs come from generators that know the language: models are built from the grammar's statements
(``grammars/lqa.lark``) with the keys and ranges of ``lqa/lang/keys.py`` and ``lqa/lang/limits.py``
(values inside, at and beyond each range), for each engine; the shipped models and experiment files
are mutated (bytes flipped, tokens deleted or duplicated, grammar keywords inserted, numbers replaced
by extremes). The command line is generated from ``lqa.cli``'s own argument parser.

Inputs run one at a time (``--jobs 2`` at most: the machine has two cores). By default each input is
a fork of this process with lqa already imported (``--spawn``: a fresh ``python -m lqa`` instead); the
signals surface always starts a fresh ``python -m lqa``, since start-up is what it tests.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import random
import re
import resource
import shlex
import shutil
import signal
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SURFACES = ("model", "cli", "yaml", "folders", "signals")
MEMORY_LIMIT = 3 << 30  # bytes of address space per input: a runaway allocation is a MemoryError, not a swap storm
TAG_VAR = "LQA_FUZZ_TAG"  # every process an input starts inherits it: how leftovers are found in /proc

# Numbers that sit at, beyond or far beyond a range; written as the language and YAML allow.
EXTREMES = ("0", "-0", "-1", "1", "0.5", "1e12", "-1e12", "1e13", "1e-12", "-1e-12", "1e-320", "1e400", "nan",
            "inf", "-inf", "1/0", "0/0", "9" * 40, "9223372036854775807", "9223372036854775808", "-9223372036854775809",
            "1e6", "1e9", "1e5", "100000", "60000", "3000", "1000", "1001", "1024", "1e-5", "1e-6", "180", "181",
            "2.5", "3.5", "1/60", "1e308", "0x10", "1_000", "+1", "--1", "1e", ".", "1.2.3")
# Strings for command-line values and YAML scalars: paths, names, empties, odd characters.
LONG = "a" * 300
ODD_STRINGS = ("", " ", "x", "-", "--", ",", ",,", "A", "A,B", "S=substrate", "S=nothing", "=", "A=", "é", "→",
               "\u2028", LONG, f"{LONG}/b", "/proc/x", "/proc/x/y", "/dev/null", "/", ".", "..", "m.lqa",
               "tcp://[::1", "tcp://127.0.0.1:1", "garbage", "runs", "out/../out", "a b", "*", "$HOME", "~")


# ---- the grammar and the key table ---------------------------------------------------------------------

def grammar_keywords() -> list[str]:
    """Every keyword and punctuation literal of grammars/lqa.lark (the tokens a mutation may insert)."""
    text = (ROOT / "grammars" / "lqa.lark").read_text(encoding="utf-8")
    words = set(re.findall(r'"([^"\\\s]+)"', text))
    words |= {"circle", "square", "triangle", "->", "→", "+=", ">=", "<=", "==", "!=", "%", ";", "\n"}
    return sorted(words)


def _limits():
    from lqa.lang.limits import LIMITS

    return LIMITS


def number_for(rnd: random.Random, limit: str | None, p_wild: float = 0.05) -> str:
    """A number for an item with range ``limit``: mostly inside, sometimes at an end, sometimes an extreme."""
    roll = rnd.random()
    if limit is None or roll < p_wild:
        return rnd.choice(EXTREMES)
    r = _limits()[limit]
    lo, hi = r.lo, min(r.hi, 1e6)
    if roll < 2 * p_wild:  # an end, or just beyond one
        x = rnd.choice((r.lo, r.hi, r.hi * 1.001 + 1, r.lo - 1))
        return str(int(x)) if r.whole or float(x).is_integer() else f"{x:g}"
    if r.whole:
        return str(rnd.randint(int(lo), int(min(hi, lo + 20))))
    small = {"size": (3, 20), "shape": (0.2, 0.8), "dt": (0.005, 0.05), "damping": (0.1, 0.9),
             "rate": (0.01, 3), "brownian": (0, 15), "within": (1, 5), "sensor": (0.5, 2)}
    a, b = small.get(limit, (lo, min(hi, max(lo, 1) * 10)))
    x = rnd.uniform(a, b)
    return rnd.choice((f"{x:.3g}", f"{round(x * 4)}/4" if x > 0.25 else f"{x:.2e}"))


def pick(rnd: random.Random, good: tuple, odd: tuple, p_odd: float = 0.05):
    """One of ``good``, or now and then (``p_odd``) one of ``odd``."""
    return rnd.choice(odd if odd and rnd.random() < p_odd else good)


# Models at the edges the language's limits guard (issue 17's list and its neighbours): each a template
# with one slot, filled with a number drawn from around and beyond the limit it tests.
PROBES = (
    ("world lattice {{ size {n} x {n} }}\ntype A\nplace 3 A random\n", ("100", "4472", "60000", "1e5", "1e12")),
    ("world lattice {{ size 10 x 10 }}\ntype A\ntype B\nplace 5 A random\nA + B -> B + B in moore {n}\n",
     ("1", "2", "50", "3000", "99999")),
    ("world lattice {{ size 10 x 10 }}\ntype A {{ valence 2 }}\nplace 9 A random\nA^n + A -> A^(n+1) rebond moore {n}\n",
     ("1", "3", "500", "100000")),
    ("world lattice {{ size 10 x 10 }}\ntype A\ntype B\nplace 5 A random\nA -> A + B @ 1 put in moore {n}\n",
     ("1", "4", "3000")),
    ("world {{ size 10 x 10 }}\ntype A\nplace 5 A random\nat 0 every {n}: place 1 A random\n",
     ("1", "0.01", "1e-5", "1e-12", "0")),
    ("world {{ size 10 x 10 }}\ntype A\nplace 5 A random\nr: A -> A @ 1\nat 0 every {n}: r.rate = 2\n",
     ("0.5", "1e-5", "1e-9")),
    ("world {{ size 10 x 10 }}\ntype A\nplace 5 A random\nat 0.5: place.A = {n}\n", ("3", "3.5", "-1", "1e12")),
    ("world {{ size 10 x 10 }}\ntype A {{ valence 2; angle stiffness {n} }}\nplace 6 A random\nA^n + A -> A^(n+1)\n",
     ("1", "1e3", "1e6", "1e11")),
    ("world {{ size 10 x 10 }}\ntype A\nplace 10 A random\nA + A -> A + A + A open @ {n}\n", ("1", "100", "1e6")),
    ("world {{ size 10 x 10 }}\ntype A\n0 -> A @ {n}\n", ("0.1", "1e3", "1e6")),
    ("world {{ size {n} x {n} }}\n", ("1", "10", "1e5")),
    ("world {{ size 20 x 20 }}\ntype A\nplace {n} A random\n", ("10", "1000", "100000", "1000000")),
    ("world {{ size 10 x 10 }}\ntype A {{ shape circle {n} }}\nplace 2 A random\n", ("0.001", "5", "1e4")),
)


def probe_model(rnd: random.Random) -> tuple[str, str]:
    """A model from PROBES with its slot filled (a listed value, or an extreme); and what it probes."""
    template, values = rnd.choice(PROBES)
    n = rnd.choice(values) if rnd.random() < 0.8 else rnd.choice(EXTREMES)
    text = template.format(n=n)
    if rnd.random() < 0.1:  # many events: the check's cost in their number
        text += "".join(f"at {i / 10:g}: place 1 A random\n" for i in range(rnd.choice((100, 500, 2000))))
    return text, f"probe {template.splitlines()[-1][:40]!r} with {n}"


ENGINE_HEADERS = {"liquid": "world", "lattice": "world lattice", "well-mixed": "world well-mixed"}


def gen_model(rnd: random.Random, engine: str | None = None) -> str:
    """A model written from the grammar's statements: a world, types, places, rules (plain, open, bonds,
    lattice neighbourhoods), params, events, walls and obstacles, with the keys of ``lqa.lang.keys``
    that the chosen engine takes (and now and then one it does not), numbers mostly within their ranges."""
    from lqa.lang.keys import KEYS, engines_taking

    engine = engine or rnd.choice(("liquid", "liquid", "lattice", "well-mixed"))
    lines: list[str] = []
    if rnd.random() < 0.3:
        lines.append(f'model "{pick(rnd, ("fuzz", "é → x"), ("", "a" * 300))}"')
    params = []
    if rnd.random() < 0.3:
        for i in range(rnd.randint(1, 3)):
            params.append(f"p{i}")
            lines.append(f"param p{i} = {number_for(rnd, 'rate')}")
    world = []
    for key in (k for k in KEYS if k.owner == "world"):
        takes = engine in engines_taking(key)
        if rnd.random() < (0.45 if takes else 0.04):
            if key.name == "size":
                side = rnd.choice((6, 8, 10, 12, 20)) if engine != "liquid" else rnd.uniform(6, 18)
                w = f"{side:.3g}" if rnd.random() > 0.1 else number_for(rnd, "size", 1.0)
                world.append(f"size {w} x {side:.3g}")
            elif key.name == "boundary":
                world.append(f"boundary {pick(rnd, ('walls', 'circle', 'none'), ('torus', 'x'))}")
            elif key.name == "brownian" and rnd.random() < 0.2:
                world.append("brownian off")
            elif key.name == "gravity":
                world.append(f"gravity {number_for(rnd, 'gravity')} {number_for(rnd, 'gravity')}")
            elif key.name == "kick":
                world.append(f"kick {pick(rnd, ('force', 'velocity'), ('both',))}")
            elif key.limit:
                val = rnd.choice(params) if params and rnd.random() < 0.1 else number_for(rnd, key.limit)
                world.append(f"{key.name} {val}")
    if "size" not in " ".join(world) and rnd.random() < 0.8:
        world.append("size 10 x 10")
    rnd.shuffle(world)
    lines.append(ENGINE_HEADERS[engine] + " { " + rnd.choice(("; ", "\n  ")).join(world) + " }")
    names = rnd.sample(["A", "B", "C", "S", "L", "K", "X", "Y"], rnd.randint(1, 4))
    bonding = []
    for name in names:
        items = []
        for key in (k for k in KEYS if k.owner == "type"):
            takes = engine in engines_taking(key)
            if rnd.random() >= (0.3 if takes else 0.03):
                continue
            if key.name == "shape":
                items.append(f"shape {rnd.choice(('circle', 'square', 'triangle'))} {number_for(rnd, 'shape')}")
            elif key.name == "mass":
                items.append("mass 1" if rnd.random() < 0.8 else f"mass {number_for(rnd, 'mass')}")
            elif key.name == "valence":
                items.append(f"valence {rnd.choice(('1', '2', '2', '3', number_for(rnd, 'valence')))}")
                bonding.append(name)
            elif key.name == "bond":
                items.append(rnd.choice(("bond pin", f"bond spring {number_for(rnd, 'bond_frequency')} "
                                         f"{number_for(rnd, 'bond_damping')}",
                                         f"bond slide {number_for(rnd, 'bond_length')} {number_for(rnd, 'bond_length')}")))
            elif key.name == "angle":
                tail = rnd.choice(("", f" rest {number_for(rnd, 'angle')}", f" min {number_for(rnd, 'angle')}"))
                items.append(f"angle stiffness {rnd.choice(('1', '10', number_for(rnd, None)))}{tail}")
            elif key.name == "color":
                items.append(f'color "{pick(rnd, ("#1f77b4", "#d62728"), ("red", "", "#zzzzzz"))}"')
            elif key.name in ("passes", "displaces"):
                items.append(f"{key.name} {', '.join(rnd.sample(names, rnd.randint(1, len(names))))}")
            elif key.name == "moves":
                items.append(f"moves {pick(rnd, ('holes', 'step', 'fixed'), ('fly',))}")
            elif key.name == "brownian" and rnd.random() < 0.2:
                items.append("brownian off")
            elif key.limit:
                items.append(f"{key.name} {number_for(rnd, key.limit)}")
        rnd.shuffle(items)
        body = (" { " + "; ".join(items) + " }") if items or rnd.random() < 0.5 else ""
        lines.append(f"type {name}{body}")
    per = 60 if engine != "well-mixed" else 200
    for name in names:
        if rnd.random() < 0.8:
            n = rnd.choice((str(rnd.randint(0, per // len(names))), str(rnd.randint(0, per // len(names))),
                            number_for(rnd, "count")))
            where = rnd.choice(("random", "random", f"at ({rnd.uniform(-3, 3):.2g}, {rnd.uniform(-3, 3):.2g})",
                                f"random within {number_for(rnd, 'within')} of (0, 0)", "random in disc 3",
                                "random in box 4 x 2 at (1, 1)", "random in box (-2, -2) (2, 2)"))
            lines.append(f"place {n} {name} {where}")
    if engine == "liquid" and rnd.random() < 0.15:
        lines.append(rnd.choice(("wall (-3, 0) (3, 0) thickness 0.3", "obstacle circle 0.4 at (0, 2) (1, 3)",
                                 "obstacle polygon (0, 0) (2, 0) (1, 2)", "obstacle box (-1, -1) (1, 1) friction 1",
                                 f"wall (0, 0) (0, 0) thickness {number_for(rnd, None)}")))
    for _ in range(rnd.randint(0, 5)):
        a, b, c, d = (rnd.choice(names) for _ in range(4))
        rate = f" @ {rnd.choice(params) if params and rnd.random() < 0.3 else number_for(rnd, 'rate')}"
        kind = rnd.random()
        label = f"r{rnd.randint(0, 99)}: " if rnd.random() < 0.4 else ""
        if kind < 0.25:
            rule = f"{a} -> {b}{rate}"
        elif kind < 0.5:
            rule = f"{a} + {b} -> {c} + {d}" + (rate if rnd.random() < 0.5 else "")
        elif kind < 0.6:
            rule = rnd.choice((f"0 -> {a}{rate}", f"{a} -> 0{rate}", f"{a} ->{rate}",
                               f"{a} -> 2{a}{rate} open", f"{a} + {a} -> {a} + {a} + {a} open"))
        elif kind < 0.72 and bonding:
            x = rnd.choice(bonding)
            guard = rnd.choice(("", f" where ring >= {number_for(rnd, 'ring')}", " where angle >= 90",
                                f" where ring >= 4, angle >= {number_for(rnd, 'angle')}"))
            rule = f"{x}^n + {x} -> {x}^(n+1){guard}"
        elif kind < 0.82 and bonding:
            x, y = rnd.choice(bonding), rnd.choice(bonding)
            rule = rnd.choice((f"{x} + {y} -> {x}.{y}", f"{x}.{y} -> {x} + {y}{rate}"))
        elif engine == "lattice":
            hood = f"{rnd.choice(('moore', 'vonneumann', 'anywhere', 'hexagon'))}" \
                   f"{rnd.choice(('', ' 2', ' ' + number_for(rnd, None)))}"
            rule = rnd.choice((f"{a} + {b} -> {c}{rate} in {hood}", f"{a} -> {b} + {c}{rate} put in {hood}, anywhere",
                               f"{a}^n + {a} -> {a}^(n+1) rebond {hood}"))
        else:
            rule = f"{a} + 2{b} -> {a} + {c}" + rnd.choice(("", " in disc 3", " in box 2 x 2 at (1, 1)", rate))
        lines.append(label + rule)
    for _ in range(rnd.choice((0, 0, 0, 1, 2))):
        at = rnd.choice(("0", "0.5", "1", number_for(rnd, None)))
        every = rnd.choice(("", "", f" every {rnd.choice(('0.5', '1', number_for(rnd, None)))}"))
        target = rnd.choice((f"world.brownian", f"place.{names[0]}", f"{names[0]}.mass", "x.rate", "p0"))
        action = rnd.choice((f"place {rnd.randint(0, 20)} {names[0]} random", f"remove 50% {names[0]}",
                             f"remove 3 {names[0]} nearest {names[-1]}", f"{target} = {number_for(rnd, None)}",
                             f"{target} += {number_for(rnd, 'brownian')}"))
        lines.append(f"at {at}{every}: {action}")
    if rnd.random() < 0.2:
        lines.insert(rnd.randint(0, len(lines)), "# a comment")
    return "\n".join(lines) + "\n"


def mutate_bytes(rnd: random.Random, data: bytes, keywords: list[str]) -> bytes:
    """The data with 1-4 edits: bytes flipped, tokens deleted or duplicated, keywords inserted, numbers
    replaced by extremes, lines duplicated or cut."""
    for _ in range(rnd.randint(1, 4)):
        kind = rnd.random()
        if not data:
            data = rnd.choice(keywords).encode()
            continue
        if kind < 0.3:
            nums = list(re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?(/\d+)?", data))
            if nums:
                m = rnd.choice(nums)
                data = data[:m.start()] + rnd.choice(EXTREMES).encode() + data[m.end():]
                continue
        if kind < 0.4:  # a byte flipped (any bit: NUL, 0xff and the rest of non-UTF-8 come this way)
            i = rnd.randrange(len(data))
            data = data[:i] + bytes([data[i] ^ (1 << rnd.randrange(8))]) + data[i + 1:]
        elif kind < 0.6:  # a token deleted or duplicated
            toks = list(re.finditer(rb"[A-Za-z_][A-Za-z0-9_.]*|\d[\d.e/-]*|->|\S", data))
            if toks:
                m = rnd.choice(toks)
                repl = b"" if rnd.random() < 0.5 else m.group() + b" " + m.group()
                data = data[:m.start()] + repl + data[m.end():]
        elif kind < 0.75:  # a grammar keyword inserted
            i = rnd.randint(0, len(data))
            data = data[:i] + (" " + rnd.choice(keywords) + " ").encode() + data[i:]
        elif kind < 0.9:  # a line duplicated or deleted
            lines = data.split(b"\n")
            i = rnd.randrange(len(lines))
            if rnd.random() < 0.5:
                lines.insert(i, lines[rnd.randrange(len(lines))])
            else:
                del lines[i]
            data = b"\n".join(lines)
        else:  # cut short
            data = data[: rnd.randint(0, len(data))]
    return data


def shrink_shipped(text: str) -> str:
    """A shipped model made small enough to run in a second or two: placements of at most 40 bodies, and a
    world of at most 200 a side (a source's bodies grow with the area: models/spheres-million.lqa's inflow
    fills its 2000 x 2000 box with 10^6 discs within seconds however few it places).

    >>> shrink_shipped("world spheres { size 2000 x 2000 }\\nplace 1000000 A random\\n")
    'world spheres { size 200 x 200 }\\nplace 40 A random\\n'
    """
    text = re.sub(r"^(place\s+)(\d+)", lambda m: m.group(1) + str(min(int(m.group(2)), 40)), text, flags=re.M)
    return re.sub(r"(\bsize\s+)(\d+)(\s*x\s*)(\d+)", lambda m: f"{m.group(1)}{min(int(m.group(2)), 200)}{m.group(3)}"
                  f"{min(int(m.group(4)), 200)}", text)


# ---- inputs ----------------------------------------------------------------------------------------------

@dataclass
class Case:
    """One input: files to write in a fresh folder, the ``lqa`` arguments, and what the judge should check."""

    surface: str
    argv: list[str]
    files: dict[str, bytes | None] = field(default_factory=dict)  # None: delete it (from a copied folder)
    folders: dict[str, str] = field(default_factory=dict)  # name in the work folder -> template to copy
    note: str = ""
    signal: int | None = None  # signals surface: send this ...
    delay: float = 0.0  # ... this many seconds after start
    entry: list[str] | None = None  # how lqa is started when it is a process of its own (signals)


SMALL = b"world { size 10 x 10; seed 1 }\ntype A\ntype B\nplace 20 A random\nab: A -> B @ 0.5\nba: B -> A @ 0.2\n"
SMALL_LATTICE = b"world lattice { size 10 x 10 }\ntype A\ntype B\nplace 20 A random\nab: A -> B @ 0.5\n"
SMALL_MIXED = b"world well-mixed { size 10 x 10 }\ntype A\ntype B\nplace 50 A random\nab: A -> B @ 0.5\n"
SMALL_YAML = b"model: m.lqa\ntime: 1\nseeds: 2\ngrid:\n  world.brownian: [1, 2]\nout: sw\n"


def _run_argv(model: str, engine: str, rnd: random.Random) -> list[str]:
    """A short ``lqa run`` of the model (steps on a lattice, seconds elsewhere)."""
    t = rnd.choice(("0.5", "1", "2")) if engine != "lattice" else rnd.choice(("3", "10"))
    return ["run", model, "--time", t, "--every", "0.5" if engine != "lattice" else "1", "--quiet", "--out", "r"]


def long_but_valid(value: str, most: float = 10.0) -> bool:
    """A run time that lqa takes and that would run for minutes (``1e5`` s of a model): not a hang to find."""
    try:
        x = float(__import__("fractions").Fraction(value.strip().strip("'\"")))
    except (ValueError, ZeroDivisionError, OverflowError):  # OverflowError: a fraction such as 1e400/3
        return False
    return most < x <= 1e9


def model_case(rnd: random.Random, keywords: list[str]) -> Case:
    """Model text: generated from the grammar, or a shipped model mutated; checked, or run briefly."""
    shipped = sorted((ROOT / "models").rglob("*.lqa"))
    roll = rnd.random()
    if roll < 0.2:
        text, note = probe_model(rnd)
        data = text.encode()
        engine = "lattice" if "world lattice" in text else "liquid"
    elif roll < 0.6:
        engine = rnd.choice(("liquid", "liquid", "lattice", "well-mixed"))
        data = gen_model(rnd, engine).encode()
        if rnd.random() < 0.35:
            data = mutate_bytes(rnd, data, keywords)
        note = f"generated ({engine})"
    else:
        src = rnd.choice(shipped)
        text = src.read_text(encoding="utf-8")
        engine = "lattice" if "world lattice" in text else "well-mixed" if "well-mixed" in text else "liquid"
        data = mutate_bytes(rnd, shrink_shipped(text).encode(), keywords)
        note = f"mutated {src.relative_to(ROOT)}"
    if rnd.random() < 0.45:
        argv = ["check", "m.lqa"]
    else:
        argv = _run_argv("m.lqa", engine, rnd)
        if note.startswith("probe"):  # long enough for a runaway to reach its stop
            argv[argv.index("--time") + 1] = "5" if engine != "lattice" else "20"
        if rnd.random() < 0.15 or (note.startswith("probe") and rnd.random() < 0.3):
            argv += rnd.choice((["--trajectory", "t.gsd"], ["--snapshot", "s.png", "--pixels", "100"],
                                ["--set", "world.brownian=3"], ["--seed", "7"]))
    return Case("model", argv, {"m.lqa": data}, note=note)


def cli_actions() -> dict[str, list]:
    """Each subcommand's options as lqa.cli's own parser declares them (view is a GUI: left out)."""
    import argparse as ap

    from lqa.cli import _parser

    sub = next(a for a in _parser()._actions if isinstance(a, ap._SubParsersAction))
    return {name: [a for a in p._actions if a.option_strings and "-h" not in a.option_strings]
            for name, p in sub.choices.items() if name != "view"}


# Values each option takes in a working command (by its dest in lqa.cli's parser); the rest are odd.
CLI_GOOD = {"time": ("0.5", "1", "2"), "seed": ("1", "7", "0"), "dt": ("0.01", "1/60", "0.05"), "every": ("0.5", "0.25"),
            "frame_every": ("0.5",), "pixels": ("100", "150"), "max_move": ("0", "1", "auto"), "iterations": ("5",),
            "threads": ("1", "2"), "overrides": ("world.brownian=2", "ab.rate=0.1", "place.A=5", "A.mass=1"),
            "window": ("0.5", "1"), "format": ("png", "svg"), "types": ("A", "A,B"), "roles": ("A=substrate",),
            "workers": ("1", "2"), "out": ("o", "sub/o", "r2"), "snapshot": ("s.png",), "movie": ("m.gif",),
            "trajectory": ("t.gsd",), "observe": ("clusters", "free(A)")}


def _cli_value(rnd: random.Random, dest: str = "", p_odd: float = 0.35) -> str:
    """A value for the option ``dest``: one that works (CLI_GOOD), or with probability ``p_odd`` an odd one."""
    if dest in CLI_GOOD and rnd.random() > p_odd:
        return rnd.choice(CLI_GOOD[dest])
    return rnd.choice((rnd.choice(EXTREMES), rnd.choice(ODD_STRINGS), rnd.choice(ODD_STRINGS),
                       f"{rnd.choice(('A', 'world', 'x', 'place'))}.{rnd.choice(('mass', 'brownian', 'rate', 'A', 'dt'))}"
                       f"={rnd.choice(EXTREMES)}", "1/60", "2", "0.5"))


def cli_case(rnd: random.Random, actions: dict[str, list]) -> Case:
    """A command line: a subcommand with options drawn from its parser, odd values, odd positionals."""
    cmd = rnd.choice(("check", "run", "run", "plot", "stats", "sweep", "bench"))
    files = {"m.lqa": rnd.choice((SMALL, SMALL, SMALL_LATTICE, SMALL_MIXED)), "exp.yaml": SMALL_YAML,
             "file.txt": b"not a folder\n"}
    folders = {}
    positional = {"check": ["m.lqa"], "run": ["m.lqa"], "plot": ["good-run"], "stats": ["good-run"],
                  "sweep": ["exp.yaml"], "bench": []}[cmd]
    if cmd in ("plot", "stats"):
        folders = {"good-run": "run", "good-sweep": "sweep"}
        positional = [rnd.choice(("good-run", "good-sweep", "file.txt", "missing", LONG, "/proc", "."))
                      for _ in range(rnd.choice((1, 1, 2)))]
    elif rnd.random() < 0.2:
        positional = [rnd.choice(ODD_STRINGS)] + (["m.lqa"] if rnd.random() < 0.3 else [])
    argv = [cmd, *positional]
    opts = actions[cmd]
    for _ in range(rnd.randint(0, 4)):
        a = rnd.choice(opts)
        flag = rnd.choice(a.option_strings)
        if a.nargs == 0:
            argv.append(flag)
        else:
            argv += [flag, rnd.choice(a.choices) if a.choices and rnd.random() < 0.5 else _cli_value(rnd, a.dest)]
    if rnd.random() < 0.1:
        argv.insert(rnd.randint(1, len(argv)), rnd.choice(("--", "-x", "--nope", "-", "--time=")))
    # keep valid runs short: a run or sweep whose time is not being fuzzed gets a short one, and a time
    # that is valid but long (--time 1e5) is made short too: a fuzzer with a time limit cannot wait for it
    for i, a in enumerate(argv[:-1]):
        if a == "--time" and long_but_valid(argv[i + 1]):
            argv[i + 1] = "2"
    if cmd == "run" and "--time" not in argv and not any(a.startswith("--time=") for a in argv):
        argv += ["--time", "1" if files["m.lqa"] != SMALL_LATTICE else "5"]
    if cmd == "run":
        argv += ["--quiet"] if "--out" in argv else ["--out", "r", "--quiet"]
    if cmd == "sweep" and "--workers" not in argv:
        argv += ["--workers", "1"]
    if cmd == "bench" and "--only" not in argv:  # a valid bench runs for minutes: fuzz its refusals only
        argv += ["--only", rnd.choice(("", ",", "nope", ",,x", " "))]
    return Case("cli", argv, files, folders)


def gen_yaml(rnd: random.Random, p_odd: float = 0.15) -> bytes:
    """An experiment file from the schema's keys (lqa.experiments.schema.KEYS): each value a valid one for
    the small models, or with probability ``p_odd`` an odd or extreme one; names that the model has and
    names it has not."""
    from lqa.experiments.schema import KEYS

    odd = lambda: rnd.random() < p_odd  # noqa: E731
    names = ["world.brownian", "ab.rate", "place.A", "ba.rate"]
    odd_names = ["A.mass", "r.rate", "world.dt", "nope.x", "A.size", "world.seed", "world", "ab"]

    def scalar():
        return rnd.choice((rnd.choice(EXTREMES), rnd.choice(EXTREMES), "'1/2'", "0.5", "1", "true", "null", "~", "''",
                           "[]", "{}", "'x'", '"\\0"', "0.10000000000001", "0.1", "1e9", "-5"))

    def values(n: int):
        if odd():
            return rnd.choice(("[" + ", ".join(scalar() for _ in range(rnd.randint(0, 3))) + "]", scalar(),
                               "[0.5, 0.5, '1/2']", "[0.1, 0.10000000000001]", "[1, 1.0]"))
        return "[" + ", ".join(rnd.sample(("0.25", "0.5", "1", "2", "'1/2'", "3"), n)) + "]"

    valid = {"time": ("0.5", "1", "2"), "seeds": ("1", "2", "[1, 2]", "[3]"), "out": ("sw",),
             "every": ("0.5", "0.25", "1"), "dt": ("0.01", "'1/60'", "0.05"), "max_move": ("0", "1", "auto"),
             "iterations": ("5", "10"), "window": ("[0, 1]", "[0.5, 1]"), "model": ("m.lqa",),
             "events": ("['at 0.5: remove 50% A']", "['at 0.5 every 0.25: place 3 A random']",
                        "['at 0.5: ab.rate = 2']")}
    wild = {"model": ("missing.lqa", LONG, "exp.yaml", "/proc", "''", "m.lqa\x00"),
            "seeds": ("[1, 1]", "[-1]", "1000000000000", "0", "[]"),
            "out": (LONG, "/proc/x", "file.txt", "''", "m.lqa", "sw/../sw"),
            "window": ("[1, 0]", "[0, 1e9]", "[null, 1]", "[1]"),
            "events": tuple(f"['{e}']" for e in ("at 0.5: A.mass = 2", "type Z", "A -> B", "place 5 A random",
                                                  "at 0.5: place.A = 3.5", "at 0 every 1e-12: ab.rate = 1",
                                                  "at 0.5:\\n remove 1 A", "at x: y", "at 1e9: remove 1 A"))}
    lines = []
    for key in ("model", "time", "seeds", "out"):
        if rnd.random() < 0.97:
            pool = wild.get(key, ()) + (scalar(),) if odd() else valid[key]
            lines.append(f"{key}: {rnd.choice(pool)}")
    optional = [k for k in KEYS if k not in ("model", "time", "seeds", "out", "scheduler", "workers")]
    for key in rnd.sample(optional, rnd.randint(0, 3)):
        if key in ("grid", "zip"):
            n = rnd.choice((1, 2, 2, 3))
            lines.append(f"{key}:" + "".join(f"\n  {name}: {values(n)}"  # one block: shuffled as one
                                            for name in rnd.sample(odd_names if odd() else names, rnd.randint(1, 2))))
        elif key == "set":
            lines.append(f"set: {{{rnd.choice(odd_names if odd() else names)}: {scalar() if odd() else '0.5'}}}")
        else:
            pool = wild.get(key, ()) + (scalar(),) if odd() else valid.get(key, ("1",))
            lines.append(f"{key}: {rnd.choice(pool)}")
    if rnd.random() < 0.05:
        lines.append(f"{rnd.choice(('nope', 'Time', 'grid '))}: 1")
    rnd.shuffle(lines)
    return ("\n".join(lines) + "\n").encode()


def adversarial_yaml(rnd: random.Random) -> bytes:
    """Files that attack a YAML reader: aliases, depth, size, bytes that are not text."""
    k = rnd.randrange(9)
    if k == 0:
        return b"a: &a [*a]\nmodel: m.lqa\n"
    if k == 1:
        n = rnd.choice((50, 1000, 5000))
        return b"model: m.lqa\ntime: 1\ngrid:\n  A.mass: " + b"[" * n + b"1" + b"]" * n + b"\n"
    if k == 2:
        rows = [b'a0: &a0 ["x","x","x","x","x","x","x","x","x"]']
        rows += [f"a{i}: &a{i} [{','.join(['*a' + str(i - 1)] * 9)}]".encode() for i in range(1, 9)]
        return b"\n".join(rows) + b"\nmodel: m.lqa\ngrid: {A.mass: *a8}\n"
    if k == 3:  # a grid beyond the points' limit (101 x 101 > 10 000), or a small one; one at the limit runs
        n = rnd.choice((12, 101, 1000))  # 100 real runs and takes about 90 s here: long, not hung
        vals = ", ".join(str(i) for i in range(1, n + 1)).encode()
        return b"model: m.lqa\ntime: 1\nout: sw\ngrid:\n  A.mass: [" + vals + b"]\n  world.brownian: [" + vals + b"]\n"
    if k == 4:
        return b"model: m\x00.lqa\ntime: 1\nout: sw\n"
    if k == 5:
        return b"model: m.lqa\ntime: 1\nout: s\x00w\n"
    if k == 6:
        return b"model: m.lqa\ntime: 1\nout: sw\n" + b"\xff\xfe\x00junk"
    if k == 7:
        return b"model: m.lqa\ntime: 1\nout: sw\ngrid:\n  A.mass: [0.5, 0.5, '1/2']\n"
    return b"model: m.lqa\ntime: 1\nout: sw\ngrid:\n  A.mass: [0.1, 0.10000000000001]\n"


def yaml_case(rnd: random.Random, keywords: list[str]) -> Case:
    """An experiment file: generated from the schema, an attack on the reader, or a shipped one mutated."""
    roll = rnd.random()
    model = rnd.choice((SMALL, SMALL, SMALL_LATTICE, SMALL_MIXED, b"not a model {\n", b"\xff\xfe not utf-8\n"))
    if roll < 0.5:
        data, note = gen_yaml(rnd), "generated"
    elif roll < 0.7:
        data, note = adversarial_yaml(rnd), "adversarial"
    else:
        src = rnd.choice(sorted((ROOT / "models" / "experiments").glob("*.yaml")))
        text = src.read_text(encoding="utf-8")
        text = re.sub(r"^model:.*$", "model: m.lqa", text, flags=re.M)  # the small model: runs in a second
        text = re.sub(r"^time:.*$", "time: 1", text, flags=re.M)
        text = re.sub(r"^seeds:.*$", "seeds: [1]", text, flags=re.M)
        text = re.sub(r"^out:.*$", "out: sw", text, flags=re.M)
        text = re.sub(r"^window:.*$", "window: [0, 1]", text, flags=re.M)
        data = mutate_bytes(rnd, text.encode(), keywords + ["&a", "*a", "[", "]", "{", "}", ":", "- ", "'"])
        note = f"mutated {src.relative_to(ROOT)} (model, time, seeds, out made small)"
        model = SMALL  # the shipped files sweep varela's names; the small model's are A, B: refusals mostly
        if "varela" in src.read_text():
            model = (ROOT / "models" / "varela.lqa").read_bytes()
            model = shrink_shipped(model.decode()).encode()
    data = re.sub(rb"^time: *(.*)$", lambda m: b"time: 1" if long_but_valid(m.group(1).decode("latin-1"))
                  else m.group(0), data, flags=re.M)  # valid but long: minutes of runs, not a hang
    from lqa.lang.limits import MAX_SWEEP_SEEDS

    data = re.sub(rb"^seeds: *([0-9]+) *$", lambda m: b"seeds: 2" if 3 < int(m.group(1)) <= MAX_SWEEP_SEEDS
                  else m.group(0), data, flags=re.M)  # 3000 seeds of a default-length run: 20 minutes, not a hang
    return Case("yaml", ["sweep", "exp.yaml", "--workers", "1", "--quiet"],
                {"exp.yaml": data, "m.lqa": model, "file.txt": b"x\n"}, note=note)


def _json_damage(rnd: random.Random, data: bytes) -> bytes:
    """A JSON file damaged by meaning: a value made null, a string, a bool, a list, deeply nested."""
    try:
        obj = json.loads(data)
    except ValueError:
        return data[: len(data) // 2]
    if not isinstance(obj, dict) or not obj:
        return b"[]"
    key = rnd.choice(sorted(obj))
    obj[key] = rnd.choice((None, "x", True, [], {}, -1, 1e308, [[[]]], {"a": None}))
    if rnd.random() < 0.1:
        return b"[" * 100000 + b"]" * 100000
    return json.dumps(obj).encode()


def _csv_damage(rnd: random.Random, data: bytes) -> bytes:
    """A CSV file damaged: a cell made odd, the header alone or gone, rows doubled, bytes, cut short."""
    rows = data.split(b"\n")
    k = rnd.random()
    if k < 0.3 and len(rows) > 1:  # a cell made odd
        i = rnd.randrange(len(rows))
        cells = rows[i].split(b",")
        cells[rnd.randrange(len(cells))] = rnd.choice((b"", b"x", b"nan", b"inf", b"-1", b"1e400", b'"', b"\x00"))
        rows[i] = b",".join(cells)
        return b"\n".join(rows)
    if k < 0.45:  # header only, or no header
        return rows[0] + b"\n" if rnd.random() < 0.5 else b"\n".join(rows[1:])
    if k < 0.6:  # rows duplicated
        return b"\n".join(rows + rows[1:])
    if k < 0.7:
        return bytes(rnd.randrange(256) for _ in range(200))
    return data[: rnd.randint(0, len(data))]


def folder_case(rnd: random.Random, templates: dict[str, Path]) -> Case:
    """A run or sweep folder from a real run, damaged (truncated, corrupted, values of the wrong kind),
    read by stats, plot or a resumed sweep."""
    kind = rnd.choice(("run", "sweep"))
    base = templates[kind]
    files = sorted(p.relative_to(base) for p in base.rglob("*") if p.is_file()
                   and p.suffix in (".json", ".csv"))
    damaged: dict[str, bytes] = {}
    for _ in range(rnd.randint(1, 2)):
        rel = rnd.choice(files)
        data = (base / rel).read_bytes()
        k = rnd.random()
        if k < 0.15:
            new = b""
        elif k < 0.3:
            new = data[: rnd.randint(0, len(data))]
        elif rel.suffix == ".json":
            new = _json_damage(rnd, data)
        else:
            new = _csv_damage(rnd, data)
        damaged[f"d/{rel}"] = new
    if rnd.random() < 0.1:
        damaged[f"d/{rnd.choice(files)}"] = None  # deleted
    if kind == "run":
        argv = rnd.choice((["stats", "d"], ["stats", "d", "--json"], ["plot", "d"], ["stats", "d", "d"],
                           ["stats", "d", "--window", rnd.choice(("0", "1", "-1", "nan", "1e12"))]))
    else:
        argv = rnd.choice((["stats", "d"], ["stats", "d", "--json"], ["plot", "d"],
                           ["sweep", "exp.yaml", "--out", "d", "--workers", "1", "--quiet"]))
    files_out = {k: v for k, v in damaged.items()}
    files_out["exp.yaml"] = SMALL_YAML
    files_out["m.lqa"] = SMALL
    return Case("folders", argv, files_out, {"d": kind}, note=f"{kind} folder, damaged: {sorted(damaged)}")


def signal_case(rnd: random.Random) -> Case:
    """``lqa run`` or ``lqa sweep`` sent SIGINT, SIGTERM or SIGHUP (and a sweep SIGKILL) at a random moment."""
    sig = rnd.choice((signal.SIGINT, signal.SIGTERM, signal.SIGHUP))
    if rnd.random() < 0.5:
        argv = ["run", "m.lqa", "--time", "100000", "--quiet", "--out", "r"]  # minutes: the signal ends it
    else:
        argv = ["sweep", "exp.yaml", "--workers", rnd.choice(("1", "2")), "--quiet"]
        if rnd.random() < 0.2:
            sig = signal.SIGKILL
    slow = SMALL.replace(b"size 10 x 10", b"size 20 x 20").replace(b"place 20", b"place 150")
    exp = b"model: m.lqa\ntime: 5000\nseeds: 3\ngrid:\n  world.brownian: [1, 2]\nout: sw\n"
    return Case("signals", argv, {"m.lqa": slow, "exp.yaml": exp}, signal=int(sig),
                delay=rnd.choice((rnd.uniform(0, 0.6), rnd.uniform(0.6, 4))), entry=rnd.choice(entry_points()))


# ---- running one input -----------------------------------------------------------------------------------

@dataclass
class Result:
    """What one input did: its exit code, its output, how long it took, what it left behind."""

    code: int | None  # None: it did not end within the time limit
    stdout: str
    stderr: str
    seconds: float
    leftovers: int = 0  # processes of this input still alive after it ended
    pre_lqa: bool = False  # the signal came before lqa.cli had its handlers (Python's own start-up)


def _catches(pid: int, signum: int) -> bool:
    """Does process ``pid`` have a handler for ``signum`` now (``SigCgt`` in /proc/PID/status)?

    lqa.cli's first lines hold SIGINT, SIGTERM and SIGHUP; before them (Python starting, ``site``, the
    ``lqa`` package's ``__init__``) SIGHUP has no handler: a signal then meets Python's defaults."""
    try:
        with open(f"/proc/{pid}/status") as f:
            mask = next(int(line.split()[1], 16) for line in f if line.startswith("SigCgt:"))
    except (OSError, StopIteration, ValueError):
        return True  # cannot tell: judge it as lqa's
    return bool(mask >> (signum - 1) & 1)


def _limit_child() -> None:
    """In the input's process: its own process group, a memory cap, a low priority, and the signals' usual
    dispositions (a fuzzer started with nohup would hand its children SIGHUP ignored, which lqa keeps)."""
    os.setpgid(0, 0)
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)
    try:
        resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    except (ValueError, OSError):
        pass
    os.nice(5)


def _tagged(tag: str) -> list[int]:
    """Pids of live processes whose environment holds this input's tag."""
    found = []
    needle = f"{TAG_VAR}={tag}".encode()
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as f:
                if needle in f.read().split(b"\0"):
                    with open(f"/proc/{d}/stat", "rb") as s:
                        if s.read().split(b") ")[-1][:1] != b"Z":
                            found.append(int(d))
        except OSError:
            continue
    return found


def _kill_tagged(tag: str) -> int:
    """Kill every live process with this input's tag; how many there were."""
    pids = _tagged(tag)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return len(pids)


def _wait(pid: int, timeout: float) -> int | None:
    """The exit code of child ``pid`` (negative: killed by that signal), or None after ``timeout`` s."""
    end = time.monotonic() + timeout
    while True:
        got, status = os.waitpid(pid, os.WNOHANG)
        if got:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > end:
            return None
        time.sleep(0.02)


def entry_points() -> list[list[str]]:
    """The ways to start lqa as a program: ``python -m lqa``, and the ``lqa`` script beside this Python."""
    script = Path(sys.executable).parent / "lqa"
    return [[sys.executable, "-m", "lqa"]] + ([[str(script)]] if script.exists() else [])


def execute(argv: list[str], cwd: Path, timeout: float, spawn: bool = False, tag: str = "",
            sig: int | None = None, delay: float = 0.0, entry: list[str] | None = None) -> Result:
    """Run ``lqa ARGV`` in ``cwd`` as a process of its own; kill it (and its group) after ``timeout`` s.

    Forked (default): the child of this process, lqa already imported, calls ``lqa.cli.main(argv)``;
    an exception that escapes it is printed as Python would and exits 70. Spawned: ``python -m lqa``.
    """
    out_path, err_path = cwd / ".stdout", cwd / ".stderr"
    pre_lqa = False
    env_tag = tag or hashlib.sha1(os.urandom(8)).hexdigest()[:12]
    t0 = time.monotonic()
    if spawn or sig is not None:
        import subprocess

        entry = entry or entry_points()[0]
        env = {**os.environ, TAG_VAR: env_tag, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg",
               "PYTHONPATH": str(ROOT)}
        with open(out_path, "wb") as fo, open(err_path, "wb") as fe:
            p = subprocess.Popen([*entry, *argv], cwd=cwd, stdout=fo, stderr=fe,
                                 stdin=subprocess.DEVNULL, env=env, preexec_fn=_limit_child)
            pid = p.pid
            if sig is not None:
                time.sleep(delay)
                pre_lqa = not _catches(pid, signal.SIGHUP)
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
            code = _wait(pid, timeout)
            p.returncode = code if code is not None else -9  # waited here, not by Popen
    else:
        sys.stdout.flush(), sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the input's process
            code = 70
            try:
                _limit_child()
                os.environ[TAG_VAR] = env_tag
                os.chdir(cwd)
                fo, fe = (os.open(p, os.O_WRONLY | os.O_CREAT | os.O_TRUNC) for p in (out_path, err_path))
                os.dup2(fo, 1), os.dup2(fe, 2)
                sys.stdout = io.TextIOWrapper(os.fdopen(1, "wb", buffering=0), write_through=True)
                sys.stderr = io.TextIOWrapper(os.fdopen(2, "wb", buffering=0), write_through=True)
                signal.signal(signal.SIGINT, signal.default_int_handler)
                from lqa.cli import main

                try:
                    code = main(list(argv))
                except SystemExit as ex:
                    code = ex.code if isinstance(ex.code, int) else (0 if ex.code is None else 1)
                    if not isinstance(ex.code, (int, type(None))):
                        print(ex.code, file=sys.stderr)
            except BaseException:  # noqa: BLE001 - what escapes main is the finding
                traceback.print_exc()
                code = 70
            finally:
                try:
                    sys.stdout.flush(), sys.stderr.flush()
                finally:
                    os._exit(code if isinstance(code, int) else 1)
        code = _wait(pid, timeout)
    if code is None:
        try:
            os.killpg(pid, signal.SIGKILL)
        except OSError:
            pass
        _wait(pid, 5)
    seconds = time.monotonic() - t0
    time.sleep(0.05 if code is not None else 0)
    left = 0
    if "sweep" in argv[:1]:  # workers die with the sweep (prctl): give them a moment, then look
        for _ in range(20):
            if not _tagged(env_tag):
                break
            time.sleep(0.1)
        left = _kill_tagged(env_tag)
    else:
        _kill_tagged(env_tag)
    read = lambda p: p.read_bytes().decode("utf-8", "replace") if p.exists() else ""  # noqa: E731
    return Result(code, read(out_path), read(err_path), seconds, left, pre_lqa)


class _Hang(BaseException):
    """Raised by the alarm in :func:`in_process`: the input did not end in time."""


def in_process(argv: list[str], cwd: Path, timeout: float) -> Result:
    """Run ``lqa.cli.main(argv)`` in this process (the test suite's way: no fork), in ``cwd``, stdout and
    stderr captured; an exception that escapes is written to stderr as a traceback; SIGALRM ends a hang."""
    import contextlib

    from lqa.cli import main

    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    old = signal.signal(signal.SIGALRM, lambda *a: (_ for _ in ()).throw(_Hang()))
    signal.setitimer(signal.ITIMER_REAL, timeout)
    t0 = time.monotonic()
    code: int | None = 70
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as ex:
                code = ex.code if isinstance(ex.code, int) else (0 if ex.code is None else 1)
            except _Hang:
                code = None
            except BaseException:  # noqa: BLE001 - what escapes main is the finding
                traceback.print_exc()
                code = 70
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        os.chdir(here)
    return Result(code, out.getvalue(), err.getvalue(), time.monotonic() - t0)


# ---- the oracle ------------------------------------------------------------------------------------------

LOCATED = re.compile(r"^.+:\d+:\d+: \S", re.M)  # FILE:LINE:COL: message
# a command-line answer: 'lqa CMD: ...', argparse's usage line, or 'WHAT: message' naming the argument
COMMAND_LINE = re.compile(r"^(lqa( \w+)?: |usage: lqa|interrupted|[^\s:][^:]*: \S)", re.M)
PYTHON_ERROR = re.compile(r"^(lqa( \w+)?: )?[A-Z]\w*(Error|Exception)\b")  # 'KeyError: x' is Python's, not a message


def _last_frame(stderr: str) -> str:
    """``ExceptionType at file:line in function`` from the last traceback on stderr."""
    frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', stderr)
    exc = next((line.split(":")[0] for line in reversed(stderr.strip().splitlines())
                if re.match(r"^[\w.]+(Error|Exception|Interrupt|Exit|Warning)\b", line)), "Traceback")
    if not frames:
        return exc
    f, ln, fn = frames[-1]
    return f"{exc} at {Path(f).name}:{ln} in {fn}"


def _blank(message: str) -> str:
    """A message with its numbers, quoted bits and paths blanked: one signature for one kind of message."""
    m = re.sub(r"'[^']*'|\"[^\"]*\"", "'_'", message)
    m = re.sub(r"(/[^\s:]+)+", "/PATH", m)
    m = re.sub(r"(0x|#x|\\x)[0-9A-Fa-f]+", "HEX", m)
    return re.sub(r"\d+(\.\d+)?(e[-+]?\d+)?", "N", m)[:160]


def _run_json(path: Path) -> dict | None:
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
        return info if isinstance(info, dict) else None
    except (OSError, ValueError):
        return None


def _sweep_folder_problem(folder: Path) -> str | None:
    """Lost data in a finished sweep folder: rows sharing a folder, a row whose folder lacks its run."""
    try:
        with open(folder / "summary.csv", newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        return f"summary.csv unreadable after a sweep that succeeded: {err}"
    runs = [r.get("run") for r in rows]
    dup = sorted({r for r in runs if runs.count(r) > 1})
    if dup:
        return f"{len(dup)} run folder(s) named by more than one summary row (data lost or counted twice)"
    for r in rows:
        if r.get("status") == "completed":
            info = _run_json(folder / str(r.get("run")) / "run.json")
            if info is None or info.get("status") != "completed" or not (folder / str(r["run"]) / "counts.csv").is_file():
                return "a completed summary row whose folder holds no completed run"
    return None


def judge(case: Case, res: Result, cwd: Path) -> tuple[str, str, str]:
    """(outcome, signature, detail): outcome is ok / located / unstable / limit / interrupted / finding."""
    cmd = case.argv[0] if case.argv else ""
    head = f"{case.surface}: lqa {cmd}"
    if res.code is None:
        # by the input's source too: hangs have no traceback to tell them apart, and one folder a signature is kept
        source = f" ({case.note})" if case.note else ""
        return "finding", f"{head}: hang{source}", f"no end within the time limit ({res.seconds:.0f} s)"
    if case.signal is not None and res.pre_lqa and not res.leftovers and (
            res.code == -case.signal or ("Traceback" in res.stderr and "/lqa/" not in res.stderr)):
        return "pre-start", "", f"signal at {case.delay:.2f} s, before lqa.cli held signals (Python's own start-up)"
    if "Traceback (most recent call last)" in res.stderr:
        return "finding", f"{head}: {_last_frame(res.stderr)}", res.stderr[-3000:]
    if res.leftovers:
        return "finding", f"{head}: worker left behind", f"{res.leftovers} process(es) of the sweep alive after it ended"
    if case.signal is not None:
        return _judge_signal(case, res, cwd)
    if res.code == 0:
        if cmd == "run":
            info = _run_json(cwd / _out_of(case.argv) / "run.json")
            if info is None or info.get("status") != "completed":
                return "finding", f"{head}: exit 0 without a completed run.json", str(info)[:500]
            try:  # the rows: a header and at least the first sample
                rows = (cwd / _out_of(case.argv) / "counts.csv").read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError):
                rows = []
            if len(rows) < 2:
                return "finding", f"{head}: completed run without counts.csv rows", f"{len(rows)} lines"
        if cmd == "sweep":
            folder = _sweep_out(case, cwd)
            problem = folder and _sweep_folder_problem(folder)
            if problem:
                return "finding", f"{head}: {_blank(problem)}", problem
        return "ok", "", ""
    if res.code in (1, 2):
        text = res.stderr.strip()
        if not text:
            return "finding", f"{head}: exit {res.code} with nothing on stderr", res.stdout[-500:]
        if cmd == "run":
            info = _run_json(cwd / _out_of(case.argv) / "run.json")
            if info is not None and info.get("status") in ("unstable", "limit") and info.get("error"):
                return info["status"], "", info["error"][:200]
            if info is not None and info.get("status") == "failed":
                return "finding", f"{head}: run failed: {_blank(str(info.get('error')))}", str(info.get("error"))
        if cmd == "sweep":
            # a point the model refuses is a failed row with its located error (the other points run)
            failed = [f for f in re.findall(r"^lqa sweep: \S+: failed: (.*)$", text, re.M) if not LOCATED.match(f)]
            if failed:
                return "finding", f"{head}: run failed: {_blank(failed[0])}", text[-1500:]
            if re.search(r"^lqa sweep: \S+: (unstable|limit):", text, re.M):
                return "unstable", "", text[:200]
        names_arg = any(text.startswith((f"{a}: ", f"{a!r}: ")) for a in case.argv[1:] if a)  # 'tcp://[::1: ...'
        if PYTHON_ERROR.match(text) or not (LOCATED.search(text) or COMMAND_LINE.match(text) or names_arg):
            return "finding", f"{head}: unlocated: {_blank(text.splitlines()[0])}", text[-1500:]
        if case.surface in ("model", "yaml") and res.code == 1 and not LOCATED.search(text) \
                and not text.startswith(("lqa run: invariant", "lqa sweep:")):
            return "finding", f"{head}: file error without FILE:LINE:COL: {_blank(text.splitlines()[0])}", text[-1500:]
        said = next((line for line in text.splitlines() if ": error: " in line), text.splitlines()[0])
        return "located", "", said[:200]
    return "finding", f"{head}: exit {res.code}", res.stderr[-1500:]


def _out_of(argv: list[str]) -> str:
    """The run folder of an ``lqa run`` command line (the cases give ``--out``; else the fuzzer's 'r')."""
    outs = [argv[i + 1] for i, a in enumerate(argv[:-1]) if a == "--out"]
    return outs[-1] if outs else "r"  # as argparse does: the last --out given


def _sweep_out(case: Case, cwd: Path) -> Path | None:
    """The folder a sweep wrote its summary.csv to: ``--out``, or wherever one appeared."""
    if "--out" in case.argv[:-1]:
        return cwd / _out_of(case.argv)
    found = [p.parent for p in cwd.rglob("summary.csv")]
    return found[0] if found else None


def _judge_signal(case: Case, res: Result, cwd: Path) -> tuple[str, str, str]:
    """A signalled run or sweep: 128 + the signal (SIGKILL: -9), and run.json not left 'running'."""
    head = f"signals: lqa {case.argv[0]} {signal.Signals(case.signal).name}"
    expected = -signal.SIGKILL if case.signal == signal.SIGKILL else 128 + case.signal
    if res.code == 0:
        return "ok", "", "ended before the signal"
    if res.code != expected:
        return "finding", f"{head}: exit {res.code}, not {expected}", f"at {case.delay:.2f} s: {res.stderr[-800:]}"
    if case.argv[0] == "run":
        info = _run_json(cwd / "r" / "run.json")
        if (cwd / "r" / "run.json").exists() and (info is None or info.get("status") not in ("interrupted", "completed")):
            return "finding", f"{head}: run.json not interrupted", str(info)[:300]
    return "interrupted", "", f"exit {res.code} at {case.delay:.2f} s"


# ---- templates and the loop ------------------------------------------------------------------------------

def make_templates(base: Path, spawn: bool = False, runner=None) -> dict[str, Path]:
    """A good run folder and a good sweep folder, made once by lqa itself, copied for each folder input
    (``runner(argv, cwd, timeout)``: how to run lqa, :func:`execute` unless given)."""
    runner = runner or (lambda argv, cwd, timeout: execute(argv, cwd, timeout, spawn))
    shutil.rmtree(base, ignore_errors=True)
    base.mkdir(parents=True)
    (base / "m.lqa").write_bytes(SMALL)
    (base / "exp.yaml").write_bytes(SMALL_YAML)
    res = runner(["run", "m.lqa", "--time", "3", "--every", "0.5", "--quiet", "--out", "run"], base, 120)
    res2 = runner(["sweep", "exp.yaml", "--workers", "1", "--quiet", "--out", "sweep"], base, 300)
    if res.code != 0 or res2.code != 0:
        raise SystemExit(f"cannot make the template folders: {res.stderr} {res2.stderr}")
    return {"run": base / "run", "sweep": base / "sweep"}


def materialise(case: Case, cwd: Path, templates: dict[str, Path]) -> None:
    """Write the case's files and copy its folders into ``cwd``."""
    for name, kind in case.folders.items():
        shutil.copytree(templates[kind], cwd / name)
    for name, data in case.files.items():
        p = cwd / name
        if data is None:
            p.unlink(missing_ok=True)
            continue
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)


def generate(surface: str, rnd: random.Random, ctx: dict) -> Case:
    """One input of ``surface``."""
    if surface == "model":
        return model_case(rnd, ctx["keywords"])
    if surface == "cli":
        return cli_case(rnd, ctx["actions"])
    if surface == "yaml":
        return yaml_case(rnd, ctx["keywords"])
    if surface == "folders":
        return folder_case(rnd, ctx["templates"])
    return signal_case(rnd)


def try_case(case: Case, templates: dict[str, Path], timeout: float, spawn: bool) -> tuple[str, str, str, Result, Path]:
    """Run one case in a fresh folder and judge it; a hang is retried once with three times the time."""
    cwd = Path(tempfile.mkdtemp(prefix="lqa-fuzz-"))
    materialise(case, cwd, templates)
    res = execute(case.argv, cwd, timeout, spawn, sig=case.signal, delay=case.delay, entry=case.entry)
    if res.code is None:  # under load a slow input is not a hang yet: once more, with more time
        shutil.rmtree(cwd, ignore_errors=True)
        cwd.mkdir()
        materialise(case, cwd, templates)
        res = execute(case.argv, cwd, 3 * timeout, spawn, sig=case.signal, delay=case.delay, entry=case.entry)
    outcome, sig, detail = judge(case, res, cwd)
    return outcome, sig, detail, res, cwd


def write_finding(out: Path, n: int, case: Case, sig: str, detail: str, res: Result, cwd: Path) -> str:
    """The finding's folder: its input files, repro.sh, stdout, stderr and what the judge said."""
    slug = re.sub(r"[^A-Za-z0-9]+", "-", sig)[:60].strip("-")
    d = out / "findings" / f"{n:03d}-{slug}"
    d.mkdir(parents=True, exist_ok=True)
    for name, data in case.files.items():
        if data is not None:
            (d / "input" / name).parent.mkdir(parents=True, exist_ok=True)
            (d / "input" / name).write_bytes(data)
    for name, kind in case.folders.items():
        note = f"# {name}/ is a copy of a good {kind} folder (lqa run / lqa sweep of m.lqa, exp.yaml), damaged by the files above\n"
        (d / "input" / "FOLDERS.txt").write_text(note)
    start = "python -m lqa" if not case.entry or case.entry[-1] == "lqa" and len(case.entry) > 1 else "lqa"
    cmd = start + " " + " ".join(shlex.quote(a) for a in case.argv)
    if case.signal is not None:
        cmd = (f"{cmd} & sleep {case.delay:.2f}; kill -{signal.Signals(case.signal).name[3:]} $!; wait $!; "
               f"echo exit $?")
    (d / "repro.sh").write_text(f"#!/bin/sh\n# {case.surface}: {case.note}\ncd \"$(dirname \"$0\")/input\"\n{cmd}\n")
    (d / "stdout.txt").write_text(res.stdout)
    (d / "stderr.txt").write_text(res.stderr)
    (d / "finding.json").write_text(json.dumps({"signature": sig, "surface": case.surface, "argv": case.argv,
                                                "code": res.code, "seconds": round(res.seconds, 2),
                                                "note": case.note, "detail": detail[-3000:]}, indent=2) + "\n")
    return str(d.relative_to(out))


OUTCOMES = ("ok", "located", "limit", "unstable", "interrupted", "pre-start", "finding")


def fuzz(surfaces: list[str], minutes: float | None, seed: int, out: Path, timeout: float, spawn: bool = False,
         count: int | None = None, quiet: bool = False) -> dict:
    """Fuzz the surfaces in turn for ``minutes`` (or ``count`` inputs); the summary (also in out/summary.json)."""
    out.mkdir(parents=True, exist_ok=True)
    rnd = random.Random(seed)
    ctx = {"keywords": grammar_keywords(), "actions": cli_actions()}
    if not spawn:  # the forked inputs find lqa and what it imports already loaded
        import lqa.analysis.plot  # noqa: F401
        import lqa.analysis.stats  # noqa: F401
        import lqa.cli  # noqa: F401
        import lqa.experiments  # noqa: F401
        import lqa.lang.loader  # noqa: F401
        import lqa.runtime.runner  # noqa: F401
    ctx["templates"] = make_templates(out / "templates", spawn)
    stats = {s: {o: 0 for o in OUTCOMES} | {"inputs": 0} for s in surfaces}
    findings: dict[str, dict] = {}
    messages: dict[str, dict[str, int]] = {s: {} for s in surfaces}
    t_end = time.monotonic() + 60 * minutes if minutes else float("inf")
    cpu0 = os.times()
    i = 0
    while time.monotonic() < t_end and (count is None or i < count):
        surface = surfaces[i % len(surfaces)]
        i += 1
        case = generate(surface, rnd, ctx)
        outcome, sig, detail, res, cwd = try_case(case, ctx["templates"], timeout, spawn)
        stats[surface]["inputs"] += 1
        stats[surface][outcome] += 1
        if outcome in ("located", "unstable", "limit"):  # what the refusals say, for the report
            said = re.sub(r"^[^:]*:(\d+:\d+: )?", "", detail)  # without the file and its location
            key = f"{outcome}: {_blank(said)[:90]}"
            messages[surface][key] = messages[surface].get(key, 0) + 1
        if outcome == "finding":
            if sig not in findings:
                findings[sig] = {"signature": sig, "surface": surface, "count": 0,
                                 "folder": write_finding(out, len(findings), case, sig, detail, res, cwd)}
                if not quiet:
                    print(f"FINDING {sig}\n  {findings[sig]['folder']}", flush=True)
            findings[sig]["count"] += 1
        shutil.rmtree(cwd, ignore_errors=True)
        if not quiet and i % 25 == 0:
            print(f"{i} inputs, {len(findings)} findings", flush=True)
    for s in surfaces:
        stats[s]["findings"] = sum(1 for f in findings.values() if f["surface"] == s)
    t = os.times()
    summary = {"seed": seed, "minutes": minutes, "timeout": timeout, "spawn": spawn, "inputs": i,
               "surfaces": stats, "findings": list(findings.values()),
               "top_messages": {s: dict(sorted(m.items(), key=lambda kv: -kv[1])[:12]) for s, m in messages.items()},
               "cpu_seconds": round((t.children_user + t.children_system + t.user + t.system)
                                    - (cpu0.children_user + cpu0.children_system + cpu0.user + cpu0.system), 1)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def table(summary: dict) -> str:
    """The summary as docs/reliability.md shows it: a row per surface."""
    rows = ["| Surface | inputs | exit 0 | located error | limit | unstable | signal's exit code | before lqa.cli | "
            "findings (distinct) |", "|---|---|---|---|---|---|---|---|---|"]
    for s, c in summary["surfaces"].items():
        rows.append(f"| {s} | {c['inputs']} | {c['ok']} | {c['located']} | {c['limit']} | {c['unstable']} "
                    f"| {c['interrupted']} | {c['pre-start']} | {c['finding']} ({c['findings']}) |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=5.0, help="wall-clock budget (default 5)")
    ap.add_argument("--count", type=int, default=None, help="stop after this many inputs")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--surface", default=",".join(SURFACES), help=f"comma-separated, of {','.join(SURFACES)}")
    ap.add_argument("--timeout", type=float, default=20.0, help="seconds before an input is retried, then a hang")
    ap.add_argument("--spawn", action="store_true", help="each input a fresh 'python -m lqa' (slower) not a fork")
    ap.add_argument("--out", default="fuzz-surfaces")
    args = ap.parse_args(argv)
    surfaces = [s.strip() for s in args.surface.split(",") if s.strip()]
    bad = [s for s in surfaces if s not in SURFACES]
    if bad or not surfaces:
        ap.error(f"--surface: unknown {bad or 'empty'}; choose from {','.join(SURFACES)}")
    summary = fuzz(surfaces, args.minutes, args.seed, Path(args.out), args.timeout, args.spawn, args.count)
    print(table(summary))
    print(f"{summary['inputs']} inputs, {len(summary['findings'])} distinct findings, "
          f"{summary['cpu_seconds']} s of cpu -> {args.out}/summary.json")
    for f in summary["findings"]:
        print(f"  {f['count']:4d}x {f['signature']}  ({f['folder']})")
    return 1 if summary["findings"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
