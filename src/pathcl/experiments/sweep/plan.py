"""The state of each run directory of a sweep (new, resume, done) and the dry run's estimated wall time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pathcl.experiments.report import read_config
from pathcl.experiments.sweep.config import RunSpec, SweepConfig, expand
from pathcl.experiments.sweep.locks import has_checkpoint
from pathcl.registry import get_env
from pathcl.train.rundir import REQUEST_NAME as REQUEST
from pathcl.train.rundir import is_run_dir, last_update, read_done, read_json


# --- state of each run directory --------------------------------------------------------------------------
@dataclass
class Planned:
    spec: RunSpec
    state: str  # "done", "resume", "new", "restart" (a partial directory without checkpoint)
    at: int = 0  # last logged update (resume)


def inspect_run(root: Path, spec: RunSpec) -> Planned:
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
    if is_run_dir(d):
        config = read_config(d)  # refuses incompatible versions
        for key in ("env", "curriculum", "seed", "preset"):
            if key in config and config[key] != getattr(spec, key):
                raise ValueError(f"run directory {d} holds {key}={config[key]!r}, this sweep asks for "
                                 f"{getattr(spec, key)!r}; use another --out or remove it")
    done = read_done(d)
    if done is not None and int(done.get("updates", 0)) >= spec.updates:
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
    return [inspect_run(Path(root), s) for s in specs]


#: Wall seconds to start a run (imports, compilation) and per evaluation where the environment gives no
#: ``seconds_per_evaluation``, for ``pathcl sweep --dry-run``'s estimate, as cpu-scale sweeps' runs (one per core)
#: took them: start-up ``results/leaper-cpu/main/README.md`` ("Cost"), the maze's evaluation
#: ``benchmarks/maze_throughput.py``.
START_S, EVAL_S = 45.0, 5.0


def seconds_per_update(env: str, preset: str) -> float | None:
    """Measured wall-clock seconds per PPO update of one run of ``env``'s trainer preset: the environment's
    ``seconds_per_update`` (preset -> seconds), None where it has no figure."""
    figures = get_env(env).seconds_per_update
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
        eval_s = get_env(p.spec.env).seconds_per_evaluation or EVAL_S
        total += START_S + (p.spec.updates - p.at) * per * _workers_ratio(p.spec) + evals * eval_s
    return (total / max(parallel, 1) if known else None), sorted(set(unknown))


