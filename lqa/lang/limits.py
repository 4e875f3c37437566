"""The ranges every number of a model must lie in, in one place.

A number outside them would crash or hang a run (an infinity, a NaN, a count
that does not fit in memory, a rate whose events never let time advance), so
each is refused where it is read, with a located error. ``docs/language.md``
("Limits") lists the same table; ``tests/test_robustness.py`` checks both.

>>> LIMITS["mass"].problem(1e400)
'must be a finite number, not inf'
>>> LIMITS["mass"].problem(0) is not None, LIMITS["mass"].problem(5) is None
(True, True)
>>> LIMITS["iterations"].describe()
'a whole number from 1 to 1000'
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass


def _pathconf(name: str, default: int) -> int:
    try:
        return int(os.pathconf("/", name))
    except (AttributeError, OSError, ValueError):  # not a POSIX system, or no such limit
        return default


# Read-time bounds, applied by the parser to every number and whole number it reads.
NUMBER_MAX = 1e12  # |x| of any number in a model; larger products of two numbers stay finite
INT_MAX = 2**63 - 1  # any whole number (seeds reach up to here)

MAX_BODIES = 1_000_000  # bodies placed, and bodies alive at once during a run (about 1 KiB each in pymunk)
MAX_RULE_COUNT = 1000  # a count in a rule (2S) and a coefficient in a chain exponent
MAX_LATTICE_CELLS = 20_000_000  # cells placement may lay over a region (160 MiB of positions)
MAX_GRID_CELLS = 4_000_000  # cells of a lattice world (W x H): the engine keeps a neighbour table of 8 bytes a
#                             cell for each offset a rule looks at (a moore rule's 8 tables: 256 MiB here)
MAX_NEIGHBOUR_TABLE = 50_000_000  # a lattice rule's neighbour table, cells x offsets of 'in moore R' (400 MiB)
MAX_EVENTS = 10_000  # 'at T: ...' statements of one model: each is checked, and planned, before a run
MAX_EVENT_FIRINGS = 1_000_000  # firings of all events in one run (planned before it starts, a row of events.csv each)
# Bodies alive at once per unit of arena area: the bodies' total area may reach this multiple of the arena's
# (discs pack to 0.91 of it at most). Beyond, the bodies overlap deeply, pymunk's cost per step grows with
# the overlaps and the run would never end: it stops 'unstable' at the step where it happens.
MAX_CROWDING = 1.5
MAX_STEPS = 10**9  # steps of one run: --time / dt
MAX_TIME = 1e9  # simulated seconds of one run (--time, an experiment's time): 30 years of simulated time

# Paths (lqa/lang/paths.py): what the operating system allows, so a longer name is refused with a message
# before pathlib raises on it.
NAME_MAX = _pathconf("PC_NAME_MAX", 255)  # bytes of one file or folder name (255 on Linux)
PATH_MAX = _pathconf("PC_PATH_MAX", 4096)  # bytes of a whole path (4096 on Linux)

# Experiment files and sweeps (lqa/experiments/). An experiment file is a few hundred bytes; these
# stop a file that would take minutes or all the memory before any run starts.
MAX_YAML_BYTES = 1_000_000  # bytes of an experiment file: room for 100 000 values
MAX_YAML_DEPTH = 20  # nesting of lists and mappings: the schema needs 3 (grid: NAME: [values]); yaml's reader
#                      recurses once per level, so 1000 levels would end in a RecursionError
MAX_YAML_NODES = 100_000  # values in the file once aliases are expanded: a "billion laughs" file expands to 10**9
MAX_SWEEP_POINTS = 10_000  # points of one sweep (grid combinations x zip rows): each is checked before any run
MAX_SWEEP_SEEDS = 10_000  # seeds of one sweep ('seeds: N' makes a list of N)
MAX_SWEEP_RUNS = 100_000  # runs of one sweep (points x seeds): a folder and a summary.csv row each
MAX_THREADS = 64  # --threads of an engine that takes any number (world spheres): numba starts them all
MAX_WORKERS = 64  # local worker processes of a sweep: each is a process of its own, and a forking pool starts
#                   them all at once (--workers 100000 forked until the machine stalled)


@dataclass(frozen=True)
class Range:
    """Allowed values: lo..hi, each end open or closed, whole numbers only if ``whole``."""

    lo: float
    hi: float
    lo_open: bool = False
    whole: bool = False
    unit: str = ""

    def problem(self, value: float) -> str | None:
        """Why ``value`` is out of range, or None if it is fine."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"must be a finite number, not {value:g}"
        if self.whole and value != int(value):
            return f"must be a whole number, not {value:g}"
        too_low = value <= self.lo if self.lo_open else value < self.lo
        if too_low or value > self.hi:
            return f"must be {self.describe()}, not {_show(value)}"
        return None

    def describe(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.lo == self.hi:
            return f"{_show(self.lo)}{unit}"
        if self.whole:
            return f"a whole number from {_show(self.lo)} to {_show(self.hi)}{unit}"
        if self.lo_open:
            return f"above {_show(self.lo)} and at most {_show(self.hi)}{unit}"
        return f"from {_show(self.lo)} to {_show(self.hi)}{unit}"


def _show(x: float) -> str:
    if isinstance(x, int) or (isinstance(x, float) and x.is_integer() and abs(x) < 1e7):
        return str(int(x))
    return f"{x:g}"


# What each number of the language may be. Keys are the items' names (world, type, placement, rule).
LIMITS: dict[str, Range] = {
    "size": Range(1e-3, 1e5, unit="(each side)"),
    "brownian": Range(0, 1e6),
    "diffusion": Range(0, 1e6, unit="(area per second)"),
    "damping": Range(0, 1, lo_open=True),
    "gravity": Range(-1e6, 1e6),
    "dt": Range(1e-5, 1, unit="s"),
    "seed": Range(0, INT_MAX, whole=True),
    "iterations": Range(1, 1000, whole=True),
    "substeps": Range(1, 1024, whole=True),
    "shape": Range(1e-3, 1e4),
    "mass": Range(1e-6, 1e6),
    "valence": Range(0, 1000, whole=True),
    "tether": Range(0, 1e9),
    "sensor": Range(0, 1e4),
    "dims": Range(2, 3, whole=True),
    "repulsion": Range(0, 1e9),
    "friction": Range(0, 1e3),
    "elasticity": Range(0, 1),
    "bond_frequency": Range(0, 1e4, lo_open=True, unit="Hz"),
    "bond_damping": Range(0, 1e3),
    "bond_length": Range(0, 1e5),
    "count": Range(0, MAX_BODIES, whole=True),
    "within": Range(0, 1e5, lo_open=True),
    # A rule's 'within R' (world spheres): the cells of the pair search are at least R wide, so R is bounded
    # like a sensor's reach; a radius near the box's side makes every cell a neighbour of every other.
    "reaction_radius": Range(0, 1e4, lo_open=True),
    "rule_count": Range(1, MAX_RULE_COUNT, whole=True),
    "rate": Range(0, 1e6, lo_open=True, unit="per second"),
    "ring": Range(0, MAX_BODIES, whole=True),
    "angle": Range(0, 180, unit="degrees"),
    "angle_stiffness": Range(0, 1e6, lo_open=True),
    "radius": Range(1, 10, whole=True, unit="cells"),
    "rebond_radius": Range(1, 1, whole=True, unit="cell"),
    "every": Range(1e-5, MAX_TIME, unit="s"),
}
