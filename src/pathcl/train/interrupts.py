"""SIGINT and SIGTERM as one clean way out: checkpoint at a batch boundary, exit with ``128 + signum``.

SLURM, Ray and ``timeout`` stop jobs with SIGTERM, whose default action kills the process on the spot and
leaves whatever was half written; Ctrl-C sends SIGINT. Both take the same path here.

Python runs a signal handler between bytecodes of the main thread, which may be inside a garbage-collection
callback (JAX registers one): an exception raised there is printed as "Exception ignored" and lost, and the
command would run on to the end. So every handler first *records* the signal (:func:`pending`), and the
places that matter (a trainer's batch boundary, the end of a command) read the record as well as catching
the exception. Stdlib only; main thread only (elsewhere both context managers are no-ops).

Python handlers never run while the main thread is inside one long C call (an XLA compilation, a jitted
rollout, a blocking wait on a device result): a signal sent then would wait for it, tens of seconds. So the
command's block (:class:`SigtermAsInterrupt`) also arms a watchdog: the C-level signal handler writes the
signal number to a pipe (:func:`signal.set_wakeup_fd`) whatever the main thread is doing, and a daemon thread
reading it gives the command :data:`GRACE_S` seconds to end on its own (the graceful path: finish the batch,
checkpoint). Past that it waits for a file write under way (:func:`writing`, at most :data:`WRITE_WAIT_S`),
prints one line saying what is kept (:func:`keep`) and ends the process with ``os._exit(128 + signum)``. The
run directory's own files (checkpoints, JSON, ``metrics.jsonl`` lines, evaluation results) go through an atomic
rename or are marked with :func:`writing`, so the hard exit leaves each either as it was or whole; TensorBoard's
event file may lose its last, buffered records (its readers skip a truncated record).

A process whose children act on the signal themselves (a sweep and its workers, each with its own watchdog)
marks its wait for them with :func:`waiting`, and a child whose parent passes the signal on, which it may have had
already (Ctrl-C reaches the whole process group), acts on its first signal only
(``SigtermAsInterrupt(once=True)``): a copy taken as a second signal would cut the checkpoint the first one
asked for.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

__all__ = ["DeferredInterrupt", "SigtermAsInterrupt", "pending", "raise_pending", "writing", "waiting", "keep",
           "GRACE_S", "WRITE_WAIT_S"]

#: seconds a command has after SIGINT/SIGTERM to end by itself before the watchdog ends it
GRACE_S = 5.0
#: seconds the watchdog then waits at most for a file write under way (:func:`writing`): an atomic write cut
#: after that still leaves the old file (and a stray ``.<name>.<random>.tmp`` beside it), so the bound only
#: costs the write's own result. GRACE_S + WRITE_WAIT_S stays under the 10 s in which every command ends after
#: a signal.
WRITE_WAIT_S = 4.0

_pending: list[int] = []
_writes = [0]  # file writes under way (a list: mutated under _lock from any thread)
_lock = threading.Lock()
_kept: list[str] = []  # what a hard exit keeps, as said by keep()
_holds: list[float] = []  # seconds after the signal that waits under way (waiting()) may last
_once = [False]  # act on the first signal only (SigtermAsInterrupt(once=True))
_seen: list[int] = []  # the signals of the command so far (with _once)


@contextlib.contextmanager
def writing() -> Iterator[None]:
    """Mark a file write the watchdog must not cut: it waits for the block to end (at most :data:`WRITE_WAIT_S`
    seconds) before a hard exit. Nests; any thread."""
    with _lock:
        _writes[0] += 1
    try:
        yield
    finally:
        with _lock:
            _writes[0] -= 1


@contextlib.contextmanager
def waiting(until_s: float) -> Iterator[None]:
    """Mark a wait for child processes that end by themselves on the signal (a sweep's workers): the watchdog
    holds its hard exit while the block runs, until ``until_s`` seconds after the signal at most. Any thread."""
    with _lock:
        _holds.append(float(until_s))
    try:
        yield
    finally:
        with _lock:
            _holds.remove(float(until_s))


def keep(what: str | None) -> None:
    """Say what a hard exit keeps from now on, for its message: e.g. ``"the checkpoint of PPO update 40 in
    runs/x/ckpt"``; ``None``: nothing. Reset when the command's block starts and ends."""
    _kept[:] = [] if what is None else [what]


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

    ``grace_s`` (default :data:`GRACE_S`; ``None``: no watchdog): the watchdog of the module docstring ends the
    process that long after the first signal if the block has not ended by then (POSIX). ``once``: only the
    first signal acts, here and in :class:`DeferredInterrupt` (a sweep worker: module docstring). :attr:`kept`:
    what :func:`keep` said last, once the block has ended (``None``: nothing said).
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, grace_s: float | None = GRACE_S, *, once: bool = False):
        self.grace_s = grace_s
        self.once = once
        self.kept: str | None = None

    def __enter__(self):
        self._old: dict[int, Any] = {}
        self._old_hook = None
        self._watchdog: _Watchdog | None = None
        if threading.current_thread() is threading.main_thread():
            for signum in self.SIGNALS:
                self._old[signum] = signal.getsignal(signum)
                signal.signal(signum, self._raise)
            self._old_hook = sys.unraisablehook
            sys.unraisablehook = self._unraisable
            if self.grace_s is not None:
                self._watchdog = _Watchdog.start(self.grace_s)
            _once[0] = self.once
        keep(None)
        return self

    @staticmethod
    def _raise(signum, frame):
        if _repeat(signum):
            return
        _record(signum)
        raise _interrupt(signum)

    def _unraisable(self, unraisable):
        if isinstance(unraisable.exc_value, KeyboardInterrupt) and _pending:
            return  # recorded; the command acts on it at the next check
        self._old_hook(unraisable)

    def __exit__(self, *exc):
        if self._watchdog is not None:
            self._watchdog.stop()
            self._watchdog = None
        for signum, old in self._old.items():
            signal.signal(signum, signal.SIG_DFL if old is None else old)
        self._old = {}
        if self._old_hook is not None:
            sys.unraisablehook = self._old_hook
        _pending.clear()  # the command is over: acted on or not, the record ends with it
        _once[0] = False
        _seen.clear()
        self.kept = _kept[0] if _kept else None
        keep(None)
        return False


def _repeat(signum: int) -> bool:
    """Whether a signal is to be ignored: a later one where only the first acts (``once``)."""
    if not _once[0]:
        return False
    _seen.append(int(signum))
    return len(_seen) > 1


_armed: list[_Watchdog] = []


def _after_fork_in_child() -> None:
    # A forked child inherits the wakeup fd: a SIGTERM it gets (a pool's terminate()) would reach the parent's
    # watchdog and end the parent. The child's copy of the pipe is pointed at /dev/null instead (dup2 works
    # from any thread, set_wakeup_fd only from the main one).
    for dog in _armed:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, dog._w)
        os.close(null)
    _armed.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


class _Watchdog:
    """The daemon thread of the module docstring, reading the signal numbers of the wakeup pipe."""

    def __init__(self, grace_s: float, read_fd: int, write_fd: int):
        self.grace_s = grace_s
        self._r, self._w = read_fd, write_fd
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="pathcl-signal-watchdog", daemon=True)

    @classmethod
    def start(cls, grace_s: float) -> _Watchdog | None:
        """Arm it (main thread); ``None`` off POSIX or when another wakeup fd is set (an event loop reads that
        one, and there is only one)."""
        if os.name != "posix":
            return None
        r, w = os.pipe()
        os.set_blocking(w, False)  # the C handler must never block on a full pipe
        try:
            old = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except ValueError:
            old = None
        if old != -1:
            if old is not None:
                signal.set_wakeup_fd(old)
            os.close(r)
            os.close(w)
            return None
        dog = cls(grace_s, r, w)
        dog._thread.start()
        _armed[:] = [dog]
        return dog

    def stop(self) -> None:
        signal.set_wakeup_fd(-1)  # first, so that no handler writes to the pipe being closed
        _armed.clear()
        self._stop.set()
        os.close(self._w)  # the thread's read sees end of file
        self._thread.join(timeout=1.0)
        if not self._thread.is_alive():
            os.close(self._r)

    def _watch(self) -> None:
        signums: list[int] = []
        while not signums:
            try:
                data = os.read(self._r, 64)
            except OSError:
                return
            if not data or self._stop.is_set():
                return
            signums = [b for b in data if b in (signal.SIGINT, signal.SIGTERM)]
        start = time.monotonic()
        if self._stop.wait(self.grace_s):
            return  # the command ended by itself
        deadline = time.monotonic() + WRITE_WAIT_S
        while (_writes[0] and time.monotonic() < deadline) or (_holds and time.monotonic() < start + max(_holds)):
            if self._stop.wait(0.02):
                return
        if self._stop.is_set():
            return
        signum = signums[0]
        kept = _kept[0] if _kept else "nothing"
        line = (f"pathcl: interrupted ({signal.Signals(signum).name}): not stopped {self.grace_s:g} s later (a long C "
                f"call, such as an XLA compilation, holds off Python's handler); exiting now. Kept: {kept}\n")
        # os.write, not print: the main thread may hold sys.stderr's lock; stdout's buffer is dropped, so no
        # half-printed result reaches a pipe
        with contextlib.suppress(OSError):
            os.write(2, (("\n" if os.isatty(2) else "") + line).encode())
        os._exit(128 + signum)


class DeferredInterrupt:
    """Turn Ctrl-C (SIGINT) and SIGTERM into a flag checked between batches.

    The trainer finishes the batch, writes a checkpoint and raises ``KeyboardInterrupt``. A second signal of
    either kind interrupts at once (it is ignored where only the first acts: ``SigtermAsInterrupt(once=True)``).
    A signal received before the block (during start-up or compilation) whose exception was swallowed counts as
    already requested. The ``KeyboardInterrupt`` leaving the block carries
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
                if _repeat(signum):
                    return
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
