"""Sweeps: a grid of training runs (env x curriculum x seed x override variant), one run directory each.

A sweep config is TOML (read with :mod:`tomllib`) or the same structure as a dict (the paper sweeps of
:mod:`pathcl.experiments.paper_sweeps`)::

    [sweep]
    name = "tiny"                  # optional; default: the file's stem
    env = "maze"                   # or a list: ["maze", "bipedal"]
    curricula = ["dr", "path"]     # pathcl.curricula names
    seeds = 2                      # n -> seeds 0..n-1, or an explicit list [0, 3, 7]
    updates = 4                    # PPO updates per run
    preset = "cpu"                 # trainer preset: "paper" | "cpu"     (default "cpu")
    eval_interval = 2              # evaluate every k updates; 0: only at the end (default: the trainer preset's)
    eval_episodes = 32             # evaluation size (default: the suites'): maze robustness episodes per
    eval_layouts = 200             #   layout (100) / walker terrains per class (128); generalization 1000
    run_fn = "pathcl.commands:train_run"   # the run function, "module:function" (default shown)
    cpus_per_run = 1               # CPUs one run asks of Ray (default 1)
    jax_cache = true               # share compiled XLA programs between runs in ROOT/.jax_cache (default true)

    [overrides]                    # curriculum hyperparameters of every run (train_run's ``overrides``)
    eps_p = 25                     # the string "none" stands for None (TOML has no null): eps_es = "none"

    [trainer]                      # trainer settings of every run (train_run's ``config_fields``), e.g.
    log_interval = 2               # TrainConfig fields; one level of tables for sub-configs:
    ppo = { num_workers = 4 }      # the trainer's PPO config fields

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
its error and log and does not stop the others. SIGINT / SIGTERM (to the sweep, or to a worker alone) start no
new run: local workers act on the signal as the CLI does (:mod:`pathcl.train.interrupts`: a checkpoint, or the
watchdog's exit 5 s later), the sweep passes its own on and waits for them, and says what each run keeps.

Modules: :mod:`~pathcl.experiments.sweep.config` (the schema, validation, the grid), :mod:`.locks` (the files a sweep
writes and the per-run lock), :mod:`.plan` (each run's state, the dry run's estimate), :mod:`.backends` (one run in
a worker; local processes and Ray), :mod:`.live` (the status line and the summary), :mod:`.driver` (:func:`run_sweep`)
and :mod:`.command` (``pathcl sweep``).

Backends run the same :func:`execute_run` on each run: ``local`` in spawned processes (at most the number
of cores at once), ``ray`` as Ray tasks on an existing cluster (``address``) or on a local Ray instance
started for the sweep. With Ray on several hosts ``ROOT`` must be a shared filesystem path.
"""

from __future__ import annotations

from pathcl.experiments.sweep.backends import LocalBackend, RayBackend, execute_run
from pathcl.experiments.sweep.command import add_backend_arguments, add_sweep_arguments, config_from_args, sweep_main
from pathcl.experiments.sweep.config import (
    DEFAULT_RUN_FN,
    TRAINER_PRESETS,
    InitFrom,
    RunSpec,
    SweepConfig,
    Variant,
    check_run_fn,
    expand,
    load_config,
    parse_config,
    resolve_run_fn,
    run_name,
)
from pathcl.experiments.sweep.driver import run_sweep
from pathcl.experiments.sweep.live import LiveView, Outcome, format_eta, status_line, summarize
from pathcl.experiments.sweep.locks import ABORTED, DONE, JAX_CACHE, RunLock, has_checkpoint
from pathcl.experiments.sweep.plan import Planned, estimate_wall_s, inspect_run, plan, seconds_per_update
from pathcl.train.rundir import LOG_NAME as LOG
from pathcl.train.rundir import REQUEST_NAME as REQUEST

__all__ = ["LiveView", "format_eta", "status_line", "inspect_run", "SweepConfig", "Variant", "InitFrom", "RunSpec",
           "Outcome", "Planned", "RunLock", "LocalBackend", "RayBackend", "load_config", "parse_config", "expand",
           "run_name", "plan", "estimate_wall_s", "seconds_per_update", "run_sweep", "execute_run", "summarize",
           "sweep_main", "add_sweep_arguments", "add_backend_arguments", "config_from_args", "check_run_fn",
           "resolve_run_fn", "has_checkpoint", "DEFAULT_RUN_FN", "TRAINER_PRESETS", "REQUEST", "DONE", "LOG",
           "ABORTED", "JAX_CACHE"]
