"""lqa: Liquid Automata, a reaction-rule language for particle chemistries.

A model file states a world, particle types, initial bodies and reaction rules in
the notation of Battle's "Simulated Autopoiesis in Liquid Automata"::

    K + 2S -> K + L
    L^n + L -> L^(n+1)   where ring >= 4
    L -> 2S @ 0.06

``lqa.load`` parses and checks such a file (or text) into an immutable :class:`lqa.model.Model`;
``lqa.run``, ``lqa.sweep`` and ``lqa.Simulation`` run it from Python (see docs/api.md).
"""

__version__ = "0.1.0"

from lqa.loader import load_text  # noqa: E402,F401
from lqa.api import Result, Simulation, load, run, sweep  # noqa: E402,F401
