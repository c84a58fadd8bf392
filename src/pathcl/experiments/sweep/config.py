"""A sweep's configuration (the TOML schema of :mod:`pathcl.experiments.sweep`), validated, and its grid of runs."""

from __future__ import annotations

import inspect
import json
import re
import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from pathcl import __version__
from pathcl.registry import env_names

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
                "label": self.label, "overrides": jsonable(self.overrides), "trainer": jsonable(self.trainer),
                "init_from": self.init_from,
                "init_update": self.init_update}


def jsonable(d: dict[str, Any]) -> dict[str, Any]:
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
        _fail(source, f"unknown trainer preset {preset!r}; allowed: {', '.join(TRAINER_PRESETS)}")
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
    return _parents_first(specs)


def _parents_first(specs: list[RunSpec]) -> list[RunSpec]:
    """The grid's order, except that a run starting from another's checkpoint comes right after its parent when the
    grid lists it before (the driver starts runs in this order, and a dependent run waits for its parent)."""
    ordered: list[RunSpec] = []
    waiting: list[RunSpec] = []
    for spec in specs:
        (waiting if spec.init_from is not None and spec.init_from not in {o.name for o in ordered}
         else ordered).append(spec)
        ready = True
        while ready:
            done = {o.name for o in ordered}
            ready = [w for w in waiting if w.init_from in done]
            ordered += ready
            waiting = [w for w in waiting if w not in ready]
    return ordered + waiting


def resolve_run_fn(path: str) -> Callable[..., Any]:
    """The run function ``"module:function"``; ValueError saying why it cannot be had."""
    from pathcl.entrypoints import resolve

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
    from pathcl.entrypoints import resolve

    fn = getattr(resolve(run_fn.partition(":")[0]), "validate_run", None)
    if fn is None:
        return lambda s: None
    return lambda s: fn(s.env, s.curriculum, s.updates, s.seed, s.preset, dict(s.overrides), s.eval_interval,
                        dict(s.trainer))


