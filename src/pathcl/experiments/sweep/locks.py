"""The sweep's files in a run directory and the per-run lock that lets several sweeps share one root."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path
from typing import Any

from pathcl.train.rundir import DONE_NAME as DONE  # noqa: F401 - re-exported by pathcl.experiments.sweep
from pathcl.train.rundir import RunDir, write_json_atomic

# --- the per-run lock and the sweep's files in a run directory ------------------------------------------
# what a sweep writes into a run directory (its request and the run's log) is named by pathcl.train.rundir
ABORTED = ".aborted"  # ROOT/.aborted/: partial run directories without a checkpoint, moved aside
JAX_CACHE = ".jax_cache"  # ROOT/.jax_cache/: XLA's persistent compilation cache, shared by the runs
STALE_AFTER_S = 600.0  # a lock from another host is stale once its holder stopped touching it this long


def _pid_alive(pid: Any) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError):
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True


class RunLock:
    """``ROOT/<run>.lock``, created with ``O_CREAT | O_EXCL`` so exactly one sweep holds a run directory.

    (Beside the run directory rather than in it: the trainer starts a new run only in a missing or empty
    directory.)

    The file records the holder's host, pid and (once started) the worker's pid. A lock is *stale* when its
    holder is gone: on this host, neither pid is alive; from another host, its modification time (the
    holder touches it every ``heartbeat`` call) is older than ``STALE_AFTER_S`` seconds. A stale lock is
    broken by renaming it away first, so two sweeps breaking the same stale lock cannot both win.
    """

    def __init__(self, path: Path, owner: str = "sweep"):
        self.path = Path(path)
        self.owner = owner
        self.held = False
        self._info: dict[str, Any] = {}

    def holder(self) -> dict[str, Any] | None:
        """The current lock's record, or None when unlocked (or unreadable: being written)."""
        try:
            return json.loads(self.path.read_text())
        except (OSError, json.JSONDecodeError):
            return None

    def is_stale(self, info: dict[str, Any] | None) -> bool:
        if info is None:
            try:  # half-written by a holder that died at once: judge by age
                return time.time() - self.path.stat().st_mtime > STALE_AFTER_S
            except OSError:
                return True
        if info.get("host") == socket.gethostname():
            return not any(_pid_alive(info.get(k)) for k in ("pid", "worker_pid") if info.get(k))
        try:
            return time.time() - self.path.stat().st_mtime > STALE_AFTER_S
        except OSError:
            return True

    def acquire(self) -> bool:
        """Take the lock; False when another live holder has it. Breaks stale locks."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                info = self.holder()
                if not self.is_stale(info):
                    return False
                self._break(info)
                continue
            self._info = {"host": socket.gethostname(), "pid": os.getpid(), "owner": self.owner,
                          "since": time.strftime("%Y-%m-%dT%H:%M:%S")}
            with os.fdopen(fd, "w") as fh:
                json.dump(self._info, fh)
            self.held = True
            return True
        return False

    def _break(self, seen: dict[str, Any] | None) -> None:
        aside = self.path.with_name(f"{self.path.name}.stale-{os.getpid()}-{time.monotonic_ns()}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return  # someone else broke it first
        try:
            moved = json.loads(aside.read_text())
        except (OSError, json.JSONDecodeError):
            moved = None
        if seen is not None and moved != seen:
            # we moved a fresh lock another sweep had just taken: put it back unless a third took the name
            try:
                os.link(aside, self.path)
            except OSError:
                pass
        aside.unlink(missing_ok=True)

    def update(self, **fields: Any) -> None:
        """Record more about the holder (e.g. ``worker_pid``), atomically."""
        if self.held:
            self._info.update(fields)
            write_json_atomic(self.path, self._info)

    def heartbeat(self) -> None:
        if self.held:
            try:
                os.utime(self.path)
            except OSError:
                pass

    def release(self) -> None:
        if self.held:
            info = self.holder()
            if info is None or (info.get("pid") == os.getpid() and info.get("host") == socket.gethostname()):
                self.path.unlink(missing_ok=True)
            self.held = False

    def describe(self) -> str:
        info = self.holder() or {}
        return f"locked by pid {info.get('pid', '?')} on {info.get('host', '?')} since {info.get('since', '?')}"


def has_checkpoint(run_dir: Path) -> bool:
    """Whether the trainer left a checkpoint to resume from (``ckpt/`` holds a file)."""
    ckpt = RunDir(run_dir).ckpt_dir
    return ckpt.is_dir() and any(not p.name.startswith(".") for p in ckpt.iterdir())


