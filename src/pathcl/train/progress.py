"""A training run's progress display: a tqdm bar on a terminal, plain lines elsewhere, and its notices."""

from __future__ import annotations

import time
from typing import Any

__all__ = ["COMPILE_NOTICE", "Progress", "postfix"]

#: What a trainer prints before its first batch, so that the first ETA (compilation included) is not read as the
#: run's.
COMPILE_NOTICE = "compiling the rollout and PPO update (about 15 s on first use; the first ETA includes it) ..."


class Progress:
    """A training loop's progress: a tqdm bar on a terminal; elsewhere (a sweep's ``log.txt``, CI, a pipe) one
    plain line per log interval instead of a redrawn bar. The interface is the part of tqdm the trainers use:
    ``update``, ``set_postfix``, ``write``, ``close``.

    The bar shows one rate, tqdm's PPO updates per second (and its ETA); the postfix (:func:`postfix`) adds the
    env steps so far, the latest mean training return, the curriculum phase and ``paths``, the number of PATH's
    paths terminated so far (``terminated_paths`` of ``metrics.jsonl``; ``None`` for other curricula).

    Args:
        total: PPO updates of the whole run; initial: those already done (a resumed run), 0.
        enabled: show anything but :meth:`write`'s messages, True.
        stream: where it goes, ``sys.stderr`` by default; tty: draw a bar (default: whether ``stream`` is a
            terminal).
    """

    def __init__(self, total: int, initial: int = 0, *, enabled: bool = True, stream: Any = None,
                 tty: bool | None = None):
        import sys

        self.total, self.n = total, initial
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.tty = tty
        self._bar = None
        self._last = (time.perf_counter(), initial)
        self._postfix: dict[str, str] = {}
        if enabled and tty:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, initial=initial, unit="upd", dynamic_ncols=True, file=self.stream)

    def update(self, n: int = 1) -> None:
        self.n += n
        if self._bar is not None:
            self._bar.update(n)

    def set_postfix(self, postfix: dict[str, str], refresh: bool = False) -> None:
        self._postfix = dict(postfix)
        if self._bar is not None:
            self._bar.set_postfix(postfix, refresh=refresh)
        elif self.enabled:
            self._line()

    def _line(self) -> None:
        now, n = time.perf_counter(), self.n
        t0, n0 = self._last
        self._last = (now, n)
        rate = (n - n0) / max(now - t0, 1e-9)
        eta = f", ETA {_duration((self.total - n) / rate)}" if rate > 0 and n < self.total else ""
        extra = "".join(f", {k} {v}" for k, v in self._postfix.items())
        self.write(f"update {n}/{self.total} ({100 * n / max(self.total, 1):.0f}%), {rate:.2f} upd/s{eta}{extra}")

    def write(self, message: str) -> None:
        """Print ``message`` on its own line (above the bar), even when the progress display is off."""
        if self._bar is not None:
            self._bar.write(message, file=self.stream)
        else:
            print(message, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"


def postfix(row: dict[str, Any]) -> dict[str, str]:
    """The bar's postfix of a ``metrics.jsonl`` row: no rate (the bar has its own, one is enough); ``paths``:
    PATH's terminated paths."""
    ret = row["mean_return"]
    steps = row["env_steps"]
    return {
        "steps": f"{steps / 1e6:.2f}M" if steps >= 1e5 else str(steps),
        "return": "-" if ret is None else f"{ret:.3f}",
        "phase": str(row["phase"]),
        "paths": str(row["terminated_paths"]),
    }
