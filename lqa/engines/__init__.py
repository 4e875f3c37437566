"""The engines that run a model, as a registry: ``world KIND { ... }`` picks one by its kind.

Each engine class declares what it is and what it takes (kind, rule kinds, world
and type keys, run options, time unit, its own checks and failure explanations:
see :class:`~lqa.engines.base.Engine`). Everything outside ``lqa/engines/``
asks the registry, never which engine it is. Adding an engine is one line here.

>>> from lqa import load_text
>>> type(make_engine(load_text("type A\\n"))).__name__
'LiquidEngine'
>>> sorted(ENGINES)
['lattice', 'liquid', 'spheres', 'well-mixed']
>>> ENGINES["lattice"].time_unit
'steps'
"""
from __future__ import annotations

from collections.abc import Iterator, Mapping
from importlib import import_module

from lqa.engines.base import Engine, Invariants
from lqa.lang.model import Model

__all__ = ["ENGINES", "Engine", "Invariants", "make_engine", "engine_class"]

# kind -> "module:Class". Imported on first use, so a lattice user never imports pymunk.
_REGISTRY: dict[str, str] = {
    "liquid": "lqa.engines.liquid:LiquidEngine",
    "lattice": "lqa.engines.lattice:LatticeEngine",
    "well-mixed": "lqa.engines.well_mixed:WellMixedEngine",
    "spheres": "lqa.engines.spheres:SpheresEngine",
}


class _Engines(Mapping):
    """kind -> engine class, importing each engine's module when it is first asked for."""

    def __init__(self, registry: dict[str, str]):
        self._where = registry
        self._loaded: dict[str, type[Engine]] = {}

    def __getitem__(self, kind: str) -> type[Engine]:
        if kind not in self._loaded:
            from lqa.runtime.pending import signals_held

            module, name = self._where[kind].split(":")
            with signals_held():  # (a Ctrl-C inside pymunk's or numba's import would leave it half made)
                self._loaded[kind] = getattr(import_module(module), name)
        return self._loaded[kind]

    def __contains__(self, kind: object) -> bool:  # without importing the engine
        return kind in self._where

    def __iter__(self) -> Iterator[str]:
        return iter(self._where)

    def __len__(self) -> int:
        return len(self._where)


ENGINES: Mapping[str, type[Engine]] = _Engines(_REGISTRY)


def engine_class(model: Model) -> type[Engine]:
    """The engine class for a model's world kind (a checked model: the kind is known)."""
    return ENGINES[model.world.kind]


def engines_that(test) -> list[str]:
    """The kinds whose engine class passes ``test`` (for messages: 'the engines that take it')."""
    return [kind for kind in ENGINES if test(ENGINES[kind])]


def make_engine(model: Model, seed: int | None = None, dt: float | None = None, **options) -> Engine:
    """A ready-to-step engine for a checked model; ``options`` are the engine's own settings."""
    return engine_class(model)(model, seed=seed, dt=dt, **options)


def __getattr__(name: str):
    # lqa.engines.LiquidEngine without importing pymunk for lattice-only users.
    if name == "LiquidEngine":
        return ENGINES["liquid"]
    raise AttributeError(name)
