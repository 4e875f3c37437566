"""Mass-action constants for bimolecular rules, and the Doi (λ–ρ) rate that gives one in 3D.

A rule ``bind: A + B -> C @ k mass-action`` means that k is the *macroscopic* constant of the
rate law dC/dt = k·[A][B] (volume per second, concentrations in bodies per unit volume); a
plain ``@ k`` keeps its meaning, k per contact per second. Each engine turns k into what it fires:

- ``world spheres`` (3D, Brownian): the Doi model. An A and a B within the reaction radius ρ
  (the rule's ``within R``, else their contact distance) react at the microscopic rate λ per
  second, and for bodies that do not interact the long-time macroscopic constant is
  (Erban and Chapman 2009, Phys. Biol. 6 046001, eq. 2.3)::

      k = 4πDρ [1 − √(D/λ)/ρ · tanh(ρ √(λ/D))],      D = D_A + D_B,

  which rises from λ·(4/3)πρ³ (reaction-limited, small λ) to Smoluchowski's 4πDρ (λ → ∞). So
  a k is reachable only below 4πDρ, and :func:`doi_lambda` inverts the relation.
- the reverse ``unbind: C -> A + B @ k_off mass-action`` (the rule that undoes a mass-action
  rule): k_off is the macroscopic dissociation constant. In the Doi model a C that splits
  places its B uniformly within ρ of its A, and detailed balance then gives the equilibrium
  [C]/([A][B]) = λ V_ρ / μ for a microscopic split rate μ (V_ρ = 4πρ³/3). μ = k_off λ V_ρ / k
  makes it k/k_off, the mass-action value (:func:`split_rate`).
- ``world well-mixed``: exact. A pair of bodies reacts at k / V per second, V the reactor's
  volume (``size X x Y x Z``, or its area X·Y when the world gives two lengths).

In 2D there is no such constant (the diffusion-limited rate of two discs decays as 1/ln t
and has no long-time limit), so world spheres refuses ``mass-action`` in 2D; the effective
constant a run shows is the ``rate(RULE)`` observable (docs/analysis.md).

>>> lam = doi_lambda(1.0, D=1.0, rho=1.0)
>>> round(doi_k(lam, D=1.0, rho=1.0), 12)
1.0
>>> round(diffusion_limit(1.0, 1.0), 4)
12.5664
>>> round(doi_k(1e-6, 1.0, 1.0) / (1e-6 * ball_volume(1.0)), 5)  # reaction-limited: k = λ V_ρ
1.0
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from lqa.lang.model import Model, Rule


def ball_volume(rho: float) -> float:
    """V_ρ = 4πρ³/3, the reaction volume of a pair."""
    return 4.0 / 3.0 * math.pi * rho ** 3


def diffusion_limit(D: float, rho: float) -> float:
    """Smoluchowski's 4πDρ: the largest macroscopic constant a pair of reaction radius ρ can have."""
    return 4.0 * math.pi * D * rho


def _shortfall(x: float) -> float:
    """1 − tanh(x)/x, with its series near 0 (x²/3 − 2x⁴/15) where the quotient loses digits."""
    if x < 1e-4:
        return x * x / 3.0 - 2.0 * x ** 4 / 15.0
    return 1.0 - math.tanh(x) / x


def doi_k(lam: float, D: float, rho: float) -> float:
    """The macroscopic constant of the Doi model (Erban and Chapman 2009, eq. 2.3).

    >>> round(doi_k(2.0, 0.5, 1.5), 6)  # below λ V_ρ = 28.27 and 4πDρ = 9.42
    6.298721
    """
    if lam <= 0:
        return 0.0
    if D <= 0:
        return lam * ball_volume(rho)  # no diffusion: the pairs within ρ react, nothing refills them
    return diffusion_limit(D, rho) * _shortfall(rho * math.sqrt(lam / D))


def doi_lambda(k: float, D: float, rho: float) -> float:
    """The microscopic rate λ (per second, within ρ) whose Doi constant is k; needs 0 < k < 4πDρ.

    Solved for x = ρ√(λ/D) by bisection on 1 − tanh(x)/x = k/(4πDρ), a function that rises
    monotonically from 0 to 1, to the last bit of a double.

    >>> round(doi_lambda(doi_k(0.3, 0.2, 1.0), 0.2, 1.0), 12)
    0.3
    """
    limit = diffusion_limit(D, rho)
    if not 0 < k < limit:
        raise ValueError(f"a mass-action constant must lie between 0 and 4πDρ = {limit:.6g}, not {k:g}")
    g = k / limit
    lo, hi = 0.0, max(1.0, 2.0 / (1.0 - g))  # 1 − tanh(x)/x ≥ 1 − 1/x, so g is reached below 1/(1 − g)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _shortfall(mid) < g:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * hi:
            break
    x = 0.5 * (lo + hi)
    return D * x * x / rho ** 2


def split_rate(k_off: float, lam: float, k: float, rho: float) -> float:
    """μ, the split rate of C in the Doi model that gives the mass-action equilibrium k / k_off.

    With the products placed uniformly within ρ, detailed balance gives [C]/([A][B]) = λV_ρ/μ.

    >>> round(split_rate(0.1, 1.0, 2.0, 1.0) / ball_volume(1.0), 12)
    0.05
    """
    return k_off * lam * ball_volume(rho) / k


# ---- the model's mass-action rules ----------------------------------------------------------
def is_mass_action_pair(rule: Rule) -> bool:
    """``A + B -> ...`` or ``2A -> ...``: two reactant bodies, not bonded (the forward form)."""
    return rule.mass_action_form == "pair"


def is_mass_action_split(rule: Rule) -> bool:
    """``C -> A + B`` or ``C -> 2A``: one body that splits into two (the reverse form)."""
    return rule.mass_action_form == "split"


def pair_types(side) -> tuple[str, str]:
    """The types of a side's two bodies: ``A + B`` gives (A, B), ``2A`` gives (A, A).

    >>> from lqa import load_text
    >>> pair_types(load_text("world well-mixed { }\\ntype A\\ntype C { mass 2 }\\n2A -> C @ 1\\n").rules[0].reactants)
    ('A', 'A')
    """
    names = [t.type for t in side for _ in range(t.count)]
    return names[0], names[1]


def reverse_of(rule: Rule, model: Model) -> Rule | None:
    """The mass-action rule ``A + B -> C`` that the split ``C -> A + B`` undoes, or None."""
    want = ({t.type for t in rule.products}, rule.reactants[0].type if rule.reactants else None)
    for r in model.rules:
        if (r.mass_action and is_mass_action_pair(r) and len(r.products) == 1 and r.products[0].count == 1
                and ({t.type for t in r.reactants}, r.products[0].type) == want):
            return r
    return None


def contact_distance(model: Model, a: str, b: str) -> float:
    """Where an A and a B are in contact for rules: one's reach plus the other's radius (the sum of the
    radii, or more with a ``sensor``), as world spheres counts a contact."""
    ta, tb = model.type(a), model.type(b)
    ra, rb = ta.shape.size, tb.shape.size
    return max(max(ta.sensor or 0.0, ra) + rb, ra + max(tb.sensor or 0.0, rb))


def reaction_radius(model: Model, rule: Rule) -> float:
    """ρ of a two-body rule: its ``within R``, else its types' contact distance."""
    if rule.within is not None:
        return float(rule.within)
    return contact_distance(model, *pair_types(rule.reactants))


@dataclass(frozen=True)
class Conversion:
    """What one mass-action rule fires: ``rate`` per contact (or per body, a split) per second."""

    index: int  # the rule's index in model.rules
    k: float  # the macroscopic constant as written (k, or k_off of a split)
    rate: float  # what the engine fires: λ (a pair within ρ), μ (a split), or k / V (well mixed)
    rho: float | None = None  # the reaction radius (world spheres)
    D: float | None = None  # D_A + D_B (world spheres)
    volume: float | None = None  # the reactor's volume (well mixed)
    split: bool = False

    def as_json(self, model: Model) -> dict:
        out = {"rule": model.rules[self.index].display_name, "k": self.k}
        if self.volume is not None:
            out.update(volume=self.volume, per_pair=self.rate)
        else:
            out.update({"rho": self.rho, "D": self.D, ("mu" if self.split else "lambda"): self.rate})
        return out

    def explain(self, model: Model) -> str:
        """A line of ``lqa check --explain``."""
        rule = model.rules[self.index]
        if self.volume is not None:
            return (f"{rule.label}: mass-action k = {self.k:.6g} -> {self.rate:.6g} per pair per second "
                    f"(k / V, V = {self.volume:.6g})")
        if self.split:
            return (f"{rule.label}: mass-action k_off = {self.k:.6g} -> split rate mu = {self.rate:.6g} per second, "
                    f"products placed uniformly within rho = {self.rho:.6g}")
        return (f"{rule.label}: mass-action k = {self.k:.6g} -> Doi lambda = {self.rate:.6g} per second within "
                f"rho = {self.rho:.6g} (D = {self.D:.6g}, 4 pi D rho = {diffusion_limit(self.D, self.rho):.6g})")


def reactor_volume(model: Model) -> float:
    """The well-mixed reactor's volume: X·Y·Z for a box of three lengths, its area X·Y for two."""
    w = model.world
    return w.size[0] * w.size[1] * (w.depth or 1.0)


def conversions(model: Model) -> dict[int, Conversion]:
    """Each mass-action rule's conversion for the model's engine (rule index → Conversion).

    Assumes the model passed ``lqa check`` (:func:`problems`): the constants are in range.
    Engines other than world spheres in 3D and world well-mixed have none (they refuse the option).

    >>> from lqa import load_text
    >>> m = load_text("world spheres { dims 3; size 10 x 10 x 10; boundary periodic }\\n"
    ...               "type A { shape sphere 0.5; diffusion 0.5 }\\ntype B { shape sphere 0.5; diffusion 0.5 }\\n"
    ...               "type C { shape sphere 0.5; mass 2; diffusion 0.5 }\\nA + B -> C @ 1 mass-action within 1.5\\n")
    >>> c = conversions(m)[0]
    >>> c.rho, round(doi_k(c.rate, c.D, c.rho), 9)
    (1.5, 1.0)
    """
    out: dict[int, Conversion] = {}
    kind = model.world.kind
    if kind == "well-mixed":
        volume = reactor_volume(model)
        for i, r in enumerate(model.rules):
            if r.mass_action and r.rate is not None:
                per = r.rate if is_mass_action_split(r) else r.rate / volume
                out[i] = Conversion(i, r.rate, per, volume=volume, split=is_mass_action_split(r))
        return out
    if kind != "spheres" or model.world.dims != 3:
        return out
    w = model.world
    forward: dict[int, Conversion] = {}
    for i, r in enumerate(model.rules):
        if r.mass_action and r.rate is not None and is_mass_action_pair(r):
            a, b = (model.type(name) for name in pair_types(r.reactants))
            D = a.diffusion_coefficient(w) + b.diffusion_coefficient(w)
            rho = reaction_radius(model, r)
            forward[i] = out[i] = Conversion(i, r.rate, doi_lambda(r.rate, D, rho), rho=rho, D=D)
    for i, r in enumerate(model.rules):
        if r.mass_action and r.rate is not None and is_mass_action_split(r):
            fwd = reverse_of(r, model)
            f = forward[model.rules.index(fwd)]
            out[i] = Conversion(i, r.rate, split_rate(r.rate, f.rate, f.k, f.rho), rho=f.rho, D=f.D, split=True)
    return out


def problems(model: Model):
    """Located errors of the mass-action rules on world spheres (3D, Brownian; k below 4πDρ; a split's
    forward rule), as :meth:`lqa.engines.spheres.SpheresEngine.check_model` reports them."""
    from lqa.lang.source import LqaError

    errs = []
    w = model.world
    names = {t.name for t in model.types}
    for r in model.rules:
        if not r.mass_action or r.rate is None:
            continue  # the generic check says what is missing
        span = r.option_spans.get("mass-action", r.span)
        if w.dims != 3:
            errs.append(LqaError(
                f"{r.label}: a mass-action constant has no meaning for discs in 2D: two discs that diffuse meet at "
                "a rate that falls as 1/ln t and has no long-time limit, so no k gives a microscopic rate", span,
                "write '@ k' (per contact per second) and read the effective constant from 'observe rate(RULE)' "
                "(docs/analysis.md), or use 'dims 3'"))
            continue
        if w.dynamics != "brownian":
            errs.append(LqaError(f"{r.label}: the Doi relation of a mass-action constant holds for Brownian motion, "
                                 f"not '{w.dynamics}' dynamics", span, "use 'dynamics brownian'"))
            continue
        if not all(t.type in names for t in (*r.reactants, *r.products)):
            continue  # unknown types have their own message
        if is_mass_action_split(r):
            if reverse_of(r, model) is None:
                a, b = pair_types(r.products)
                errs.append(LqaError(f"{r.label}: a split's mass-action constant is the dissociation constant of a "
                                     f"mass-action rule '{a} + {b} -> {r.reactants[0].type} @ k mass-action', "
                                     "and the model has none", span,
                                     "add that rule, or drop 'mass-action' (the rate is then per body per second)"))
            continue
        if not is_mass_action_pair(r):
            continue  # the generic check refuses the form
        a, b = (model.type(name) for name in pair_types(r.reactants))
        D = a.diffusion_coefficient(w) + b.diffusion_coefficient(w)
        rho = reaction_radius(model, r)
        limit = diffusion_limit(D, rho)
        if not r.rate < limit:
            errs.append(LqaError(
                f"{r.label}: k = {r.rate:g} is at or above the diffusion-limited maximum 4πDρ = {limit:.6g} "
                f"(D = D_{a.name} + D_{b.name} = {D:.6g}, ρ = {rho:.6g}): no microscopic rate gives it",
                r.rate_span or span, "a larger reaction radius ('within R') or faster diffusion raises the maximum"))
    return errs
