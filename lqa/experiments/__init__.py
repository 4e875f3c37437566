"""Experiments: sweeps over parameters and seeds (``lqa sweep``), their tables and figures.

- :mod:`lqa.experiments.schema`: the experiment file (YAML) and its located errors;
- :mod:`lqa.experiments.sweep`: every point x seed as a run, on local processes or a Dask cluster, resumable;
- :mod:`lqa.experiments.summary`: summary.csv, and per-point statistics across seeds (``lqa stats SWEEP_DIR``);
- :mod:`lqa.experiments.figures`: observables against swept parameters, heat maps (``lqa plot SWEEP_DIR``).

Perturbations during a run (``at T: ...``) live in :mod:`lqa.runtime.events`; experiments add them to every run.
"""
from lqa.experiments.schema import Experiment, ExperimentErrors, parse_experiment, read_experiment  # noqa: F401
from lqa.experiments.sweep import RunSpec, SweepError, SweepOutcome, execute, run_sweep  # noqa: F401
