"""Executing one run in a worker, and the backends that run workers: local processes and Ray tasks."""

from __future__ import annotations

import inspect
import math
import multiprocessing as mp
import os
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from pathcl.experiments.sweep.config import RunSpec, resolve_run_fn
from pathcl.experiments.sweep.locks import JAX_CACHE
from pathcl.train.rundir import LOG_NAME as LOG
from pathcl.train.rundir import REQUEST_NAME as REQUEST
from pathcl.train.rundir import RunDir, is_run_dir, read_done, write_json_atomic


# --- executing one run (in a worker process) -------------------------------------------------------------
def _set_parent_death_signal() -> None:
    """Linux: the worker gets SIGTERM if the sweep process dies, so no orphan keeps writing a run directory."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def _use_jax_cache(path: Path) -> None:
    """Point XLA's persistent compilation cache at ``path``: runs of one sweep compile the same programs
    (about half of a short run's time on a CPU). Before JAX is imported (spawned workers) through the
    environment, else (reused Ray workers) through ``jax.config``."""
    settings = {"jax_compilation_cache_dir": str(path), "jax_persistent_cache_min_compile_time_secs": 0,
                "jax_persistent_cache_min_entry_size_bytes": -1}
    if "jax" in sys.modules:
        for k, v in settings.items():
            try:
                sys.modules["jax"].config.update(k, v)
            except (AttributeError, KeyError, ValueError):
                pass
    else:
        for k, v in settings.items():
            os.environ.setdefault(k.upper(), str(v))


class _Adopter:
    """Moves the sweep's log and request into the run directory once the trainer has created it.

    The trainer opens a *new* run only in a missing or empty directory, so until its ``config.json``
    exists the log is ``ROOT/<run>.log`` beside it (the open file descriptor survives the rename).
    """

    def __init__(self, run_dir: Path, log_path: Path, request: dict[str, Any]):
        self.run_dir, self.log_path, self.request = run_dir, log_path, request
        self.done = threading.Event()
        self.mutex = threading.Lock()
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()

    def _watch(self) -> None:
        while not self.done.wait(0.2):
            if is_run_dir(self.run_dir):
                self.adopt()

    def adopt(self) -> Path:
        """Move the log in (when the run directory exists); returns where the log is now."""
        with self.mutex:
            if self.run_dir.is_dir() and not self.done.is_set():
                self.done.set()
                if self.log_path != self.run_dir / LOG:
                    os.replace(self.log_path, self.run_dir / LOG)
                    self.log_path = self.run_dir / LOG
                write_json_atomic(self.run_dir / REQUEST, self.request)
            return self.log_path

    def stop(self) -> Path:
        where = self.adopt()
        self.done.set()
        self.thread.join(timeout=5)
        return where


def execute_run(task: dict[str, Any]) -> dict[str, Any]:
    """Run one grid point: the one function both backends call. Never raises; returns a result dict.

    ``task``: ``spec`` (RunSpec fields), ``root``, ``run_fn``, ``resume``, ``parent_dir`` (dependent runs).
    stdout and stderr (file descriptors 1 and 2, so the run's progress bar and C-level output too) go to
    ``<run_dir>/log.txt`` for the duration and are restored afterwards (Ray reuses worker processes).
    The result's ``log`` is the log's path (``ROOT/<run>.log`` when the run failed before its directory
    was created, e.g. on a bad override).
    """
    spec = RunSpec(**task["spec"])
    root = Path(task["root"])
    run_dir = root / spec.name
    if task.get("die_with_parent"):
        _set_parent_death_signal()
    if task.get("jax_cache"):
        _use_jax_cache(root / JAX_CACHE)
    if task.get("cpus") and "jax" not in sys.modules and hasattr(os, "sched_setaffinity"):
        # Several runs share the machine: each is pinned to its own cores before JAX starts, so XLA sizes its
        # thread pool to them. The maze's PPO update is a sequential LSTM scan that XLA's thread pool barely
        # speeds up, and unpinned multithreaded runs fight over every core (measured on 2 cores: 0.32 s per
        # update for each of two unpinned runs, 0.17-0.19 s for each of two pinned ones).
        try:
            os.sched_setaffinity(0, set(task["cpus"]))
        except OSError:
            pass
    start = time.time()
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    log_path = run_dir / LOG if run_dir.is_dir() else root / f"{spec.name}.log"
    log = open(log_path, "a", buffering=1)
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    adopter = _Adopter(run_dir, log_path, spec.request())
    result: dict[str, Any] = {"name": spec.name, "status": "failed", "error": None}
    try:
        print(f"=== pathcl sweep: {spec.name} {'resumed' if task['resume'] else 'started'} "
              f"{time.strftime('%Y-%m-%d %H:%M:%S')} on {socket.gethostname()} pid {os.getpid()}", flush=True)
        fn = resolve_run_fn(task["run_fn"])
        kwargs = dict(env=spec.env, curriculum=spec.curriculum, updates=spec.updates, seed=spec.seed,
                      out=run_dir, preset=spec.preset, overrides=dict(spec.overrides) or None,
                      resume=task["resume"], eval_interval=spec.eval_interval)
        if spec.trainer:
            kwargs["config_fields"] = dict(spec.trainer)
        for key in ("eval_episodes", "eval_layouts"):
            if getattr(spec, key) is not None:
                kwargs[key] = getattr(spec, key)
        if spec.init_from is not None:
            kwargs["init_from"] = {"run_dir": task["parent_dir"], "update": spec.init_update}
        if "progress" in inspect.signature(fn).parameters:
            kwargs["progress"] = True
        fn(**kwargs)
        adopter.stop()
        wall = time.time() - start
        done = read_done(run_dir)
        if done is None or done.get("updates") != spec.updates:  # train_run writes its own
            write_json_atomic(RunDir(run_dir).done_path, {"updates": spec.updates, "wall_s": round(wall, 3),
                                     "finished": time.strftime("%Y-%m-%dT%H:%M:%S")})
        print(f"=== pathcl sweep: {spec.name} done in {wall:.1f} s", flush=True)
        result.update(status="done")
    except BaseException as err:  # a failed run is reported, never allowed to stop the sweep
        traceback.print_exc()
        msg = f"{type(err).__name__}: {err}".splitlines()[0][:500] if str(err) else type(err).__name__
        print(f"=== pathcl sweep: {spec.name} FAILED: {msg}", flush=True)
        result.update(error=msg)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        result["log"] = str(adopter.stop())
        if task.get("restore_output", True):  # a reused (Ray) worker; a spawned one keeps its log until exit
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            log.close()
        os.close(saved[0])
        os.close(saved[1])
    result["wall_s"] = time.time() - start
    return result


def _local_child(task: dict[str, Any], conn: Any) -> None:
    conn.send(execute_run(task))
    conn.close()


# --- backends ---------------------------------------------------------------------------------------------
class LocalBackend:
    """Spawned processes (not forked: JAX is multithreaded), at most ``workers`` at once."""

    def __init__(self, workers: int):
        self.workers = workers
        self.ctx = mp.get_context("spawn")
        self.procs: dict[str, tuple[Any, Any]] = {}
        self.logs: dict[str, Path] = {}
        self.cpus: dict[str, list[int]] = {}  # the cores each running worker is pinned to

    def submit(self, name: str, task: dict[str, Any]) -> int:
        recv, send = self.ctx.Pipe(duplex=False)
        # the worker keeps its output in the run's log until it exits (threads may still print at exit)
        proc = self.ctx.Process(target=_local_child, args=({**task, "die_with_parent": True,
                                                             "cpus": self._cpus_for(name),
                                                             "restore_output": False}, send),
                                name=f"pathcl-{name}", daemon=False)
        proc.start()
        send.close()
        self.procs[name] = (proc, recv)
        self.logs[name] = Path(task["root"]) / name
        return proc.pid

    def _cpus_for(self, name: str) -> list[int] | None:
        """The cores of a new worker when several share the machine: the machine's cores split into
        ``workers`` disjoint groups, the first group no running worker holds (None for one worker)."""
        if self.workers < 2 or not hasattr(os, "sched_getaffinity"):
            return None
        cores = sorted(os.sched_getaffinity(0))
        if len(cores) < self.workers:
            return None
        per = len(cores) // self.workers
        groups = [cores[i * per:(i + 1) * per] for i in range(self.workers)]
        held = {tuple(c) for c in self.cpus.values()}
        free = next((g for g in groups if tuple(g) not in held), None)
        if free is not None:
            self.cpus[name] = free
        return free

    def poll(self) -> list[dict[str, Any]]:
        out = []
        for name, (proc, recv) in list(self.procs.items()):
            try:
                result = recv.recv() if recv.poll() else None
            except (EOFError, OSError):  # the worker died without sending its result
                result = None
            if result is None and proc.is_alive():
                continue
            proc.join(timeout=30)
            if result is None:
                d = self.logs[name]
                log = d / LOG if (d / LOG).exists() else d.with_name(f"{d.name}.log")
                result = {"name": name, "status": "failed", "wall_s": 0.0, "log": str(log),
                          "error": f"worker process died (exit code {proc.exitcode})"}
            recv.close()
            del self.procs[name]
            self.cpus.pop(name, None)
            out.append(result)
        return out

    def shutdown(self, grace_s: float = 0.0) -> None:
        """Stop the workers; with ``grace_s`` (after Ctrl-C, which they got too) let them checkpoint first."""
        deadline = time.monotonic() + grace_s
        for proc, _ in self.procs.values():
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
        for proc, _ in self.procs.values():
            proc.terminate()
        for proc, recv in self.procs.values():
            proc.join(timeout=10)
            if proc.is_alive():
                proc.kill()
            recv.close()
        self.procs.clear()


def _check_reachable(address: str) -> None:
    """Fail fast (ValueError) when a host:port Ray address does not answer, instead of Ray's long retries."""
    if address in ("auto", "local") or "://" in address and not address.startswith("ray://"):
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"Ray address {address!r} is not host:port (or 'auto', or ray://host:port)")
    try:
        socket.create_connection((host, int(port)), timeout=5).close()
    except OSError as err:
        raise ValueError(f"cannot reach the Ray cluster at {address}: {err.strerror or err}") from None


class RayBackend:
    """Ray tasks running :func:`execute_run`; on ``address`` or on a local instance started here."""

    def __init__(self, workers: int | None, address: str | None, cpus_per_run: float):
        try:
            import ray
        except ImportError:
            raise ValueError("the ray backend needs Ray: pip install 'pathcl[ray]'") from None
        self.ray = ray
        self.started = False
        if address is not None:
            _check_reachable(address)
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"ignore_reinit_error": True, "log_to_driver": False}
            if address is None:
                kwargs["include_dashboard"] = False
                # a local instance: its workers see this process's import path (the run function's module)
                kwargs["num_cpus"] = max(1, math.ceil((workers or os.cpu_count() or 1) * cpus_per_run))
                kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
            try:
                ray.init(address=address, **kwargs)
            except (ConnectionError, RuntimeError, ValueError) as err:
                raise ValueError(f"cannot connect to Ray at {address or 'a new local instance'}: {err}") from None
            self.started = True
        total = ray.cluster_resources().get("CPU", 1.0)
        self.workers = workers or max(1, int(total // cpus_per_run))
        self.remote = ray.remote(num_cpus=cpus_per_run, max_retries=0)(execute_run)
        self.refs: dict[Any, str] = {}
        self.logs: dict[str, str] = {}

    def submit(self, name: str, task: dict[str, Any]) -> None:
        self.refs[self.remote.remote(task)] = name
        self.logs[name] = str(Path(task["root"]) / name / LOG)

    def poll(self) -> list[dict[str, Any]]:
        if not self.refs:
            return []
        ready, _ = self.ray.wait(list(self.refs), num_returns=len(self.refs), timeout=0)
        out = []
        for ref in ready:
            name = self.refs.pop(ref)
            try:
                out.append(self.ray.get(ref))
            except Exception as err:  # the task itself died (worker crash, node lost)
                out.append({"name": name, "status": "failed", "wall_s": 0.0, "log": self.logs.get(name),
                            "error": f"{type(err).__name__}: {str(err).splitlines()[0][:300]}"})
        return out

    def shutdown(self, grace_s: float = 0.0) -> None:
        for ref in self.refs:
            self.ray.cancel(ref, force=True)
        self.refs.clear()
        if self.started:
            self.ray.shutdown()


