"""Tables of a sweep: one row per run (summary.csv), and per point across seeds (``lqa stats SWEEP_DIR``).

A run's row is computed from its folder only (counts.csv and run.json), so a
run made by a local worker, a Dask worker or an earlier, resumed sweep gives
the same row.

>>> rmsd_against([10.0, 12.0], 11.0), round(nrmsd_against([10.0, 12.0], 10.0), 4)
(1.0, 0.1414)
"""
from __future__ import annotations

import csv
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SUMMARY_CSV = "summary.csv"
EXPERIMENT_JSON = "experiment.json"  # what the sweep ran: swept names, types, window (for stats and plot)


# ---- time-course summaries: the 'summary:' key of an experiment ----------
SUMMARY_FUNCTIONS = {
    "peak": "the largest value in the window",
    "peak_time": "the time of the largest value (its first sample)",
    "final": "the value at the window's last sample",
    "time_to": "the first time in the window at which a condition holds, such as time_to(I >= 50)",
}
_SUMMARY = re.compile(r"^\s*([A-Za-z_]\w*)\s*\(\s*([A-Za-z][A-Za-z0-9_]*)\s*(?:(>=|<=|>|<)\s*([^()\s]+)\s*)?\)\s*$")
_OPS = {">=": np.greater_equal, "<=": np.less_equal, ">": np.greater, "<": np.less}


@dataclass(frozen=True)
class Summary:
    """One summary of a time course: ``peak(I)``, ``peak_time(I)``, ``final(R)``, ``time_to(I>=50)``.

    ``name`` is the column it reads (a type or ``bonds``); ``text`` is its canonical spelling, the
    column's name in summary.csv.

    >>> parse_summary("time_to( I >= 5e1 )").text
    'time_to(I>=50)'
    >>> s = parse_summary("peak_time(I)")
    >>> s.of(np.array([0.0, 1, 2, 3]), {"I": np.array([1.0, 4, 9, 2])})
    2.0
    """

    function: str
    name: str
    op: str | None = None
    threshold: float | None = None

    @property
    def text(self) -> str:
        cond = f"{self.op}{self.threshold:g}" if self.op is not None else ""
        return f"{self.function}({self.name}{cond})"

    @property
    def is_time(self) -> bool:
        """Whether its value is a time (in the run's unit), not a count."""
        return self.function in ("peak_time", "time_to")

    def label(self, unit: str = "s") -> str:
        """How a figure's axis or a table names it."""
        if self.function == "time_to":
            return f"time until {self.name} {self.op} {self.threshold:g} ({unit})"
        return {"peak": f"peak of {self.name} (count)", "peak_time": f"time of {self.name}'s peak ({unit})",
                "final": f"final {self.name} (count)"}[self.function]

    def of(self, t: np.ndarray, cols: dict[str, np.ndarray]) -> float | None:
        """Its value for one run's samples ``t`` (already cut to the window); None where it has none
        (no samples, the column missing, a threshold never reached)."""
        x = cols.get(self.name)
        if x is None or len(t) == 0:
            return None
        x = np.asarray(x, dtype=float)
        ok = np.isfinite(x)
        if not ok.any():
            return None
        if self.function == "peak":
            return float(np.max(x[ok]))
        if self.function == "peak_time":
            return float(t[ok][np.argmax(x[ok])])
        if self.function == "final":
            return float(x[ok][-1])
        hit = np.flatnonzero(ok & _OPS[self.op](np.where(ok, x, 0.0), self.threshold))
        return float(t[hit[0]]) if hit.size else None


def parse_summary(text: str) -> Summary:
    """``peak(I)`` and the like as a :class:`Summary`; ValueError saying what is wrong.

    >>> parse_summary("top(I)")
    Traceback (most recent call last):
    ...
    ValueError: unknown summary 'top'; the summaries are peak, peak_time, final, time_to
    """
    from lqa.lang.overrides import parse_value

    m = _SUMMARY.match(text) if isinstance(text, str) else None
    if m is None:
        raise ValueError(f"{text!r} is not a summary; write FUNCTION(TYPE) such as peak(I), "
                         f"or time_to(TYPE >= N)")
    function, name, op, value = m.groups()
    if function not in SUMMARY_FUNCTIONS:
        raise ValueError(f"unknown summary '{function}'; the summaries are {', '.join(SUMMARY_FUNCTIONS)}")
    if function == "time_to":
        if op is None:
            raise ValueError(f"time_to needs a condition, such as time_to({name} >= 50)")
        try:
            threshold = float(parse_value(value))
        except ValueError:
            raise ValueError(f"time_to({name} {op} ...): {value!r} is not a number") from None
        if not math.isfinite(threshold):
            raise ValueError(f"time_to({name} {op} ...): the threshold must be finite, not {value}")
        return Summary(function, name, op, threshold)
    if op is not None:
        raise ValueError(f"{function} takes a column alone, {function}({name}); only time_to takes a condition")
    return Summary(function, name)


def observables(types: list[str]) -> list[str]:
    """The windowed quantities of every run: each type's count and the bonds."""
    return [*types, "bonds"]


def summary_columns(swept: list[str], types: list[str], summaries: list[Summary] = (),
                    closure: bool = True) -> list[str]:
    """summary.csv's header: the run, swept values, seed, status, time, the window's means and sds, the
    time-course summaries (``peak(I)``, ...), and closure's columns where the model can close around a
    catalyst (``closure``: :func:`lqa.runtime.observables.encloses`)."""
    cols = ["run", *swept, "seed", "status", "wall_seconds"]
    for name in observables(types):
        cols += [f"{name}_mean", f"{name}_sd"]
    cols += [s.text for s in summaries]
    return cols + (list(CLOSURE_QUANTITIES) if closure else []) + ["error"]


def _read_counts(path: Path) -> dict[str, np.ndarray]:
    """counts.csv through the one reader (lqa.runtime.counts); a run that wrote none, or a damaged one, has no rows."""
    from lqa.runtime.counts import read_counts

    try:
        return read_counts(path)
    except (OSError, ValueError):
        return {}


def run_row(folder: Path, types: list[str], window: tuple[float, float],
            summaries: list[Summary] = ()) -> dict[str, Any]:
    """The summary of one run folder over the window: means, sds, the time-course summaries, closure,
    recovery."""
    from lqa.chem.observe import closure_summary

    info = read_json_object(folder / "run.json")
    cols = _read_counts(folder / "counts.csv")
    wall = info.get("wall_seconds")
    status = info.get("status", "")
    row: dict[str, Any] = {"status": status if isinstance(status, str) else str(status),
                           # a damaged run.json's value is left out, not copied into a summary.csv no reader takes
                           "wall_seconds": wall if isinstance(wall, (int, float)) and not isinstance(wall, bool)
                           and math.isfinite(wall) else None,
                           "error": info.get("error") or ""}
    t = cols.get("t", np.zeros(0))
    inside = (t >= window[0] - 1e-9) & (t <= window[1] + 1e-9)
    for name in observables(types):
        x = cols.get(name)
        if x is None or not inside.any():
            row[f"{name}_mean"] = row[f"{name}_sd"] = None
            continue
        w = x[inside]
        row[f"{name}_mean"] = float(np.mean(w))
        row[f"{name}_sd"] = float(np.std(w, ddof=1)) if w.size > 1 else 0.0
    for s in summaries:
        row[s.text] = s.of(t[inside], {k: v[inside] for k, v in cols.items() if len(v) == len(t)})
    enclosed = cols.get("enclosed")
    if enclosed is not None and inside.any():
        s = closure_summary(t[inside], enclosed[inside], start=window[0])
        row["enclosed_fraction"] = s["enclosed_fraction"]
        row["mean_repair_time"] = s["mean_repair_time"]
        on = np.flatnonzero(np.nan_to_num(enclosed) > 0)
        row["first_closure"] = float(t[on[0]]) if on.size else None
    # over the damage events that broke the enclosure and were mended
    records = info.get("recovery") if isinstance(info.get("recovery"), list) else []  # a damaged run.json: none
    rec = [r["recovery_time"] for r in records if isinstance(r, dict) and r.get("broken") is True
           and isinstance(r.get("recovery_time"), (int, float)) and not isinstance(r.get("recovery_time"), bool)]
    row["mean_recovery_time"] = float(np.mean(rec)) if rec else None
    return row


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.10g}"
    return str(v).replace("\n", " ")


def _exact(v: Any) -> str:
    """A swept value as its folder names it: ten digits where they say it exactly, else every digit, so
    two distinct points never read back as one (0.1 and 0.10000000000001)."""
    text = _fmt(v)
    return repr(float(v)) if isinstance(v, float) and text and float(text) != v else text


def write_summary(path: Path, columns: list[str], rows: list[dict], exact: tuple[str, ...] = ()) -> None:
    """summary.csv, rewritten whole (atomically) each time a run finishes; the ``exact`` columns (the
    swept names) keep every digit a value needs."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([(_exact if c in exact else _fmt)(r.get(c)) for c in columns])
    tmp.replace(path)


# ---- across seeds: lqa stats SWEEP_DIR ----------------------------------
def rmsd_against(values, reference: float) -> float:
    """Root-mean-square deviation of per-seed values from a reference value."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean((v - reference) ** 2))) if v.size else math.nan


def nrmsd_against(values, reference: float) -> float:
    """The RMSD as a fraction of the reference (the seed program's NRMSD)."""
    return rmsd_against(values, reference) / abs(reference) if reference else math.nan


class SweepFolderError(ValueError):
    """A file of a sweep folder that cannot be read as 'lqa sweep' writes it; the message names the file."""


def read_json_object(path: Path) -> dict:
    """A JSON object from a file a sweep or a run wrote; :class:`SweepFolderError` naming the file if it is not."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise SweepFolderError(f"{path}: cannot read it: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise SweepFolderError(f"{path}: not UTF-8 text: byte {err.start} cannot be read") from None
    except json.JSONDecodeError as err:
        raise SweepFolderError(f"{path}: not valid JSON (line {err.lineno}, column {err.colno}: {err.msg}); "
                               f"it may have been cut short") from None
    except RecursionError:
        raise SweepFolderError(f"{path}: nested too deeply to be what lqa wrote") from None
    if not isinstance(data, dict):
        raise SweepFolderError(f"{path}: does not hold a JSON object")
    return data


def _check_meta(path: Path, meta: dict) -> None:
    """experiment.json's keys that stats and plot read, of the kinds the sweep writes."""
    def names(key: str) -> bool:
        v = meta.get(key)
        return isinstance(v, list) and all(isinstance(x, str) for x in v)

    for key in ("swept", "types"):
        if not names(key):
            raise SweepFolderError(f"{path}: '{key}' should be a list of names, not {json.dumps(meta.get(key))[:60]}")
    w = meta.get("window")
    if not (isinstance(w, list) and len(w) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                         and math.isfinite(x) for x in w)):
        raise SweepFolderError(f"{path}: 'window' should be [START, END] in seconds, not {json.dumps(w)[:60]}")
    # written since the summaries and model-shaped figures (older sweeps lack them: defaults)
    for key, kind, what in (("title", str, "a text"), ("time_unit", str, "a text"), ("colors", dict, "a mapping"),
                            ("scale", dict, "a mapping"), ("summary", list, "a list")):
        if key in meta and not isinstance(meta[key], kind):
            raise SweepFolderError(f"{path}: '{key}' should be {what}, not {json.dumps(meta[key])[:60]}")
    for item in meta.get("summary", []):
        try:
            parse_summary(item)
        except ValueError as err:
            raise SweepFolderError(f"{path}: 'summary' holds {json.dumps(item)[:60]}: {err}") from None


TEXT_COLUMNS = ("run", "status", "error")


def read_sweep(folder: Path | str) -> tuple[dict, list[dict]]:
    """experiment.json and summary.csv's rows (values as floats where they are numbers).

    A file that is not as the sweep wrote it (cut short, binary, a cell that is not a number) is a
    :class:`SweepFolderError` that names it, and the line."""
    folder = Path(folder)
    meta = read_json_object(folder / EXPERIMENT_JSON)
    _check_meta(folder / EXPERIMENT_JSON, meta)
    path = folder / SUMMARY_CSV
    try:
        data = path.read_bytes()
    except OSError as err:
        raise SweepFolderError(f"{path}: cannot read it: {err.strerror}") from None
    bad = data.find(b"\x00")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        bad = err.start if bad < 0 else min(bad, err.start)
    if bad >= 0:
        raise SweepFolderError(f"{path}: not a text table: binary data at byte {bad}")
    try:
        table = list(csv.reader(text.splitlines()))
    except csv.Error as err:
        raise SweepFolderError(f"{path}: not a CSV table: {err}") from None
    header = table[0] if table else []
    missing = [c for c in ("run", *meta["swept"], "seed", "status") if c not in header]
    if missing:
        raise SweepFolderError(f"{path}: the header has no column {', '.join(repr(c) for c in missing)}; "
                               f"it is not the summary.csv that 'lqa sweep' wrote for {EXPERIMENT_JSON}")
    rows = []
    for line, cells in enumerate(table[1:], start=2):
        if not cells:
            continue
        if len(cells) != len(header):
            raise SweepFolderError(f"{path}:{line}: {len(cells)} cells where the header has {len(header)}; "
                                   f"the file may have been cut short")
        raw = dict(zip(header, cells))
        r: dict[str, Any] = dict(raw)
        for k, v in raw.items():
            if k in TEXT_COLUMNS:
                continue
            try:
                r[k] = float(v) if v != "" else math.nan
            except ValueError:
                raise SweepFolderError(f"{path}:{line}: column '{k}' holds {v[:40]!r}, not a number") from None
        for k in (*meta["swept"], "seed"):  # the sweep always writes these: a point is named by them
            if not math.isfinite(r[k]):
                raise SweepFolderError(f"{path}:{line}: column '{k}' holds {raw[k][:40]!r}, "
                                       f"not a finite number (the swept values and the seed name a run)")
        rows.append(r)
    return meta, rows


CLOSURE_QUANTITIES = ("enclosed_fraction", "first_closure", "mean_repair_time", "mean_recovery_time")


def sweep_summaries(meta: dict) -> list[Summary]:
    """The time-course summaries a sweep was asked for (experiment.json's 'summary'; none for older sweeps)."""
    return [parse_summary(x) for x in meta.get("summary", [])]


def point_stats(folder: Path | str, include_failed: bool = False) -> dict:
    """Per point: mean and sd across its completed seeds of every summary quantity, and the
    homeostasis figures: RMSD and NRMSD of each point's per-seed means against the first point's mean.

    A run that stopped (``unstable``, ``interrupted``, ``failed``) is named in ``stopped`` with its
    reason, and left out of the means unless ``include_failed`` (its rows then count as far as they go)."""
    meta, rows = read_sweep(folder)
    swept = meta["swept"]
    summaries = [s.text for s in sweep_summaries(meta)]
    quantities = [f"{n}_mean" for n in observables(meta["types"])] + summaries + list(CLOSURE_QUANTITIES)
    points: list[dict] = []
    stopped: list[dict] = []
    index: dict[tuple, dict] = {}
    for r in rows:
        key = tuple(r.get(n) for n in swept)
        if key not in index:
            index[key] = {"values": dict(zip(swept, key)), "runs": [], "failed": 0, "pending": 0}
            points.append(index[key])
        if r["status"] == "completed":
            index[key]["runs"].append(r)
        elif r["status"] == "pending":  # not run yet (a sweep cut short)
            index[key]["pending"] += 1
        else:
            index[key]["failed"] += 1
            stopped.append({"run": r["run"], "status": r["status"] or "failed",
                            "reason": r.get("error") or "no reason recorded", "included": include_failed})
            if include_failed and any(isinstance(r.get(q), float) and math.isfinite(r[q]) for q in quantities):
                index[key]["runs"].append(r)
    for p in points:
        p["seeds"] = len(p["runs"])
        p["stats"] = {}
        for q in quantities:
            v = np.array([r.get(q, math.nan) for r in p["runs"]], dtype=float)
            v = v[np.isfinite(v)]
            p["stats"][q] = {"mean": float(v.mean()) if v.size else None,
                             "sd": float(v.std(ddof=1)) if v.size > 1 else (0.0 if v.size else None), "n": int(v.size)}
    first = points[0] if points else None
    for p in points:
        p["homeostasis"] = {}
        for n in observables(meta["types"]):
            ref = first["stats"][f"{n}_mean"]["mean"] if first else None
            per_seed = [r.get(f"{n}_mean", math.nan) for r in p["runs"]]
            p["homeostasis"][n] = {
                "rmsd": rmsd_against(per_seed, ref) if ref is not None else None,
                "nrmsd": nrmsd_against(per_seed, ref) if ref is not None else None}
    return _no_nan({"folder": str(folder), "swept": swept, "types": meta["types"], "window": meta["window"],
                    "points": points, "runs": len(rows), "completed": sum(r["status"] == "completed" for r in rows),
                    "summary": summaries, "stopped": stopped, "include_failed": include_failed,
                    "time_unit": meta.get("time_unit", "s"), "title": meta.get("title") or Path(
                        str(meta.get("model") or folder)).stem, "colors": meta.get("colors", {}),
                    "scale": meta.get("scale", {})})


POINTS_CSV = "points.csv"  # per point: mean, sd and number of seeds of every quantity


def point_columns(s: dict) -> list[str]:
    """points.csv's header: the swept values, the seeds counted, then ``Q_mean, Q_sd, Q_n`` for each window
    mean, each summary and each closure quantity a run has."""
    quantities = [f"{n}_mean" for n in observables(s["types"])] + list(s.get("summary", []))
    quantities += [q for q in CLOSURE_QUANTITIES if any(p["stats"][q]["mean"] is not None for p in s["points"])]
    cols = [*s["swept"], "seeds", "failed", "pending"]
    for q in quantities:
        name = q[:-5] if q.endswith("_mean") else q  # S_mean's mean over seeds is S_mean, not S_mean_mean
        cols += [f"{name}_mean", f"{name}_sd", f"{name}_n"]
    return cols


def write_points(folder: Path | str) -> Path:
    """points.csv beside summary.csv: a row per point with the mean ± sd over its completed seeds of every
    quantity (the table ``lqa stats SWEEP_DIR`` prints), for a spreadsheet or pandas."""
    folder = Path(folder)
    s = point_stats(folder)
    cols = point_columns(s)
    rows = []
    for p in s["points"]:
        row = {**p["values"], "seeds": p["seeds"], "failed": p["failed"], "pending": p["pending"]}
        for q, st in p["stats"].items():
            name = q[:-5] if q.endswith("_mean") else q
            # one value has no spread: its sd is left empty, not written as 0
            row.update({f"{name}_mean": st["mean"], f"{name}_sd": st["sd"] if st["n"] > 1 else None,
                        f"{name}_n": st["n"]})
        rows.append(row)
    write_summary(folder / POINTS_CSV, cols, rows, exact=tuple(s["swept"]))
    return folder / POINTS_CSV


def _no_nan(x):
    """NaN (a value no run has) as None, so ``lqa stats --json`` prints valid JSON."""
    if isinstance(x, float) and math.isnan(x):
        return None
    if isinstance(x, dict):
        return {k: _no_nan(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_no_nan(v) for v in x]
    return x


def _num(v, digits: int = 4) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def format_point_stats(s: dict) -> str:
    """The per-point table (mean ± sd across seeds) and the RMSD/NRMSD table, as text."""
    swept, obs = s["swept"], observables(s["types"])
    if all(p["stats"]["bonds_mean"]["mean"] in (None, 0.0) for p in s["points"]):
        obs.remove("bonds")  # a model that makes no bond: a column of zeros says nothing
    unit = s.get("time_unit", "s")
    summaries = s.get("summary", [])
    lines = [f"sweep {s['folder']}: {s.get('title', '')}" if s.get("title") else f"sweep {s['folder']}",
             f"  {len(s['points'])} points, {s['completed']} of {s['runs']} runs completed, "
             f"window {s['window'][0]:g}-{s['window'][1]:g} {unit}; mean ± sd across seeds"
             + (" (stopped runs included)" if s.get("include_failed") else "")]
    # a quantity no run has (closure in a model without a catalyst) would be a column of dashes
    closure = [q for q in CLOSURE_QUANTITIES if any(p["stats"][q]["mean"] is not None for p in s["points"])]
    names = {"enclosed_fraction": "enclosed", "first_closure": f"first closure ({unit})",
             "mean_repair_time": f"repair ({unit})", "mean_recovery_time": f"recovery ({unit})"}
    head = [*swept, "seeds", *[f"{n} mean" for n in obs], *summaries, *[names[q] for q in closure]]
    body = []
    for p in s["points"]:
        notes = [f"{p[k]} {k}" for k in ("failed", "pending") if p[k]]
        cells = [_num(p["values"][n]) for n in swept] + [str(p["seeds"]) + (f" ({', '.join(notes)})" if notes else "")]
        for q in [f"{n}_mean" for n in obs] + summaries + closure:
            st = p["stats"][q]
            text = "-" if st["mean"] is None else _num(st["mean"]) if st["n"] == 1 else \
                f"{_num(st['mean'])} ± {_num(st['sd'], 2)}"  # one value has no spread to show
            if st["mean"] is not None and st["n"] < p["seeds"]:  # time_to a level some seeds never reach
                text += f" (n={st['n']})"
            cells.append(text)
        body.append(cells)
    lines += _table(head, body)
    if any(parse_summary(x).is_time for x in summaries):
        lines.append(f"  times in {unit}; (n=K): only K of the point's seeds have a value (a level never reached)")
    for r in s.get("stopped", []):
        lines.append(f"  run {r['run']} stopped {r['status']}: {r['reason']}"
                     + (" (included)" if r.get("included") else " (left out of the means; --include-failed "
                        "counts it)"))
    lines.append("")
    lines.append("homeostasis: RMSD and NRMSD of each point's per-seed means against the first point's mean")
    head = [*swept] + [f"{n} {k}" for n in obs for k in ("RMSD", "NRMSD")]
    body = [[_num(p["values"][n]) for n in swept] + [_num(p["homeostasis"][n][k], 3) for n in obs
                                                     for k in ("rmsd", "nrmsd")] for p in s["points"]]
    lines += _table(head, body)
    return "\n".join(lines)


def _table(head: list[str], body: list[list[str]]) -> list[str]:
    widths = [max(len(head[j]), *(len(r[j]) for r in body)) if body else len(head[j]) for j in range(len(head))]
    fmt = lambda cells: "  " + "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
    return [fmt(head)] + [fmt(r) for r in body]
