"""The mass of a side of a rule, as ``const + sum(coef * var)`` over chain exponents: what the checker
compares to prove a rule conserves mass, and what the hints of open rules weigh.
"""
from __future__ import annotations

import math

from lqa.lang.model import Term


def mass_of(terms: tuple[Term, ...], masses: dict[str, float]) -> tuple[float, dict[str, float]]:
    """Total mass of one side of a rule as ``const + sum(coef * var)``.

    >>> from lqa.lang.model import Linear
    >>> mass_of((Term(1, "L", Linear(0, (("n", 1),))), Term(1, "L")), {"L": 10})
    (10.0, {'n': 10.0})
    """
    const, coefs = 0.0, {}
    for t in terms:
        m = masses.get(t.type, 1.0) * t.count
        if t.chain is None:
            const += m
            continue
        c, vs = t.chain.scale(m)
        const += c
        for v, k in vs.items():
            coefs[v] = coefs.get(v, 0.0) + k
    return const, {v: k for v, k in coefs.items() if k}


def format_mass(const: float, coefs: dict[str, float]) -> str:
    parts = [(f"{k:g}" if k != 1 else "") + v for v, k in sorted(coefs.items())]
    if const or not parts:
        parts.append(f"{const:g}")
    return " + ".join(parts).replace("+ -", "- ")


def same_mass(a: tuple[float, dict], b: tuple[float, dict]) -> bool:
    close = lambda x, y: math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)  # noqa: E731
    return close(a[0], b[0]) and all(close(a[1].get(v, 0.0), b[1].get(v, 0.0)) for v in set(a[1]) | set(b[1]))
