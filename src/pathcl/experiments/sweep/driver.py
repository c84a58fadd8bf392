"""The sweep driver: plan the grid, launch unfinished runs on a backend, follow them, collect outcomes."""

from __future__ import annotations

import os
import signal
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, TextIO

from pathcl import __version__
from pathcl.experiments.sweep.backends import WORKER_STOP_S, LocalBackend, RayBackend
from pathcl.experiments.sweep.config import SweepConfig, check_run_fn, jsonable
from pathcl.experiments.sweep.live import LiveView, Outcome, format_eta, status_line
from pathcl.experiments.sweep.locks import ABORTED, RunLock, has_checkpoint
from pathcl.experiments.sweep.plan import (
    EVAL_S,
    START_S,
    Planned,
    estimate_wall_s,
    inspect_run,
    plan,
    seconds_per_update,
)
from pathcl.train import interrupts
from pathcl.train.rundir import RunDir, checkpoint_update, write_json_atomic


# --- the driver -------------------------------------------------------------------------------------------
def run_sweep(cfg: SweepConfig, root: str | Path | None, *, backend: str = "local", workers: int | None = None,
              address: str | None = None, dry_run: bool = False, stream: TextIO | None | str = "stderr",
              poll_s: float = 0.5) -> list[Outcome]:
    """Run (or, with ``dry_run``, list) every unfinished run of ``cfg`` under ``root``.

    Args:
        backend: ``"local"`` (processes; ``workers`` defaults to, and is capped at, the number of cores) or
            ``"ray"`` (``address`` of a running cluster, or None to start a local instance).
        stream: where the live status line goes (default: stderr; None: silent). A dry run lists the runs on
            stdout.
    Returns one :class:`Outcome` per run, in grid order. Bad input raises ValueError / FileNotFoundError
    before any file is written.
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"unknown backend {backend!r}; allowed: local, ray")
    if address is not None and backend != "ray":
        raise ValueError("--address is only for --backend ray")
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if root is None and not dry_run:
        raise ValueError("--out (the sweep root) is required, except with --dry-run")
    root = None if root is None else Path(root)
    if root is not None and root.exists() and not root.is_dir():
        raise ValueError(f"sweep root {root} exists and is not a directory")
    planned = plan(cfg, root)
    check_run_fn(cfg, [p.spec for p in planned])
    view = LiveView(sys.stderr if stream == "stderr" else stream)  # type: ignore[arg-type]
    if dry_run:
        for p in planned:
            what = {"done": "finished, skip", "resume": f"resume from update {p.at}", "new": "new",
                    "restart": f"restart (no checkpoint; the partial directory goes to {ABORTED}/)"}[p.state]
            print(f"{p.spec.name:<40} {p.spec.updates:>7} updates  {what}")
        print(f"{len(planned)} runs, {sum(p.state != 'done' for p in planned)} to run (dry run: nothing written)")
        cores = os.cpu_count() or 1
        parallel = (workers or cores) if backend == "ray" else min(workers or cores, cores)
        seconds, unknown = estimate_wall_s(planned, parallel)
        if seconds is not None:
            pairs = sorted({(p.spec.env, p.spec.preset) for p in planned if p.state != "done"} - {
                tuple(u.split("/", 1)) for u in unknown})
            figures = ", ".join(f"{e}/{pr} {seconds_per_update(e, pr)} s" for e, pr in pairs)
            print(f"estimated wall time: {format_eta(seconds)} with {parallel} runs at once (an estimate from the "
                  f"seconds per PPO update measured on a shared 2-core CPU, {figures}, plus ~{START_S:.0f} s to "
                  f"start each run and the trainer's seconds per evaluation (default {EVAL_S:.0f} s); other machines "
                  "and sizes differ)")
        if unknown:
            print(f"no seconds-per-update figure for {', '.join(unknown)}: left out of the estimate")
        return [Outcome(p.spec.name, "skipped" if p.state == "done" else "pending") for p in planned]

    outcomes = {p.spec.name: Outcome(p.spec.name, "skipped") for p in planned if p.state == "done"}
    pending = [p for p in planned if p.state != "done"]
    cores = os.cpu_count() or 1
    be: Any = None
    if pending and backend == "local":
        if workers is not None and workers > cores:
            view.message(f"sweep: --workers {workers} capped at the {cores} cores of this machine")
        be = LocalBackend(min(workers or cores, cores))
    elif pending:
        be = RayBackend(workers, address, cfg.cpus_per_run)  # before writing anything: may not connect
    root.mkdir(parents=True, exist_ok=True)
    write_json_atomic(root / f"sweep-{cfg.name}.json", {
        "name": cfg.name, "pathcl_version": __version__, "config": jsonable(asdict(cfg)),
        "runs": [p.spec.name for p in planned]})
    locks: dict[str, RunLock] = {}
    started: dict[str, float] = {}
    total_updates = sum(p.spec.updates - p.at for p in pending)
    t0, beat = time.monotonic(), time.monotonic()
    by_name = {p.spec.name: p for p in planned}
    stopped: str | None = None  # a run interrupted by a signal of its own: no new run starts
    interrupts.keep(f"the checkpoints the runs in {root} wrote (the same sweep command resumes them)")
    try:
        while (pending and stopped is None) or locks:
            interrupts.raise_pending()  # a signal whose exception was swallowed must not let a run start
            # launch what fits; dependent runs wait for their parent
            for p in list(pending) if stopped is None else []:
                if len(be_running(be)) >= be.workers:
                    break
                parent = p.spec.init_from
                if parent is not None and parent not in outcomes:
                    continue
                pending.remove(p)
                if parent is not None and outcomes[parent].status not in ("done", "skipped"):
                    outcomes[p.spec.name] = Outcome(p.spec.name, "blocked", f"parent run {parent} did not finish")
                    continue
                launch(root, cfg, p, be, locks, outcomes, started, view, by_name)
            for result in be.poll():
                name = result["name"]
                record(result, locks, outcomes)
                if result["status"] == "interrupted":
                    stopped = name
                    view.message(f"sweep: {name} interrupted {result['error']}: no new run starts; kept: "
                                 f"{kept_line(root, [name])}")
                elif result["status"] != "done":
                    view.message(f"sweep: {name} failed: {result.get('error')} (log: {result.get('log')})")
            if time.monotonic() - beat > 30:
                for lock in locks.values():
                    lock.heartbeat()
                beat = time.monotonic()
            view.show(status_line(planned, outcomes, locks, root, total_updates, t0))
            if pending or locks:
                time.sleep(poll_s)
    except KeyboardInterrupt as err:  # SIGINT / SIGTERM: no new run starts, the running ones checkpoint and end
        running = sorted(locks)
        signum = int(getattr(err, "signum", signal.SIGINT))
        view.message(f"sweep: interrupted ({signal.Signals(signum).name}): stopping {len(running)} running run(s), "
                     "each writes its checkpoint")
        if be is not None:
            with interrupts.waiting(WORKER_STOP_S + 0.3):
                for result in be.shutdown(signum):
                    record(result, locks, outcomes)
        interrupts.keep(kept_line(root, running) if running else None)  # the CLI's last line says it
        raise
    except BaseException:
        if be is not None:
            be.shutdown(signal.SIGTERM)
        raise
    finally:
        for lock in locks.values():
            lock.release()
    if be is not None:
        be.shutdown()
    interrupts.keep(None)
    for p in pending:
        outcomes[p.spec.name] = Outcome(p.spec.name, "not started", f"{stopped} was interrupted")
    view.show(status_line(planned, outcomes, {}, root, total_updates, t0), force=True)
    view.close()
    result = [outcomes[p.spec.name] for p in planned]
    write_json_atomic(root / f"sweep-{cfg.name}.json", {
        "name": cfg.name, "pathcl_version": __version__, "config": jsonable(asdict(cfg)),
        "runs": [p.spec.name for p in planned], "outcomes": [asdict(o) for o in result]})
    return result


def record(result: dict[str, Any], locks: dict[str, RunLock], outcomes: dict[str, Outcome]) -> None:
    """A finished worker's result: its run's lock released, its outcome kept."""
    name = result["name"]
    locks.pop(name).release()
    outcomes[name] = Outcome(name, result["status"], result.get("error"), float(result.get("wall_s", 0.0)),
                             result.get("log"))


def kept_line(root: Path, names: list[str]) -> str:
    """What the stopped runs ``names`` keep: each one's checkpoint, which the same sweep resumes."""
    parts = []
    for name in names:
        update = checkpoint_update(RunDir(root / name).ckpt_dir)
        parts.append(f"{name} at its checkpoint of update {update}" if update is not None
                     else f"{name} at its checkpoint" if has_checkpoint(root / name)
                     else f"{name} with no checkpoint yet (it starts again)")
    return f"{', '.join(parts)}; the same sweep command (--out {root}) resumes {'it' if len(names) == 1 else 'them'}"


def be_running(be: Any) -> dict:
    return be.procs if isinstance(be, LocalBackend) else be.refs


def launch(root: Path, cfg: SweepConfig, p: Planned, be: Any, locks: dict[str, RunLock],
            outcomes: dict[str, Outcome], started: dict[str, float], view: LiveView,
            by_name: dict[str, Planned]) -> None:
    name, d = p.spec.name, root / p.spec.name
    lock = RunLock(root / f"{name}.lock", owner=f"sweep {cfg.name}")
    if not lock.acquire():
        outcomes[name] = Outcome(name, "locked", lock.describe())
        view.message(f"sweep: {name} skipped: {lock.describe()}")
        return
    try:
        fresh = inspect_run(root, p.spec)  # another sweep may have finished it meanwhile
    except (ValueError, FileNotFoundError) as err:
        lock.release()
        outcomes[name] = Outcome(name, "failed", str(err))
        return
    if fresh.state == "done":
        lock.release()
        outcomes[name] = Outcome(name, "skipped")
        return
    if fresh.state == "restart":
        aside = root / ABORTED / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
        aside.parent.mkdir(exist_ok=True)
        os.replace(d, aside)
        view.message(f"sweep: {name} had no checkpoint; its partial directory is now {aside}")
    task = {"spec": asdict(p.spec), "root": str(root), "run_fn": cfg.run_fn, "resume": fresh.state == "resume",
            "jax_cache": cfg.jax_cache,
            "parent_dir": str(root / p.spec.init_from) if p.spec.init_from else None}
    locks[name] = lock
    started[name] = time.monotonic()
    pid = be.submit(name, task)
    if pid is not None:
        lock.update(worker_pid=pid)


