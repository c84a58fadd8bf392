"""SIGINT and SIGTERM as one clean way out: checkpoint at a batch boundary, exit with ``128 + signum``.

SLURM, Ray and ``timeout`` stop jobs with SIGTERM, whose default action kills the process on the spot and
leaves whatever was half written; Ctrl-C sends SIGINT. Both take the same path here.

Python runs a signal handler between bytecodes of the main thread, which may be inside a garbage-collection
callback (JAX registers one): an exception raised there is printed as "Exception ignored" and lost, and the
command would run on to the end. So every handler first *records* the signal (:func:`pending`), and the
places that matter (a trainer's batch boundary, the end of a command) read the record as well as catching
the exception. Stdlib only; main thread only (elsewhere both context managers are no-ops).
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any

__all__ = ["DeferredInterrupt", "SigtermAsInterrupt", "pending", "raise_pending"]

_pending: list[int] = []


def pending() -> int | None:
    """The number of the first signal received and not yet acted on, or ``None``."""
    return _pending[0] if _pending else None


def raise_pending() -> None:
    """Raise the ``KeyboardInterrupt`` of a recorded signal whose exception was swallowed; else nothing.

    Trainers call it just before their loop starts, so a signal received during start-up ends the run
    there, before anything is checkpointed, whether or not its exception survived.
    """
    if _pending:
        signum = _pending.pop()
        raise _interrupt(signum)


def _record(signum: int) -> None:
    if not _pending:
        _pending.append(int(signum))


def _interrupt(signum: int) -> KeyboardInterrupt:
    err = KeyboardInterrupt()
    err.signum = signum
    return err


class SigtermAsInterrupt:
    """SIGINT and SIGTERM raise ``KeyboardInterrupt`` (with ``signum``) for the duration of a command.

    The trainers defer both signals to a batch boundary (:class:`DeferredInterrupt`); this covers the rest of
    the command (start-up, JIT compilation, evaluation). Both signals are recorded (:func:`pending`), and a
    ``KeyboardInterrupt`` that Python could not raise (it landed in a GC callback) is not printed as an
    "Exception ignored" traceback: the record stands for it.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __enter__(self):
        self._old: dict[int, Any] = {}
        self._old_hook = None
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._old[signum] = signal.getsignal(signum)
                signal.signal(signum, self._raise)
            self._old_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
        return self

    @staticmethod
    def _raise(signum, frame):
        _record(signum)
        raise _interrupt(signum)

    def _unraisable(self, unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _pending:
            return  # recorded; the command acts on it at the next check
        self._old_hook(unraisable)

    def __exit__(self, *exc):
        for signum, old in self._old.items():
            signal.signal(signum, signal.SIG_DFL if old is None else old)
        self._old = {}
        if self._old_hook is not None:
            sys.unraisablehook = self._old_hook
        _pending.clear()  # the command is over: acted on or not, the record ends with it
        return False


class DeferredInterrupt:
    """Turn Ctrl-C (SIGINT) and SIGTERM into a flag checked between batches.

    The trainer finishes the batch, writes a checkpoint and raises ``KeyboardInterrupt``. A second signal of
    either kind interrupts at once. A signal received before the block (during start-up or compilation) whose
    exception was swallowed counts as already requested. The ``KeyboardInterrupt`` leaving the block carries
    the first signal's number as ``signum`` (the CLI exits with ``128 + signum``: 130 for SIGINT, 143 for
    SIGTERM, as a shell reports).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signum: int | None = pending()
        self.requested = self.signum is not None
        self._old: dict[int, Any] = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():

            def handler(signum, frame):
                _record(signum)
                if self.requested:  # a second signal interrupts at once
                    raise _interrupt(self.signum or signum)
                self.requested = True
                self.signum = signum

            for signum in self.SIGNALS:
                self._old[signum] = signal.getsignal(signum)
                signal.signal(signum, handler)
        return self

    def __exit__(self, exc_type, exc, tb):
        for signum, old in self._old.items():
            # getsignal gives None for a handler installed from C; SIG_DFL is the nearest we can restore
            signal.signal(signum, signal.SIG_DFL if old is None else old)
        self._old = {}
        if isinstance(exc, KeyboardInterrupt):
            _pending.clear()  # acted on: the interrupt leaves the block
            if self.signum is not None and not hasattr(exc, "signum"):
                exc.signum = self.signum
        return False
