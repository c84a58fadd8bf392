"""What the ``train``, ``eval``, ``demo`` and ``bench maze`` commands do, as library functions.

``train_run`` is the one run function used by the CLI, the demo and the sweeps (local processes or Ray
tasks): it builds the configuration, trains with periodic evaluation, always evaluates the final policy,
and marks a finished run with ``done.json``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

ENVS = ("maze",)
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


# --- maze -------------------------------------------------------------------------------------------
def maze_config(curriculum: str, updates: int, seed: int, preset: str = "cpu",
                overrides: dict[str, Any] | None = None, eval_interval: int | None = None, **fields: Any):
    """The resolved :class:`~pathcl.train.maze.TrainConfig` of a maze run (validates everything)."""
    from pathcl.curricula import CURRICULA
    from pathcl.train.maze import TrainConfig

    if curriculum not in CURRICULA:
        raise ValueError(f"unknown curriculum {curriculum!r}; choose one of {', '.join(CURRICULA)}")
    extra = dict(fields)
    if eval_interval is not None:
        extra["eval_interval"] = eval_interval
    config = TrainConfig.from_preset(preset, curriculum=curriculum, updates=updates, seed=seed,
                                     curriculum_hparams=dict(overrides or {}), **extra)
    return config.resolved()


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
              progress: bool = True, eval_episodes: int = 100, eval_layouts: int = 1000,
              config_fields: dict[str, Any] | None = None) -> Path:
    """Train one run into ``out`` (or resume it) and evaluate the final policy; returns the run directory.

    The final evaluation is ``eval/update_<updates>.json``; ``done.json`` marks a finished run. A finished
    run asked for the same number of updates is left as it is.
    """
    _check_env(env)
    from pathcl.train.maze import make_network, train
    from pathcl.train.rundir import write_json_atomic

    out = Path(out)
    config = maze_config(curriculum, updates, seed, preset, overrides, eval_interval, **(config_fields or {}))
    done = out / DONE_FILE
    if resume and done.exists():
        info = json.loads(done.read_text())
        if info.get("updates") == updates:
            return out
        done.unlink()  # asked for more updates: continue
    network = make_network(config)
    evaluate = maze_evaluator(network, episodes=eval_episodes, layouts=eval_layouts)
    start = time.time()
    result = train(config, out, resume=resume, evaluate_fn=evaluate, progress=progress)
    final = out / "eval" / f"update_{result.counters['update']}.json"
    if not final.exists():
        params = result.train_state.params
        record = {"update": result.counters["update"], "env_steps": result.counters["env_steps"], **evaluate(params)}
        write_json_atomic(final, record)
    write_json_atomic(done, {"updates": updates, "counters": result.counters, "wall_s": time.time() - start})
    return out


def load_maze_run(run_dir: str | Path):
    """``(config, network, params)`` of the latest checkpoint in ``run_dir`` (never modifies it)."""
    from pathcl.train.checkpoint import load_checkpoint
    from pathcl.train.maze import TrainConfig, init_train_state, make_network
    from pathcl.train.rundir import RunDir

    run = RunDir(run_dir)
    if not run.path.is_dir():
        raise FileNotFoundError(f"run directory {run.path} does not exist")
    if not run.config_path.exists():
        raise FileNotFoundError(f"{run.path} is not a pathcl run directory: no config.json")
    try:
        config = TrainConfig.from_dict(json.loads(run.config_path.read_text())["config"])
    except (json.JSONDecodeError, KeyError, TypeError) as err:
        raise ValueError(f"{run.config_path} is not a valid run config ({err})") from None
    network = make_network(config)
    import jax

    template = init_train_state(config, network, jax.random.key(0))
    ckpt = load_checkpoint(run.ckpt_dir, train_state_template=template)
    return config, network, ckpt.train_state.params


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
                    overrides=parse_overrides(args.set), resume=args.resume, eval_interval=args.eval_interval)
    print(f"run directory: {out}")
    return 0


def evaluate(args) -> int:
    from pathcl.evaluate.maze import markdown_table

    if (args.run_dir is None) == (args.env is None):
        raise ValueError("give either a run directory or --env (to evaluate a reference policy), not both")
    if args.env is not None:
        _check_env(args.env)
        policy = args.policy or "oracle"
        if policy == "trained":
            raise ValueError("--policy trained needs a run directory")
    else:
        policy = args.policy or "trained"
        if not Path(args.run_dir).is_dir():
            raise FileNotFoundError(f"run directory {args.run_dir} does not exist")
    results = evaluate_maze(policy, args.run_dir, args.suite, episodes=args.episodes, layouts=args.layouts,
                            max_steps=args.max_steps)
    print(json.dumps(results) if args.json else markdown_table(results))
    return 0


def bench_maze(args) -> int:
    from pathcl.train.maze import benchmark

    figures = benchmark(args.preset, args.updates)
    if args.json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            print(f"{k:>24}: {v:.4g}" if isinstance(v, float) and math.isfinite(v) else f"{k:>24}: {v}")
    return 0


def demo(args) -> int:
    from pathcl.experiments.demo import run_demo

    return run_demo(out=Path(args.out), updates=args.updates, seed=args.seed)
