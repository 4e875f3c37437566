"""Signals that reached lqa before a run's own handlers, kept in case their exception was lost.

Before :class:`lqa.runtime.runner.StopOnSignal` is installed, SIGTERM and SIGHUP end lqa by raising
(``lqa.cli._terminate_like_ctrl_c``). Python drops an exception raised while it runs a finalizer or a
cffi callback (pymunk frees its bodies in one: "Exception ignored from callback for ffi.gc"), so a
signal that lands there would be lost and the run would go on. The handler notes the signal here
first; StopOnSignal reads it when it takes over, and the run stops at its first step. Ctrl-C is noted
too (Python's own KeyboardInterrupt is lost there the same way).

A command that waits rather than steps (``lqa sweep`` waiting for its workers) asks
:func:`raise_if_noted` between short waits: a signal whose exception was lost then ends it as it
would have.

Python then prints the dropped exception as "Exception ignored ..." with a traceback, which reads as
a crash although the run stops as asked; :func:`quiet_lost_signals` keeps that print for every other
exception and drops it for these, which were noted.

>>> note(15); taken()
[15]
>>> taken()
[]
"""
from __future__ import annotations

import contextlib
import signal
import sys

_PENDING: list[int] = []


def note(signum: int) -> None:
    """Keep ``signum`` until a run's handler takes it."""
    _PENDING.append(signum)


def taken() -> list[int]:
    """The signals noted so far, cleared."""
    out = list(_PENDING)
    _PENDING.clear()
    return out


class Signalled(KeyboardInterrupt):
    """A noted signal raised again, where its own exception was lost: ``signum`` says which."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def raise_if_noted() -> None:
    """Raise :class:`Signalled` for the first signal noted and not yet taken (it stays noted, so the
    command's own handler, which takes them, ends as for that signal).

    >>> note(1)
    >>> try:
    ...     raise_if_noted()
    ... except KeyboardInterrupt as err:
    ...     print(err.signum, taken())
    1 [1]
    >>> raise_if_noted()   # nothing noted: nothing raised
    """
    if _PENDING:
        raise Signalled(_PENDING[0])


def quiet_lost_signals() -> None:
    """Let ``sys.unraisablehook`` say nothing of a KeyboardInterrupt (Ctrl-C, or lqa's SIGTERM and SIGHUP,
    which are KeyboardInterrupts) that Python dropped in a finalizer or callback: it was noted, and the
    run stops on it. Every other unraisable exception goes to the hook as before. Installed once."""
    previous = sys.unraisablehook
    if getattr(previous, "_lqa_quiet", False):
        return

    def hook(unraisable) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _PENDING:
            return
        previous(unraisable)

    hook._lqa_quiet = True  # type: ignore[attr-defined]
    sys.unraisablehook = hook


HELD_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextlib.contextmanager
def signals_held():
    """Hold Ctrl-C, SIGTERM and SIGHUP for the block, then deliver each that came, in order, to the
    handler that was in place (a signal ignored stays ignored; off the main thread nothing is held).

    For imports of extension modules: an exception raised inside one leaves it half initialized, and a
    KeyboardInterrupt that escapes code run by eval() (as namedtuple's is) makes CPython end the
    process by SIGINT at exit whatever caught it.

    >>> import os, signal
    >>> seen = []
    >>> old = signal.signal(signal.SIGTERM, lambda signum, frame: seen.append(signum))
    >>> with signals_held():
    ...     os.kill(os.getpid(), signal.SIGTERM)
    ...     held_until_here = list(seen)
    >>> held_until_here, seen
    ([], [15])
    >>> _ = signal.signal(signal.SIGTERM, old)
    """
    held: list[int] = []
    old: dict[int, object] = {}
    try:
        for s in HELD_SIGNALS:
            if signal.getsignal(s) not in (signal.SIG_IGN, None):
                old[s] = signal.signal(s, lambda signum, frame: held.append(signum))
    except ValueError:  # not the main thread: its signals are not this thread's to hold
        old = {}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for s in held:
            signal.raise_signal(s)
