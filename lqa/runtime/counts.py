"""The one reader of counts.csv: columns as float arrays, a bad cell as NaN, a bad file as a ValueError.

stats, plot, the sweep summary and the API read a run's rows through
:func:`read_counts`, so they agree on what a damaged file holds.

>>> import tempfile, pathlib
>>> p = pathlib.Path(tempfile.mkdtemp()) / "counts.csv"
>>> _ = p.write_text("t,A,bonds\\n0,5,0\\n1,x,0\\n")
>>> cols = read_counts(p); sorted(cols), cols["A"].tolist()
(['A', 'bonds', 't'], [5.0, nan])
"""
from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np


def _float(cell: str) -> float:
    try:
        return float(cell)
    except ValueError:
        return math.nan  # an empty or garbled cell must not lose the whole run


def read_counts(path: Path | str) -> dict[str, np.ndarray]:
    """``{column: values}`` of a counts.csv; ValueError naming the file if it is not one."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError(f"{path}: not UTF-8 text: byte {err.start} cannot be read") from None
    if "\x00" in text:
        raise ValueError(f"{path}: holds a NUL byte: not a counts.csv that lqa wrote")
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        raise ValueError(f"{path}: empty file, expected a header starting with 't'")
    header = [h.strip() for h in rows[0]]
    if not header or header[0] != "t":
        raise ValueError(f"{path}: header must start with 't', got {header[:3]}")
    body = [r for r in rows[1:] if r and any(c.strip() for c in r)]
    data = np.full((len(body), len(header)), np.nan)
    for i, r in enumerate(body):
        for j, cell in enumerate(r[: len(header)]):
            data[i, j] = _float(cell)
    return {h: data[:, j].copy() for j, h in enumerate(header)}
