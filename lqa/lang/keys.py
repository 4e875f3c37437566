"""One table of the keys of ``world { ... }`` and ``type T { ... }``: what each is, its default, its range,
whether it can change during a run, and (from the engines' own declarations) which engines take it.

The table drives the checks of numbers against their ranges (:func:`lqa.lang.check._check_limits`), the
names that ``--set`` and events may set (:mod:`lqa.lang.overrides`), and the language reference's table of
keys by engine (docs/language.md, written by :func:`markdown_table`; a test holds the two equal).

>>> KEY["world.damping"].default, KEY["world.damping"].limit, KEY["world.damping"].settable
(0.5, 'damping', True)
>>> engines_taking(KEY["type.moves"])
['lattice']
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """A key of a world or type block, as the model writes it (the name in its block's ``spans``)."""

    owner: str  # "world" or "type"
    name: str  # as written: 'damping', 'shape', 'moves'
    value: str  # what follows it: "number", "whole number", "word", ...
    default: object  # the language's default ("none": absent unless written)
    limit: str | None  # the key of lqa.lang.limits.LIMITS its number(s) must lie in
    settable: bool  # may --set / an event change it ('world.NAME', 'TYPE.NAME')
    meaning: str

    @property
    def qualified(self) -> str:
        return f"{self.owner}.{self.name}"

    @property
    def whole(self) -> bool:
        return self.value == "whole number"


KEYS: tuple[Key, ...] = (
    Key("world", "size", "W x H [x D]", "30 x 30", "size", False,
        "the arena (cells, on a lattice; the reactor's area, well mixed; a box of three lengths in 3D)"),
    Key("world", "boundary", "word", "walls", None, False, "walls, circle or none (walls or periodic: spheres)"),
    Key("world", "brownian", "number", 1.0, "brownian", True, "δ, the strength of Brownian motion"),
    Key("world", "damping", "number", 0.5, "damping", True, "fraction of velocity kept after a second"),
    Key("world", "gravity", "gx gy [gz]", "0 0", "gravity", False, "a uniform acceleration (gz in 3D)"),
    Key("world", "dt", "number", 1 / 60, "dt", True, "the time step in seconds"),
    Key("world", "seed", "whole number", 1, "seed", True, "the seed of the run's random generator"),
    Key("world", "iterations", "whole number", 10, "iterations", True, "pymunk solver iterations"),
    Key("world", "substeps", "whole number", 1, "substeps", True, "pymunk steps per time step"),
    Key("world", "kick", "word", "force", None, False, "how the Brownian kick enters a step: force or velocity"),
    Key("world", "dims", "whole number", 2, "dims", False, "2 (discs) or 3 (spheres)"),
    Key("world", "dynamics", "word", "brownian", None, False, "brownian (overdamped) or langevin (with inertia)"),
    Key("world", "repulsion", "number", "chosen stable", "repulsion", False,
        "stiffness of the soft repulsion (force per overlap), one for every pair; chosen per pair when absent"),
    Key("type", "shape", "circle R, square S, triangle R, sphere R", "circle 0.5", "shape", True, "the body's outline ('T.size')"),
    Key("type", "mass", "number", 1.0, "mass", True, "the body's mass"),
    Key("type", "valence", "whole number", 0, "valence", True, "the most bonds a body may hold"),
    Key("type", "brownian", "number", "the world's", "brownian", True, "this type's own δ"),
    Key("type", "diffusion", "number", "none", "diffusion", False,
        "D: sets δ by the free-particle relation D = δ²/(2m²γ²)"),
    Key("type", "tether", "number", "none", "tether", True, "a spring to a fixed point"),
    Key("type", "sensor", "number", "none", "sensor", True, "a sensor disc reaching past the outline"),
    Key("type", "bond", "spring HZ RATIO, pin, slide MIN MAX", "spring 4 0.5", None, False, "how its bonds behave"),
    Key("type", "angle", "stiffness K [rest D | min D]", "none", None, False, "an angular spring between two bonds"),
    Key("type", "friction", "number", 0.2, "friction", True, "Coulomb friction of the outline"),
    Key("type", "elasticity", "number", 0.0, "elasticity", True, "restitution in collisions"),
    Key("type", "color", '"#rrggbb"', "chosen by the drawing", None, False, "its colour in pictures"),
    Key("type", "passes", "T, U, ...", "none", None, False, "types it passes through"),
    Key("type", "moves", "word", "holes", None, False, "how it moves on a lattice: holes, step or fixed"),
    Key("type", "displaces", "T, U, ...", "none", None, False, "types a stepping body swaps places with"),
)
KEY: dict[str, Key] = {k.qualified: k for k in KEYS}

# Rule options as a model writes them (engines declare them by the names in Rule.option_spans).
RULE_OPTION_WORDS = {"near": "in", "put": "put in", "rebond": "rebond"}


# Keys that --set and events name otherwise: a type's shape is set by its size ('T.size').
SET_AS = {"shape": "size"}


def settable(owner: str) -> dict[str, type]:
    """The names ``--set`` and events give the settable keys of ``owner``, with the type of their value."""
    out = {}
    for k in KEYS:
        if k.owner == owner and k.settable:
            out[SET_AS.get(k.name, k.name)] = int if k.whole else float
    return out


def key_set_as(setting: str) -> str:
    """The key, as the model writes it, that a --set name sets: ``key_set_as("size") == "shape"``."""
    return next((key for key, name in SET_AS.items() if name == setting), setting)


def engines_taking(key: Key) -> list[str]:
    """The engines whose declared world_keys / type_keys hold the key."""
    from lqa.engines import engines_that

    declared = "world_keys" if key.owner == "world" else "type_keys"
    return engines_that(lambda e: key.name in getattr(e, declared))


def markdown_table() -> str:
    """The language reference's table of keys by engine (docs/language.md, "Keys by engine")."""
    from lqa.lang.limits import LIMITS

    rows = ["| Key | Value | Default | Range | `--set` | Engines | Meaning |", "|---|---|---|---|---|---|---|"]
    for k in KEYS:
        default = f"{k.default:.6g}" if isinstance(k.default, float) else str(k.default)
        rng = LIMITS[k.limit].describe() if k.limit else ""
        who = ", ".join(engines_taking(k)) or "none"
        name = f"`{k.owner} {{ {k.name} }}`" if k.owner == "world" else f"`type {{ {k.name} }}`"
        rows.append(f"| {name} | {k.value} | {default} | {rng} | {'yes' if k.settable else ''} | {who} | {k.meaning} |")
    return "\n".join(rows) + "\n"


def engines_table() -> str:
    """The language reference's table of engines: what each fires and takes, from the registry."""
    from lqa.engines import ENGINES

    rows = ["| Engine | Asked for by | Simulates | Time | Rule kinds it fires | Also takes |", "|---|---|---|---|---|---|"]
    for kind, e in ENGINES.items():
        extra = sorted(e.features) + [f"`{RULE_OPTION_WORDS.get(o, o)}`" for o in sorted(e.rule_options)]
        rows.append(f"| {kind} | `{e.header()}` | {e.summary} | {e.time_unit} | {', '.join(sorted(e.rule_kinds))} "
                    f"| {', '.join(extra) or '—'} |")
    return "\n".join(rows) + "\n"


def reference_tables() -> str:
    """Both tables, as docs/language.md holds them between its 'generated' markers."""
    return engines_table() + "\n" + markdown_table()


if __name__ == "__main__":  # python -m lqa.lang.keys: the tables for docs/language.md ("Engines and their keys")
    print(reference_tables(), end="")
