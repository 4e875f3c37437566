"""The paper's numbers from run folders: correlations, the dS = -2 dL check, closure.

A run folder holds ``counts.csv`` (header ``t,<types...>,bonds,ke,rings,enclosed``,
the last two optional, more columns allowed) and ``run.json``. No scipy: the
p-value of a Pearson r comes from the Student t distribution, computed here with
a continued fraction for the regularized incomplete beta function.

>>> r, p = pearson([1, 2, 3, 4], [2, 4, 6, 8.5])
>>> round(r, 4), p < 0.01
(0.9984, True)
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from lqa.runtime.counts import _float, read_counts
from lqa.runtime.observables import NON_TYPE_COLUMNS

from lqa.chem.observe import closure_summary

__all__ = [
    "ROLES",
    "Run",
    "load_run",
    "betainc",
    "t_sf",
    "pearson",
    "moving_rate",
    "conservation",
    "single_run_stats",
    "run_stats",
    "format_p",
    "format_stats",
    "jsonable",
    "parse_roles",
    "undefined_reason",
    "default_window",
    "pool_correlations",
    "stop_reason",
]

ROLES = ("substrate", "link", "catalyst", "other")
# Columns the engine writes after the type columns; anything else after
# "bonds" is an extra observable, never a particle type.
_NON_TYPE = NON_TYPE_COLUMNS  # bonds and the observables' columns (lqa.runtime.observables)


# ---- loading --------------------------------------------------------------
@dataclass
class Run:
    """One run folder: its columns, particle types and their roles.

    ``roles`` maps each type column name to one of :data:`ROLES`.
    """

    path: Path
    columns: dict[str, np.ndarray]
    types: list[str]
    roles: dict[str, str]
    meta: dict[str, Any] = field(default_factory=dict)
    reactions: dict[str, np.ndarray] = field(default_factory=dict)  # reactions.csv: t and firings per rule

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def title(self) -> str:
        """The model's title (run.json), else its file's stem, else the run folder's name."""
        title = self.meta.get("title")
        if isinstance(title, str) and title.strip():
            return title.strip()
        model = self.meta.get("model")
        if isinstance(model, str) and model and not model.startswith("<"):
            return Path(model).stem
        return self.name

    @cached_property
    def colors(self) -> dict[str, str]:
        """Each type's colour as its snapshots draw it (:func:`lqa.drawing.colors.type_colors`, the one
        source): from run.json's ``types``, or, for a run recorded before they were, from its model file
        if that is unchanged (its sha256); else none."""
        types = self.meta.get("types") if isinstance(self.meta.get("types"), list) else []
        found = {str(e["name"]): e["color"] for e in types
                 if isinstance(e, dict) and isinstance(e.get("color"), str) and "name" in e}
        model = self.meta.get("model")
        if found or not (isinstance(model, str) and Path(model).is_file()):
            return found
        try:
            import hashlib

            data = Path(model).read_bytes()
            if hashlib.sha256(data).hexdigest() != self.meta.get("model_sha256"):
                return {}  # the file changed since the run: its colours may not be the run's
            from lqa.drawing.colors import type_colors
            from lqa.lang.loader import load_text

            return type_colors(load_text(data.decode("utf-8"), model))
        except Exception:  # a model that no longer loads: the plot still draws, in default colours
            return {}

    @property
    def time_unit(self) -> str:
        """The run's time unit from run.json: ``s``, or ``steps`` for an engine that counts steps."""
        unit = self.meta.get("time_unit")
        return unit if isinstance(unit, str) and unit else "s"

    @property
    def rule_names(self) -> list[str]:
        """Rules in reactions.csv order (empty for runs written before it existed)."""
        return [c for c in self.reactions if c != "t"]

    def varies(self, name: str) -> bool:
        """Whether a column takes more than one finite value."""
        v = self.columns.get(name)
        if v is None:
            return False
        v = v[np.isfinite(v)]
        return len(v) > 1 and bool(np.ptp(v) > 0)

    def stoichiometry(self, sub: str, link: str) -> float | None:
        """Substrate used per link made, from run.json's rules: 2 for ``K + 2S -> K + L``.

        None when run.json lists rules but none turns ``sub`` into ``link``; 2 (the
        paper's rule) for older runs whose run.json has no rule table.
        """
        rules = self.meta.get("rules")
        if not isinstance(rules, list):
            return 2.0
        for r in rules:
            change = r.get("change", {}) if isinstance(r, dict) else {}
            ds, dl = change.get(sub, 0), change.get(link, 0)
            if ds < 0 < dl or dl < 0 < ds:
                return abs(ds / dl)
        return None

    def column_for(self, role: str) -> str | None:
        """Name of the first type column with this role, or None."""
        for name in self.types:
            if self.roles.get(name) == role:
                return name
        return None

    def get(self, role_or_name: str) -> np.ndarray | None:
        """A column by role ("substrate", "link", "catalyst") or by column name."""
        if role_or_name in self.columns:
            return self.columns[role_or_name]
        name = self.column_for(role_or_name)
        return self.columns[name] if name is not None else None


_read_counts = read_counts  # the one reader of counts.csv (lqa.runtime.counts)


def _type_columns(header: list[str]) -> list[str]:
    """Type columns sit between ``t`` and the first engine column (usually ``bonds``)."""
    out = []
    for h in header[1:]:
        if h in _NON_TYPE:
            break
        out.append(h)
    return out


def _guess_roles(types: list[str], labels: dict[str, str]) -> dict[str, str]:
    """Roles for a folder without run.json roles: by the paper's letters (S, L, K) or a label's word only.

    Never by position: a model whose types are named otherwise gets no roles
    (give them with ``--roles``).
    """
    roles = {name: "other" for name in types}
    hints = {"substrate": ("S", "substrate"), "link": ("L", "link"), "catalyst": ("K", "catalyst")}
    for role, (short, word) in hints.items():
        for name in types:
            text = (name + " " + labels.get(name, "")).lower()
            if roles[name] == "other" and (name == short or word in text):
                roles[name] = role
                break
    return roles


def parse_roles(text: str) -> dict[str, str]:
    """``S=substrate,L=link`` as a dict; ValueError naming what is wrong.

    >>> parse_roles("S=substrate, L=link")
    {'S': 'substrate', 'L': 'link'}
    """
    out: dict[str, str] = {}
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        name, eq, role = (x.strip() for x in item.partition("="))
        if not eq or not name or not role:
            raise ValueError(f"'{item}': write TYPE=ROLE, e.g. S=substrate")
        if role not in ROLES:
            raise ValueError(f"'{role}' is not a role; the roles are {', '.join(ROLES)}")
        out[name] = role
    return out


def _read_reactions(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        return {}
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:  # named and located, as counts.csv is
        raise ValueError(f"{path}: not a text table: binary data at byte {err.start}") from None
    if "\x00" in text:
        raise ValueError(f"{path}: not a text table: binary data at byte {text.index(chr(0))}")
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if r]
    if not rows or rows[0][0] != "t":
        return {}
    data = np.array([[_float(c) for c in r[: len(rows[0])]] for r in rows[1:]
                     if len(r) >= len(rows[0])], dtype=float).reshape(-1, len(rows[0]))
    return {h: data[:, j].copy() for j, h in enumerate(rows[0])}


def load_run(dir: Path | str, roles: dict[str, str] | None = None) -> Run:
    """Read ``counts.csv``, ``reactions.csv`` and ``run.json`` (both optional) from a run folder.

    Roles come from run.json (what the model's structure implies, see
    :func:`lqa.runtime.record.infer_roles`), else from the paper's letters; ``roles``
    (``{type: role}``) overrides both, and names a type the run does not have
    at the cost of a ValueError.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "counts.csv").write_text("t,S,L,K,bonds,ke\\n0,10,0,1,0,0\\n1,8,1,1,0,0\\n")
    >>> r = load_run(d)
    >>> r.types, r.roles["L"], r.get("substrate").tolist()
    (['S', 'L', 'K'], 'link', [10.0, 8.0])
    """
    d = Path(dir)
    override = roles
    columns = _read_counts(d / "counts.csv")
    header = list(columns)
    types = _type_columns(header)
    meta: dict[str, Any] = {}
    js = d / "run.json"
    if js.exists():
        loaded = json.loads(js.read_text())
        meta = loaded if isinstance(loaded, dict) else {"value": loaded}

    declared = meta.get("types")
    roles: dict[str, str] | None = None
    labels: dict[str, str] = {}
    if isinstance(declared, list) and declared:
        roles = {name: "other" for name in types}
        for entry in declared:
            if not isinstance(entry, dict):
                continue
            name, label = str(entry.get("name", "")), str(entry.get("label", "") or "")
            # The column may be headed by the type's name or, failing that, its label.
            col = name if name in roles else (label if label in roles else None)
            if col is None:
                continue
            labels[col] = label
            role = entry.get("role")
            if role in ROLES:
                roles[col] = role
        if not any("role" in e for e in declared if isinstance(e, dict)):
            roles = None  # a "types" list without roles at all: guess from names and labels
    if roles is None:
        roles = _guess_roles(types, labels)
    if override:
        unknown = [n for n in override if n not in roles]
        if unknown:
            raise ValueError(f"--roles names {', '.join(unknown)}, not a type of this run "
                             f"(its types are {', '.join(types) or 'none'})")
        for role in set(override.values()) - {"other"}:
            roles = {n: ("other" if r == role else r) for n, r in roles.items()}  # one type per role
        roles.update(override)
    return Run(path=d, columns=columns, types=types, roles=roles, meta=meta,
               reactions=_read_reactions(d / "reactions.csv"))


# ---- special functions ---------------------------------------------------
def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction for I_x(a, b) (modified Lentz), valid for x < (a+1)/(a+b+2)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    # Convergence takes O(sqrt(max(a, b))) terms; a generous cap covers large n.
    for m in range(1, 100000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c
        c = c if abs(c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < 3e-16:
            break
    return h


def betainc(a: float, b: float, x: float, y: float | None = None) -> float:
    """Regularized incomplete beta I_x(a, b); pass ``y = 1 - x`` if known exactly.

    Giving ``y`` avoids the cancellation in 1 - x when x is near 1, which is
    where tiny p-values live.

    >>> round(betainc(2.0, 3.0, 0.4), 6)
    0.5248
    """
    if y is None:
        y = 1.0 - x
    if a <= 0 or b <= 0:
        raise ValueError("betainc needs a > 0 and b > 0")
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    log_front = math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log(y)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _betacf(a, b, x) / a
    # By symmetry I_x(a,b) = 1 - I_y(b,a); the fraction converges fast on this side.
    return 1.0 - math.exp(log_front) * _betacf(b, a, y) / b


def t_sf(t: float, df: float) -> float:
    """Two-sided tail P(|T| >= |t|) of Student's t with ``df`` degrees of freedom.

    >>> round(t_sf(2.0, 10), 6)
    0.073388
    """
    if math.isnan(t):
        return math.nan
    if math.isinf(t):
        return 0.0
    t2 = t * t
    # P(|T| > t) = I_{df/(df+t^2)}(df/2, 1/2); both x and 1-x are formed directly.
    return betainc(df / 2.0, 0.5, df / (df + t2), t2 / (df + t2))


def pearson(x: Iterable[float], y: Iterable[float]) -> tuple[float, float]:
    """Pearson r and its two-sided p-value (t test, n - 2 degrees of freedom).

    Pairs with a nan in either series are dropped. A constant series, or fewer
    than three pairs, gives ``(nan, 1.0)``.

    >>> pearson([1, 2, 3], [3, 2, 1])
    (-1.0, 0.0)
    >>> pearson([1, 1, 1], [1, 2, 3])
    (nan, 1.0)
    """
    xa = np.asarray(list(x) if not isinstance(x, np.ndarray) else x, dtype=float).ravel()
    ya = np.asarray(list(y) if not isinstance(y, np.ndarray) else y, dtype=float).ravel()
    if len(xa) != len(ya):
        raise ValueError(f"pearson: lengths differ ({len(xa)} and {len(ya)})")
    ok = np.isfinite(xa) & np.isfinite(ya)
    xa, ya = xa[ok], ya[ok]
    n = len(xa)
    # ptp, not variance, decides constancy: the mean of equal floats can be off
    # by an ulp and leave a spurious non-zero variance.
    if n < 3 or np.ptp(xa) == 0 or np.ptp(ya) == 0:
        return (math.nan, 1.0)
    dx, dy = xa - xa.mean(), ya - ya.mean()
    r = float(np.dot(dx, dy) / math.sqrt(float(np.dot(dx, dx)) * float(np.dot(dy, dy))))
    r = max(-1.0, min(1.0, r))
    df = n - 2
    if abs(r) == 1.0:
        return (r, 0.0)
    tstat = r * math.sqrt(df / ((1.0 - r) * (1.0 + r)))
    return (r, t_sf(tstat, df))


# ---- rates and the conservation check -------------------------------------
def moving_rate(t: np.ndarray, x: np.ndarray, window: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
    """Rate of change per second of ``x``, smoothed by a centred ``window`` (s).

    Returns the midpoints of successive samples and, at each, the change of x
    over all sample intervals whose midpoint lies within window/2, divided by
    their total duration: a time-weighted moving average that stays right for
    uneven sampling. ``window <= 0`` gives the raw rates.

    >>> tm, r = moving_rate(np.arange(5.0), np.array([0, 2, 4, 6, 8.0]), 2.0)
    >>> tm.tolist(), r.tolist()
    ([0.5, 1.5, 2.5, 3.5], [2.0, 2.0, 2.0, 2.0])
    """
    tt = np.asarray(t, dtype=float)
    xx = np.asarray(x, dtype=float)
    if len(tt) < 2:
        return np.zeros(0), np.zeros(0)
    dt = np.diff(tt)
    dx = np.diff(xx)
    tm = tt[:-1] + dt / 2
    if window <= 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            return tm, dx / dt
    with np.errstate(invalid="ignore"):  # a garbled cell (read as nan or inf) leaves a gap, not a warning
        cdx = np.concatenate([[0.0], np.cumsum(dx)])
        cdt = np.concatenate([[0.0], np.cumsum(dt)])
    lo = np.searchsorted(tm, tm - window / 2, side="left")
    hi = np.searchsorted(tm, tm + window / 2, side="right")
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = (cdx[hi] - cdx[lo]) / (cdt[hi] - cdt[lo])
    return tm, rate


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of y on x (with intercept); nan if x does not vary."""
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 2 or np.ptp(x) == 0:
        return math.nan
    dx = x - x.mean()
    return float(np.dot(dx, y - y.mean()) / np.dot(dx, dx))


def conservation(t: np.ndarray, s: np.ndarray, l: np.ndarray, window: float = 20.0, ratio: float = 2.0) -> dict:
    """The check dS = -ratio dL (2 for ``K + 2S -> K + L``) between successive samples and on smoothed rates.

    ``slope`` is the least-squares slope of dS on dL (expect -ratio), ``max_residual``
    is max |dS + ratio dL| over samples (expect 0), ``rate_slope`` the same slope on
    the ``window``-smoothed rates.

    >>> c = conservation(np.arange(4.0), np.array([10, 8, 4, 6.0]), np.array([0, 1, 3, 2.0]))
    >>> c["slope"], c["max_residual"]
    (-2.0, 0.0)
    """
    ds, dl = np.diff(np.asarray(s, float)), np.diff(np.asarray(l, float))
    resid = np.abs(ds + ratio * dl)
    resid = resid[np.isfinite(resid)]
    _, rs = moving_rate(t, s, window)
    _, rl = moving_rate(t, l, window)
    return {
        "slope": _slope(dl, ds),
        "max_residual": float(resid.max()) if len(resid) else math.nan,
        "rate_slope": _slope(rl, rs),
        "steps": int(len(ds)),
        "ratio": float(ratio),
    }


# ---- per-run and multi-run statistics ---------------------------------------
def _pair_key(a: str, b: str) -> str:
    return f"{a}~{b}"


def undefined_reason(names: tuple[str, str], x: np.ndarray, y: np.ndarray) -> str | None:
    """Why Pearson's r of two series is undefined, or None if it is defined.

    >>> undefined_reason(("X", "K"), np.array([1.0, 2, 3]), np.ones(3))
    'K is constant'
    >>> undefined_reason(("X", "Y"), np.array([1.0, 2]), np.array([2.0, 1]))
    'only 2 samples (3 needed)'
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return f"only {int(ok.sum())} sample{'s' if ok.sum() != 1 else ''} (3 needed)"
    flat = [n for n, v in zip(names, (x[ok], y[ok])) if np.ptp(v) == 0]
    if len(flat) == 2:
        return f"{flat[0]} and {flat[1]} are constant"
    if flat:
        return f"{flat[0]} is constant"
    return None


def default_window(t: np.ndarray) -> float:
    """The moving average's window when none is given: a tenth of the run's span (a 60 s epidemic is
    smoothed over 6 s, not flattened by a fixed 20 s), 0 (raw rates) for a run of under two samples.

    >>> default_window(np.arange(0, 61.0))
    6.0
    """
    t = np.asarray(t, dtype=float)
    t = t[np.isfinite(t)]
    return float(t[-1] - t[0]) / 10 if len(t) >= 2 else 0.0


STOPPED = ("unstable", "interrupted", "failed", "running")  # run.json statuses of a run that did not complete


def stop_reason(meta: dict) -> str | None:
    """Why a run stopped before its end, from run.json (``unstable``: the invariant that failed, and what to
    try; ``interrupted``: the signal), or None for a run that completed (or has no run.json).

    >>> stop_reason({"status": "interrupted", "signal": "SIGTERM", "error": None})
    'interrupted by SIGTERM'
    >>> stop_reason({"status": "completed"}) is None
    True
    """
    status = meta.get("status")
    if status not in STOPPED:
        return None
    error = meta.get("error") if isinstance(meta.get("error"), str) and meta.get("error") else None
    if status == "interrupted":
        sig = meta.get("signal") if isinstance(meta.get("signal"), str) else "a signal"
        return f"interrupted by {sig}" + (f": {error}" if error and "interrupted" not in error else "")
    if status == "running":
        return "run.json still says running: the process ended without closing the run"
    return f"{status}: {error}" if error else f"{status} (no reason recorded)"


def single_run_stats(run: Run, window: float | None = None, types: list[str] | None = None) -> dict:
    """All statistics for one loaded run (see :func:`run_stats`); ``types`` limits them to those type columns;
    ``window`` (the smoothed rates' moving average) defaults to a tenth of the run."""
    cols = run.columns
    t = run.t
    n = len(t)
    duration = float(t[-1] - t[0]) if n else 0.0
    window = default_window(t) if window is None else float(window)
    chosen = list(run.types) if types is None else [c for c in types if c in run.types]
    count_cols = [c for c in cols if c != "t" and (c not in run.types or c in chosen)]
    out: dict[str, Any] = {
        "dir": str(run.path),
        "name": run.name,
        "title": run.title,
        "status": run.meta.get("status") if isinstance(run.meta.get("status"), str) else None,
        "stopped": stop_reason(run.meta),  # None for a run that completed
        "time_unit": run.time_unit,
        "window": window,
        "samples": n,
        "t_end": float(t[-1]) if n else math.nan,
        "duration": duration,
        "types": chosen,
        "roles": {c: run.roles.get(c, "other") for c in chosen},
        "columns": {},
        "pearson": {},
        "conservation": None,
        "conservation_note": None,
        "events": {},
        "closure": None,
        "closure_json": None,
    }
    for c in count_cols:
        v = cols[c][np.isfinite(cols[c])]
        out["columns"][c] = {
            "mean": float(v.mean()) if len(v) else math.nan,
            "std": float(v.std()) if len(v) else math.nan,  # population std of the series
            "min": float(v.min()) if len(v) else math.nan,
            "max": float(v.max()) if len(v) else math.nan,
        }

    # Correlations between the chosen types, and bonds if the model ever made one.
    group = chosen + (["bonds"] if "bonds" in cols and np.nanmax(np.r_[cols["bonds"], 0]) > 0 else [])
    for i, a in enumerate(group):
        for b in group[i + 1:]:
            why = undefined_reason((a, b), cols[a], cols[b])
            r, p = (None, None) if why else pearson(cols[a], cols[b])
            pairs = int(np.sum(np.isfinite(cols[a]) & np.isfinite(cols[b])))
            out["pearson"][_pair_key(a, b)] = {"a": a, "b": b, "r": r, "p": p, "n": pairs, "undefined": why}

    sub, link = run.column_for("substrate"), run.column_for("link")
    if sub in chosen and link in chosen:
        ratio = run.stoichiometry(sub, link)
        if ratio is None:
            out["conservation_note"] = f"no rule turns {sub} into {link}: the check d{sub} = -k d{link} is skipped"
        else:
            out["conservation"] = {"s": sub, "l": link, **conservation(t, cols[sub], cols[link], window, ratio)}

    totals = run.meta.get("events") if isinstance(run.meta.get("events"), dict) else {}
    names = run.rule_names or list(totals)
    for name in names:
        series = run.reactions.get(name)
        total = totals.get(name, series[-1] if series is not None and len(series) else None)
        if total is None:
            continue
        span = float(run.reactions["t"][-1] - run.reactions["t"][0]) if series is not None and len(series) > 1 \
            else float(run.meta.get("t_end") or duration)
        out["events"][name] = {"total": int(total), "rate": float(total) / span if span > 0 else math.nan}

    bonded = any(c in cols and np.nanmax(np.r_[cols[c], 0]) > 0 for c in ("bonds", "rings", "enclosed"))
    if "enclosed" in cols and n and (bonded or run.column_for("link")):
        start = 100.0 if t[-1] > 100.0 else 0.0
        out["closure"] = closure_summary(t, cols["enclosed"], start=start)
    if "closure" in run.meta:
        out["closure_json"] = run.meta["closure"]
    out["observables"] = fitted_observables(run.meta)
    return out


def fitted_observables(meta: dict) -> dict[str, dict]:
    """The fitted values of the run's asked observables (run.json ``observables``): D(A) and msd(A) with
    their standard errors, rate(RULE) with its, and their units; ``{}`` for a run that asked for none."""
    out: dict[str, dict] = {}
    table = meta.get("observables") if isinstance(meta.get("observables"), dict) else {}
    for name, entry in table.items():
        if not isinstance(entry, dict) or (name.startswith("msd(") and "D" + name[3:] in table):
            continue  # msd(A) beside D(A) holds the same fit: said once
        for value, error in (("D", "D_se"), ("k", "k_se")):
            v = entry.get(value)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                e = entry.get(error)
                out[name] = {value: float(v), error: float(e) if isinstance(e, (int, float)) else math.nan,
                             "units": str(entry.get("units", ""))}
    return out


def _flatten(d: Any, prefix: str = "") -> dict[str, float]:
    """Numeric scalars of a nested dict as dotted paths (bools and lists left out)."""
    flat: dict[str, float] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            flat.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, (int, float, np.integer, np.floating)) and not isinstance(d, (bool, np.bool_)):
        flat[prefix] = float(d)
    return flat


def norm_sf2(z: float) -> float:
    """Two-sided tail P(|Z| >= |z|) of the standard normal.

    >>> round(norm_sf2(1.959963985), 6)
    0.05
    """
    return math.erfc(abs(z) / math.sqrt(2.0))


def pool_correlations(items: list[tuple[float, int]]) -> dict:
    """Correlations of several runs pooled by Fisher's z: each r as z = atanh(r), weighted by n - 3 (the
    inverse of z's variance), the mean z back to r = tanh(z), and p from the pooled test
    Z = mean z * sqrt(sum(n - 3)) against the standard normal. Never an average of p-values: that is not
    a p-value of anything. ``items`` are (r, n samples); a run of fewer than 4 samples carries no weight.

    >>> d = pool_correlations([(0.5, 13), (0.5, 13)])
    >>> round(d["r"], 6), d["weight"], d["runs"]
    (0.5, 20, 2)
    """
    used = [(max(-1 + 1e-15, min(1 - 1e-15, float(r))), int(n)) for r, n in items
            if r is not None and math.isfinite(r) and n > 3]
    if not used:
        return {"r": math.nan, "z": math.nan, "se": math.nan, "p": math.nan, "runs": 0, "weight": 0, "samples": 0}
    w = np.array([n - 3 for _, n in used], dtype=float)
    z = np.arctanh(np.array([r for r, _ in used]))
    zbar = float(np.dot(w, z) / w.sum())
    se = 1.0 / math.sqrt(float(w.sum()))
    return {"r": math.tanh(zbar), "z": zbar, "se": se, "p": norm_sf2(zbar / se), "runs": len(used),
            "weight": int(w.sum()), "samples": int(sum(n for _, n in used))}


def _pooled(runs: list[dict]) -> dict[str, dict]:
    """Each pair's correlation pooled over the runs (:func:`pool_correlations`)."""
    keys: list[str] = []
    for r in runs:
        keys.extend(k for k in r.get("pearson", {}) if k not in keys)
    out = {}
    for k in keys:
        got = [r["pearson"][k] for r in runs if k in r.get("pearson", {})]
        out[k] = {"a": got[0]["a"], "b": got[0]["b"],
                  **pool_correlations([(g["r"], g.get("n", 0)) for g in got if g.get("r") is not None])}
    return out


def _aggregate(runs: list[dict]) -> dict[str, dict]:
    keys: list[str] = []
    flats = []
    for r in runs:
        # correlations are pooled by Fisher's z (_pooled), never averaged, nor their p-values
        f = _flatten({k: r.get(k) for k in ("samples", "duration", "columns", "conservation", "events",
                                             "closure", "closure_json", "observables")})
        flats.append(f)
        keys.extend(k for k in f if k not in keys)
    agg: dict[str, dict] = {}
    for k in keys:
        vals = np.array([f[k] for f in flats if k in f and math.isfinite(f[k])])
        agg[k] = {
            "mean": float(vals.mean()) if len(vals) else math.nan,
            # Sample std across runs: runs are draws from the model's distribution.
            "std": float(vals.std(ddof=1)) if len(vals) > 1 else math.nan,
            "n": int(len(vals)),
        }
    return agg


def run_stats(dirs: list[Path] | list[str], window: float | None = None, types: list[str] | None = None,
              roles: dict[str, str] | None = None, include_failed: bool = False) -> dict:
    """Statistics of one or more run folders.

    Returns ``{"window", "runs": [per-run dict], "aggregate": {dotted key: {mean, std, n}}, "pooled":
    {pair: pooled correlation}, "left_out": [runs]}``. ``window`` defaults to a tenth of each run. A run
    that stopped (``unstable``, ``interrupted``: its ``stopped`` says why) is left out of ``aggregate``
    and ``pooled`` unless ``include_failed``; ``left_out`` names those that were.
    Each run dict holds ``columns`` (mean, std, min, max of every count column),
    ``pearson`` (``"A~B": {a, b, r, p}`` for each pair of substrate, link, bonds
    of type columns and bonds; ``r`` and ``p`` are None and ``undefined`` says why when
    r is undefined), ``conservation`` (dS = -k dL check for a substrate and a link,
    k from the rule that turns one into the other, or None), ``events`` (each
    rule's firings: ``total`` and mean ``rate`` per second),
    ``closure`` (:func:`lqa.chem.observe.closure_summary` with start = 100 s if the run
    is longer, or None without an ``enclosed`` column) and ``closure_json`` (run.json's
    "closure"). ``aggregate`` is filled only for two or more runs.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "counts.csv").write_text("t,S,L,K,bonds,ke\\n0,10,0,1,0,0\\n1,8,1,1,1,0\\n2,4,3,1,2,0\\n")
    >>> s = run_stats([d])
    >>> s["runs"][0]["pearson"]["S~L"]["r"], s["runs"][0]["conservation"]["slope"]
    (-1.0, -2.0)
    """
    runs = [single_run_stats(load_run(Path(d), roles=roles), window, types) for d in dirs]
    kept = [r for r in runs if include_failed or not r["stopped"]]
    many = len(runs) > 1
    return {
        "window": window,
        "runs": runs,
        "aggregate": _aggregate(kept) if many and kept else {},
        "pooled": _pooled(kept) if many and kept else {},
        "included": len(kept),
        "left_out": [{"name": r["name"], "dir": r["dir"], "stopped": r["stopped"]} for r in runs if r not in kept],
        "include_failed": include_failed,
    }


# ---- text report ------------------------------------------------------------
def format_p(p: float) -> str:
    """``p < 1e-300``, ``p = 3.2e-05`` or ``p = 0.042``.

    >>> format_p(0.0), format_p(3.2e-5), format_p(0.0421)
    ('p < 1e-300', 'p = 3.2e-05', 'p = 0.042')
    """
    if p is None or (isinstance(p, float) and math.isnan(p)):
        return "p = nan"
    if p < 1e-300:
        return "p < 1e-300"
    if p < 1e-3:
        return f"p = {p:.1e}"
    return f"p = {p:.3f}"


def _num(v: Any, digits: int = 3) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "-"
        if v != 0 and (abs(v) >= 1e6 or abs(v) < 10 ** (-digits)):
            return f"{v:.{digits}e}"
        return f"{v:.{digits}f}"
    return str(v)


def _table(header: list[str], rows: list[list[str]], align: str = "", indent: str = "  ") -> list[str]:
    """Aligned columns: ``align`` has one "l" or "r" per column (default: text left, numbers right)."""
    align = align or "l" + "r" * (len(header) - 1)
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]

    def line(cells: list[str]) -> str:
        parts = [str(c).ljust(w) if a == "l" else str(c).rjust(w) for c, w, a in zip(cells, widths, align)]
        return indent + "  ".join(parts).rstrip()

    return [line(header), indent + "  ".join("-" * w for w in widths)] + [line(r) for r in rows]


def _format_run(r: dict) -> list[str]:
    title = r.get("title") or r["name"]
    unit = r.get("time_unit") or "s"
    per = "step" if unit == "steps" else unit
    lines = [f"run {r['name']}: {title}  ({r['dir']})" if title != r["name"] else f"run {r['name']}  ({r['dir']})"]
    if r.get("stopped"):
        lines.append(f"  STOPPED {r['stopped']}")
    lines.append(f"  samples {r['samples']}, t_end {_num(r['t_end'], 1)} {unit}")
    role_of = r["roles"]
    rows = []
    for c, s in r["columns"].items():
        role = role_of.get(c, "")
        rows.append([c, "" if role == "other" else role, _num(s["mean"]), _num(s["std"]), _num(s["min"]),
                     _num(s["max"])])
    lines += _table(["column", "role", "mean", "std", "min", "max"], rows, "llrrrr")
    if r["pearson"]:
        lines.append("  correlations:")
        for v in r["pearson"].values():
            if v.get("undefined") or v["r"] is None or math.isnan(v["r"]):
                lines.append(f"    r({v['a']}, {v['b']}) undefined: {v.get('undefined') or 'no variation'}")
            else:
                lines.append(f"    r({v['a']}, {v['b']}) = {v['r']:.3f} ({format_p(v['p'])})")
    if r.get("events"):
        lines.append(f"  reactions (firings in the run, mean per {per}):")
        rows = [[name, str(e["total"]), _num(e["rate"])] for name, e in r["events"].items()]
        lines += _table(["rule", "total", f"per {per}"], rows, "lrr", indent="    ")
    c = r["conservation"]
    if c:
        s, l, k = c["s"], c["l"], c.get("ratio", 2.0)
        if math.isnan(c["slope"]):
            lines.append(f"  d{s} = -{k:g} d{l} check: undefined: {l} does not change between samples")
        else:
            lines.append(f"  d{s} = -{k:g} d{l} check: slope d{s}/d{l} = {_num(c['slope'])} (expect -{k:g}), "
                         f"max |d{s} + {k:g} d{l}| = {_num(c['max_residual'])}, "
                         f"smoothed-rate slope = {_num(c['rate_slope'])} ({_num(r.get('window'), 3)} {unit} "
                         f"moving average)")
    if r.get("conservation_note"):
        lines.append(f"  {r['conservation_note']}")
    cl = r["closure"]
    if cl:
        first = cl["first_closure"]
        first_text = "never" if first is None or math.isnan(first) else f"{_num(first, 2)} {unit}"
        repair = cl["mean_repair_time"]
        repair_text = "" if repair is None or math.isnan(repair) else f", mean repair time {_num(repair, 2)} {unit}"
        lines.append(f"  closure (from t >= {_num(cl['start'], 0)} {unit}): first closure "
                     f"{first_text}, enclosed fraction {_num(cl['enclosed_fraction'])}, "
                     f"breaks {cl['breaks']}, repairs {len(cl['repair_times'])}{repair_text}")
    if r["closure_json"] is not None and cl:
        cj = r["closure_json"]
        text = ", ".join(f"{k} {_num(v)}" for k, v in cj.items()) if isinstance(cj, dict) else str(cj)
        lines.append(f"  run.json closure: {text}")
    for name, fit in (r.get("observables") or {}).items():  # D(A), rate(RULE): what the observe block fitted
        value, error = ("D", "D_se") if "D" in fit else ("k", "k_se")
        units = fit["units"].split(" (D)")[0].split(", ")[-1] if value == "D" else fit["units"]
        lines.append(f"  {name}: {value} = {_num(fit[value])} ± {_num(fit[error])} {units}")
    return lines


def jsonable(x: Any) -> Any:
    """``x`` with every nan or infinity replaced by None, so ``json.dumps`` writes valid JSON.

    >>> jsonable({"r": float("nan"), "xs": [1.0, float("inf")]})
    {'r': None, 'xs': [1.0, None]}
    """
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


# Bookkeeping the report leaves out of the cross-run table (still in the dict).
_QUIET = (".min", ".max", "closure.samples", "closure.start", "conservation.steps")


def format_stats(d: dict) -> str:
    """A plain-text report of :func:`run_stats` output, one block per run then the aggregate.

    >>> print(format_stats({"window": 20.0, "runs": [], "aggregate": {}}))
    no runs
    """
    if not d.get("runs"):
        return "no runs"
    lines: list[str] = []
    for r in d["runs"]:
        lines += _format_run(r)
        lines.append("")
    agg = d.get("aggregate") or {}
    left = d.get("left_out") or []
    for r in left:
        lines.append(f"left out of the figures across runs: {r['name']} ({r['dir']}) stopped {r['stopped']}; "
                     f"--include-failed counts it")
    if d.get("include_failed") and len(d["runs"]) > 1:
        stopped = [r for r in d["runs"] if r.get("stopped")]
        for r in stopped:
            lines.append(f"included although it stopped: {r['name']} ({r['stopped']})")
    if left:
        lines.append("")
    if agg:
        n = d.get("included", len(d["runs"]))
        lines.append(f"across {n} runs (mean, sample std, runs with a value):")
        rows = [[k, _num(v["mean"]), _num(v["std"]), str(v["n"])] for k, v in agg.items()
                if not k.endswith(_QUIET)]
        lines += _table(["quantity", "mean", "std", "n"], rows)
    pooled = d.get("pooled") or {}
    if pooled:
        lines.append("")
        lines.append("correlations pooled across runs (Fisher z = atanh r, weighted by samples - 3; p from the "
                     "pooled z test):")
        for v in pooled.values():
            if not v["runs"]:
                lines.append(f"  r({v['a']}, {v['b']}) undefined in every run")
            else:
                lines.append(f"  r({v['a']}, {v['b']}) = {v['r']:.3f} ({format_p(v['p'])}; {v['runs']} runs, "
                             f"{v['samples']} samples)")
        lines.append("  (samples of one run follow each other in time: they are not independent, and p is "
                     "smaller than it would be for independent draws)")
    return "\n".join(lines).rstrip() + "\n"
