"""Files that ship beside the package: models/ and benchmarks/ of the repository.

``pip install .`` installs them inside the package, as ``lqa.models`` and ``lqa.benchmarks``; in a
source checkout (what ``python -m pytest`` imports from) they sit beside ``lqa/``. Both are found
the same way here, so ``lqa bench`` and its models work from either.

>>> shipped("models", "varela.lqa").name
'varela.lqa'
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

CHECKOUT = Path(__file__).resolve().parent.parent  # the folder that holds lqa/


def shipped(folder: str, name: str) -> Path:
    """The path of ``folder/name``: inside the installed package, or beside ``lqa/`` in a checkout."""
    from importlib.resources import files

    try:
        installed = Path(str(files(f"lqa.{folder}") / name))
        if installed.exists():
            return installed
    except (ModuleNotFoundError, TypeError):
        pass
    return CHECKOUT / folder / name


def bench_module() -> ModuleType:
    """``benchmarks/bench.py``, the code of ``lqa bench``, as the module ``lqa.benchmarks.bench``."""
    name = "lqa.benchmarks.bench"
    if name in sys.modules:
        return sys.modules[name]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError:  # a checkout whose lqa/ is not the installed one: load the file itself
        spec = importlib.util.spec_from_file_location(name, shipped("benchmarks", "bench.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module

