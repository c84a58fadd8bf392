"""What a sweep shows while it runs: the outcome of each run, the live status line and the summary."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from pathcl.experiments.report import last_update
from pathcl.experiments.sweep.plan import Planned


@dataclass
class Outcome:
    name: str
    status: str  # "done" (ran now), "skipped" (already finished), "failed", "locked", "blocked", "interrupted"
    # (by a signal: its checkpoint resumes it), "not started" (after an interruption)
    error: str | None = None
    wall_s: float = 0.0
    log: str | None = None


class LiveView:
    """One status line (refreshed in place on a terminal, a new line per change otherwise)."""

    def __init__(self, stream: TextIO | None):
        self.stream = stream
        self.tty = bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())
        self.last = ""
        self.last_t = 0.0

    def show(self, text: str, *, force: bool = False) -> None:
        if self.stream is None:
            return
        if self.tty:
            if force or time.monotonic() - self.last_t > 1.0:
                self.stream.write("\r" + text.ljust(len(self.last)))
                self.stream.flush()
                self.last, self.last_t = text, time.monotonic()
        else:
            key = text.split(" | ETA")[0]  # a pipe or a file: one line per change of counts
            if key != self.last.split(" | ETA")[0] or force:
                self.stream.write(text + "\n")
                self.stream.flush()
                self.last = text

    def message(self, text: str) -> None:
        if self.stream is None:
            return
        if self.tty and self.last:
            self.stream.write("\r" + " " * len(self.last) + "\r")
        self.stream.write(text + "\n")
        self.stream.flush()
        if self.tty and self.last:
            self.show(self.last, force=True)

    def close(self) -> None:
        if self.stream is not None and self.tty and self.last:
            self.stream.write("\n")
            self.stream.flush()


#: outcomes of runs that did not finish (each listed by the summary)
_UNFINISHED = ("failed", "locked", "blocked", "interrupted", "not started")


def format_eta(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def status_line(planned: list[Planned], outcomes: dict[str, Outcome], running: dict, root: Path,
                 total_updates: int, t0: float) -> str:
    counts = {k: sum(o.status == k for o in outcomes.values()) for k in ("done", "skipped", *_UNFINISHED)}
    finished = counts["done"] + counts["skipped"]
    done_updates = 0
    for p in planned:
        o = outcomes.get(p.spec.name)
        if o is not None and o.status == "done":
            done_updates += p.spec.updates - p.at
        elif p.spec.name in running:
            done_updates += max(0, last_update(root / p.spec.name) - p.at)
    elapsed = time.monotonic() - t0
    eta = (total_updates - done_updates) * elapsed / done_updates if done_updates > 0 else None
    if done_updates >= total_updates:
        eta = 0.0
    bad = "".join(f", {counts[k]} {k}" for k in _UNFINISHED if counts[k])
    queued = len(planned) - len(outcomes) - len(running)
    return (f"sweep: {finished}/{len(planned)} finished ({counts['skipped']} skipped), {len(running)} running, "
            f"{queued} queued{bad} | ETA {format_eta(eta)}")


def summarize(outcomes: list[Outcome], root: Path, stream: TextIO | None = None) -> int:
    """Print (to ``stream``, default stderr) one line per unfinished run; 0 when every run finished, else 1."""
    stream = stream or sys.stderr
    counts = {k: sum(o.status == k for o in outcomes) for k in ("done", "skipped", *_UNFINISHED)}
    stopped = "".join(f", {counts[k]} {k}" for k in ("interrupted", "not started") if counts[k])
    print(f"sweep {root}: {counts['done']} ran, {counts['skipped']} already finished, {counts['failed']} failed, "
          f"{counts['locked']} locked by another sweep, {counts['blocked']} blocked{stopped}", file=stream)
    for o in outcomes:
        if o.status in _UNFINISHED:
            log = f" (log: {o.log})" if o.log else ""
            print(f"  {o.name}: {o.status}: {o.error}{log}", file=stream)
    return 0 if all(o.status in ("done", "skipped", "pending") for o in outcomes) else 1


