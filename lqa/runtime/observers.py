"""The asked observables of one run: their columns at every sample, their tables, their summary in run.json.

:class:`Observers` takes the items of a model's ``observe { ... }`` block and of
``lqa run --observe`` (checked by :func:`lqa.runtime.observables.check_observe`),
and at each sample turns the engine's frame, counts and firings into

- counts.csv columns (``clusters``, ``cluster_mean``, ``cluster_max``, ``bonds(A-B)``,
  ``bound(A)``, ``free(A)``, ``msd(A)``, ``D(A)``, ``rate(RULE)``);
- tables in the run folder: ``clusters.csv`` (t, size, count) and ``compositions.csv``
  (t, composition, count), a row per complex size and composition at every sample;
  ``rdf.csv`` (r, then g(A,B) per pair) averaged over the run's later half;
  ``density.npz`` (a map per sample and type);
- a summary for run.json (D with its standard error, each rate constant with its
  standard error and units, the rdf window).

Nothing is computed that was not asked for; the frame is read only when some
asked observable needs positions or bonds.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from lqa.chem import clusters as cl
from lqa.lang.model import Model, ObserveItem
from lqa.runtime.observables import OBSERVABLES, asked_items, item_columns
from lqa.runtime.spatial import MSD, RDF, DensityMap

RDF_BINS = 100
DENSITY_CELLS = (4, 32)  # the fewest and most cells along the arena's longer side


def density_cells(model: Model) -> int:
    """Cells along the longer side of a density map: about four bodies placed per cell, 4 to 32.

    Coarse on purpose: a map of mostly empty cells shows where bodies are, not how dense they are.

    >>> from lqa import load_text
    >>> density_cells(load_text("type A\\nplace 700 A random\\n")), density_cells(load_text("type A\\n"))
    (13, 4)
    """
    placed = sum(p.count for p in model.placements)
    return int(np.clip(round(math.sqrt(placed / 4)), *DENSITY_CELLS))


def arena_measure(model: Model, dims: int = 2) -> float:
    """The arena's area (its volume in 3D): what counts per area (per volume) are taken over."""
    area = float(model.world.arena.area)
    depth = float(getattr(model.world, "depth", 0.0) or 0.0)
    return area * depth if dims == 3 and depth > 0 else area


def reactant_orders(rule) -> dict[str, int]:
    """Bodies of each type that a rule takes: ``K + 2S`` gives ``{'K': 1, 'S': 2}``."""
    out: dict[str, int] = {}
    for t in rule.reactants:
        out[t.type] = out.get(t.type, 0) + t.count
    return out


def rate_units(order: int, time_unit: str, dims: int = 2) -> str:
    """Units of a rate constant of ``order`` reactant bodies: area^(m-1) per time (volume in 3D)."""
    space = "length^3" if dims == 3 else "length^2"
    if order == 0:
        return f"1 / ({space} {time_unit})"
    if order == 1:
        return f"1 / {time_unit}"
    power = "" if order == 2 else f"^{order - 1}"
    return f"({space}){power} / {time_unit}" if power else f"{space} / {time_unit}"


class Observers:
    """The asked observables of a run; ``sample`` once per sample, ``close`` once at the end."""

    def __init__(self, model: Model, extra: tuple[ObserveItem, ...] = (), out: Path | str | None = None,
                 horizon: float = 0.0, time_unit: str = "s", dims: int = 2):
        self.model = model
        self.items = tuple(i for i in asked_items(model, extra) if OBSERVABLES[i.name].asked)
        self.columns = tuple(dict.fromkeys(c for i in self.items for c in item_columns(i)))
        self.out = Path(out) if out is not None else None
        self.horizon = float(horizon)
        self.time_unit = time_unit
        self.dims = dims
        self.names = [t.name for t in model.types]
        self._index = {n: k for k, n in enumerate(self.names)}
        kinds = {i.name for i in self.items}
        self.needs_frame = bool(kinds - {"rate"})
        self._msd: dict[str, MSD] = {}
        self._rdf: dict[str, RDF] = {}
        self._density: DensityMap | None = None
        self._rates: dict[str, dict] = {}
        self._files: list = []
        self._clusters = self._compositions = None
        self._last: tuple[float, dict, np.ndarray] | None = None  # t, counts, events at the last sample
        size = tuple(float(x) for x in model.world.size)
        periodic = getattr(model.world, "boundary", "walls") == "periodic"
        box = (*size, float(getattr(model.world, "depth", 0.0)))[:dims] if periodic else None
        for item in self.items:
            if item.name in ("msd", "D") and item.args[0] not in self._msd:
                self._msd[item.args[0]] = MSD(self._index[item.args[0]], dims, box)
            elif item.name == "rdf":
                a, b = item.args[0], item.args[-1]
                reach = model.type(a).shape.radius + model.type(b).shape.radius
                shape = "disc" if getattr(model.world, "boundary", "walls") == "circle" else "box"
                lengths = (*size, float(getattr(model.world, "depth", 0.0)))[:dims]
                inner = tuple(max(x - (0 if periodic else reach), 1e-9) for x in lengths)
                self._rdf[f"g({a},{b})"] = RDF(self._index[a], self._index[b], min(lengths) / 4, RDF_BINS,
                                               shape, inner, periodic, dims)
            elif item.name == "rate":
                rule = next(r for r in model.rules if r.display_name == item.args[0])
                orders = reactant_orders(rule)
                self._rates[item.column] = {"rule": model.rules.index(rule), "orders": orders,
                                            "order": sum(orders.values()), "fired": 0.0, "exposure": 0.0}
        dens = [i for i in self.items if i.name == "density"]
        if dens:
            wanted = [n for n in self.names if any(not i.args or n in i.args for i in dens)]
            self._density = DensityMap([self._index[n] for n in wanted], size[:2], density_cells(model))
            self._density_types = wanted
        if self.out is not None and any(i.name == "clusters" for i in self.items):
            self.out.mkdir(parents=True, exist_ok=True)
            self._clusters = self._table("clusters.csv", ["t", "size", "count"])
            self._compositions = self._table("compositions.csv", ["t", "composition", "count"])

    def _table(self, name: str, header: list[str]):
        f = open(self.out / name, "w", newline="", encoding="utf-8")
        self._files.append(f)
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        f.flush()
        return f, w

    def sample(self, t: float, counts: dict[str, int], events, frame=None) -> dict[str, float]:
        """One sample's columns; writes the per-sample table rows. ``frame`` is needed when ``needs_frame``."""
        row: dict[str, float] = {}
        stamp = f"{round(t, 9):.12g}"
        if self.needs_frame:
            kinds = np.asarray(frame.kinds, dtype=np.int64)
            bonds = np.asarray(frame.bonds, dtype=np.int64).reshape(-1, 2)
            n = len(kinds)
        labels = None
        for item in self.items:
            name = item.name
            if name == "clusters":
                labels = cl.complex_labels(n, bonds) if labels is None else labels
                sizes = cl.sizes(labels)
                big = sizes[sizes >= 2]
                row["clusters"] = int(big.size)
                row["cluster_mean"] = float(big.mean()) if big.size else 0.0
                row["cluster_max"] = int(sizes.max()) if sizes.size else 0
                if self._clusters is not None:
                    f, w = self._clusters
                    w.writerows([stamp, s, c] for s, c in cl.size_histogram(labels).items())
                    f.flush()
                    f, w = self._compositions
                    w.writerows([stamp, k, c] for k, c in cl.compositions(kinds, labels, self.names).items())
                    f.flush()
            elif name == "bonds":
                row[item.column] = cl.bonds_between(kinds, bonds, self._index[item.args[0]],
                                                    self._index[item.args[1]])
            elif name in ("bound", "free"):
                mine = kinds == self._index[item.args[0]]
                held = int(np.count_nonzero(cl.bound_mask(n, bonds)[mine]))
                row[item.column] = held if name == "bound" else int(np.count_nonzero(mine)) - held
        for type_name, m in self._msd.items():
            value = m.add(t, frame.positions, frame.kinds, frame.ids)
            row[f"msd({type_name})"] = value
            row[f"D({type_name})"] = m.diffusion()
        if self._rdf and t >= self.horizon / 2:
            for acc in self._rdf.values():
                acc.add(frame.positions, frame.kinds)
        if self._density is not None:
            self._density.add(t, frame.positions, frame.kinds)
        ev = np.asarray(events, dtype=float)
        for col, r in self._rates.items():
            product = self._product(counts, r["orders"])
            value = math.nan
            if self._last is not None:
                t0, c0, e0 = self._last
                fired = ev[r["rule"]] - e0[r["rule"]]
                exposure = (t - t0) * (self._product(c0, r["orders"]) + product) / 2  # the trapezoid rule
                r["fired"] += fired
                r["exposure"] += exposure
                value = self._constant(fired, exposure, r["order"])
            row[col] = value
        self._last = (t, dict(counts), ev.copy())
        return {c: row.get(c, math.nan) for c in self.columns}

    @staticmethod
    def _product(counts: dict[str, int], orders: dict[str, int]) -> float:
        """The mass-action product of a rule's reactants: ∏ C(n_T, m_T), the sets of bodies it may take."""
        return float(np.prod([math.comb(int(counts.get(k, 0)), m) for k, m in orders.items()])) if orders else 1.0

    def _constant(self, fired: float, exposure: float, order: int) -> float:
        """Firings over the time-integral of the product, scaled to counts per area: area^(m-1) per time."""
        if exposure <= 0:
            return math.nan
        return fired / exposure * arena_measure(self.model, self.dims) ** (order - 1)

    def close(self) -> dict:
        """Write the tables that sum over samples; return what run.json says of each asked observable."""
        for f in self._files:
            f.close()
        self._files = []
        out: dict[str, dict] = {}
        for item in self.items:
            o = OBSERVABLES[item.name]
            entry = {"described": o.described, "units": o.units, "columns": list(item_columns(item)),
                     "files": list(o.files)}
            if item.name in ("msd", "D"):
                d, se, n = self._msd[item.args[0]].diffusion_with_error()
                entry.update(D=_num(d), D_se=_num(se), bodies=n, units="length^2 (msd), length^2 / "
                             f"{self.time_unit} (D)", fit="MSD = 2 d D t + c over the samples of the later half")
            elif item.name == "rate":
                r = self._rates[item.column]
                k = self._constant(r["fired"], r["exposure"], r["order"])
                se = k / math.sqrt(r["fired"]) if r["fired"] > 0 else math.nan  # firings are Poisson
                measure = arena_measure(self.model, self.dims)
                entry.update(k=_num(k), k_se=_num(se), firings=int(r["fired"]), order=r["order"],
                             units=rate_units(r["order"], self.time_unit, self.dims), area=measure,
                             per_set=_num(k / measure ** (r["order"] - 1)) if math.isfinite(k) else None,
                             per_set_units=f"1 / {self.time_unit} per set of reactant bodies")
            elif item.name == "rdf":
                entry.update(window_start=self.horizon / 2, samples=self._rdf[_rdf_key(item)].samples)
            elif item.name == "density" and self._density is not None:
                entry.update(cell=self._density.cell, types=list(self._density_types))
            out[item.column] = entry
        if self.out is not None and self._rdf:
            self._write_rdf()
        if self.out is not None and self._density is not None and self._density.maps:
            d = self._density
            np.savez_compressed(self.out / "density.npz", t=np.array(d.t), maps=np.array(d.maps),
                                types=np.array(self._density_types), x_edges=d.x_edges, y_edges=d.y_edges,
                                time_unit=np.array(self.time_unit))
        return out

    def _write_rdf(self) -> None:
        r = None
        cols = {}
        for key, acc in self._rdf.items():
            r, g = acc.table()
            cols[key] = g
        with open(self.out / "rdf.csv", "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(["r", *cols])
            for j, x in enumerate(r):
                w.writerow([f"{x:.6g}", *(f"{g[j]:.6g}" for g in cols.values())])


def _rdf_key(item: ObserveItem) -> str:
    return f"g({item.args[0]},{item.args[-1]})"


def _num(x: float):
    """A float for JSON: None for NaN or infinity."""
    return float(x) if x is not None and math.isfinite(x) else None
