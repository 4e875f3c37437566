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
from pathlib import Path
from typing import Any

import numpy as np

SUMMARY_CSV = "summary.csv"
EXPERIMENT_JSON = "experiment.json"  # what the sweep ran: swept names, types, window (for stats and plot)


def observables(types: list[str]) -> list[str]:
    """The windowed quantities of every run: each type's count and the bonds."""
    return [*types, "bonds"]


def summary_columns(swept: list[str], types: list[str]) -> list[str]:
    """summary.csv's header: the run, swept values, seed, status, time, the window's means and sds, closure."""
    cols = ["run", *swept, "seed", "status", "wall_seconds"]
    for name in observables(types):
        cols += [f"{name}_mean", f"{name}_sd"]
    return cols + ["enclosed_fraction", "first_closure", "mean_repair_time", "mean_recovery_time", "error"]


def _read_counts(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    out = {}
    for j, name in enumerate(header):
        out[name] = np.array([float(r[j]) if j < len(r) and r[j] not in ("", "nan") else math.nan for r in body])
    return out


def run_row(folder: Path, types: list[str], window: tuple[float, float]) -> dict[str, Any]:
    """The summary of one run folder over the window: means, sds, closure, recovery."""
    from lqa.observe import closure_summary

    info = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    cols = _read_counts(folder / "counts.csv")
    row: dict[str, Any] = {"status": info.get("status", ""), "wall_seconds": info.get("wall_seconds"),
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
    enclosed = cols.get("enclosed")
    if enclosed is not None and inside.any():
        s = closure_summary(t[inside], enclosed[inside], start=window[0])
        row["enclosed_fraction"] = s["enclosed_fraction"]
        row["mean_repair_time"] = s["mean_repair_time"]
        on = np.flatnonzero(np.nan_to_num(enclosed) > 0)
        row["first_closure"] = float(t[on[0]]) if on.size else None
    # over the damage events that broke the enclosure and were mended
    rec = [r["recovery_time"] for r in info.get("recovery", []) if r.get("broken") and r.get("recovery_time") is not None]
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


def write_summary(path: Path, columns: list[str], rows: list[dict]) -> None:
    """summary.csv, rewritten whole (atomically) each time a run finishes."""
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(columns)
        for r in rows:
            w.writerow([_fmt(r.get(c)) for c in columns])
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


def read_sweep(folder: Path | str) -> tuple[dict, list[dict]]:
    """experiment.json and summary.csv's rows (values as floats where they are numbers)."""
    folder = Path(folder)
    meta = json.loads((folder / EXPERIMENT_JSON).read_text(encoding="utf-8"))
    with open(folder / SUMMARY_CSV, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k, v in r.items():
            if k in ("run", "status", "error"):
                continue
            try:
                r[k] = float(v) if v != "" else math.nan
            except ValueError:
                pass
    return meta, rows


def point_stats(folder: Path | str) -> dict:
    """Per point: mean and sd across its completed seeds of every summary quantity, and the
    homeostasis figures: RMSD and NRMSD of each point's per-seed means against the first point's mean."""
    meta, rows = read_sweep(folder)
    swept = meta["swept"]
    quantities = [f"{n}_mean" for n in observables(meta["types"])] + [
        "enclosed_fraction", "first_closure", "mean_repair_time", "mean_recovery_time"]
    points: list[dict] = []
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
                    "points": points, "runs": len(rows), "completed": sum(p["seeds"] for p in points)})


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
    lines = [f"sweep {s['folder']}: {len(s['points'])} points, {s['completed']} of {s['runs']} runs completed, "
             f"window {s['window'][0]:g}-{s['window'][1]:g} s; mean ± sd across seeds"]
    head = [*swept, "seeds", *[f"{n} mean" for n in obs], "enclosed", "first closure", "repair", "recovery"]
    body = []
    for p in s["points"]:
        notes = [f"{p[k]} {k}" for k in ("failed", "pending") if p[k]]
        cells = [_num(p["values"][n]) for n in swept] + [str(p["seeds"]) + (f" ({', '.join(notes)})" if notes else "")]
        for q in [f"{n}_mean" for n in obs] + ["enclosed_fraction", "first_closure", "mean_repair_time", "mean_recovery_time"]:
            st = p["stats"][q]
            cells.append("-" if st["mean"] is None else f"{_num(st['mean'])} ± {_num(st['sd'], 2)}")
        body.append(cells)
    lines += _table(head, body)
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
