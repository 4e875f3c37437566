"""Signals that reached lqa before a run's own handlers, kept in case their exception was lost.

Before :class:`lqa.runtime.runner.StopOnSignal` is installed, SIGTERM and SIGHUP end lqa by raising
(``lqa.cli._terminate_like_ctrl_c``). Python drops an exception raised while it runs a finalizer or a
cffi callback (pymunk frees its bodies in one: "Exception ignored from callback for ffi.gc"), so a
signal that lands there would be lost and the run would go on. The handler notes the signal here
first; StopOnSignal reads it when it takes over, and the run stops at its first step.

>>> note(15); taken()
[15]
>>> taken()
[]
"""
from __future__ import annotations

_PENDING: list[int] = []


def note(signum: int) -> None:
    """Keep ``signum`` until a run's handler takes it."""
    _PENDING.append(signum)


def taken() -> list[int]:
    """The signals noted so far, cleared."""
    out = list(_PENDING)
    _PENDING.clear()
    return out
