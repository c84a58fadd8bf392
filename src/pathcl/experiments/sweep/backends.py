"""Executing one run in a worker, and the backends that run workers: local processes and Ray tasks."""

from __future__ import annotations

import inspect
import math
import multiprocessing as mp
import os
import signal
import socket
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any

from pathcl.experiments.sweep.config import RunSpec, resolve_run_fn
from pathcl.experiments.sweep.locks import JAX_CACHE
from pathcl.train import interrupts
from pathcl.train.rundir import LOG_NAME as LOG
from pathcl.train.rundir import REQUEST_NAME as REQUEST
from pathcl.train.rundir import RunDir, is_run_dir, read_done, write_json_atomic

#: seconds a local worker may take to end after the signal the sweep passes on: its watchdog's grace period and
#: wait for a write under way (pathcl.train.interrupts), and a little for the process to exit
WORKER_STOP_S = interrupts.GRACE_S + interrupts.WRITE_WAIT_S + 0.5
#: exit codes of a worker ended by SIGINT / SIGTERM: by its watchdog (128 + signal) or by the signal itself
_SIGNAL_EXITS = {code: s for s in (signal.SIGINT, signal.SIGTERM) for code in (128 + s, -s)}


# --- executing one run (in a worker process) -------------------------------------------------------------
def _set_parent_death_signal() -> None:
    """Linux: the worker gets SIGTERM if the sweep process dies, so no orphan keeps writing a run directory."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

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
        # speeds up, and unpinned multithreaded runs fight over every core, each slower than a pinned one
        # (benchmarks/maze_throughput.py has the figures).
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
    except KeyboardInterrupt as err:  # SIGINT / SIGTERM: the trainer has written its checkpoint
        signum = int(getattr(err, "signum", signal.SIGINT))
        print(f"=== pathcl sweep: {spec.name} interrupted ({_signame(signum)})", flush=True)
        result.update(status="interrupted", error=f"by {_signame(signum)}", signum=signum)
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


def _signame(signum: int) -> str:
    return signal.Signals(signum).name


def _local_child(task: dict[str, Any], conn: Any) -> None:
    # the CLI's handling of SIGINT / SIGTERM, watchdog included: a worker held in an XLA compilation ends within
    # 10 s of the signal, its last checkpoint kept; only the first signal acts, as the sweep passes its own on
    run_dir = Path(task["root"]) / task["spec"]["name"]
    try:
        with interrupts.SigtermAsInterrupt(once=True):
            interrupts.keep(f"the checkpoint in {RunDir(run_dir).ckpt_dir} (a later sweep resumes it)"
                            if task["resume"] else f"no checkpoint of {run_dir} yet")
            result = execute_run(task)
            conn.send(result)
    except KeyboardInterrupt as err:  # outside the run's own handling: no result, the exit code says it
        result = {"status": "interrupted", "signum": int(getattr(err, "signum", signal.SIGINT))}
    conn.close()
    if result["status"] == "interrupted":  # past the interpreter's teardown, as the CLI (pathcl.cli._exit_now)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(128 + result["signum"])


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

    def poll(self, join_s: float = 30.0) -> list[dict[str, Any]]:
        """The results of the workers that ended; one that sent its result and has not exited ``join_s`` later is
        killed."""
        out = []
        for name, (proc, recv) in list(self.procs.items()):
            try:
                result = recv.recv() if recv.poll() else None
            except (EOFError, OSError):  # the worker died without sending its result
                result = None
            if result is None and proc.is_alive():
                continue
            proc.join(timeout=join_s)
            if proc.is_alive():
                proc.kill()
            if result is None:
                d = self.logs[name]
                log = d / LOG if (d / LOG).exists() else d.with_name(f"{d.name}.log")
                result = {"name": name, "status": "failed", "wall_s": 0.0, "log": str(log),
                          "error": f"worker process died (exit code {proc.exitcode})"}
                if proc.exitcode in _SIGNAL_EXITS:  # its watchdog's hard exit, or the signal before the handler
                    signum = _SIGNAL_EXITS[proc.exitcode]
                    result.update(status="interrupted", error=f"by {_signame(signum)}", signum=signum)
            recv.close()
            del self.procs[name]
            self.cpus.pop(name, None)
            out.append(result)
        return out

    def shutdown(self, signum: int | None = None) -> list[dict[str, Any]]:
        """Stop the workers; the results of those that ended. ``signum`` (the sweep got it): each worker gets it
        too and has :data:`WORKER_STOP_S` to write its checkpoint and end; what is left then is killed."""
        if signum is not None:
            for proc, _ in self.procs.values():
                if proc.is_alive():
                    try:
                        os.kill(proc.pid, signum)
                    except OSError:  # ended meanwhile
                        pass
        deadline = time.monotonic() + (WORKER_STOP_S if signum is not None else 0.0)
        results = self.poll(join_s=0.0)
        while self.procs and time.monotonic() < deadline:
            time.sleep(0.05)
            results += self.poll(join_s=max(0.0, deadline - time.monotonic()))
        for proc, recv in self.procs.values():
            proc.kill()
            proc.join(timeout=5)
            recv.close()
        self.procs.clear()
        self.cpus.clear()
        return results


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

    def shutdown(self, signum: int | None = None) -> list[dict[str, Any]]:
        for ref in self.refs:
            self.ray.cancel(ref, force=True)
        self.refs.clear()
        if self.started:
            self.ray.shutdown()
        return []


