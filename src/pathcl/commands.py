"""What the ``train``, ``eval``, ``demo`` and ``bench maze|bipedal`` commands do, as library functions.

``train_run`` is the one run function used by the CLI, the demo and the sweeps (local processes or Ray
tasks): it builds the configuration (maze: :mod:`pathcl.train.maze`; bipedal: :mod:`pathcl.train.bipedal`),
trains with periodic evaluation, always evaluates the final policy, and marks a finished run with
``done.json``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

ENVS = ("maze", "bipedal")
#: default evaluation sizes per env: (robustness episodes per layout / terrains per class, generalization
#: layouts / terrains); the walker's are Appendix C.2's 128 terrains per class and 1000 terrains.
EVAL_SIZES = {"maze": (100, 1000), "bipedal": (128, 1000)}
DONE_FILE = "done.json"


def _check_env(env: str) -> None:
    if env not in ENVS:
        raise ValueError(f"unknown environment {env!r}; choose one of {', '.join(ENVS)}")


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``["eps_es=0.5", "eps_p=20", "eps_es=none"]`` -> ``{"eps_es": None, "eps_p": 20}`` (JSON values)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        if text.lower() in ("none", "null"):
            value: Any = None
        else:
            try:
                value = json.loads(text)
            except json.JSONDecodeError:
                value = text
        out[key.strip()] = value
    return out


# --- configurations ---------------------------------------------------------------------------------
_TRAINERS = {"maze": "pathcl.train.maze", "bipedal": "pathcl.train.bipedal"}


def run_config(env: str, curriculum: str, updates: int, seed: int, preset: str = "cpu",
               overrides: dict[str, Any] | None = None, eval_interval: int | None = None, **fields: Any):
    """The resolved ``TrainConfig`` of a run of ``env`` (:mod:`pathcl.train.maze` or
    :mod:`pathcl.train.bipedal`); validates everything and raises ``ValueError`` naming the problem."""
    import importlib

    from pathcl.curricula import CURRICULA

    _check_env(env)
    if curriculum not in CURRICULA:
        raise ValueError(f"unknown curriculum {curriculum!r}; choose one of {', '.join(CURRICULA)}")
    extra = dict(fields)
    if eval_interval is not None:
        extra["eval_interval"] = eval_interval
    train_config = importlib.import_module(_TRAINERS[env]).TrainConfig
    config = train_config.from_preset(preset, curriculum=curriculum, updates=updates, seed=seed,
                                      curriculum_hparams=dict(overrides or {}), **extra)
    return config.resolved()


def validate_run(env: str, curriculum: str, updates: int, seed: int, preset: str = "cpu",
                 overrides: dict[str, Any] | None = None, eval_interval: int | None = None,
                 config_fields: dict[str, Any] | None = None) -> None:
    """The sweep's check of one run before any run starts (:func:`run_config` without keeping it)."""
    run_config(env, curriculum, updates, seed, preset, overrides, eval_interval, **(config_fields or {}))


# --- maze -------------------------------------------------------------------------------------------
def maze_evaluator(network: Any, *, episodes: int = 100, layouts: int = 1000, max_steps: int | None = None,
                   png_dir: Path | None = None):
    """``evaluate(params) -> {"env", "robustness", "generalization"}`` for the trained maze policy."""
    from pathcl.evaluate import maze as suites

    def evaluate(params: Any, tag: str = "") -> dict[str, Any]:
        policy = suites.trained_policy(network, params, network.initial_carry)
        png = (lambda name: None) if png_dir is None else (lambda name: png_dir / f"{name}{tag}.png")
        return {
            "env": "maze",
            "robustness": suites.robustness(policy, episodes=episodes, max_steps=max_steps, png=png("robustness")),
            "generalization": suites.generalization(policy, layouts=layouts, png=png("generalization")),
        }

    return evaluate


def train_run(env: str, curriculum: str, updates: int, seed: int, out: str | Path, preset: str = "cpu",
              overrides: dict[str, Any] | None = None, resume: bool = False, eval_interval: int | None = None,
              progress: bool = True, eval_episodes: int | None = None, eval_layouts: int | None = None,
              config_fields: dict[str, Any] | None = None, init_from: Any = None,
              eval_max_steps: int | None = None) -> Path:
    """Train one run into ``out`` (or resume it) and evaluate the final policy; returns the run directory.

    The final evaluation is ``eval/update_<updates>.json``; ``done.json`` marks a finished run. A finished
    run asked for the same number of updates is left as it is.

    ``eval_episodes`` / ``eval_layouts``: maze robustness episodes per layout (100) / generalization layouts
    (1000); walker robustness terrains per class (128) / generalization terrains (1000). ``eval_max_steps``:
    an episode limit for the evaluation (default: each suite's own). ``init_from`` (walker only): start from
    another run's checkpoint, a run directory or ``{"run_dir": ..., "update": N}``
    (:func:`pathcl.train.bipedal.train`).
    """
    _check_env(env)
    import importlib

    from pathcl.train.rundir import write_json_atomic

    default_episodes, default_layouts = EVAL_SIZES[env]
    eval_episodes = default_episodes if eval_episodes is None else eval_episodes
    eval_layouts = default_layouts if eval_layouts is None else eval_layouts
    if init_from is not None and env != "bipedal":
        raise ValueError("init_from is supported for the bipedal walker only")
    out = Path(out)
    config = run_config(env, curriculum, updates, seed, preset, overrides, eval_interval, **(config_fields or {}))
    done = out / DONE_FILE
    if resume and done.exists():
        info = json.loads(done.read_text())
        if info.get("updates") == updates:
            return out
        done.unlink()  # asked for more updates: continue
    if resume:
        from pathcl.train.rundir import RunDir

        # stopped before its first checkpoint (e.g. SIGTERM while compiling): nothing to resume, start again
        aside = RunDir.restart_unstarted(out, config.to_dict())
        if aside is not None:
            print(f"pathcl: {out} has no checkpoint yet; starting it again from update 0 "
                  f"(the partial directory is now {aside})", file=sys.stderr)
            resume = False
    trainer = importlib.import_module(_TRAINERS[env])
    extra: dict[str, Any] = {}
    if env == "maze":
        evaluate = maze_evaluator(trainer.make_network(config), episodes=eval_episodes, layouts=eval_layouts,
                                  max_steps=eval_max_steps)
    else:
        # Training evaluates in this process (workers=1): sweeps already run one training process per core.
        evaluate = bipedal_evaluator(config.network.hidden, terrains_per_class=eval_episodes, terrains=eval_layouts,
                                     max_steps=eval_max_steps)
        extra["init_from"] = init_from
    start = time.time()
    result = trainer.train(config, out, resume=resume, evaluate_fn=evaluate, progress=progress, **extra)
    final = out / "eval" / f"update_{result.counters['update']}.json"
    if not final.exists():
        params = result.train_state.params
        record = {"update": result.counters["update"], "env_steps": result.counters["env_steps"], **evaluate(params)}
        write_json_atomic(final, record)
    write_json_atomic(done, {"updates": updates, "counters": result.counters, "wall_s": time.time() - start})
    return out


# --- bipedal walker ----------------------------------------------------------------------------------
def bipedal_evaluator(hidden: tuple[int, ...] = (64, 64), *, terrains_per_class: int = 128, terrains: int = 1000,
                      max_steps: int | None = None, workers: int = 1):
    """``evaluate(params) -> {"env", "robustness", "generalization"}`` for a trained walker policy (the MLP's
    deterministic mean action, :func:`pathcl.evaluate.bipedal.mlp_mean_policy`)."""
    from pathcl.evaluate import bipedal as suites

    def evaluate(params: Any) -> dict[str, Any]:
        policy = suites.mlp_mean_policy(params, hidden)
        return _bipedal_suites(policy, "all", terrains_per_class, terrains, max_steps, workers)

    return evaluate


def _bipedal_suites(policy: Any, suite: str, terrains_per_class: int, terrains: int, max_steps: int | None,
                    workers: int, png: Any = None) -> dict[str, Any]:
    from pathcl.evaluate import bipedal as suites

    png = png or (lambda name: None)
    results: dict[str, Any] = {"env": "bipedal"}
    if suite in ("robustness", "all"):
        results["robustness"] = suites.robustness(policy, terrains_per_class, max_steps=max_steps, workers=workers,
                                                  png=png("robustness"))
    if suite in ("generalization", "all"):
        results["generalization"] = suites.generalization(policy, terrains, max_steps=max_steps, workers=workers,
                                                          png=png("generalization"))
        # the cropped solvable subspace [6, 6, 3, 3, 6] (Appendix "Solvable Subspace") as the second set
        results["generalization-solvable"] = suites.generalization(
            policy, terrains, subspace=True, max_steps=max_steps, workers=workers,
            png=png("generalization-solvable"))
    return results


def _walker_policy(name: str):
    from pathcl.evaluate import bipedal as suites

    policies = {"random": suites.random_policy, "zero": suites.zero_policy}
    if name not in policies:
        raise ValueError(f"policy {name!r} is not available for the bipedal walker; choose trained, random or zero")
    return policies[name]()


def evaluate_bipedal(policy_name: str, run_dir: str | Path | None, suite: str, *, terrains_per_class: int = 128,
                     terrains: int = 1000, max_steps: int | None = None, workers: int | None = None) -> dict[str, Any]:
    """Walker results of ``suite`` ("robustness", "generalization" or "all"); writes files into ``run_dir``
    if any. ``workers``: evaluation processes (default: every core for 64+ episodes, else 1)."""
    import os

    from pathcl.evaluate import bipedal as suites

    if policy_name == "trained":
        if run_dir is None:
            raise ValueError("--policy trained needs a run directory")
        from pathcl.train.bipedal import load_run

        config, _, params, _ = load_run(run_dir)
        policy = suites.mlp_mean_policy(params, config.network.hidden)
    else:
        policy = _walker_policy(policy_name)
    if workers is None:
        episodes = (6 * terrains_per_class if suite != "generalization" else 0) + (
            terrains if suite != "robustness" else 0)
        workers = (os.cpu_count() or 1) if episodes >= 64 else 1
    out_dir = None
    if run_dir is not None:
        out_dir = Path(run_dir) / "eval"
        out_dir.mkdir(exist_ok=True)
    png = None if out_dir is None else (lambda name: out_dir / f"{name}_{policy_name}.png")
    results = {"env": "bipedal", "policy": policy_name,
               **_bipedal_suites(policy, suite, terrains_per_class, terrains, max_steps, workers, png)}
    if out_dir is not None:
        from pathcl.train.rundir import write_json_atomic

        write_json_atomic(out_dir / f"cli_{policy_name}_{suite}.json", results)
        (out_dir / f"cli_{policy_name}_{suite}.md").write_text(suites.markdown_table(results))
    return results


def _run_env(run_dir: str | Path) -> str:
    """The ``env`` of a run directory's config (``"maze"`` when unreadable: the maze loader reports why)."""
    try:
        return str(json.loads((Path(run_dir) / "config.json").read_text())["config"].get("env", "maze"))
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return "maze"


def load_maze_run(run_dir: str | Path):
    """``(config, network, params)`` of the latest checkpoint in ``run_dir`` (never modifies it)."""
    from pathcl.train.maze import load_run

    config, network, params, _ = load_run(run_dir)
    return config, network, params


def _reference_policy(name: str):
    from pathcl.evaluate import maze as suites

    return {"oracle": suites.oracle_policy, "random": suites.random_policy}[name]()


def evaluate_maze(policy_name: str, run_dir: str | Path | None, suite: str, *, episodes: int = 100,
                  layouts: int = 1000, max_steps: int | None = None) -> dict[str, Any]:
    """Results of ``suite`` ("robustness", "generalization" or "all"); writes files into ``run_dir`` if any."""
    from pathcl.evaluate import maze as suites

    out_dir = None
    if run_dir is not None and policy_name == "trained":
        _, network, params = load_maze_run(run_dir)
        policy = suites.trained_policy(network, params, network.initial_carry)
    else:
        policy = _reference_policy(policy_name)
    if run_dir is not None:
        out_dir = Path(run_dir) / "eval"
        out_dir.mkdir(exist_ok=True)
    results: dict[str, Any] = {"env": "maze", "policy": policy_name}
    png = (lambda name: None) if out_dir is None else (lambda name: out_dir / f"{name}_{policy_name}.png")
    if suite in ("robustness", "all"):
        results["robustness"] = suites.robustness(policy, episodes=episodes, max_steps=max_steps,
                                                  png=png("robustness"))
    if suite in ("generalization", "all"):
        results["generalization"] = suites.generalization(policy, layouts=layouts, png=png("generalization"))
    if out_dir is not None:
        from pathcl.train.rundir import write_json_atomic

        write_json_atomic(out_dir / f"cli_{policy_name}_{suite}.json", results)
        (out_dir / f"cli_{policy_name}_{suite}.md").write_text(suites.markdown_table(results))
    return results


# --- CLI entry points --------------------------------------------------------------------------------
def train(args) -> int:
    _check_env(args.env)
    out = train_run(args.env, args.curriculum, args.updates, args.seed, args.out, preset=args.preset,
                    overrides=parse_overrides(args.set), resume=args.resume, eval_interval=args.eval_interval,
                    eval_episodes=args.eval_episodes, eval_layouts=args.eval_layouts)
    print(f"run directory: {out}")
    return 0


def evaluate(args) -> int:
    if (args.run_dir is None) == (args.env is None):
        raise ValueError("give either a run directory or --env (to evaluate a reference policy), not both")
    if args.env is not None:
        _check_env(args.env)
        env = args.env
        policy = args.policy or ("oracle" if env == "maze" else "random")
        if policy == "trained":
            raise ValueError("--policy trained needs a run directory")
    else:
        policy = args.policy or "trained"
        if not Path(args.run_dir).is_dir():
            raise FileNotFoundError(f"run directory {args.run_dir} does not exist")
        env = _run_env(args.run_dir)
        _check_env(env)
    episodes = EVAL_SIZES[env][0] if getattr(args, "episodes", None) is None else args.episodes
    layouts = EVAL_SIZES[env][1] if getattr(args, "layouts", None) is None else args.layouts
    if env == "bipedal":
        from pathcl.evaluate.bipedal import markdown_table

        results = evaluate_bipedal(policy, args.run_dir, args.suite, terrains_per_class=episodes, terrains=layouts,
                                   max_steps=args.max_steps)
    else:
        from pathcl.evaluate.maze import markdown_table

        if policy == "zero":
            raise ValueError("policy 'zero' is for the bipedal walker; the maze has trained, random and oracle")
        results = evaluate_maze(policy, args.run_dir, args.suite, episodes=episodes, layouts=layouts,
                                max_steps=args.max_steps)
    print(json.dumps(results) if args.json else markdown_table(results))
    return 0


def _print_figures(figures: dict[str, Any], as_json: bool) -> int:
    if as_json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            print(f"{k:>24}: {v:.4g}" if isinstance(v, float) and math.isfinite(v) else f"{k:>24}: {v}")
    return 0


def bench_maze(args) -> int:
    """``pathcl bench maze``: training throughput, rollout and update split (:func:`pathcl.train.maze.benchmark`)."""
    from pathcl.train.maze import benchmark

    return _print_figures(benchmark(args.preset, args.updates), args.json)


def bench_bipedal(args) -> int:
    """``pathcl bench bipedal``: raw env, training and update throughput (:func:`pathcl.train.bipedal.benchmark`)."""
    from pathcl.train.bipedal import benchmark

    overrides = {} if getattr(args, "vector", None) is None else {"vector": args.vector}
    return _print_figures(benchmark(args.preset, args.updates, **overrides), args.json)


def demo(args) -> int:
    from pathcl.experiments.demo import run_demo

    return run_demo(out=Path(args.out), updates=args.updates, seed=args.seed)
