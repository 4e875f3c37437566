"""Text to model objects: the lark grammar in ``grammars/lqa.lark`` and a Transformer.

The Transformer has one method per alias of the grammar, so the two read side
by side. It builds :mod:`lqa.lang.model` objects with their source spans and
collects problems it can see locally (unknown world keys, repeated items)
instead of stopping at the first.

>>> m = parse(Source("m.lqa", "type A\\ntype B\\nA -> B @ 1/2\\n"))
>>> m.rules[0].rate
0.5
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import replace
from functools import lru_cache
from importlib import resources
from pathlib import Path

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken, VisitError

from lark import Tree

from lqa.lang.geometry import Obstacle
from lqa.lang.limits import INT_MAX, NUMBER_MAX
from lqa.lang.model import (AngleSpec, BondSpec, Event, Guard, Linear, Model, Neighbourhood, ObserveItem, Param,
                       ParticleType, Placement,
                       Region, Rule,
                       Shape, Term, World)
from lqa.lang.source import LqaError, ModelErrors, Source, Span

DEFAULT_WALL_THICKNESS = 0.2  # a wall without 'thickness'

# What a user calls the grammar's terminals in messages.
_TERMINAL_NAMES = {
    "NAME": "a name", "WORLD_KIND": "an engine's name (lattice, well-mixed)", "INT": "a whole number", "SIGNED_NUMBER": "a number", "STRING": "a quoted string",
    "ARROW": "'->'", "_SEP": "a new line or ';'", "$END": "the end of the file", "SHAPE": "a shape (circle, square, triangle)",
    "COMPARE": "a comparison (>=, <=, ==, !=, >, <)", "SIGN": "'+' or '-'",
}


def grammar_text() -> str:
    """The grammar, from the installed package or, in a source checkout, ``grammars/``."""
    try:
        return resources.files("lqa.grammars").joinpath("lqa.lark").read_text(encoding="utf-8")
    except (ModuleNotFoundError, FileNotFoundError, NotADirectoryError):
        return (Path(__file__).resolve().parents[2] / "grammars" / "lqa.lark").read_text(encoding="utf-8")


@lru_cache(maxsize=1)
def _parser() -> Lark:
    # cache=True keeps the built LALR tables in the temp folder, keyed by the grammar's hash:
    # building them is most of the start-up of 'lqa check'.
    return Lark(grammar_text(), parser="lalr", lexer="contextual", propagate_positions=True, maybe_placeholders=True,
                cache=True)


_KEYWORD_RUN = re.compile(r"([A-Za-z]+)[0-9_][A-Za-z0-9_]*")


def _span(meta_or_token) -> Span:
    m = meta_or_token
    return Span(m.line, m.column, m.end_line, m.end_column)


def _num(tok: Token) -> float:
    return float(tok)


class _Build(Transformer):
    """Tree to model objects; one method per grammar alias."""

    def __init__(self, source: Source, params: dict | None = None):
        super().__init__()
        self.errors: list[LqaError] = []
        self.text = source.text
        self.params: dict[str, Param] = params or {}
        self.param_uses: list[tuple[str, Span]] = []

    def _spaced(self, meta) -> None:
        """A keyword runs into what follows ('mass3'): the lexer split it, the user did not."""
        m = _KEYWORD_RUN.match(self.text, meta.start_pos)
        if m:
            kw = m.group(1)
            self.errors.append(LqaError(f"'{m.group(0)}' is not a keyword: write a space after '{kw}'",
                                        Span(meta.line, meta.column, meta.line, meta.column + len(m.group(0)))))

    # ---- numbers and small pieces
    @v_args(meta=True)
    def number(self, meta, items):
        value = _num(items[0])
        if items[1] is not None:
            den = _num(items[1])
            if den == 0:
                self.errors.append(LqaError("division by zero in a fraction", _span(meta)))
                return (1.0, _span(meta))
            value /= den
        # Every number passes here, so no later stage meets an infinity, a NaN or an overflow.
        if not math.isfinite(value) or abs(value) > NUMBER_MAX:
            self.errors.append(LqaError(f"this number is too large: numbers in a model lie within "
                                        f"±{NUMBER_MAX:g}", _span(meta)))
            return (1.0, _span(meta))
        return (value, _span(meta))

    @v_args(meta=True)
    def param_ref(self, meta, items):
        """A parameter where a number goes: its value (after any override)."""
        name, span = str(items[0]), _span(meta)
        p = self.params.get(name)
        if p is None:
            msg = f"unknown parameter '{name}'"
            close = difflib.get_close_matches(name, list(self.params), n=1, cutoff=0.5)
            hint = (f"did you mean '{close[0]}'?" if close else
                    f"declare it first: 'param {name} = 1'" if not self.params else
                    "parameters: " + ", ".join(self.params))
            self.errors.append(LqaError(msg, span, hint))
            return (1.0, span)
        self.param_uses.append((name, span))
        return (p.value, span)

    def count(self, items):
        return self._whole(items[0])

    @v_args(meta=True)
    def count_param(self, meta, items):
        """A parameter where a whole number goes (a count, valence, seed): it must be whole."""
        value, span = self.param_ref(meta, items)
        name = str(items[0])
        if not math.isfinite(value) or abs(value) > INT_MAX:
            self.errors.append(LqaError(f"'{name}' is {value:g} here, too large for a whole number", span))
            return 1
        if value != int(value):
            p = self.params.get(name)
            self.errors.append(LqaError(f"'{name}' is {value:g} here, but a whole number goes here", span,
                                        param_hint(p) if p else None))
        return int(value)

    def _whole(self, tok: Token) -> int:
        """A whole number (count, valence, seed...): one that fits in 64 bits, or a located error."""
        if len(tok) > 19 or int(tok) > INT_MAX:
            self.errors.append(LqaError(f"this whole number is too large: at most {INT_MAX}", _span(tok)))
            return 1
        return int(tok)

    def point(self, items):
        return (items[0][0], items[1][0])

    def point3(self, items):
        return ("xyz", (items[0][0], items[1][0], items[2][0]))

    # ---- parameters
    @v_args(meta=True)
    def param(self, meta, items):
        name = str(items[0])
        return ("param", self.params.get(name) or Param(name, items[1][0], items[1][0], _span(meta)))

    # ---- observe { clusters; bonds(H-T); rdf(A,B) }: what the run writes (lqa.runtime.observables)
    @v_args(meta=True)
    def observe(self, meta, items):
        return ("observe", tuple(i for i in items if i is not None), _span(meta))

    observe_line = observe

    @v_args(meta=True)
    def observe_item(self, meta, items):
        name, *args = items
        args = [a for a in args if a is not None]
        pair = any(a[2] for a in args)
        if pair and len(args) > 1:
            self.errors.append(LqaError("a bond's type pair is the one argument: write bonds(A-B)", _span(meta)))
        names = tuple(n for a in args for n in (a[0] if a[2] else (a[0],)))
        spans = tuple(sp for a in args for sp in (a[1] if a[2] else (a[1],)))
        return ObserveItem(str(name), names, pair, _span(meta), spans)

    def observe_arg(self, items):
        return (str(items[0]), _span(items[0]), False)

    def observe_pair(self, items):
        a, sign, b = items
        if str(sign) != "-":
            self.errors.append(LqaError(f"a type pair is written with '-', not '{sign}': {a}-{b}", _span(sign)))
        return ((str(a), str(b)), (_span(a), _span(b)), True)

    # ---- events (perturbations during a run)
    @v_args(meta=True)
    def event(self, meta, items):
        when, every, action = items
        text = " ".join(self.text[meta.start_pos:meta.end_pos].split())
        ev = replace(action, time=when[0], every=every[0] if every is not None else None, text=text, span=_span(meta))
        return ("event", ev)

    def ev_place(self, items):
        count, name, (kind, arg) = items
        ev = Event(0.0, "place", type=str(name), count=float(count), type_span=_span(name))
        if kind == "at":
            return replace(ev, at=arg)
        if kind == "within":
            return replace(ev, within=arg[0], center=arg[1])
        if kind == "in":
            return replace(ev, region=arg)
        return ev

    def ev_remove(self, items):
        amount, percent, name, nearest = items
        return Event(0.0, "remove", type=str(name), count=amount[0], percent=percent is not None,
                     nearest=str(nearest) if nearest is not None else None, type_span=_span(name),
                     nearest_span=_span(nearest) if nearest is not None else Span(0, 0))

    def ev_set(self, items):
        (name, span), value = items
        return Event(0.0, "set", name=name, value=value[0], name_span=span)

    def ev_step(self, items):
        (name, span), value = items
        return Event(0.0, "step", name=name, value=value[0], name_span=span)

    @v_args(meta=True)
    def target_name(self, meta, items):
        return (".".join(str(i) for i in items if i is not None), _span(meta))

    @v_args(meta=True)
    def target_world(self, meta, items):
        return ("world." + str(items[0]), _span(meta))

    @v_args(meta=True)
    def target_place(self, meta, items):
        return ("place." + str(items[0]), _span(meta))

    # ---- title
    @v_args(meta=True)
    def title(self, meta, items):
        return ("title", items[0][1:-1], _span(meta))

    # ---- world
    @v_args(meta=True)
    def world(self, meta, items):
        kind, *rest = items  # 'world lattice { ... }': the engine; None for plain 'world { ... }'
        return ("world", [i for i in rest if i is not None], _span(meta), kind)

    def _item(key):
        @v_args(meta=True)
        def method(self, meta, items):
            self._spaced(meta)
            items = [self._whole(i) if isinstance(i, Token) and i.type == "INT" else i for i in items]
            return (key, items, _span(meta))
        return method

    size = _item("size")
    size3 = _item("size3")  # size X x Y x Z: world spheres in 3D
    dims = _item("dims")
    dynamics = _item("dynamics")
    repulsion = _item("repulsion")
    boundary = _item("boundary")
    world_brownian = _item("brownian")
    damping = _item("damping")
    gravity = _item("gravity")
    dt = _item("dt")
    seed = _item("seed")
    iterations = _item("iterations")
    substeps = _item("substeps")
    kick = _item("kick")

    @v_args(meta=True)
    def world_brownian_off(self, meta, items):
        return ("brownian", [(0.0, _span(meta))], _span(meta))

    # ---- types
    shape = _item("shape")
    mass = _item("mass")
    valence = _item("valence")
    type_brownian = _item("brownian")
    diffusion = _item("diffusion")
    tether = _item("tether")
    sensor = _item("sensor")
    bond_spring = _item("bond_spring")
    bond_pin = _item("bond_pin")
    bond_slide = _item("bond_slide")
    friction = _item("friction")
    elasticity = _item("elasticity")
    color = _item("color")
    passes = _item("passes")
    angle_formed = _item("angle_formed")
    angle_rest = _item("angle_rest")
    angle_min = _item("angle_min")
    moves = _item("moves")
    displaces = _item("displaces")

    @v_args(meta=True)
    def type_brownian_off(self, meta, items):
        return ("brownian", [(0.0, _span(meta))], _span(meta))

    @v_args(meta=True)
    def type_decl(self, meta, items):
        name, label, *rest = items
        return ("type", name, label, [i for i in rest if i is not None], _span(meta))

    # ---- placements
    def place_at(self, items):
        return ("at", items[0])

    def place_random(self, items):
        return ("random", None)

    def place_random_within(self, items):
        return ("within", (items[0][0], items[1]))

    def place_random_in(self, items):
        return ("in", items[0])

    @v_args(meta=True)
    def region_corners(self, meta, items):
        """``box (x0, y0) (x1, y1)``: the same box region, given by its corners."""
        (x0, y0), (x1, y1) = items
        return Region("box", ((x0 + x1) / 2, (y0 + y1) / 2), size=(x1 - x0, y1 - y0), span=_span(meta))

    @v_args(meta=True)
    def place(self, meta, items):
        count, name, where = items
        kind, arg = where
        p = Placement(count=count, type=str(name), span=_span(meta), type_span=_span(name))
        if kind == "at":
            p = replace(p, at=arg)
        elif kind == "within":
            p = replace(p, within=arg[0], center=arg[1], region=Region("disc", arg[1], radius=arg[0], span=_span(meta)))
        elif kind == "in":
            p = replace(p, region=arg)
        return ("place", p)

    # ---- obstacles: each statement yields one Obstacle per piece
    @v_args(meta=True)
    def obstacle_thickness(self, meta, items):
        return ("thickness", items[0][0], _span(meta))

    @v_args(meta=True)
    def obstacle_friction(self, meta, items):
        return ("friction", items[0][0], _span(meta))

    @v_args(meta=True)
    def obstacle_elasticity(self, meta, items):
        return ("elasticity", items[0][0], _span(meta))

    def _obstacle_options(self, options: list, allowed: tuple[str, ...]) -> dict:
        """The options' values by key, and under ``spans`` where the friction and elasticity were written
        (an engine without them refuses them there)."""
        values: dict = {}
        spans: dict = {}
        for key, value, span in options:
            if key not in allowed:
                self.errors.append(LqaError(f"'{key}' is for walls only: an obstacle's shape gives its size", span,
                                            "an obstacle takes 'friction' and 'elasticity'"))
                continue
            if key in values:
                self.errors.append(LqaError(f"'{key}' is given twice for this obstacle", span))
            values[key] = value
            if key in ("friction", "elasticity"):
                spans[key] = span
        if spans:
            values["spans"] = spans
        return values

    @staticmethod
    def _split(items):
        points = [i for i in items if isinstance(i, tuple) and len(i) == 2 and not isinstance(i[1], Span)]
        options = [i for i in items if isinstance(i, tuple) and len(i) == 3 and isinstance(i[0], str)]
        return points, options

    @v_args(meta=True)
    def wall(self, meta, items):
        points, options = self._split(items)
        o = self._obstacle_options(options, ("thickness", "friction", "elasticity"))
        half = o.get("thickness", DEFAULT_WALL_THICKNESS) / 2
        extra = {k: o[k] for k in ("friction", "elasticity", "spans") if k in o}
        return ("obstacles", [Obstacle("segment", (a, b), radius=half, span=_span(meta), **extra)
                              for a, b in zip(points, points[1:])], o.get("thickness"), _span(meta))

    @v_args(meta=True)
    def obstacle_circle(self, meta, items):
        radius, *rest = items
        points, options = self._split(rest)
        o = self._obstacle_options(options, ("friction", "elasticity"))
        return ("obstacles", [Obstacle("circle", (c,), radius=radius[0], span=_span(meta), **o) for c in points],
                None, _span(meta))

    @v_args(meta=True)
    def obstacle_polygon(self, meta, items):
        points, options = self._split(items)
        o = self._obstacle_options(options, ("friction", "elasticity"))
        return ("obstacles", [Obstacle("polygon", tuple(points), span=_span(meta), **o)], None, _span(meta))

    @v_args(meta=True)
    def obstacle_box(self, meta, items):
        points, options = self._split(items)
        o = self._obstacle_options(options, ("friction", "elasticity"))
        (x0, y0), (x1, y1) = points
        corners = ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
        return ("obstacles", [Obstacle("polygon", corners, span=_span(meta), **o)], None, _span(meta))

    @v_args(meta=True)
    def obstacle_sphere(self, meta, items):
        radius, *rest = items
        points = [i[1] for i in rest if isinstance(i, tuple) and i[0] == "xyz"]
        o = self._obstacle_options([i for i in rest if i[0] != "xyz"], ("friction", "elasticity"))
        return ("obstacles", [Obstacle("sphere", (c,), radius=radius[0], span=_span(meta), **o) for c in points],
                None, _span(meta))

    @v_args(meta=True)
    def obstacle_plane(self, meta, items):
        (_, at), (_, normal), *rest = items
        o = self._obstacle_options(rest, ("friction", "elasticity"))
        return ("obstacles", [Obstacle("plane", (at, normal), span=_span(meta), **o)], None, _span(meta))

    # ---- rules
    def exp_var(self, items):
        return Linear(0, ((str(items[0]), 1),))

    def exp_int(self, items):
        return Linear(self._whole(items[0]))

    def exponent(self, items):  # "(" linear ")"
        return items[0]

    def lin_int(self, items):
        return Linear(self._whole(items[0]))

    def lin_var(self, items):
        coef, name = items
        return Linear(0, ((str(name), self._whole(coef) if coef is not None else 1),))

    def linear(self, items):
        total = items[0]
        for sign, term in zip(items[1::2], items[2::2]):
            if sign == "-":
                term = Linear(-term.const, tuple((v, -c) for v, c in term.terms))
            total = total + term
        return total

    @v_args(meta=True)
    def term(self, meta, items):
        count, name, chain = items
        return Term(count=self._whole(count) if count is not None else 1, type=str(name), chain=chain,
                    span=_span(meta), type_span=_span(name))

    @v_args(meta=True)
    def zero_term(self, meta, items):
        """``0``: nothing, one side of a source or a sink. Any other bare number is a slip."""
        if int(items[0]) != 0:
            self.errors.append(LqaError(f"'{items[0]}' is a count without a type: write '{items[0]}A' for "
                                        f"{items[0]} bodies of A, or '0' for nothing", _span(meta)))
        return ("zero", _span(meta))

    def complex(self, items):
        # 'A.B': each term but the last is bonded to the next; a side stays a flat tuple of terms.
        zeros = [t for t in items if isinstance(t, tuple)]
        if zeros and len(items) > 1:
            self.errors.append(LqaError("'0' stands for nothing and cannot be bonded", zeros[0][1]))
            items = [t for t in items if not isinstance(t, tuple)]
        return tuple(replace(t, bond_next=True) for t in items[:-1]) + tuple(items[-1:])

    def side(self, items):
        items = [t for group in items for t in group]
        zeros = [t for t in items if isinstance(t, tuple)]
        if zeros and len(items) > 1:
            self.errors.append(LqaError("'0' stands for nothing and stands alone on its side of a rule", zeros[0][1]))
        return tuple(t for t in items if not isinstance(t, tuple))

    # ---- regions and open rules
    @v_args(meta=True)
    def region_disc(self, meta, items):
        radius, at = items
        return Region("disc", at if at is not None else (0.0, 0.0), radius=radius[0], span=_span(meta))

    @v_args(meta=True)
    def region_box(self, meta, items):
        w, h, at = items
        return Region("box", at if at is not None else (0.0, 0.0), size=(w[0], h[0]), span=_span(meta))

    def in_region(self, items):
        return ("region", items[0])

    @v_args(meta=True)
    def open_mark(self, meta, items):
        return ("open", _span(meta))

    @v_args(meta=True)
    def within_radius(self, meta, items):
        return ("within", items[0][0], _span(meta))

    @v_args(meta=True)
    def mass_action(self, meta, items):
        return ("mass-action", True, _span(meta))

    @v_args(meta=True)
    def rate(self, meta, items):
        return ("rate", items[0][0], _span(meta))

    @v_args(meta=True)
    def condition(self, meta, items):
        name, op, value = items
        return Guard(str(name), str(op), value[0], _span(meta))

    @v_args(meta=True)
    def condition_of(self, meta, items):
        name, of, op, value = items
        return Guard(str(name), str(op), value[0], _span(meta), of=str(of), of_span=_span(of))

    def guard(self, items):
        return ("guard", tuple(items))

    # ---- lattice options of a rule
    @v_args(meta=True)
    def neighbourhood(self, meta, items):
        name, radius = items
        return Neighbourhood(str(name), int(radius) if radius is not None else 1, span=_span(meta))

    @v_args(meta=True)
    def near(self, meta, items):
        return ("near", items[0], _span(meta))

    @v_args(meta=True)
    def put(self, meta, items):
        return ("put", tuple(items), _span(meta))

    @v_args(meta=True)
    def rebond(self, meta, items):
        return ("rebond", (items[0], items[1], items[2] or ()), _span(meta))

    def rebond_where(self, items):
        return tuple(items)

    @v_args(meta=True)
    def rule(self, meta, items):
        name, reactants, _arrow, products, *options = items
        rate = rate_span = None
        guards: tuple[Guard, ...] = ()
        extra: dict = {}
        option_spans: dict = {}
        for opt in options:
            if opt[0] == "rate":
                if rate is not None:
                    self.errors.append(LqaError("a rule has at most one rate", opt[2]))
                rate, rate_span = opt[1], opt[2]
            elif opt[0] == "region":
                if "region" in extra:
                    self.errors.append(LqaError("a rule has at most one region ('in ...')", opt[1].span))
                extra["region"] = opt[1]
            elif opt[0] == "open":
                extra.update(open=True, open_span=opt[1])
            elif opt[0] == "guard":
                guards += opt[1]
            elif opt[0] in ("within", "mass-action"):  # engines declare them by these names (option_spans)
                _once(opt[0], opt[2], option_spans, self.errors, "rule")
                extra["mass_action" if opt[0] == "mass-action" else "within"] = opt[1]
            else:  # lattice options: 'in moore', 'put in ...', 'rebond ...'
                _once(opt[0], opt[2], option_spans, self.errors, "rule")
                if opt[0] == "rebond":
                    extra["rebond"], extra["rebond_pairs"], extra["rebond_guards"] = opt[1]
                else:
                    extra[opt[0]] = opt[1]
        return ("rule", Rule(name=str(name) if name is not None else "", reactants=reactants or (),
                             products=products or (), rate=rate, guards=guards, span=_span(meta),
                             rate_span=rate_span, option_spans=option_spans, **extra))

    def start(self, items):
        return [i for i in items if i is not None]


_WORLD_KEYS = {"size", "boundary", "brownian", "damping", "gravity", "dt", "seed", "iterations", "substeps", "kick",
               "dims", "dynamics", "repulsion"}


def param_hint(p: Param) -> str:
    """Where a parameter's value comes from, for an error it causes.

    >>> param_hint(Param("decay", 0.06, 0.0075, Span(3, 1)))
    'decay = 0.06 is set by an override (the file sets 0.0075 at line 3)'
    """
    if p.value != p.default:
        return f"{p.name} = {p.value:g} is set by an override (the file sets {p.default:g} at line {p.span.line})"
    return f"{p.name} = {p.value:g} is set at line {p.span.line}"


def _param_values(trees: list, overrides: dict[str, float], errors: list[LqaError]) -> dict[str, Param]:
    """The parameters declared in the file, in order, with overrides applied: known before any use."""
    params: dict[str, Param] = {}
    declared = {str(st.children[0]) for tree in trees for st in tree.children
                if isinstance(st, Tree) and st.data == "param"}
    for tree in trees:
        for st in tree.children:
            if not (isinstance(st, Tree) and st.data == "param"):
                continue
            tok, num = st.children
            name, span = str(tok), _span(st.meta)
            if num.data == "param_ref":
                ref_name = str(num.children[0])
                ref = params.get(ref_name)
                value = ref.value if ref is not None else 1.0  # an unknown name is reported when it is built
                if ref is None and ref_name in declared:
                    errors.append(LqaError(f"parameter '{ref_name}' is used before its 'param' line", _span(num.meta)))
            else:
                value = _num(num.children[0])
                if num.children[1] is not None and _num(num.children[1]) != 0:
                    value /= _num(num.children[1])
            if name in params:
                errors.append(LqaError(f"parameter '{name}' is declared twice", span,
                                       f"the first is at line {params[name].span.line}"))
                continue
            params[name] = Param(name, float(overrides.get(name, value)), value, span)
    return params


def _assemble(source: Source, statements: list, errors: list[LqaError], params: dict[str, Param] | None = None,
              uses: list | None = None) -> Model:
    """Statements, in file order, to one Model; repeated or misplaced items are errors."""
    title, world = "", World()
    types: list[ParticleType] = []
    placements: list[Placement] = []
    rules: list[Rule] = []
    obstacles: list[Obstacle] = []
    events: list[Event] = []
    observe: list[ObserveItem] = []
    seen_world: Span | None = None
    for i, st in enumerate(statements):
        kind = st[0]
        if kind == "title":
            if title:
                errors.append(LqaError("a model has one title; this is the second", st[2]))
            title = st[1]
        elif kind == "world":
            if seen_world is not None:
                errors.append(LqaError("a model has one world block; merge this one into the first", st[2]))
            seen_world = st[2]
            world = _build_world(st[1], errors)
            if st[3] is not None:  # 'world lattice { ... }'
                spans = dict(world.spans, kind=_span(st[3]))
                world = replace(world, kind=str(st[3]), spans=spans)
        elif kind == "type":
            types.append(_build_type(st, errors))
        elif kind == "place":
            placements.append(st[1])
        elif kind == "rule":
            r = st[1]
            rules.append(replace(r, name=r.name or f"rule#{len(rules) + 1}"))
        elif kind == "obstacles":
            if st[2] is not None and st[2] <= 0:
                errors.append(LqaError(f"a wall's thickness must be positive, not {st[2]:g}", st[3]))
            obstacles += st[1]
        elif kind == "event":
            events.append(st[1])
        elif kind == "observe":
            for item in st[1]:
                if item.column in (o.column for o in observe):
                    errors.append(LqaError(f"'{item.column}' is observed twice", item.span))
                else:
                    observe.append(item)
    return Model(title=title, world=world, types=tuple(types), placements=tuple(placements),
                 rules=tuple(rules), path=source.path, obstacles=tuple(obstacles), params=tuple((params or {}).values()),
                 events=tuple(events), observe=tuple(observe), param_uses=tuple(uses or ()), text=source.text)


def _once(key: str, span: Span, seen: dict, errors: list[LqaError], where: str) -> None:
    if key in seen:
        errors.append(LqaError(f"'{key}' is given twice in this {where}", span,
                               hint=f"the first is at line {seen[key].line}"))
    seen[key] = span


def _build_world(items: list, errors: list[LqaError]) -> World:
    values: dict = {}
    spans: dict[str, Span] = {}
    for key, args, span in items:
        _once("size" if key == "size3" else key, span, spans, errors, "world block")
        if key == "size":
            values["size"] = (args[0][0], args[1][0])
        elif key == "size3":  # X x Y x Z (world spheres in 3D): the third length is the depth
            values["size"] = (args[0][0], args[1][0])
            values["depth"] = args[2][0]
        elif key in ("boundary", "kick", "dynamics"):
            values[key] = str(args[0])
        elif key == "gravity":
            values["gravity"] = tuple(a[0] for a in args)  # GX GY, or GX GY GZ (world spheres in 3D)
        elif key in ("seed", "iterations", "substeps", "dims"):
            values[key] = int(args[0])
        else:
            values[key] = args[0][0]
    return World(**values, spans=spans)


def _build_type(st: tuple, errors: list[LqaError]) -> ParticleType:
    _, name, label, items, span = st
    values: dict = {}
    spans: dict[str, Span] = {}
    for key, args, item_span in items:
        group = "bond" if key.startswith("bond") else "angle" if key.startswith("angle") else key
        _once(group, item_span, spans, errors, f"type {name}")
        if key == "shape":
            values["shape"] = Shape(str(args[0]), args[1][0])
        elif key == "valence":
            values["valence"] = int(args[0])
        elif key == "color":
            values["color"] = args[0][1:-1]
        elif key == "passes":
            values["passes"] = tuple(str(a) for a in args)
            spans["passes_names"] = tuple(Span(a.line, a.column, a.end_line, a.end_column) for a in args)
        elif key == "displaces":
            values["displaces"] = tuple(str(a) for a in args)
            spans["displaces_names"] = tuple(Span(a.line, a.column, a.end_line, a.end_column) for a in args)
        elif key == "moves":
            values["moves"] = str(args[0])
        elif key == "bond_spring":
            values["bond"] = BondSpec("spring", frequency=args[0][0], damping_ratio=args[1][0])
        elif key == "bond_pin":
            values["bond"] = BondSpec("pin")
        elif key == "bond_slide":
            values["bond"] = BondSpec("slide", min=args[0][0], max=args[1][0])
        elif key.startswith("angle_"):
            mode = key[len("angle_"):]
            values["angle"] = AngleSpec(args[0][0], mode, args[1][0] if len(args) > 1 else 0.0)
        else:
            values[key] = args[0][0]
    if "diffusion" in spans and "brownian" in spans:
        errors.append(LqaError(f"type {name} sets its Brownian motion twice: by 'brownian' (line "
                               f"{spans['brownian'].line}) and by 'diffusion'", spans["diffusion"],
                               "give one: 'diffusion D' sets the Brownian strength from D"))
    return ParticleType(name=str(name), label=label[1:-1] if label else "", span=span, spans=spans, **values)


def _syntax_error(err: UnexpectedInput, text: str) -> LqaError:
    """A lark error in the user's words, with a 'did you mean' for misspelt keywords."""
    line, col = err.line, err.column
    if isinstance(err, UnexpectedCharacters):
        ch = text[err.pos_in_stream] if err.pos_in_stream < len(text) else "?"
        return LqaError(f"unexpected character {ch!r}", Span(line, col, line, col + 1))
    tok = getattr(err, "token", None)
    expected = sorted(getattr(err, "expected", None) or getattr(err, "accepts", None) or [])
    words = []
    keywords = []
    # Where a number goes a parameter's name may too: say so once, rather than "a name, a number".
    numeric = "NAME" in expected and ("SIGNED_NUMBER" in expected or "INT" in expected)
    for name in expected:
        if numeric and name == "NAME":
            continue
        if numeric and name in ("SIGNED_NUMBER", "INT"):
            words.append(_TERMINAL_NAMES[name] + " (or a parameter)")
            continue
        if name in _TERMINAL_NAMES:
            words.append(_TERMINAL_NAMES[name])
            continue
        pattern = _parser().get_terminal(name).pattern
        value = getattr(pattern, "value", name)
        if pattern.type == "str":
            keywords.append(value)
            words.append(f"'{value}'")
        else:
            words.append(name.lower())
    if isinstance(err, UnexpectedEOF) or tok is None or tok.type == "$END":
        where = "the end of the file"
        span = Span(line if line > 0 else text.count("\n") + 1, max(col, 1))
    else:
        shown = "end of line" if tok.type == "_SEP" and "\n" in tok else repr(str(tok).strip() or str(tok))
        where = shown
        span = Span(tok.line, tok.column, tok.line, tok.column + max(1, len(str(tok).split("\n")[0])))
    msg = f"unexpected {where}"
    if words:
        msg += "; expected " + (words[0] if len(words) == 1 else "one of " + ", ".join(dict.fromkeys(words)))
    hint = None
    if tok is not None and tok.type in ("NAME", "WORLD_KIND"):  # a word where a keyword goes
        close = difflib.get_close_matches(str(tok), keywords, n=1)
        if close:
            hint = f"did you mean '{close[0]}'?"
    return LqaError(msg, span, hint)


def _statement_chunks(text: str) -> list[tuple[int, int]]:
    """Start and end offsets of top-level statements: used to go on after a syntax error."""
    chunks, depth, start, i = [], 0, 0, 0
    in_string = in_comment = False
    while i < len(text):
        c = text[i]
        if in_comment:
            in_comment = c != "\n"
            if in_comment:
                i += 1
                continue
        if in_string:
            in_string = c != '"' and c != "\n"
        elif c == "#":
            in_comment = True
        elif c == '"':
            in_string = True
        elif c == "{":
            depth += 1
        elif c == "}":
            depth = max(0, depth - 1)
        elif c in ";\n" and depth == 0:
            chunks.append((start, i))
            start = i + 1
        i += 1
    chunks.append((start, len(text)))
    return [(a, b) for a, b in chunks if text[a:b].split("#")[0].strip()]


def _blank_outside(text: str, a: int, b: int) -> str:
    """The text with everything outside [a, b) blanked, newlines kept, so positions stay right."""
    keep = lambda s: "".join(c if c == "\n" else " " for c in s)  # noqa: E731
    return keep(text[:a]) + text[a:b] + keep(text[b:])


def _without_broken_items(text: str, a: int, b: int, err: UnexpectedInput, tries: int = 20) -> tuple:
    """The statement text[a:b] parsed with the block items that hold syntax errors blanked, and the errors
    of the items after the first; (None, []) if an error lies outside its ``{ ... }`` block.

    So a type whose block has a mistake is still declared, with the items that parse, and the rest
    of the check does not report every use of it as an unknown type.
    """
    brace = text.find("{", a, b)
    if brace < 0:
        return None, []
    more: list[LqaError] = []
    current = text
    for attempt in range(tries):
        pos = getattr(err, "pos_in_stream", None)
        tok = getattr(err, "token", None)
        if tok is not None and getattr(tok, "start_pos", None) is not None and tok.type != "$END":
            pos = tok.start_pos
        if pos is None or not brace < pos < b or isinstance(err, UnexpectedEOF):
            return None, []
        start = max(current.rfind(c, brace, pos) for c in ";\n{") + 1
        ends = [i for i in (current.find(c, pos, b) for c in ";\n}") if i >= 0]
        end = min(ends) if ends else b
        if end < b and current[end] == ";":
            end += 1  # the item's own separator goes with it: '{ mass 2; mass ; valence 2 }' stays well formed
        if not current[start:end].strip(" \t;"):
            return None, []  # nothing left to take out
        current = current[:start] + "".join(" " if c != "\n" else c for c in current[start:end]) + current[end:]
        try:
            return _parser().parse(_blank_outside(current, a, b)), more
        except UnexpectedInput as again:
            err = again
            more.append(_syntax_error(again, text))
    return None, []


def parse(source: Source, params: dict[str, float] | None = None) -> Model:
    """Parse a model; raise :class:`ModelErrors` with every syntax error found."""
    model, errors = parse_partial(source, params)
    if errors:
        raise ModelErrors(source, errors)
    return model


def parse_partial(source: Source, params: dict[str, float] | None = None) -> tuple[Model, list[LqaError]]:
    """Parse a model as far as it goes: the statements that parse, and the syntax errors.

    After a syntax error each top-level statement is parsed on its own, so one
    run reports the errors of all statements, not only the first. ``params``
    replaces the values of declared parameters (overrides) before anything uses them.
    """
    text = source.text if source.text.endswith("\n") else source.text + "\n"
    errors: list[LqaError] = []
    try:
        trees = [_parser().parse(text)]
    except UnexpectedInput:
        trees = []
        for a, b in _statement_chunks(text):
            try:
                trees.append(_parser().parse(_blank_outside(text, a, b)))
            except UnexpectedInput as err:
                errors.append(_syntax_error(err, text))
                tree, more = _without_broken_items(text, a, b, err)
                if tree is not None:  # 'type A { mass ; }' still declares A: one mistake, one error
                    trees.append(tree)
                    errors += more
    # Parameters first: a value is known wherever it is used, before or after its 'param' line.
    values = _param_values(trees, params or {}, errors)
    statements: list = []
    uses: list = []
    for tree in trees:
        build = _Build(source, values)
        try:
            statements += build.transform(tree)
        except VisitError as err:  # a bug in the builder, not in the model
            raise err.orig_exc from err
        errors += build.errors
        uses += build.param_uses
    return _assemble(source, statements, errors, values, uses), errors
