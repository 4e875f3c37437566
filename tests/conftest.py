"""Shared helpers: build models from text and run them without the CLI."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


@pytest.fixture
def model_text():
    """Write model text to a temporary .lqa file and return its path."""
    def write(tmp_path: Path, text: str, name: str = "m.lqa") -> Path:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text).lstrip("\n"))
        return p
    return write


def small_varela(decay: float = 0.05, size: int = 10, brownian: int = 10, n_s: int = 30, n_l: int = 0) -> str:
    """A small Varela chemistry with a ``decay`` parameter, for tests of parameters, sweeps and events.

    >>> "place 30 S random" in small_varela()
    True
    """
    links = f"place {n_l} L random\n" if n_l else ""
    return (f"param decay = {decay:g}\n"
            f"world {{ size {size} x {size}; brownian {brownian}; damping 0.5 }}\n"
            "type S { shape circle 0.5; mass 5 }\n"
            "type L { shape square 1.2; mass 10; valence 2 }\n"
            "type K { shape triangle 1; mass 15; tether 8; brownian off }\n"
            "place 1 K at (0, 0)\n"
            f"place {n_s} S random\n" + links +
            "composition: K + 2S -> K + L\n"
            "concatenation: L^n + L -> L^(n+1) where ring >= 4\n"
            "disintegration: L -> 2S @ decay\n")

