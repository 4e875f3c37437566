"""lqa's benchmarks: run time against error, floors, stress scenes, fuzzers (not tests: they measure).

Installed as ``lqa.benchmarks`` so that ``lqa bench`` (benchmarks/bench.py) and its bare-pymunk
floor work from ``pip install .``; each other file is a script, run as ``python benchmarks/NAME.py``.
"""
