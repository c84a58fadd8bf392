"""Sweeps: a grid of training runs (env x curriculum x seed x override variant), one run directory each.

A sweep config is TOML (read with :mod:`tomllib`) or the same structure as a dict (the presets)::

    [sweep]
    name = "tiny"                  # optional; default: the file's stem
    env = "maze"                   # or a list: ["maze", "bipedal"]
    curricula = ["dr", "path"]     # pathcl.curricula names
    seeds = 2                      # n -> seeds 0..n-1, or an explicit list [0, 3, 7]
    updates = 4                    # PPO updates per run
    preset = "cpu"                 # trainer preset: "paper" | "cpu"     (default "cpu")
    eval_interval = 2              # evaluate every k updates; 0: only at the end (default: the preset's)
    eval_episodes = 32             # evaluation size (default: the suites'): maze robustness episodes per
    eval_layouts = 200             #   layout (100) / walker terrains per class (128); generalization 1000
    run_fn = "pathcl.commands:train_run"   # the run function, "module:function" (default shown)
    cpus_per_run = 1               # CPUs one run asks of Ray (default 1)
    jax_cache = true               # share compiled XLA programs between runs in ROOT/.jax_cache (default true)

    [overrides]                    # curriculum hyperparameters of every run (train_run's ``overrides``)
    eps_p = 25                     # the string "none" stands for None (TOML has no null): eps_es = "none"

    [trainer]                      # trainer settings of every run (train_run's ``config_fields``), e.g.
    log_interval = 2               # TrainConfig fields; one level of tables for sub-configs:
    ppo = { num_workers = 4 }      # PPOConfig fields

    [[variant]]                    # optional; each variant is one point of the override axis
    label = "es0.5"                # part of the run name; "" is the unmodified run
    display = "PATH (eps_es=0.5)"  # optional name in reports
    curricula = ["path"]           # optional: only these curricula get the variant (default: all)
    overrides = { eps_es = 0.5 }   # merged over [overrides]; also trainer = {...} over [trainer]
    updates = 10000                # optional, per variant; also eval_interval
    init_from = { curriculum = "path", label = "", update = 8000 }   # optional: a dependent run

Without ``[[variant]]`` tables the override axis has one point, label "" (variants may share a label when
their curricula are disjoint). Every run's settings are checked before any run starts (the run function's
module's ``validate_run``, e.g. :func:`pathcl.commands.validate_run`).

Files. Run directories are ``ROOT/<env>-<curriculum>[-<label>]-s<seed>`` (``docs/design.md``'s layout, written by
the trainer) plus the sweep's ``run.json`` (the request: label, overrides; reports read the label from it),
``log.txt`` (the run's stdout/stderr and progress bar) and ``done.json`` (finished). Beside them:
``ROOT/<run>.lock`` while a sweep holds the run, ``ROOT/<run>.log`` for a run that failed before its
directory existed, ``ROOT/sweep-<name>.json`` (the grid and the outcomes), ``ROOT/.jax_cache/`` and
``ROOT/.aborted/`` (partial directories of runs killed before their first checkpoint, moved aside).

Idempotent: a run whose ``done.json`` reaches its budget is skipped, one with a checkpoint is resumed
(``resume=True``; a larger budget extends a finished run), a run directory holding another configuration
(or written by an incompatible pathcl) is an error before anything is written. The lock
(:class:`RunLock`, ``O_CREAT | O_EXCL``, stale-lock detection) is held from launch to end, so two sweeps
sharing a root split the work instead of writing into the same directory. A failed run is reported with
its error and log and does not stop the others.

Backends run the same :func:`execute_run` on each run: ``local`` in spawned processes (at most the number
of cores at once), ``ray`` as Ray tasks on an existing cluster (``address``) or on a local Ray instance
started for the sweep. With Ray on several hosts ``ROOT`` must be a shared filesystem path.
"""

from __future__ import annotations

import inspect
import json
import math
import multiprocessing as mp
import os
import re
import socket
import sys
import threading
import time
import tomllib
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

from pathcl import __version__
from pathcl.envs.registry import DEFAULT_ENV, env_names, get_env
from pathcl.experiments.report import CONFIG, last_update, read_config, read_json
from pathcl.train.rundir import write_json_atomic

__all__ = ["SweepConfig", "Variant", "RunSpec", "Outcome", "load_config", "parse_config", "expand",
           "plan", "run_sweep", "execute_run", "DEFAULT_RUN_FN", "TRAINER_PRESETS"]

DEFAULT_RUN_FN = "pathcl.commands:train_run"
TRAINER_PRESETS = ("paper", "cpu")
_LABEL = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
_SCALAR = (bool, int, float, str)
_SWEEP_KEYS = {"name", "env", "curricula", "seeds", "updates", "preset", "eval_interval", "eval_episodes",
               "eval_layouts", "run_fn", "cpus_per_run",
               "jax_cache"}
_VARIANT_KEYS = {"label", "display", "curricula", "overrides", "trainer", "updates", "eval_interval", "init_from"}
_INIT_KEYS = {"curriculum", "label", "update"}
_TOP_KEYS = {"sweep", "overrides", "trainer", "variant"}


# --- the per-run lock and the sweep's files in a run directory ------------------------------------------
REQUEST, DONE, LOG = "run.json", "done.json", "log.txt"  # what a sweep itself writes into a run directory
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
    ckpt = Path(run_dir) / "ckpt"
    return ckpt.is_dir() and any(not p.name.startswith(".") for p in ckpt.iterdir())


# --- configuration --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class InitFrom:
    """A dependent run starts from ``update``'s checkpoint of the same-seed run (curriculum, label)."""

    curriculum: str
    label: str
    update: int


@dataclass(frozen=True)
class Variant:
    label: str = ""
    display: str = ""
    curricula: tuple[str, ...] | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    trainer: dict[str, Any] = field(default_factory=dict)
    updates: int | None = None
    eval_interval: int | None = None
    init_from: InitFrom | None = None


@dataclass(frozen=True)
class SweepConfig:
    name: str
    envs: tuple[str, ...]
    curricula: tuple[str, ...]
    seeds: tuple[int, ...]
    updates: int
    preset: str = "cpu"
    eval_interval: int | None = None
    eval_episodes: int | None = None
    eval_layouts: int | None = None
    run_fn: str = DEFAULT_RUN_FN
    cpus_per_run: float = 1.0
    jax_cache: bool = True
    overrides: dict[str, Any] = field(default_factory=dict)
    trainer: dict[str, Any] = field(default_factory=dict)
    variants: tuple[Variant, ...] = (Variant(),)


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid: the arguments of the run function, plus its name and group label."""

    name: str
    env: str
    curriculum: str
    seed: int
    updates: int
    preset: str
    label: str = ""
    display: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    trainer: dict[str, Any] = field(default_factory=dict)
    eval_interval: int | None = None
    eval_episodes: int | None = None  # evaluation sizes (None: the run function's defaults)
    eval_layouts: int | None = None
    init_from: str | None = None  # the parent run's name
    init_update: int | None = None

    def request(self) -> dict[str, Any]:
        """What ``run.json`` records; ``identity`` fields must match for a resume."""
        return {**asdict(self), "pathcl_version": __version__}

    def identity(self) -> dict[str, Any]:
        return {"env": self.env, "curriculum": self.curriculum, "seed": self.seed, "preset": self.preset,
                "label": self.label, "overrides": _jsonable(self.overrides), "trainer": _jsonable(self.trainer),
                "init_from": self.init_from,
                "init_update": self.init_update}


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(d, sort_keys=True))


def _fail(source: str, msg: str) -> None:
    raise ValueError(f"sweep config {source}: {msg}")


def _check_keys(source: str, where: str, data: Any, allowed: set[str], required: set[str] = frozenset()) -> None:
    if not isinstance(data, dict):
        _fail(source, f"{where} must be a table, got {type(data).__name__}")
    unknown = sorted(set(data) - allowed)
    if unknown:
        _fail(source, f"unknown key(s) {', '.join(unknown)} in {where}; allowed: {', '.join(sorted(allowed))}")
    missing = sorted(required - set(data))
    if missing:
        _fail(source, f"missing key(s) {', '.join(missing)} in {where}")


def _int(source: str, where: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        _fail(source, f"{where} must be an integer >= {low}, got {value!r}")
    return value


def _names(source: str, where: str, value: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) for v in items):
        _fail(source, f"{where} must be a non-empty list of names, got {value!r}")
    bad = [v for v in items if v not in allowed]
    if bad:
        _fail(source, f"unknown {where} {', '.join(map(repr, bad))}; allowed: {', '.join(allowed)}")
    if len(set(items)) != len(items):
        _fail(source, f"{where} lists a name twice: {items!r}")
    return tuple(items)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``, merging one level of tables (``ppo = {...}``)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = {**out[k], **v} if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _overrides(source: str, where: str, value: Any, nested: bool = False) -> dict[str, Any]:
    if not isinstance(value, dict):
        _fail(source, f"{where} must be a table of key = value, got {value!r}")
    out: dict[str, Any] = {}
    for key, v in value.items():
        if isinstance(v, dict) and not nested:  # one level: trainer sub-configs, e.g. ppo = {num_workers = 4}
            out[key] = _overrides(source, f"{where}.{key}", v, nested=True)
        elif isinstance(v, dict) or not isinstance(v, _SCALAR + (list,)):
            _fail(source, f"{where}.{key} must be a number, string, boolean, list or table, got {v!r}")
        else:
            out[key] = None if isinstance(v, str) and v.lower() == "none" else v
    return out


def _curriculum_names() -> tuple[str, ...]:
    from pathcl.curricula import CURRICULA

    return tuple(CURRICULA)


def parse_config(data: dict[str, Any], source: str = "<dict>", name: str | None = None) -> SweepConfig:
    """Validate a parsed sweep config (module docstring) and return it; ValueError names the bad key."""
    _check_keys(source, "the top level", data, _TOP_KEYS, {"sweep"})
    sw = data["sweep"]
    _check_keys(source, "[sweep]", sw, _SWEEP_KEYS, {"env", "curricula", "seeds", "updates"})
    curricula = _names(source, "curricula", sw["curricula"], _curriculum_names())
    seeds = sw["seeds"]
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = list(range(_int(source, "seeds", seeds, 1)))
    if not isinstance(seeds, list) or not seeds:
        _fail(source, f"seeds must be a count or a non-empty list of integers, got {sw['seeds']!r}")
    seeds = [_int(source, "seeds[]", s, 0) for s in seeds]
    if len(set(seeds)) != len(seeds):
        _fail(source, f"seeds lists a seed twice: {seeds!r}")
    preset = sw.get("preset", "cpu")
    if preset not in TRAINER_PRESETS:
        _fail(source, f"unknown preset {preset!r}; allowed: {', '.join(TRAINER_PRESETS)}")
    eval_interval = sw.get("eval_interval")
    if eval_interval is not None:
        _int(source, "eval_interval", eval_interval, 0)
    sizes = {k: _int(source, k, sw[k], 1) for k in ("eval_episodes", "eval_layouts") if k in sw}
    run_fn = sw.get("run_fn", DEFAULT_RUN_FN)
    if not isinstance(run_fn, str) or not re.fullmatch(r"[\w.]+:\w+", run_fn):
        _fail(source, f"run_fn must be 'module:function', got {run_fn!r}")
    cpus = sw.get("cpus_per_run", 1)
    if isinstance(cpus, bool) or not isinstance(cpus, int | float) or not cpus > 0:
        _fail(source, f"cpus_per_run must be a number > 0, got {cpus!r}")
    jax_cache = sw.get("jax_cache", True)
    if not isinstance(jax_cache, bool):
        _fail(source, f"jax_cache must be true or false, got {jax_cache!r}")
    sweep_name = sw.get("name", name or "sweep")
    if not isinstance(sweep_name, str) or not _LABEL.match(sweep_name):
        _fail(source, f"name must be a word of letters, digits and _.+=-, got {sweep_name!r}")
    cfg = SweepConfig(
        name=sweep_name, envs=_names(source, "env", sw["env"], env_names()), curricula=curricula, seeds=tuple(seeds),
        updates=_int(source, "updates", sw["updates"], 1), preset=preset, eval_interval=eval_interval,
        **sizes, run_fn=run_fn, cpus_per_run=float(cpus), jax_cache=jax_cache,
        overrides=_overrides(source, "[overrides]", data.get("overrides", {})),
        trainer=_overrides(source, "[trainer]", data.get("trainer", {})),
        variants=_variants(source, data.get("variant"), curricula))
    return cfg


def _variants(source: str, data: Any, curricula: tuple[str, ...]) -> tuple[Variant, ...]:
    if data is None:
        return (Variant(),)
    if not isinstance(data, list) or not data:
        _fail(source, "[[variant]] must be a non-empty array of tables")
    out = []
    for i, v in enumerate(data):
        where = f"[[variant]] #{i + 1}"
        _check_keys(source, where, v, _VARIANT_KEYS, {"label"})
        label = v["label"]
        if not isinstance(label, str) or (label and not _LABEL.match(label)):
            _fail(source, f"{where}: label must be '' or a word of letters, digits and _.+=-, got {label!r}")
        curs = _names(source, f"{where} curricula", v["curricula"], curricula) if "curricula" in v else None
        init = None
        if "init_from" in v:
            _check_keys(source, f"{where} init_from", v["init_from"], _INIT_KEYS, {"curriculum", "update"})
            ini = v["init_from"]
            init = InitFrom(_names(source, f"{where} init_from.curriculum", ini["curriculum"], curricula)[0],
                            str(ini.get("label", "")), _int(source, f"{where} init_from.update", ini["update"], 1))
        display = v.get("display", "")
        if not isinstance(display, str):
            _fail(source, f"{where}: display must be a string, got {display!r}")
        out.append(Variant(
            label=label, display=display, curricula=curs,
            overrides=_overrides(source, f"{where} overrides", v.get("overrides", {})),
            trainer=_overrides(source, f"{where} trainer", v.get("trainer", {})),
            updates=_int(source, f"{where} updates", v["updates"], 1) if "updates" in v else None,
            eval_interval=_int(source, f"{where} eval_interval", v["eval_interval"], 0)
            if "eval_interval" in v else None,
            init_from=init))
    return tuple(out)


def load_config(path: str | Path) -> SweepConfig:
    """Read and validate a sweep TOML file (FileNotFoundError / ValueError naming the file)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep config {path} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"sweep config {path}: not valid TOML ({err})") from None
    return parse_config(data, str(path), name=path.stem)


# --- the grid ---------------------------------------------------------------------------------------------
def run_name(env: str, curriculum: str, label: str, seed: int) -> str:
    return f"{env}-{curriculum}{'-' + label if label else ''}-s{seed}"


def expand(cfg: SweepConfig) -> list[RunSpec]:
    """Every run of the grid, parents before the runs that start from their checkpoints."""
    specs = []
    for env in cfg.envs:
        for var in cfg.variants:
            for cur in var.curricula or cfg.curricula:
                for seed in cfg.seeds:
                    parent = None
                    if var.init_from is not None:
                        parent = run_name(env, var.init_from.curriculum, var.init_from.label, seed)
                    specs.append(RunSpec(
                        name=run_name(env, cur, var.label, seed), env=env, curriculum=cur, seed=seed,
                        updates=var.updates or cfg.updates, preset=cfg.preset, label=var.label,
                        display=var.display, overrides={**cfg.overrides, **var.overrides},
                        trainer=_merge(cfg.trainer, var.trainer),
                        eval_interval=var.eval_interval if var.eval_interval is not None else cfg.eval_interval,
                        eval_episodes=cfg.eval_episodes, eval_layouts=cfg.eval_layouts,
                        init_from=parent, init_update=var.init_from.update if var.init_from else None))
    names = {s.name for s in specs}
    if len(names) != len(specs):
        dup = sorted({s.name for s in specs if sum(t.name == s.name for t in specs) > 1})
        raise ValueError(f"sweep {cfg.name}: variants with the same label give run(s) {', '.join(dup)} twice; "
                         f"give the variants different labels or disjoint curricula")
    for s in specs:
        if s.init_from is not None and s.init_from not in names:
            raise ValueError(f"run {s.name} starts from {s.init_from}, which is not in the sweep")
    return sorted(specs, key=lambda s: s.init_from is not None)


def resolve_run_fn(path: str) -> Callable[..., Any]:
    """The run function ``"module:function"``; ValueError saying why it cannot be had."""
    from pathcl.envs.registry import resolve

    try:
        return resolve(path, attribute=True)
    except (ImportError, AttributeError, ValueError) as err:
        raise ValueError(f"run function {path!r} cannot be imported: {err}") from None


def check_run_fn(cfg: SweepConfig, specs: list[RunSpec]) -> None:
    """The run function exists and takes every argument the grid passes (init_from only where used)."""
    fn = resolve_run_fn(cfg.run_fn)
    params = inspect.signature(fn).parameters
    needed = {"env", "curriculum", "updates", "seed", "out", "preset", "overrides", "resume", "eval_interval"}
    if any(s.init_from for s in specs):
        needed.add("init_from")
    needed |= {k for k in ("eval_episodes", "eval_layouts") if any(getattr(s, k) is not None for s in specs)}
    missing = sorted(needed - set(params))
    if missing and not any(p.kind is p.VAR_KEYWORD for p in params.values()):
        raise ValueError(f"run function {cfg.run_fn} lacks parameter(s) {', '.join(missing)}"
                         + ("; dependent runs (init_from) need a run function that supports init_from"
                            if "init_from" in missing else ""))
    if any(s.trainer for s in specs) and "config_fields" not in params:
        raise ValueError(f"[trainer] settings need a run function with a config_fields parameter; "
                         f"{cfg.run_fn} has none")
    validate = _validator(cfg.run_fn)
    for s in specs:
        try:
            validate(s)
        except (ValueError, TypeError) as err:
            raise ValueError(f"sweep {cfg.name}, run {s.name}: {err}") from None


def _validator(run_fn: str) -> Callable[[RunSpec], Any]:
    """A check of one run's settings before anything runs: the run function module's
    ``validate_run(env, curriculum, updates, seed, preset, overrides, eval_interval, config_fields)``
    (:func:`pathcl.commands.validate_run` builds the run's resolved configuration); a module without one
    is not checked."""
    from pathcl.envs.registry import resolve

    fn = getattr(resolve(run_fn.partition(":")[0]), "validate_run", None)
    if fn is None:
        return lambda s: None
    return lambda s: fn(s.env, s.curriculum, s.updates, s.seed, s.preset, dict(s.overrides), s.eval_interval,
                        dict(s.trainer))


# --- state of each run directory --------------------------------------------------------------------------
@dataclass
class Planned:
    spec: RunSpec
    state: str  # "done", "resume", "new", "restart" (a partial directory without checkpoint)
    at: int = 0  # last logged update (resume)


def _inspect(root: Path, spec: RunSpec) -> Planned:
    d = root / spec.name
    if not d.exists():
        return Planned(spec, "new")
    if not d.is_dir():
        raise ValueError(f"{d} exists and is not a directory")
    if not any(d.iterdir()):
        return Planned(spec, "new")
    request = d / REQUEST
    if request.is_file():
        old = read_json(request)
        mine = spec.identity()
        theirs = {k: old.get(k) for k in mine}
        if theirs != mine:
            diff = ", ".join(f"{k}: {theirs[k]!r} there, {mine[k]!r} here" for k in mine if theirs[k] != mine[k])
            raise ValueError(f"run directory {d} holds another configuration ({diff}); "
                             f"use another --out or remove it")
    if (d / CONFIG).is_file():
        config = read_config(d)  # refuses incompatible versions
        for key in ("env", "curriculum", "seed", "preset"):
            if key in config and config[key] != getattr(spec, key):
                raise ValueError(f"run directory {d} holds {key}={config[key]!r}, this sweep asks for "
                                 f"{getattr(spec, key)!r}; use another --out or remove it")
    done = d / DONE
    if done.is_file() and int(read_json(done).get("updates", 0)) >= spec.updates:
        return Planned(spec, "done", spec.updates)
    if has_checkpoint(d):
        return Planned(spec, "resume", last_update(d))
    return Planned(spec, "restart")  # started, but no checkpoint yet: nothing to resume from


def plan(cfg: SweepConfig, root: str | Path | None) -> list[Planned]:
    """The state of every run of ``cfg`` under ``root``; any conflict is a ValueError before anything runs.
    ``root`` None: no sweep root yet, every run is new."""
    specs = expand(cfg)
    if root is None:
        return [Planned(s, "new") for s in specs]
    return [_inspect(Path(root), s) for s in specs]


#: Seconds to start a run (imports, compilation) and per evaluation, for ``pathcl sweep --dry-run``'s estimate
#: (measured on a shared 2-core CPU with one run per core: :mod:`pathcl.experiments.presets`).
START_S, EVAL_S = 45.0, 5.0


def seconds_per_update(env: str, preset: str) -> float | None:
    """Measured wall-clock seconds per PPO update of one run of ``env``'s trainer preset: the trainer module's
    ``SECONDS_PER_UPDATE`` (preset -> seconds; see its ``PRESETS`` notes), None where it has no figure."""
    figures = getattr(get_env(env).trainer_module(), "SECONDS_PER_UPDATE", None) or {}
    value = figures.get(preset)
    return None if value is None else float(value)


def _workers_ratio(spec: RunSpec) -> float:
    """A run's workers over its trainer preset's (a PPO update's cost grows with the workers it rolls out)."""
    workers = (spec.trainer.get("ppo") or {}).get("num_workers")
    presets = getattr(get_env(spec.env).trainer_module(), "PRESETS", {})
    base = presets.get(spec.preset)
    if not workers or base is None:
        return 1.0
    return float(workers) / float(base.ppo.num_workers)


def estimate_wall_s(planned: list[Planned], parallel: int) -> tuple[float | None, list[str]]:
    """``(seconds, unknown)``: the estimated wall time of the unfinished runs in ``planned`` with ``parallel``
    runs at once (:func:`seconds_per_update`; None when no run has a figure), and the ``env/preset`` pairs
    without a figure (left out of the estimate)."""
    total, unknown, known = 0.0, [], False
    for p in planned:
        if p.state == "done":
            continue
        per = seconds_per_update(p.spec.env, p.spec.preset)
        if per is None:
            unknown.append(f"{p.spec.env}/{p.spec.preset}")
            continue
        known = True
        evals = (p.spec.updates // p.spec.eval_interval if p.spec.eval_interval else 0) + 1
        eval_s = getattr(get_env(p.spec.env).trainer_module(), "SECONDS_PER_EVALUATION", EVAL_S)
        total += START_S + (p.spec.updates - p.at) * per * _workers_ratio(p.spec) + evals * eval_s
    return (total / max(parallel, 1) if known else None), sorted(set(unknown))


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
            if (self.run_dir / CONFIG).is_file():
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
        done = run_dir / DONE
        if not done.is_file() or read_json(done).get("updates") != spec.updates:  # train_run writes its own
            write_json_atomic(done, {"updates": spec.updates, "wall_s": round(wall, 3),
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


# --- the driver -------------------------------------------------------------------------------------------
@dataclass
class Outcome:
    name: str
    status: str  # "done" (ran now), "skipped" (already finished), "failed", "locked", "blocked"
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


def _fmt_eta(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "?"
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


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
            print(f"estimated wall time: {_fmt_eta(seconds)} with {parallel} runs at once (an estimate from the "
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
        "name": cfg.name, "pathcl_version": __version__, "config": _jsonable(asdict(cfg)),
        "runs": [p.spec.name for p in planned]})
    locks: dict[str, RunLock] = {}
    started: dict[str, float] = {}
    total_updates = sum(p.spec.updates - p.at for p in pending)
    t0, beat = time.monotonic(), time.monotonic()
    by_name = {p.spec.name: p for p in planned}
    try:
        while pending or locks:
            # launch what fits; dependent runs wait for their parent
            for p in list(pending):
                if len(be_running(be)) >= be.workers:
                    break
                parent = p.spec.init_from
                if parent is not None and parent not in outcomes:
                    continue
                pending.remove(p)
                if parent is not None and outcomes[parent].status not in ("done", "skipped"):
                    outcomes[p.spec.name] = Outcome(p.spec.name, "blocked", f"parent run {parent} did not finish")
                    continue
                _launch(root, cfg, p, be, locks, outcomes, started, view, by_name)
            for result in be.poll():
                name = result["name"]
                locks.pop(name).release()
                outcomes[name] = Outcome(name, result["status"], result.get("error"),
                                         float(result.get("wall_s", 0.0)), result.get("log"))
                if result["status"] != "done":
                    view.message(f"sweep: {name} failed: {result.get('error')} (log: {result.get('log')})")
            if time.monotonic() - beat > 30:
                for lock in locks.values():
                    lock.heartbeat()
                beat = time.monotonic()
            view.show(_status_line(planned, outcomes, locks, root, total_updates, t0))
            if pending or locks:
                time.sleep(poll_s)
    except KeyboardInterrupt:
        view.message("sweep: interrupted; the runs write their checkpoints (a later sweep resumes them)")
        be.shutdown(grace_s=30.0)
        raise
    except BaseException:
        be.shutdown()
        raise
    finally:
        for lock in locks.values():
            lock.release()
    if be is not None:
        be.shutdown()
    view.show(_status_line(planned, outcomes, {}, root, total_updates, t0), force=True)
    view.close()
    result = [outcomes[p.spec.name] for p in planned]
    write_json_atomic(root / f"sweep-{cfg.name}.json", {
        "name": cfg.name, "pathcl_version": __version__, "config": _jsonable(asdict(cfg)),
        "runs": [p.spec.name for p in planned], "outcomes": [asdict(o) for o in result]})
    return result


def be_running(be: Any) -> dict:
    return be.procs if isinstance(be, LocalBackend) else be.refs


def _launch(root: Path, cfg: SweepConfig, p: Planned, be: Any, locks: dict[str, RunLock],
            outcomes: dict[str, Outcome], started: dict[str, float], view: LiveView,
            by_name: dict[str, Planned]) -> None:
    name, d = p.spec.name, root / p.spec.name
    lock = RunLock(root / f"{name}.lock", owner=f"sweep {cfg.name}")
    if not lock.acquire():
        outcomes[name] = Outcome(name, "locked", lock.describe())
        view.message(f"sweep: {name} skipped: {lock.describe()}")
        return
    try:
        fresh = _inspect(root, p.spec)  # another sweep may have finished it meanwhile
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


def _status_line(planned: list[Planned], outcomes: dict[str, Outcome], running: dict, root: Path,
                 total_updates: int, t0: float) -> str:
    counts = {k: sum(o.status == k for o in outcomes.values()) for k in ("done", "skipped", "failed", "locked",
                                                                           "blocked")}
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
    bad = "".join(f", {counts[k]} {k}" for k in ("failed", "locked", "blocked") if counts[k])
    queued = len(planned) - len(outcomes) - len(running)
    return (f"sweep: {finished}/{len(planned)} finished ({counts['skipped']} skipped), {len(running)} running, "
            f"{queued} queued{bad} | ETA {_fmt_eta(eta)}")


# --- command line (wired into pathcl.cli by the lead) -------------------------------------------------------
def add_backend_arguments(parser: Any) -> None:
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: processes on this machine (at most one per core); ray: Ray tasks")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (host:port, ray://host:port or auto); default: start a local Ray")
    parser.add_argument("--workers", type=int, default=None,
                        help="runs at once (default: the number of cores, or the Ray cluster's CPUs)")


def add_sweep_arguments(parser: Any) -> None:
    """``pathcl sweep [CONFIG.toml | --preset NAME --scale paper|cpu] --out ROOT ...``"""
    parser.add_argument("config", nargs="?", help="sweep config (TOML); or use --preset")
    parser.add_argument("--preset", default=None,
                        help="a built-in sweep: main, components, early-stop, perturbation, short-horizon")
    parser.add_argument("--scale", choices=("paper", "cpu"), default="cpu",
                        help="with --preset: paper budgets (20k updates, 5 seeds) or the 2-core cpu scale")
    parser.add_argument("--env", default=DEFAULT_ENV,
                        help=f"with --preset: a registered environment, {', '.join(env_names())} "
                             f"(default: {DEFAULT_ENV})")
    parser.add_argument("--seeds", type=int, default=None,
                        help="with --preset: seeds 0..N-1 instead of the preset's 5 (e.g. 3 for a shorter study)")
    parser.add_argument("--out", default=None, help="sweep root: one run directory per run (required unless --dry-run)")
    add_backend_arguments(parser)
    parser.add_argument("--dry-run", action="store_true",
                        help="list the runs, their state (all new without --out) and an estimated wall time; write "
                             "nothing")


def config_from_args(args: Any) -> SweepConfig:
    if (args.config is None) == (args.preset is None):
        raise ValueError("give either a sweep config file or --preset NAME")
    if args.config is not None:
        return load_config(args.config)
    from pathcl.experiments.presets import NOTES, sweep_preset

    data = sweep_preset(args.preset, args.scale, args.env)
    if getattr(args, "seeds", None) is not None:
        if args.seeds < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {args.seeds}")
        data["sweep"]["seeds"] = args.seeds
    cfg = parse_config(data, source=f"preset {args.preset}")
    for note in NOTES:
        print(f"pathcl sweep: note: {note}", file=sys.stderr)
    return cfg


def summarize(outcomes: list[Outcome], root: Path, stream: TextIO | None = None) -> int:
    """Print (to ``stream``, default stderr) one line per unfinished run; 0 when every run finished, else 1."""
    stream = stream or sys.stderr
    counts = {k: sum(o.status == k for o in outcomes) for k in ("done", "skipped", "failed", "locked", "blocked")}
    print(f"sweep {root}: {counts['done']} ran, {counts['skipped']} already finished, {counts['failed']} failed, "
          f"{counts['locked']} locked by another sweep, {counts['blocked']} blocked", file=stream)
    for o in outcomes:
        if o.status in ("failed", "locked", "blocked"):
            log = f" (log: {o.log})" if o.log else ""
            print(f"  {o.name}: {o.status}: {o.error}{log}", file=stream)
    return 0 if all(o.status in ("done", "skipped", "pending") for o in outcomes) else 1


def sweep_main(args: Any) -> int:
    cfg = config_from_args(args)
    outcomes = run_sweep(cfg, args.out, backend=args.backend, workers=args.workers, address=args.address,
                         dry_run=args.dry_run)
    return 0 if args.dry_run else summarize(outcomes, Path(args.out))
