"""Paper sweeps: the paper's experiments (Section 4, Appendix C) as sweep configs, at two scales
(``pathcl sweep --preset NAME``, ``pathcl reproduce --preset NAME``).

Each paper sweep is a dict in the TOML schema of :mod:`pathcl.experiments.sweep` (``examples/sweeps/*.toml`` use
the same), built by :func:`paper_sweep` ``(name, scale, env)``:

- ``main``: DR, Robust PLR (the paper's "PLR", :mod:`pathcl.experiments.paper_numbers`), ACCEL, PATH x 5 seeds
  (Section 4; Tables ``tab:mg_envwise_solved``, ``tab:mg_solved_rates``, ``tab:bw_envwise_returns``).
- ``components``: PATH vs PATH:Random vs PATH:Active (Section 4.3). Maze: all three from scratch. Walker: the
  paper continues PATH's switch checkpoint (8k of 20k) with PATH:Random; that dependent run
  (``init_from``) is in the grid only when the run function accepts ``init_from``, else it is left out
  (:data:`NOTES` says so).
- ``early-stop``: PATH^{eps_p}_{eps_es} variants and no early stop (Appendix "Hyperparameter ablation"),
  all switching to PATH:Active at 40% of the budget (the paper's 8k of 20k). Walker: the paper's values
  (eps_es 100/150/200, eps_p 20/30, None). Maze (the paper ablates the walker only): the same ratios around
  the maze defaults, eps_es 0.5/0.7/0.9 (~ x2/3, x4/3) and eps_p 25/38 (x1.5).
- ``perturbation``: DR, PLR, ACCEL and PATH with p_perturb in {0, 0.1, 0.3, 0.5}, half the budget, PATH
  switching at a quarter (the paper: switch at 5k, total 10k; Appendix "Robustness to DAG Misspecification").
- ``short-horizon``: DR, PLR, ACCEL, PATH:Active, PATH:Random, PATH at half the budget, PATH switching at a
  quarter (Appendix "Two-Phase Validation"), evaluated at least at both.
- ``short-horizon-5k`` (the maze: environments whose report carries the table): the 5k column of the paper's
  shortened-horizon table (``tab:mg_shortened``) at the paper's own data budget at every scale: 32 workers x 256
  steps x 5000 PPO updates (41M environment steps), DR, Robust PLR, ACCEL, PATH:Active, PATH:Random x 3 seeds,
  both suites at the paper's sizes every 1000 updates. PATH is not run: at 5k the paper's PATH is still in its
  random phase and equals PATH:Random (the table says so), which our PATH does draw for draw before its switch.
  The curricula take Table ``tab:hyperparams``' values unscaled (N 4000): 32 x 5k is a budget the paper reports
  (:data:`pathcl.curricula.budget.PAPER_REPORTED_BUDGETS`). At the ``cpu`` scale the student is the cpu preset's
  network (LSTM 64: the paper's LSTM 256 costs several times the CPU time per update, too much for 15 runs of
  5000 updates on a CPU of a few cores; ``results/maze-paper-5k`` has the cost) with every other PPO setting the
  paper's (Table ``tab:hyperparams``: 32 workers, Adam lr 1e-4 rather than the cpu preset's 3e-4), so that the
  student's width is the one difference from the paper's runs.
- ``short-horizon-10k`` (the maze): the whole shortened-horizon table at the paper's own budget, 32 x 256 x 10k
  updates (Table ``tab:hyperparams`` unscaled: a budget the paper reports), PATH:Random, PATH:Active, DR, Robust
  PLR, ACCEL and PATH x 3 seeds, both suites every 1000 updates (its 5k and 10k columns). PATH's switch is forced
  at 5k, and PATH branches from PATH:Random's checkpoint at 5k (``init_from``: PATH draws as PATH:Random until
  its switch, so the branch is the PATH run from scratch, without repeating its first 5k updates). The student as
  in ``short-horizon-5k``.

Scales (maze; the walker uses the same structure):

- ``paper``: 20k PPO updates, 5 seeds, evaluation every 1k updates (the paper's budgets), trainer preset
  ``paper``.
- ``cpu``: trainer preset ``cpu`` (16 workers x 256 steps, LSTM 64, Adam 3e-4), 5 seeds, 1600 PPO updates, 5
  evaluations per run (the times of the maze's ``main`` are in ``results/maze-cpu/main``). The curricula's
  buffers, T_switch, switch checks and top-k follow the budget rule (:mod:`pathcl.curricula.budget`): no paper
  sweep overrides them. 1600 divides into the budgets below (1/2, 1/4, 2/5, 1/20).

A forced switch at update S uses PATH's own hyperparameters: ``switch_after = 0`` (no terminated paths
required) and ``switch_check_interval = S`` (the first check is at update S).
"""

from __future__ import annotations

import inspect
from typing import Any

from pathcl.curricula import PATH_FAMILY
from pathcl.registry import DEFAULT_ENV, get_env

__all__ = ["PAPER_SWEEPS", "SCALES", "NOTES", "paper_sweep", "budget_notes"]

SCALES = ("paper", "cpu")
PAPER_UPDATES = 20_000  # Section 4: "Agents are trained for 20k PPO updates"
PAPER_SEEDS = 5  # every table: 5 runs per method
PAPER_EVAL_INTERVAL = 1_000  # Figure fig:bw_robust_train_curve: "evaluated every 1k PPO updates"

CPU_SEEDS = 5
# the cpu scale's budget, evaluation points and suite sizes per environment: Environment.sweep
# (pathcl.registry.SweepKnobs); the early-stop variants too

NOTES: list[str] = []  # what a paper sweep left out, and why (filled by paper_sweep)


def budget_notes(specs: list[Any]) -> list[str]:
    """What the budget rule says of a paper sweep's runs (:class:`pathcl.experiments.sweep.RunSpec` s): one line per
    distinct clamp (``BudgetWarning``: the buffer floor binds, so the run holds fewer draws per slot than the paper's
    and is not a reproduction). A paper sweep at the cpu scale is meant as a smaller copy of the paper's runs, so
    the commands print these; a user's own runs are their experiment and get no such warning."""
    import warnings

    from pathcl.curricula import CURRICULA, paper_hparams

    notes: list[str] = []
    for spec in specs:
        if spec.curriculum not in CURRICULA:
            continue
        env = get_env(spec.env)
        workers = spec.trainer.get("ppo", {}).get("num_workers")
        if workers is None:  # the trainer preset's (a plug-in's trainer may have none: nothing to say then)
            preset = getattr(env.trainer_module(), "PRESETS", {}).get(spec.preset)
            workers = getattr(getattr(preset, "ppo", None), "num_workers", None)
        if not isinstance(workers, int):
            continue
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                paper_hparams(env.curriculum_column, spec.curriculum, batch_size=workers, updates=spec.updates,
                              warn=True)
            except ValueError:  # a column without a paper budget: no rule to hold
                continue
        for w in caught:
            text = " ".join(str(w.message).split())
            if text.startswith(f"{env.curriculum_column}: "):
                text = f"{spec.env}: {text[len(env.curriculum_column) + 2:]}"
            if text not in notes:
                notes.append(text)
    return notes


def _switch(at: int) -> dict[str, Any]:
    return {"switch_after": 0, "switch_check_interval": max(1, at)}


def _run_fn_supports_init_from(run_fn: str) -> bool:
    from pathcl.entrypoints import resolve

    try:
        fn = resolve(run_fn, attribute=True)
    except (ImportError, AttributeError, ValueError):
        return False
    return "init_from" in inspect.signature(fn).parameters


def _base(name: str, scale: str, env: str, curricula: list[str], updates: int) -> dict[str, Any]:
    paper = scale == "paper"
    knobs = get_env(env).sweep
    evals = PAPER_EVAL_INTERVAL if paper else max(1, updates // knobs.cpu_evals)
    sweep = {"name": f"{name}-{env}-{scale}", "env": env, "curricula": curricula,
             "seeds": PAPER_SEEDS if paper else CPU_SEEDS, "updates": updates, "preset": scale,
             "eval_interval": evals}
    if not paper:
        sweep.update(knobs.cpu_eval_sizes)
    return {"sweep": sweep}


def paper_sweep(name: str, scale: str = "cpu", env: str = DEFAULT_ENV,
                 run_fn: str = "pathcl.commands:train_run") -> dict[str, Any]:
    """The sweep config (TOML schema, as a dict) of paper sweep ``name`` at ``scale`` for ``env`` (a registered
    environment, :mod:`pathcl.registry`; its ``Environment.sweep`` gives the cpu-scale budget)."""
    if name not in PAPER_SWEEPS:
        raise ValueError(f"unknown paper sweep {name!r}; allowed: {', '.join(PAPER_SWEEPS)}")
    if scale not in SCALES:
        raise ValueError(f"unknown scale {scale!r}; allowed: {', '.join(SCALES)}")
    full = PAPER_UPDATES if scale == "paper" else get_env(env).sweep.cpu_updates
    NOTES.clear()
    return _reported_switch_points(PAPER_SWEEPS[name](scale, env, full, run_fn))


def _reported_switch_points(cfg: dict[str, Any]) -> dict[str, Any]:
    """The sweep with ``switch_rule = "fraction"`` for its PATH-family runs: a paper sweep reproduces the paper's
    runs, so PATH switches where the paper's did (:data:`pathcl.curricula.budget.PAPER_SWITCH_POINTS`; a forced
    switch's explicit settings stay as they are), not by Algorithm 2's count at another budget, the default
    elsewhere. A variant holding both kinds of curricula is split in two with the same label (disjoint curricula,
    the same run names and order)."""
    variants = cfg.get("variant") or [{"label": ""}]
    out = []
    for var in variants:
        curricula = var.get("curricula") or cfg["sweep"]["curricula"]
        path = [c for c in curricula if c in PATH_FAMILY]
        other = [c for c in curricula if c not in PATH_FAMILY]
        if other:
            out.append({**var, "curricula": other})
        if path:
            overrides = {**cfg.get("overrides", {}), **var.get("overrides", {})}
            out.append({**var, "curricula": path, "overrides": {"switch_rule": "fraction", **overrides}})
    return {**cfg, "variant": out}


def _main(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    # the cpu scale needs no overrides: the trainer resolves every curriculum's budget-dependent settings by the
    # rule of pathcl.curricula.budget (buffers, T_switch, the switch check interval, top-k)
    return _base("main", scale, env, ["dr", "robust-plr", "accel", "path"], full)


def _components(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    cfg = _base("components", scale, env, list(PATH_FAMILY), full)
    from_switch = get_env(env).sweep.components_from_switch
    if from_switch is not None:
        switch = int(full * from_switch)  # the paper's walker: PATH switches at 8k of 20k
        cfg["sweep"]["curricula"] = ["path", "path-active", "path-random"]
        base = {"label": "", "curricula": ["path", "path-active"], "overrides": _switch(switch)}
        if _run_fn_supports_init_from(run_fn):
            cfg["variant"] = [base, {"label": f"from-path-{switch}", "display": "PATH:Random (from PATH's switch)",
                                     "curricula": ["path-random"], "init_from": {"curriculum": "path",
                                                                                 "update": switch}}]
        else:
            cfg["sweep"]["curricula"] = ["path", "path-active"]
            cfg["variant"] = [base]
            NOTES.append(f"components/{env}: PATH:Random continued from PATH's update-{switch} checkpoint is left "
                         f"out: the run function {run_fn} has no init_from parameter")
    return cfg


def _early_stop(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    cfg = _base("early-stop", scale, env, ["path"], full)
    switch = _switch(int(full * 0.4))  # the paper: same PATH:Random phase for 8k of 20k, then PATH:Active
    cfg["variant"] = [{"label": label, "display": disp, "overrides": {**switch, "eps_es": "none" if es is None
                                                                      else es, "eps_p": p}}
                      for label, es, p, disp in get_env(env).sweep.early_stop]
    return cfg


def _perturbation(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    half = full // 2
    cfg = _base("perturbation", scale, env, ["dr", "robust-plr", "accel", "path"], half)
    switch = _switch(half // 2)
    cfg["variant"] = [{"label": "", "curricula": ["dr", "robust-plr", "accel"]},
                      {"label": "switch-half", "display": "PATH",
                       "curricula": ["path"], "overrides": switch}]
    # p_perturb is a trainer setting (it wraps the level family, pathcl.dag), not a curriculum hyperparameter
    cfg["variant"] += [{"label": f"perturb{p}", "display": f"PATH ({int(p * 100)}% perturb)", "curricula": ["path"],
                        "overrides": switch, "trainer": {"p_perturb": p}} for p in (0.1, 0.3, 0.5)]
    return cfg


def _short_horizon(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    half = full // 2
    cfg = _base("short-horizon", scale, env, ["dr", "robust-plr", "accel", "path-active", "path-random", "path"],
                half)
    # evaluate at the switch and at the end at least (the paper's 5k and 10k columns)
    switch = max(1, half // 2)
    cfg["sweep"]["eval_interval"] = max(d for d in range(1, cfg["sweep"]["eval_interval"] + 1) if switch % d == 0)
    cfg["variant"] = [{"label": "", "curricula": ["dr", "robust-plr", "accel", "path-active", "path-random"]},
                      {"label": "switch-half", "display": "PATH",
                       "curricula": ["path"], "overrides": _switch(switch)}]
    return cfg


#: The paper's baselines are dcd's code (Section 4: "baselines configurations from ACCEL"), whose runner replays per
#: episode: a worker whose episode ends in a replay batch takes a new draw from the replay distribution, and every
#: episode scores its level. The maze sweeps of the paper's shortened-horizon table run Robust PLR and ACCEL so
#: (``replay_mode = "episode"``, :mod:`pathcl.train.maze`); the reasons and the ablations are in
#: ``docs/baselines.md``. Elsewhere the trainers' default, one level per worker per rollout, stays.
DCD_BASELINES = ("robust-plr", "accel")
DCD_BASELINE_TRAINER = {"replay_mode": "episode"}

SHORT_HORIZON_5K = PAPER_UPDATES // 4  # the paper's shortened-horizon table: the 5k column (of 10k)


def _short_horizon_5k(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    from pathcl.registry import env_names

    table = "tab:mg_shortened"  # the paper's shortened-horizon table: the environments whose reports carry it
    having = [n for n in env_names() if table in get_env(n).report.paper_tables]
    if env not in having:
        raise ValueError(f"short-horizon-5k is the 5k column of the paper's MiniGrid table {table}; {env!r} has no "
                         f"such table (environments with it: {', '.join(having)})")
    cfg = _base("short-horizon-5k", scale, env, ["dr", "robust-plr", "accel", "path-active", "path-random"],
                SHORT_HORIZON_5K)
    cfg["sweep"].update(seeds=3, eval_interval=PAPER_EVAL_INTERVAL)
    for key in ("eval_episodes", "eval_layouts"):  # the paper's suite sizes (Appendix C.1), at every scale
        cfg["sweep"].pop(key, None)
    if scale == "cpu":  # the cpu student (LSTM 64) at the paper's PPO settings (Table tab:hyperparams)
        cfg["trainer"] = {"ppo": {"num_workers": 32, "lr": 1e-4}}
    curricula = cfg["sweep"]["curricula"]
    cfg["variant"] = [{"label": "", "curricula": [c for c in curricula if c not in DCD_BASELINES]},
                      {"label": "", "curricula": [c for c in curricula if c in DCD_BASELINES],
                       "trainer": dict(DCD_BASELINE_TRAINER)}]
    return cfg


SHORT_HORIZON_10K = PAPER_UPDATES // 2  # the paper's shortened-horizon runs: 10k updates, PATH switching at 5k


def _short_horizon_10k(scale: str, env: str, full: int, run_fn: str) -> dict[str, Any]:
    cfg = _short_horizon_5k(scale, env, full, run_fn)  # the same table, students, suites and seeds
    cfg["sweep"].update(name=f"short-horizon-10k-{env}-{scale}", updates=SHORT_HORIZON_10K,
                        curricula=["path-random", "path-active", "dr", "robust-plr", "accel", "path"])
    switch = SHORT_HORIZON_10K // 2
    # PATH is PATH:Random up to its switch, so it branches from PATH:Random's checkpoint kept at the switch instead
    # of repeating its first 5k updates (pathcl.train.maze: init_from; the branch equals PATH from scratch)
    path = {"label": "", "display": "PATH", "curricula": ["path"], "overrides": _switch(switch)}
    if _run_fn_supports_init_from(run_fn):
        path["init_from"] = {"curriculum": "path-random", "update": switch}
    else:
        NOTES.append(f"short-horizon-10k/{env}: PATH is trained from scratch (the run function {run_fn} has no "
                     "init_from parameter to branch it from PATH:Random's checkpoint)")
    # the order runs start in (issue order: the two-phase claim's runs first, then the baselines)
    cfg["variant"] = [{"label": "", "curricula": ["path-random"]}, path, {"label": "", "curricula": ["path-active"]},
                      {"label": "", "curricula": ["dr"]},
                      {"label": "", "curricula": list(DCD_BASELINES), "trainer": dict(DCD_BASELINE_TRAINER)}]
    return cfg


PAPER_SWEEPS = {"main": _main, "components": _components, "early-stop": _early_stop,
                 "perturbation": _perturbation, "short-horizon": _short_horizon,
                 "short-horizon-5k": _short_horizon_5k, "short-horizon-10k": _short_horizon_10k}
