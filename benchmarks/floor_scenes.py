"""Scenes for the speed floors: Varela, a reaction-heavy scene and plain discs at any number of bodies.

>>> "place 980 A random" in reactive_text(1000)
True
"""
from __future__ import annotations

import math
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
VARELA = ROOT / "models" / "varela.lqa"


def side_for(n: int) -> float:
    """The arena side that gives n bodies the density of the paper's 701 in 30 x 30; below 200
    bodies one body width more, or the lattice start does not fit in so small an arena.

    >>> side_for(701), round(side_for(50), 2)
    (30.0, 9.01)
    """
    return 30.0 * math.sqrt(n / 701) + (1.0 if n < 200 else 0.0)


def varela_text(n: int) -> str:
    """models/varela.lqa with n bodies in all (one K, n - 1 S) at the paper's density."""
    text = VARELA.read_text()
    text, k1 = re.subn(r"size\s+30\s*x\s*30", f"size {side_for(n):.3f} x {side_for(n):.3f}", text)
    text, k2 = re.subn(r"place\s+700\s+S\s+random", f"place {n - 1} S random", text)
    if not (k1 and k2):
        raise RuntimeError("models/varela.lqa no longer has 'size 30 x 30' and 'place 700 S random'")
    return text


def reactive_text(n: int) -> str:
    """n discs of one shape at Varela's density: A -> B at 0.05 per second, and B back to A on
    touching one of the 2 % catalysts C. Every reaction is a conversion between kinds of the same
    shape, about n / 20 a second, and the contact rule needs callbacks on the B-C contacts."""
    n_c = max(1, n // 50)
    side = side_for(n)
    return f"""model "reaction-heavy, {n} bodies"
world {{ size {side:.3f} x {side:.3f}; boundary walls; brownian 15; damping 0.5; dt 1/60; seed 1 }}
type A {{ shape circle 0.5; mass 5; friction 0.2 }}
type B {{ shape circle 0.5; mass 5; friction 0.2 }}
type C {{ shape circle 0.5; mass 5; friction 0.2 }}
place {n - n_c} A random
place {n_c} C random
decay: A -> B @ 0.05
recycle: B + C -> A + C
"""


def discs_text(n: int) -> str:
    """Issue 19's scene: n discs at the paper's density (358.3 x 358.3 for 100 000), no rules.

    Without rules the engine installs no collision handlers, so nothing holds
    it in a reference cycle: CPython frees it as soon as the run returns, and
    the exit cost (freeing the pymunk space) is paid inside the process.

    >>> discs_text(100000).splitlines()[0]
    'world { size 358.313 x 358.313; brownian 15; damping 0.5; dt 1/60 }'
    """
    side = side_for(n)
    return (f"world {{ size {side:.3f} x {side:.3f}; brownian 15; damping 0.5; dt 1/60 }}\n"
            f"type S {{ shape circle 0.5; mass 5; friction 0.2 }}\n"
            f"place {n} S random\n")


def write(kind: str, n: int, folder: Path) -> Path:
    path = Path(folder) / f"{kind}-{n}.lqa"
    text = {"varela": varela_text, "reactive": reactive_text, "discs": discs_text}[kind](n)
    path.write_text(text)
    return path
