"""Property-based tests: random valid models and random mutations of them (hypothesis).

The generator knows the grammar: it writes world blocks, types, placements and
rules (spontaneous, contact, bonding with guards) with numbers drawn across
and beyond their ranges. ``mutate`` then damages the text the way hands and
tools do: extreme numbers, deleted or inserted characters, odd line breaks,
swapped or cut lines. Properties:

- ``check`` never raises anything but ModelErrors, and every error it reports
  has a line and column inside the text;
- a model it accepts runs one second without a traceback (``unstable`` is
  allowed: it is a clear, deliberate stop);
- mass is exact: a model's total mass at the end equals its mass at the start
  (plus what open rules such as a sink 'A ->' took or made), to the last bit:
  the masses are whole numbers, so the sums are exact.

The CI budget is small (tens of examples per property, tiny worlds); the long
run is ``benchmarks/fuzz.py``, with its figures in docs/reliability.md.
"""
from __future__ import annotations

import math
import random
import tempfile

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lqa.lang.loader import load_text
from lqa.lang.source import ModelErrors

SHAPES = ("circle", "square", "triangle")
EXTREMES = ("1e400", "-1e400", "1e400/1e400", "1e308", "1e-320", "0", "-0", "-1", "1e12", "1e13", "1/0",
            "99999999999999999999", "9" * 400, "1e-9", "0.0000001", "nan", "inf", "1e6", "1000001", "2.5",
            "1e-5", "1000", "1024", "10000", "0.001", "1e-6", "100000", "180", "1e9")  # and the limits themselves
INSERTS = ("\x0c", "\x0b", "\x1c", "\x85", "\u2028", "\u2029", "\r", "\t", "{", "}", "@", "->", "^", "(", ")",
           ";", "\n", "#", '"', "0", "-", "/", "x", "+", " ", "\x00", "é", "→")


def _num(rnd: random.Random, lo: float, hi: float, whole: bool = False) -> str:
    """A number in [lo, hi], written as the language allows (int, decimal, exponent or fraction)."""
    if whole:
        return str(rnd.randint(int(lo), int(hi)))
    x = rnd.uniform(lo, hi)
    form = rnd.random()
    if form < 0.15 and lo <= round(x) <= hi:
        return str(round(x))
    if form < 0.25 and x > 0:
        den = rnd.choice((2, 3, 4, 60))
        num = max(1, round(x * den))
        if lo <= num / den <= hi:
            return f"{num}/{den}"
    if form < 0.35:
        return f"{x:.3e}"
    return f"{x:.4g}"


def random_model(rnd: random.Random, max_bodies: int = 30) -> str:
    """The text of a random model that is valid by construction (small, so it runs fast).

    All masses are whole numbers and every rule has as many bodies on each side,
    of types of one mass, so every rule conserves mass and sums of masses are exact.
    """
    lines: list[str] = []
    if rnd.random() < 0.3:
        lines.append('model "fuzz"')
    size = rnd.uniform(6, 25)
    world = [f"size {size:.3g} x {rnd.uniform(6, 25):.3g}"]
    if rnd.random() < 0.5:
        world.append(f"brownian {_num(rnd, 0, 20)}" if rnd.random() < 0.8 else "brownian off")
    if rnd.random() < 0.4:
        world.append(f"damping {_num(rnd, 0.05, 0.95)}")
    if rnd.random() < 0.3:
        world.append(f"dt {rnd.choice(('1/60', '1/30', '1/120', '0.05', '0.01'))}")
    if rnd.random() < 0.2:
        world.append(f"gravity {_num(rnd, -5, 5)} {_num(rnd, -5, 5)}")
    if rnd.random() < 0.2:
        world.append(f"iterations {rnd.randint(1, 30)}")
    if rnd.random() < 0.2:
        world.append(f"substeps {rnd.randint(1, 3)}")
    if rnd.random() < 0.2:
        world.append(f"seed {rnd.randint(0, 10**6)}")
    if rnd.random() < 0.2:
        world.append(f"kick {rnd.choice(('force', 'velocity'))}")
    rnd.shuffle(world)
    sep = rnd.choice(("; ", "\n    "))
    lines.append("world { " + sep.join(world) + " }")
    n_types = rnd.randint(1, 4)
    names = rnd.sample(["A", "B", "C", "S", "L", "K", "x", "mass", "T2"], n_types)
    mass = rnd.choice((1, 2, 5))  # one mass for all: any rule with equal counts conserves it
    bonding = [n for n in names if rnd.random() < 0.4]
    sensors = set()
    for name in names:
        kind = rnd.choice(SHAPES)
        r = rnd.uniform(0.15, 0.8)
        items = [f"shape {kind} {r:.3g}", f"mass {mass}"]
        if name in bonding:
            items.append(f"valence {rnd.randint(1, 3)}")
            items.append(rnd.choice(("bond spring 4 0.5", f"bond spring {_num(rnd, 0.5, 20)} {_num(rnd, 0, 2)}",
                                     "bond pin", f"bond slide 0 {_num(rnd, 1, 3)}")))
        if rnd.random() < 0.2:
            items.append(f"sensor {r * rnd.uniform(1.3, 3):.3g}")
            sensors.add(name)
        if rnd.random() < 0.2:
            items.append(f"friction {_num(rnd, 0, 2)}")
        if rnd.random() < 0.2:
            items.append(f"elasticity {_num(rnd, 0, 1)}")
        if rnd.random() < 0.15:
            items.append(f"tether {_num(rnd, 0, 20)}")
        if rnd.random() < 0.2:
            items.append(f"brownian {_num(rnd, 0, 10)}" if rnd.random() < 0.7 else "brownian off")
        if rnd.random() < 0.1:
            items.append(f"passes {rnd.choice(names)}")
        rnd.shuffle(items)
        label = ' "a label"' if rnd.random() < 0.2 else ""
        lines.append(f"type {name}{label} {{ " + "; ".join(items) + " }")
    budget = max_bodies
    for name in names:
        if budget <= 0 or rnd.random() < 0.2:
            continue
        n = rnd.randint(0, min(budget, 15))
        budget -= n
        where = rnd.random()
        if where < 0.2:
            lines.append(f"place {n} {name} at ({rnd.uniform(-2, 2):.2g}, {rnd.uniform(-2, 2):.2g})")
        elif where < 0.35:
            lines.append(f"place {n} {name} random within {rnd.uniform(2, 4):.2g} of (0, 0)")
        else:
            lines.append(f"place {n} {name} random")
    for _ in range(rnd.randint(0, 4)):
        a, b = rnd.choice(names), rnd.choice(names)
        kind = rnd.random()
        if kind < 0.4:
            lines.append(f"{a} -> {b} @ {_num(rnd, 0.01, 5)}")
        elif kind < 0.7:
            c = rnd.choice(names)
            rate = f" @ {_num(rnd, 0.1, 5)}" if rnd.random() < 0.4 else ""
            lines.append(f"{a} + {b} -> {c} + {rnd.choice(names)}{rate}")
        elif kind < 0.8:
            lines.append(f"{a} + 2{b} -> {a} + {b} + {rnd.choice(names)}")
        elif bonding:
            x = rnd.choice(bonding)
            bonding.remove(x)  # one bonding rule per type
            guards = []
            if rnd.random() < 0.5:
                guards.append(f"ring >= {rnd.randint(3, 8)}")
            if rnd.random() < 0.3:
                guards.append(f"angle >= {rnd.randint(0, 120)}")
            guard = (" where " + ", ".join(guards)) if guards else ""
            rate = f" @ {_num(rnd, 0.5, 5)}" if rnd.random() < 0.3 else ""
            lines.append(f"{x}^n + {x} -> {x}^(n+1){guard}{rate}")
    if rnd.random() < 0.3:
        lines.insert(rnd.randint(0, len(lines)), "# a comment")
    return "\n".join(lines) + "\n"


def random_lattice_model(rnd: random.Random) -> str:
    """A random lattice model, valid by construction: moving, fixed and bonding types, contact rules in
    Moore and von Neumann neighbourhoods, decays that put their bodies nearby, sources, sinks, births.

    One mass for every type except a pair type of twice it, so each closed rule conserves mass and the
    books (start + in - out) are sums of whole numbers: exact.
    """
    w, h = rnd.randint(4, 16), rnd.randint(4, 16)
    lines = [f"world lattice {{ size {w} x {h}; seed {rnd.randint(0, 10**6)} }}"]
    names = rnd.sample(["A", "B", "S", "K", "x"], rnd.randint(1, 3))
    m = rnd.choice((1, 2, 3))
    for name in names:
        moves = rnd.choice(("step", "holes", "fixed"))
        extra = f"; displaces {rnd.choice(names)}" if moves == "step" and rnd.random() < 0.3 else ""
        lines.append(f"type {name} {{ mass {m}; moves {moves}{extra} }}")
    bond = rnd.random() < 0.5
    if bond:  # a link of twice the mass, made from and falling back into two of names[0]
        lines.append(f"type L {{ mass {2 * m}; valence 2; moves {rnd.choice(('step', 'holes'))} }}")
    cells = w * h
    budget = cells // 2
    for name in names + (["L"] if bond else []):
        n = rnd.randint(0, max(0, min(budget, cells // 4)))
        budget -= n
        if rnd.random() < 0.2 and w > 4 and h > 4:
            lines.append(f"place {n // 4} {name} random in box {w // 2} x {h // 2} at (0, 0)")
        else:
            lines.append(f"place {n} {name} random")
    hood = lambda: rnd.choice(("moore", "vonneumann", "moore 2", "vonneumann 2", "vonneumann 3"))  # noqa: E731
    for _ in range(rnd.randint(0, 4)):
        a, b, c = rnd.choice(names), rnd.choice(names), rnd.choice(names)
        kind = rnd.random()
        if kind < 0.25:
            lines.append(f"{a} -> {b} @ {_num(rnd, 0.01, 0.5)}")
        elif kind < 0.5:
            rate = f" @ {_num(rnd, 0.05, 1)}" if rnd.random() < 0.5 else ""
            lines.append(f"{a} + {b} -> {a} + {c}{rate} in {hood()}")
        elif kind < 0.65:
            lines.append(f"0 -> {a} @ {_num(rnd, 0.05, 2)}")
        elif kind < 0.8:
            lines.append(f"{a} -> 0 @ {_num(rnd, 0.01, 0.3)}")
        else:
            lines.append(f"{a} -> {a} + {a} @ {_num(rnd, 0.01, 0.3)} put in {hood()}, anywhere open")
    if bond:
        a = names[0]
        guard = " where ring >= 4" if rnd.random() < 0.5 else ""
        lines.append(f"{a} + {a} -> L @ {_num(rnd, 0.1, 1)} in {hood()}")
        lines.append(f"L^n + L -> L^(n+1){guard} in {rnd.choice(('moore', 'vonneumann'))}")
        rebond = " rebond moore" if rnd.random() < 0.5 else ""
        lines.append(f"L -> 2{a} @ {_num(rnd, 0.01, 0.2)} put in {hood()}, anywhere{rebond}")
    return "\n".join(lines) + "\n"


def random_open_model(rnd: random.Random) -> str:
    """A random open liquid model, valid by construction: sources (in a region or anywhere), sinks,
    births and deaths marked open, and events that place, remove and change rates during the run."""
    size = rnd.uniform(8, 20)
    lines = [f"world {{ size {size:.3g} x {size:.3g}; brownian {_num(rnd, 0, 10)} }}"]
    names = rnd.sample(["A", "B", "C", "S"], rnd.randint(1, 3))
    m = rnd.choice((1, 2, 5))
    for name in names:
        lines.append(f"type {name} {{ shape {rnd.choice(SHAPES)} {rnd.uniform(0.2, 0.6):.3g}; mass {m} }}")
    for name in names:
        if rnd.random() < 0.7:
            lines.append(f"place {rnd.randint(0, 12)} {name} random")
    named = []
    for i in range(rnd.randint(1, 4)):
        a, b = rnd.choice(names), rnd.choice(names)
        kind = rnd.random()
        label = f"r{i}: " if rnd.random() < 0.5 else ""
        if kind < 0.3:
            region = f" in disc {rnd.uniform(1, 3):.2g} at (0, 0)" if rnd.random() < 0.4 else ""
            lines.append(f"{label}0 -> {a} @ {_num(rnd, 0.5, 20)}{region}")
        elif kind < 0.55:
            lines.append(f"{label}{a} -> 0 @ {_num(rnd, 0.05, 2)}")
        elif kind < 0.75:
            lines.append(f"{label}{a} -> {a} + {a} @ {_num(rnd, 0.05, 2)} open")
        elif kind < 0.9:
            lines.append(f"{label}{a} + {b} -> {a} open")
        else:
            lines.append(f"{label}{a} -> {b} @ {_num(rnd, 0.1, 2)}")
        if label:
            named.append(f"r{i}")
    for _ in range(rnd.randint(0, 3)):
        t = f"{rnd.uniform(0, 0.9):.2g}"
        every = f" every {rnd.uniform(0.1, 0.5):.2g}" if rnd.random() < 0.3 else ""
        kind = rnd.random()
        if kind < 0.4:
            lines.append(f"at {t}{every}: place {rnd.randint(0, 8)} {rnd.choice(names)} random")
        elif kind < 0.7:
            lines.append(f"at {t}{every}: remove {rnd.randint(0, 100)}% {rnd.choice(names)}")
        elif named:
            lines.append(f"at {t}: {rnd.choice(named)}.rate = {_num(rnd, 0.05, 5)}")
    return "\n".join(lines) + "\n"


def run_steps(text: str, time: float) -> dict:
    """Run an accepted model through the runner (lqa run's books and run.json); its summary."""
    from lqa.runtime.runner import RunOptions, run

    model = load_text(text, "m.lqa")
    with tempfile.TemporaryDirectory() as d:
        return run(model, RunOptions(time=time, every=time / 2, out=d, quiet=True))


def mutate(rnd: random.Random, text: str, edits: int | None = None) -> str:
    """The text with a few random edits: extreme numbers, characters in and out, lines moved or cut."""
    for _ in range(edits if edits is not None else rnd.randint(1, 3)):
        kind = rnd.random()
        if kind < 0.4:  # a number replaced by an extreme
            import re

            nums = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?(/\d+)?", text))
            if nums:
                m = rnd.choice(nums)
                text = text[:m.start()] + rnd.choice(EXTREMES) + text[m.end():]
                continue
        if kind < 0.6 and text:  # a character inserted
            i = rnd.randint(0, len(text))
            text = text[:i] + rnd.choice(INSERTS) + text[i:]
        elif kind < 0.75 and text:  # a character deleted
            i = rnd.randrange(len(text))
            text = text[:i] + text[i + 1:]
        elif kind < 0.9:  # lines swapped or duplicated
            lines = text.split("\n")
            i, j = rnd.randrange(len(lines)), rnd.randrange(len(lines))
            if rnd.random() < 0.5:
                lines[i], lines[j] = lines[j], lines[i]
            else:
                lines.insert(i, lines[j])
            text = "\n".join(lines)
        else:  # cut short
            text = text[: rnd.randint(0, len(text))]
    return text


def errors_are_located(text: str) -> list[str]:
    """Load the text; return what is wrong with the errors it reports (empty if all fine or accepted)."""
    try:
        load_text(text, "m.lqa")
    except ModelErrors as err:
        lines = text.split("\n")
        problems = []
        for e in err.errors:
            sp = e.span
            if sp is None:
                problems.append(f"no location: {e.message}")
            elif not (1 <= sp.line <= len(lines) + 1 and 1 <= sp.column <= len(lines[sp.line - 1]
                                                                             if sp.line <= len(lines) else "") + 1):
                problems.append(f"location {sp.line}:{sp.column} outside the text: {e.message}")
        err.render()  # rendering must work too
        return problems
    return []


def run_one_second(text: str) -> dict:
    """Run an accepted model for one simulated second through the runner; its summary."""
    from lqa.runtime.runner import RunOptions, run

    model = load_text(text, "m.lqa")
    with tempfile.TemporaryDirectory() as d:
        return run(model, RunOptions(time=1.0, every=0.5, out=d, quiet=True))


FAST = settings(max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.randoms(use_true_random=False))
def test_generated_models_are_accepted(rnd):
    text = random_model(rnd)
    assert errors_are_located(text) == []
    try:
        load_text(text)  # valid by construction: accepted, unless its bodies happen not to fit
    except ModelErrors as err:
        assert all(e.message.startswith("cannot place") for e in err.errors), err.render()


@FAST
@given(st.randoms(use_true_random=False))
def test_check_never_raises_and_locates_every_error(rnd):
    assert errors_are_located(mutate(rnd, random_model(rnd))) == []


@settings(max_examples=25, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False), st.booleans())
def test_an_accepted_model_runs_one_second_and_keeps_its_mass_exactly(rnd, mutated):
    text = random_model(rnd)
    if mutated:
        text = mutate(rnd, text, edits=1)
    try:
        load_text(text)
    except ModelErrors:
        return  # refused (and located: the property above): nothing to run
    summary = run_one_second(text)
    assert summary["status"] in ("completed", "unstable"), summary["error"]
    if summary["status"] == "unstable":
        assert "invariant" in summary["error"] and "try" in summary["error"]
    else:
        assert summary["t_end"] == 1.0 or math.isclose(summary["t_end"], 1.0)
    assert mass_change(summary["invariants"]) == 0.0  # whole masses: exact


GENERATORS = {"lattice": (random_lattice_model, 10.0), "open": (random_open_model, 1.0)}


@FAST
@given(st.randoms(use_true_random=False), st.sampled_from(sorted(GENERATORS)))
def test_generated_lattice_and_open_models_are_accepted_and_mutations_located(rnd, kind):
    text = GENERATORS[kind][0](rnd)
    try:
        load_text(text)  # valid by construction: accepted, unless its bodies happen not to fit
    except ModelErrors as err:
        assert all(e.message.startswith("cannot place") for e in err.errors), err.render()
    assert errors_are_located(mutate(rnd, text)) == []


@settings(max_examples=16, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False), st.sampled_from(sorted(GENERATORS)), st.booleans())
def test_an_accepted_lattice_or_open_model_runs_and_its_books_close_exactly(rnd, kind, mutated):
    make, time = GENERATORS[kind]
    text = make(rnd)
    if mutated:
        text = mutate(rnd, text, edits=1)
    try:
        load_text(text)
    except ModelErrors:
        return  # refused, and located (the property above)
    summary = run_steps(text, time)
    assert summary["status"] in ("completed", "unstable"), summary["error"]
    if summary["status"] == "completed":
        assert math.isclose(summary["t_end"], time)
    assert mass_change(summary["invariants"]) == 0.0  # whole masses: exact, sources and sinks included


def test_the_lattice_and_open_generators_cover_their_forms():
    rnd = random.Random(3)
    lattice = "".join(random_lattice_model(rnd) for _ in range(100))
    for piece in ("world lattice", "moves step", "moves holes", "moves fixed", "displaces", "in moore",
                  "in vonneumann 2", "0 ->", "-> 0 @", "open", "L^n + L", "rebond moore", "in box"):
        assert piece in lattice, piece
    opened = "".join(random_open_model(rnd) for _ in range(100))
    for piece in ("0 ->", "in disc", "-> 0 @", "open", "at ", "every", "place", "remove", ".rate ="):
        assert piece in opened, piece


def mass_change(inv: dict) -> float:
    """The end mass minus what the account predicts (start + in - out; closed models: start)."""
    expected = (inv["mass_start"] + inv.get("mass_in", 0.0) - inv.get("mass_out", 0.0)
                + inv.get("mass_added", 0.0) - inv.get("mass_removed", 0.0))
    return inv["mass_end"] - expected


def test_the_generator_covers_the_grammar():
    rnd = random.Random(7)
    texts = "".join(random_model(rnd) for _ in range(200))
    for piece in ("world {", "shape circle", "shape square", "shape triangle", "valence", "bond pin",
                  "bond slide", "sensor", "place", "at (", "within", "->", "@", "^n", "where ring", "angle >=",
                  "brownian off", "passes", "/"):
        assert piece in texts, piece
