"""lqa: Liquid Automata, a reaction-rule language for particle chemistries.

A model file states a world, particle types, initial bodies and reaction rules in
the notation of Battle's "Simulated Autopoiesis in Liquid Automata"::

    K + 2S -> K + L
    L^n + L -> L^(n+1)   where ring >= 4
    L -> 2S @ 0.06

``lqa.load`` parses and checks such a file (or text) into an immutable :class:`lqa.lang.model.Model`;
``lqa.run``, ``lqa.sweep`` and ``lqa.Simulation`` run it from Python (see docs/api.md).
"""

__version__ = "0.1.0"

# What ``import lqa`` offers, imported on first use: ``import lqa.cli`` then stays light (no pandas,
# numpy or pymunk), so a Ctrl-C while the command starts reaches its handler, not an import traceback.
_LAZY = {"load_text": "lqa.lang.loader", "Result": "lqa.api", "Simulation": "lqa.api", "load": "lqa.api",
         "run": "lqa.api", "sweep": "lqa.api"}
__all__ = ["Result", "Simulation", "load", "load_text", "run", "sweep"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'lqa' has no attribute {name!r}")
