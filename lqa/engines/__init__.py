"""Two engines over one model: ``world { ... }`` runs on pymunk, ``world lattice { ... }`` on a lattice.

:func:`make_engine` picks the engine that the model's world asks for; both
implement :class:`~lqa.engines.base.Engine`.

>>> from lqa import load_text
>>> type(make_engine(load_text("type A\\n"))).__name__
'LiquidEngine'
"""
from __future__ import annotations

from lqa.engines.base import Engine, Invariants
from lqa.model import Model

__all__ = ["Engine", "Invariants", "make_engine", "engine_class"]


def engine_class(model: Model) -> type[Engine]:
    """The engine class for a model's world kind."""
    kind = getattr(model.world, "kind", "liquid")
    if kind == "lattice":
        from lqa.engines.lattice import LatticeEngine

        return LatticeEngine
    from lqa.engines.liquid import LiquidEngine

    return LiquidEngine


def make_engine(model: Model, seed: int | None = None, dt: float | None = None, **options) -> Engine:
    """A ready-to-step engine for a checked model; ``options`` are the engine's own settings."""
    return engine_class(model)(model, seed=seed, dt=dt, **options)


def __getattr__(name: str):
    # lqa.engines.LiquidEngine without importing pymunk for lattice-only users.
    if name == "LiquidEngine":
        from lqa.engines.liquid import LiquidEngine

        return LiquidEngine
    raise AttributeError(name)
