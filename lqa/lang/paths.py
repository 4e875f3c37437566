"""Paths given on the command line or in an experiment file, checked before anything uses them.

The operating system refuses a name longer than it allows (255 bytes on Linux)
or a path with a NUL byte, and pathlib then raises from ``exists()`` or
``is_file()`` where a reader expects True or False. :func:`path_problem` says
so in one line first, so the command can refuse the path with its flag.

>>> path_problem("runs/v2") is None
True
>>> path_problem("a" * 300)
'a name in the path is 300 bytes long; names on this system are at most 255 bytes'
>>> path_problem("a\\x00b")
'a path cannot hold a NUL byte'
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from lqa.lang.limits import NAME_MAX, PATH_MAX


def path_problem(path: str) -> str | None:
    """Why ``path`` cannot be a file or folder name on this system, or None."""
    if "\x00" in path:
        return "a path cannot hold a NUL byte"
    try:
        raw = os.fsencode(path)
    except UnicodeError:
        return "the path cannot be written in this system's encoding"
    if len(raw) > PATH_MAX:
        return f"the path is {len(raw)} bytes long; paths on this system are at most {PATH_MAX} bytes"
    for part in raw.split(b"/"):
        if len(part) > NAME_MAX:
            return f"a name in the path is {len(part)} bytes long; names on this system are at most {NAME_MAX} bytes"
    return None


def in_the_way(folder: Path) -> str | None:
    """A file where ``folder`` or one of its parents should be, said in one line; or None."""
    if folder.exists() and not folder.is_dir():
        return "is a file, not a folder"
    for parent in folder.parents:
        if parent.exists():
            return f"{parent} is a file, not a folder" if not parent.is_dir() else None
    return None


def probe_folder(folder: Path) -> str | None:
    """Can a file be written in this existing folder? Tried for real: permissions alone can mislead."""
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".lqa-probe-"):
            pass
    except OSError as err:
        return f"cannot write in {folder}: {err.strerror}"
    return None


def make_folder(folder: Path) -> str | None:
    """Make ``folder`` (and its parents) and try writing in it; why that cannot be done, or None.

    >>> import tempfile, pathlib
    >>> make_folder(pathlib.Path(tempfile.mkdtemp()) / "a" / "b") is None
    True
    """
    problem = in_the_way(folder)
    if problem:
        return problem
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return f"cannot make the folder: {err.strerror}"
    return probe_folder(folder)


def can_make(folder: Path) -> str | None:
    """Why ``folder``, which does not exist yet, could not be made (a file in the way, a parent that cannot
    be written in), or None; nothing is made.

    >>> can_make(Path("/proc/lqa-not-here/sub")).startswith("cannot write in /proc")
    True
    """
    problem = in_the_way(folder)
    if problem:
        return problem
    parent = next((p for p in folder.parents if p.exists()), Path("."))
    return probe_folder(parent)


def into_run_folder(target: str | None, out: str | Path) -> str | None:
    """Where an output file of a run goes: a bare file name (``end.png``) into the run folder ``out``;
    any path with a folder in it (``./end.png``, ``pics/end.png``, ``/tmp/end.png``) where it says.

    >>> into_run_folder("end.png", "runs/sir"), into_run_folder("./end.png", "runs/sir")
    ('runs/sir/end.png', './end.png')
    >>> into_run_folder(None, "runs/sir") is None
    True
    """
    if not target or os.sep in target or (os.altsep and os.altsep in target):
        return target
    return str(Path(out) / target)
