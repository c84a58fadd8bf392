"""What the ``train``, ``eval`` and ``bench <env>`` commands do, as library functions, for every environment of
:mod:`pathcl.registry`.

``train_run`` is the one run function used by the CLI, the demo and the sweeps (local processes or Ray
tasks): it builds the configuration (the environment's trainer module, ``Environment.trainer``), trains with
periodic evaluation (``Environment.suites``) through :func:`pathcl.train.generic.train`, always evaluates the
final policy, and marks a finished run with ``done.json``. Nothing here depends on which environment it is.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from pathcl.registry import DEFAULT_ENV, get_env, resolve
from pathcl.train.rundir import DONE_NAME as DONE_FILE  # noqa: F401 - public name of pathcl.commands
from pathcl.train.rundir import RunDir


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
def run_config(env: str, curriculum: str, updates: int, seed: int, preset: str = "cpu",
               overrides: dict[str, Any] | None = None, eval_interval: int | None = None, **fields: Any):
    """The resolved ``TrainConfig`` of a run of ``env`` (its trainer's, ``Environment.trainer``), its ``env`` the
    registry's name (a trainer never names itself); validates everything and raises ``ValueError`` naming the
    problem."""
    from pathcl.curricula import check_curriculum

    spec = get_env(env)
    check_curriculum(curriculum)
    extra = dict(fields)
    if eval_interval is not None:
        extra["eval_interval"] = eval_interval
    train_config = spec.trainer_module().TrainConfig
    config = train_config.from_preset(preset, env=spec.name, curriculum=curriculum, updates=updates, seed=seed,
                                      curriculum_hparams=dict(overrides or {}), **extra)
    return config.resolved()


def validate_run(env: str, curriculum: str, updates: int, seed: int, preset: str = "cpu",
                 overrides: dict[str, Any] | None = None, eval_interval: int | None = None,
                 config_fields: dict[str, Any] | None = None) -> None:
    """The sweep's check of one run before any run starts (:func:`run_config` without keeping it)."""
    run_config(env, curriculum, updates, seed, preset, overrides, eval_interval, **(config_fields or {}))


# --- training ---------------------------------------------------------------------------------------
def run_evaluator(env: str, config: Any, *, episodes: int | None = None, layouts: int | None = None,
                  max_steps: int | None = None):
    """``evaluate(params) -> {"env", "robustness", "generalization", ...}``: every suite of ``env`` on the
    trained policy of a run with ``config``, in this process (sweeps already run one training process per core).
    ``episodes`` / ``layouts``: the suite sizes (default: ``Environment.eval_sizes``)."""
    spec = get_env(env)
    suites = spec.suites_module()
    network = spec.trainer_module().make_network(config)
    episodes = spec.eval_sizes[0] if episodes is None else episodes
    layouts = spec.eval_sizes[1] if layouts is None else layouts

    def evaluate(params: Any) -> dict[str, Any]:
        policy = suites.policy_of_run(config, network, params)
        return {"env": spec.name, **suites.run_suites(policy, "all", episodes=episodes, layouts=layouts,
                                                      max_steps=max_steps, workers=1)}

    return evaluate


def train_run(env: str, curriculum: str, updates: int, seed: int, out: str | Path, preset: str = "cpu",
              overrides: dict[str, Any] | None = None, resume: bool = False, eval_interval: int | None = None,
              progress: bool = True, eval_episodes: int | None = None, eval_layouts: int | None = None,
              config_fields: dict[str, Any] | None = None, init_from: Any = None,
              eval_max_steps: int | None = None) -> Path:
    """Train one run into ``out`` (or resume it) and evaluate the final policy; returns the run directory.

    The final evaluation is ``eval/update_<updates>.json``; ``done.json`` marks a finished run. A finished
    run asked for the same number of updates is left as it is.

    ``eval_episodes`` / ``eval_layouts``: the evaluation sizes, robustness episodes (or terrains) per task and
    generalization levels (default: ``Environment.eval_sizes``). ``eval_max_steps``: an episode limit for the
    evaluation (default: each suite's own). ``init_from``: start from another run's checkpoint, a run directory
    or ``{"run_dir": ..., "update": N}``, for environments with an ``init_from`` mode.
    """
    from pathcl.train.rundir import read_done, write_json_atomic

    spec = get_env(env)
    if init_from is not None and spec.init_from is None:
        raise ValueError(f"init_from is not supported for {spec.title} ({env}): its trainer cannot start from "
                         "another run (Environment.init_from is None)")
    out = Path(out)
    config = run_config(env, curriculum, updates, seed, preset, overrides, eval_interval, **(config_fields or {}))
    run = RunDir(out)
    done = run.done_path
    if resume and done.exists():
        # a finished run is checked like any other; writes nothing
        RunDir.open(out, config.to_dict(), resume=True, defaults=type(config)().to_dict())
        info = read_done(out)
        if info.get("updates") == updates:
            return out
        done.unlink()  # asked for more updates: continue
    if resume:
        # stopped before its first checkpoint (e.g. SIGTERM while compiling): nothing to resume, start again
        aside = RunDir.restart_unstarted(out, config.to_dict())
        if aside is not None:
            print(f"pathcl: {out} has no checkpoint yet; starting it again from update 0 "
                  f"(the partial directory is now {aside})", file=sys.stderr)
            resume = False
    evaluate = run_evaluator(env, config, episodes=eval_episodes, layouts=eval_layouts, max_steps=eval_max_steps)
    from pathcl.train.generic import train as train_env

    start = time.time()
    result = train_env(spec, config, out, resume=resume, evaluate_fn=evaluate, progress=progress, init_from=init_from)
    final = run.eval_path(result.counters["update"])
    if not final.exists():
        if progress:
            print(f"evaluating the final policy (update {result.counters['update']}) on the test suites ...",
                  file=sys.stderr, flush=True)
        params = result.train_state.params
        results = evaluate(params)
        record = {"update": result.counters["update"], "env_steps": result.counters["env_steps"], **results}
        write_json_atomic(final, record)
        _final_eval_tb(out, results, result.counters)
    write_json_atomic(done, {"updates": updates, "counters": result.counters, "wall_s": time.time() - start})
    return out


def _final_eval_tb(out: Path, results: dict[str, Any], counters: dict[str, Any]) -> None:
    """The final evaluation (made after the trainer closed its TensorBoard writer) in ``tb/`` too."""
    from tensorboardX import SummaryWriter

    from pathcl.train.metrics import write_eval_tb

    writer = SummaryWriter(str(RunDir(out).tb_dir))
    try:
        write_eval_tb(writer, results, counters["update"], counters.get("env_steps"))
    finally:
        writer.close()


# --- evaluation -------------------------------------------------------------------------------------
def checkpoint_dirs(run_dir: str | Path) -> dict[int, Path]:
    """The checkpoints of a run directory that ``pathcl eval --checkpoint`` can evaluate: update -> the
    directory holding its ``latest.npz`` (``ckpt/`` for the latest checkpoint, ``ckpt/update_<N>/`` for those a
    trainer keeps, e.g. the walker's at every evaluation)."""
    from pathcl.train.rundir import checkpoint_update, kept_checkpoint_dirs

    ckpt = RunDir(run_dir).ckpt_dir
    out = kept_checkpoint_dirs(ckpt)
    latest = checkpoint_update(ckpt)
    if latest is not None:
        out[latest] = ckpt
    return dict(sorted(out.items()))


def _load_trained(spec: Any, run_dir: str | Path, checkpoint: int | None) -> tuple[Any, Any, Any, dict[str, Any]]:
    """``(config, network, params, which)`` of the latest checkpoint of ``run_dir`` or the one kept at update
    ``checkpoint``; ``which``: ``{"update", "checkpoint"}`` (the file evaluated, relative to the run)."""
    from pathcl.train.generic import load_policy
    from pathcl.train.rundir import CHECKPOINT_NAME

    run_dir = Path(run_dir)
    if checkpoint is None:
        where = RunDir(run_dir).ckpt_dir
    else:
        available = checkpoint_dirs(run_dir)
        if checkpoint not in available:
            kept = ", ".join(map(str, available)) or "none"
            raise ValueError(f"{run_dir} has no checkpoint at update {checkpoint}; available: {kept} (a run keeps "
                             "its latest checkpoint, and the walker also one at every evaluation)")
        where = available[checkpoint]
    config, network, params, counters = load_policy(spec, run_dir, checkpoint_dir=where)
    update = counters.get("update", checkpoint)
    return config, network, params, {"update": update,
                                     "checkpoint": str((where / CHECKPOINT_NAME).relative_to(run_dir))}


def eval_stem(policy: str, suite: str, episodes: int, layouts: int, max_steps: int | None,
              which: dict[str, Any] | None = None, finished: bool = False) -> str:
    """The name (without suffix) under which ``pathcl eval`` keeps one evaluation in ``eval/``, e.g.
    ``final_update_1600_ep100_lay1000``: which policy (``final``/``latest``/``checkpoint_update_<N>`` for a
    run's own, else the reference policy's name), the suite when not both, and the settings. Never
    ``update_<N>``, the names of the training-time evaluations that reports read."""
    if which is None:
        parts = [policy]
    elif which["checkpoint"].startswith("ckpt/update_"):
        parts = [f"checkpoint_update_{which['update']}"]
    else:
        parts = [f"{'final' if finished else 'latest'}_update_{which['update']}"]
    if suite != "all":
        parts.append(suite)
    if suite in ("all", "robustness"):
        parts.append(f"ep{episodes}")
    if suite in ("all", "generalization"):
        parts.append(f"lay{layouts}")
    if max_steps is not None:
        parts.append(f"steps{max_steps}")
    return "_".join(parts)


def evaluate_policy(env: str, policy_name: str, run_dir: str | Path | None, suite: str, *,
                    episodes: int | None = None, layouts: int | None = None, max_steps: int | None = None,
                    workers: int | None = None, checkpoint: int | None = None) -> dict[str, Any]:
    """Results of ``suite`` ("robustness", "generalization" or "all") for policy ``policy_name``: ``"trained"``
    (the latest checkpoint of ``run_dir``, or the one kept at update ``checkpoint``; never modified) or one of
    ``Environment.policies``.

    With a ``run_dir`` every evaluation is kept (none replaces another unless its policy, checkpoint and
    settings are the same): ``run_dir/eval/<stem>.json`` and ``.md`` and ``<stem>_<suite>.png``, ``<stem>`` from
    :func:`eval_stem`; the JSON records the update and checkpoint evaluated and the settings. The returned
    results hold the same plus ``"files"``: the paths written. ``episodes`` / ``layouts``: suite sizes (default
    ``Environment.eval_sizes``); ``workers``: evaluation processes (default: the suites' own choice)."""
    spec = get_env(env)
    suites = spec.suites_module()
    episodes = spec.eval_sizes[0] if episodes is None else episodes
    layouts = spec.eval_sizes[1] if layouts is None else layouts
    which = None
    if policy_name == "trained":
        if run_dir is None:
            raise ValueError("--policy trained needs a run directory")
        config, network, params, which = _load_trained(spec, run_dir, checkpoint)
        policy = suites.policy_of_run(config, network, params)
    else:
        if checkpoint is not None:
            raise ValueError("--checkpoint needs --policy trained (a run's own policy)")
        policy = spec.reference_policy(policy_name)
    out_dir = stem = None
    pngs: list[Path] = []
    if run_dir is not None:
        run = RunDir(run_dir)
        out_dir = run.eval_dir
        out_dir.mkdir(exist_ok=True)
        stem = eval_stem(policy_name, suite, episodes, layouts, max_steps, which, finished=run.done_path.exists())

    def png(name: str) -> Path | None:
        if out_dir is None:
            return None
        pngs.append(out_dir / f"{stem}_{name}.png")
        return pngs[-1]

    settings = {"suite": suite, "episodes": episodes, "layouts": layouts, "max_steps": max_steps}
    results = {"env": spec.name, "policy": policy_name, **(which or {}), "settings": settings,
               **suites.run_suites(policy, suite, episodes=episodes, layouts=layouts, max_steps=max_steps, png=png,
                                   workers=workers)}
    if out_dir is not None:
        from pathcl.train.rundir import write_atomic, write_json_atomic

        files = {"json": out_dir / f"{stem}.json", "markdown": out_dir / f"{stem}.md",
                 "png": [p for p in pngs if p.exists()]}
        write_json_atomic(files["json"], results)
        table = suites.markdown_table(results)
        write_atomic(files["markdown"], lambda f: f.write(table))  # whole or absent, even after a hard exit
        results = {**results, "files": {k: [str(p) for p in v] if isinstance(v, list) else str(v)
                                        for k, v in files.items()}}
    return results


def run_env(run_dir: str | Path) -> str:
    """The ``env`` of a run directory's config (:data:`pathcl.registry.DEFAULT_ENV` when unreadable: that
    env's loader then reports why)."""
    from pathcl.train.rundir import read_config

    try:
        return str((read_config(run_dir, missing_ok=True) or {}).get("env", DEFAULT_ENV))
    except ValueError:
        return DEFAULT_ENV


# --- CLI entry points --------------------------------------------------------------------------------
#: ``pathcl train`` flags that a resume takes from the saved configuration when they are not given: flag ->
#: the ``TrainConfig`` field.
RESUME_FLAGS = {"curriculum": "curriculum", "seed": "seed", "preset": "preset", "eval_interval": "eval_interval"}


#: ``TrainConfig`` fields that have their own ``pathcl train`` flag (``--set`` refuses them).
_FLAG_FIELDS = {"preset": "--preset", "env": "the env argument", "curriculum": "--curriculum", "seed": "--seed",
                "updates": "--updates", "eval_interval": "--eval-interval", "curriculum_hparams": "--set KEY=VALUE"}


def _did_you_mean(word: str, candidates: list[str]) -> str:
    """`` (did you mean log_interval?)`` for the closest of ``candidates`` (difflib), or ``""``."""
    import difflib

    close = difflib.get_close_matches(word, candidates, n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def split_overrides(env: str, overrides: dict[str, Any],
                    curriculum: str | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """``--set`` values as ``(curriculum hyperparameters, trainer fields)``: ``ppo.num_workers=4`` (a sub-config
    field, dotted) and ``log_interval=5`` (a top-level ``TrainConfig`` field of ``env``'s trainer) are trainer
    fields, in :func:`run_config`'s ``fields`` form (``{"ppo": {"num_workers": 4}, "log_interval": 5}``);
    every other key is a curriculum hyperparameter.

    ``curriculum``: the run's curriculum; given, a key that is neither a trainer field nor one of its
    hyperparameters raises ``ValueError`` listing both (and the closest name, ``--set log_intervall=5``: "did you
    mean log_interval?"), as does an unknown field of a sub-configuration."""
    import dataclasses

    klass = get_env(env).trainer_module().TrainConfig
    top = {f.name for f in dataclasses.fields(klass)}
    hparams: dict[str, Any] = {}
    fields: dict[str, Any] = {}
    for key, value in overrides.items():
        head, dot, rest = key.partition(".")
        if head in _FLAG_FIELDS and head in top:
            raise ValueError(f"--set {key}: give it with {_FLAG_FIELDS[head]}")
        if dot:
            if head not in klass.SUB_CONFIGS or "." in rest:
                raise ValueError(f"--set {key}: {head!r} is not a sub-configuration of the {env} trainer; "
                                 f"allowed: {', '.join(f'{n}.FIELD' for n in klass.SUB_CONFIGS)}")
            sub = [f.name for f in dataclasses.fields(klass.SUB_CONFIGS[head])]
            if rest not in sub:
                raise ValueError(f"--set {key}: the {env} trainer's {head!r} has no field {rest!r}"
                                 f"{_did_you_mean(rest, sub).replace('mean ', f'mean {head}.')}; its fields: "
                                 f"{', '.join(sub)}")
            fields.setdefault(head, {})[rest] = value
        elif key in top:
            if key in klass.SUB_CONFIGS:
                raise ValueError(f"--set {key}: set its fields one by one, e.g. --set {key}.FIELD=VALUE")
            fields[key] = value
        else:
            hparams[key] = value
    if curriculum is not None:
        from pathcl.curricula import CURRICULA, hyperparameters

        if curriculum in CURRICULA:  # an unknown curriculum is run_config's error, which names the allowed ones
            allowed = list(hyperparameters(curriculum))
            unknown = [k for k in hparams if k not in allowed]
            if unknown:
                trainer = sorted(top - set(_FLAG_FIELDS) - set(klass.SUB_CONFIGS))
                dotted = [f"{n}.{f.name}" for n, c in klass.SUB_CONFIGS.items() for f in dataclasses.fields(c)]
                key = unknown[0]
                raise ValueError(
                    f"--set {key}: not a trainer field of {env} nor a hyperparameter of curriculum {curriculum!r}"
                    f"{_did_you_mean(key, trainer + allowed + dotted)}; allowed trainer fields: {', '.join(trainer)} "
                    f"(and {', '.join(f'{n}.FIELD' for n in klass.SUB_CONFIGS)}); allowed curriculum hyperparameters: "
                    f"{', '.join(allowed) or 'none'}")
    return hparams, fields


def resume_arguments(out: str | Path, given: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any] | None:
    """The :func:`train_run` arguments of ``pathcl train --resume``: the saved configuration of the run in
    ``out`` for every flag not given (``given``: flag -> value, None when not given; ``overrides``: the
    ``--set`` values). Only given flags are compared with the saved configuration: any difference is the
    "differs from the saved one in ..." ``ValueError`` of every resume, finished run or not. ``updates`` may
    grow (extend the run); not given, it is the saved one. None when ``out`` has no ``config.json`` (the
    ordinary resume then says why it cannot resume)."""
    from pathcl.train.rundir import read_config, resume_mismatch

    saved = read_config(out, missing_ok=True)
    if saved is None:
        return None
    spec = get_env(str(saved.get("env", DEFAULT_ENV)))
    klass = spec.trainer_module().TrainConfig
    diffs = [(field, saved.get(field), given[flag]) for flag, field in RESUME_FLAGS.items()
             if given.get(flag) is not None and given[flag] != saved.get(field)]
    set_hparams, set_fields = split_overrides(spec.name, overrides, curriculum=saved.get("curriculum"))
    hparams = dict(saved.get("curriculum_hparams") or {})
    diffs += [(f"curriculum_hparams.{k}", hparams.get(k), v) for k, v in set_hparams.items()
              if k not in hparams or hparams[k] != v]
    for key, value in set_fields.items():
        for sub, v in (value.items() if isinstance(value, dict) else [(None, value)]):
            old = saved.get(key, {}).get(sub) if sub is not None else saved.get(key)
            if old != v:
                diffs.append((key if sub is None else f"{key}.{sub}", old, v))
    if diffs:
        raise resume_mismatch(out, diffs)
    fixed = {"env", "preset", "curriculum", "curriculum_hparams", "seed", "updates", "eval_interval"}
    fields = {k: v for k, v in saved.items() if k not in fixed}
    klass.from_preset(str(saved.get("preset", "paper")), **fields)  # the saved fields still fit this version
    updates = given.get("updates")
    return {"env": spec.name, "curriculum": saved.get("curriculum"), "seed": saved.get("seed"),
            "preset": saved.get("preset"), "eval_interval": saved.get("eval_interval"),
            "updates": saved.get("updates") if updates is None else updates,
            "overrides": hparams, "config_fields": fields}


def _refuse_existing(out: str | Path) -> None:
    """``pathcl train`` without ``--resume`` into a directory that holds anything: the one-line error, in CLI words,
    before any configuration is built (so no budget warning precedes it)."""
    path = Path(out)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        from pathcl.train.rundir import RunDirExistsError

        raise RunDirExistsError(f"run directory {path} already exists and is not empty; add --resume to continue it, "
                                "or choose another --out")


def train(args) -> int:
    get_env(args.env)
    branch_from, at = getattr(args, "branch_from", None), getattr(args, "at", None)
    if at is not None and branch_from is None:
        raise ValueError("--at is the update to branch at: give the run to branch from with --from")
    if branch_from is not None and args.resume:
        raise ValueError("--from starts a new run; to continue a branched run, --resume it without --from")
    overrides = parse_overrides(args.set)
    given = {flag: getattr(args, flag) for flag in (*RESUME_FLAGS, "updates")}
    kwargs = resume_arguments(args.out, given, overrides) if args.resume else None
    if kwargs is not None and kwargs["env"] != get_env(args.env).name:
        raise ValueError(f"cannot resume {args.out}: it is a {kwargs['env']} run, not {args.env}")
    if kwargs is None and args.resume:
        raise FileNotFoundError(f"cannot resume: {RunDir(args.out).config_path} does not exist (is {args.out} a "
                                "pathcl run directory?)")
    if kwargs is None:
        missing = [f"--{flag}" for flag in ("curriculum", "updates") if given[flag] is None]
        if missing:
            raise ValueError(f"{' and '.join(missing)} {'is' if len(missing) == 1 else 'are'} required "
                             "(a resume takes them from the run directory)")
        hparams, fields = split_overrides(get_env(args.env).name, overrides, curriculum=args.curriculum)
        _refuse_existing(args.out)
        kwargs = {"env": args.env, "curriculum": args.curriculum, "updates": args.updates, "seed": args.seed or 0,
                  "preset": args.preset or "paper", "eval_interval": args.eval_interval, "overrides": hparams,
                  "config_fields": fields}
    env, curriculum, updates, seed = (kwargs.pop(k) for k in ("env", "curriculum", "updates", "seed"))
    if branch_from is not None:
        kwargs["init_from"] = {"run_dir": branch_from, "update": at}
    out = train_run(env, curriculum, updates, seed, args.out, resume=args.resume, eval_episodes=args.eval_episodes,
                    eval_layouts=args.eval_layouts, **kwargs)
    print(f"run directory: {out}")
    return 0


def evaluate(args) -> int:
    if (args.run_dir is None) == (args.env is None):
        raise ValueError("give either a run directory or --env (to evaluate a reference policy), not both")
    if args.env is not None:
        spec = get_env(args.env)
        policy = args.policy or next(iter(spec.policies))
        if policy == "trained":
            raise ValueError("--policy trained needs a run directory")
    else:
        policy = args.policy or "trained"
        if not Path(args.run_dir).is_dir():
            raise FileNotFoundError(f"run directory {args.run_dir} does not exist")
        spec = get_env(run_env(args.run_dir))
    results = evaluate_policy(spec.name, policy, args.run_dir, args.suite, episodes=getattr(args, "episodes", None),
                              layouts=getattr(args, "layouts", None), max_steps=args.max_steps,
                              checkpoint=getattr(args, "checkpoint", None))
    print(json.dumps(results) if args.json else spec.suites_module().markdown_table(results))
    files = results.get("files")
    if files:  # on stderr, so that --json keeps stdout one JSON object
        print(f"evaluation of {results.get('checkpoint', policy)}"
              + (f" (update {results['update']})" if "update" in results else "")
              + f": {files['json']}, {files['markdown']}"
              + (f"; pictures: {', '.join(files['png'])}" if files["png"] else ""), file=sys.stderr)
    return 0


def _print_figures(figures: dict[str, Any], as_json: bool) -> int:
    if as_json:
        print(json.dumps(figures))
    else:
        for k, v in figures.items():
            print(f"{k:>24}: {v:.4g}" if isinstance(v, float) and math.isfinite(v) else f"{k:>24}: {v}")
    return 0


def no_benchmark(preset: str, updates: int, **options: Any) -> dict[str, Any]:
    """The benchmark of an environment registered without one (``pathcl.register_env`` leaves ``bench`` out)."""
    raise ValueError("this environment has no benchmark; register it with bench=BenchSpec(...) to add one")


def bench(args) -> int:
    """``pathcl bench <env>``: the environment's benchmark (``Environment.bench``), printed or as one JSON object;
    ``--preset`` defaults to the trainer's first preset."""
    spec = get_env(args.bench)
    options = {o.kwarg: getattr(args, _dest(o.flag)) for o in spec.bench.options
               if getattr(args, _dest(o.flag), None) is not None}
    preset = args.preset or spec.presets[0]
    return _print_figures(resolve(spec.bench.function)(preset, args.updates, **options), args.json)


def _dest(flag: str) -> str:
    """argparse's attribute name of an option: ``--max-steps`` -> ``max_steps``."""
    return flag.lstrip("-").replace("-", "_")
