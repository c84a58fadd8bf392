"""The environment registry: what each environment provides to the commands, one :class:`EnvSpec` per name.

``pathcl train|eval|bench|sweep|report|reproduce`` look an environment up here (:func:`get_env`) and never
branch on its name. Everything heavy is named by a dotted path (``"package.module"`` or
``"package.module:attribute"``) and imported only when a command uses it, so importing this module (and
``pathcl``, and the light core) imports no JAX and no environment code (``import pathcl`` itself imports only
Gymnasium, when installed, to register the walker's id by an entry-point string: see :mod:`pathcl`).

This module is the composition root: it sits above ``envs/``, ``train/`` and ``evaluate/`` and names their code by
strings; only the commands (``pathcl.cli``, ``pathcl.commands``, ``pathcl.experiments``) import it.

Adding an environment, from any package (Gymnasium style): ``pathcl.register_env(name=..., family="pkg.mod:Family",
trainer="pkg.train_mod", suites="pkg.eval_mod", curriculum_column=..., ...)`` (or ``register_env(EnvSpec(...))``) at
import time of that package; the built-in three are registered at the bottom of this module. A column of curriculum
hyperparameters outside the paper's comes with the entry (``curriculum_table`` and ``paper_budget``: the budget rule
needs the budget the values belong to; an environment without one is refused at registration, never silently
unscaled). The trainer module's contract is :class:`TrainerModule` (:func:`check_trainer` lists what a module lacks).
An entry must provide (every field of :class:`EnvSpec`; ``tests/test_registry.py`` checks them all):

- ``name``: the command-line name (``pathcl train NAME``), also the ``env`` of its run directories' configs and
  the first part of sweep run names. It is declared here only: :func:`pathcl.commands.run_config` writes it into
  the trainer's ``TrainConfig.env``, and a trainer never names itself (nothing below the registry imports it).
  ``title``: a few words for help texts and errors ("the MiniGrid maze").
- ``family``: ``"module:Class"`` of the level family (the protocol of :class:`pathcl.dag.LevelFamily`).
- ``trainer``: the trainer module. It must hold ``TrainConfig`` (a :class:`pathcl.train.config.RunConfig`
  with ``from_preset(preset, curriculum=, updates=, seed=, curriculum_hparams=, **fields)`` and
  ``resolved()``; an ``env`` field, None by default, and ``CURRICULUM_COLUMN`` equal to ``curriculum_column``),
  ``PRESETS`` (whose keys are ``presets``), ``make_network(config)``, ``train(config, out_dir, *, resume,
  evaluate_fn, progress[, init_from])`` returning a result with ``counters`` and ``train_state.params``, and
  ``load_policy(run_dir) -> (config, network, params, counters)`` (the trained policy of a run directory's latest
  checkpoint; a plug-in's ``load_run``, its old name, still works with a ``DeprecationWarning``).
- ``presets``: the trainer preset names (``--preset``), ``("paper", "cpu")``.
- ``curriculum_column``: the column of :func:`pathcl.curricula.paper_hparams` the curricula resolve against (the paper's
  ``"minigrid"``, ``"bipedal"``, ``"leaper"``, or a new one given by ``curriculum_table`` = ``"module:attr"`` of a
  ``{curriculum: hyperparameters}`` dict with ``paper_budget`` = ``(workers, PPO updates)``).
- ``suites``: the evaluation module. It must hold ``policy_of_run(config, network, params) -> policy``,
  ``run_suites(policy, suite, *, episodes, layouts, max_steps, png, workers) -> {"robustness": ...,
  "generalization": ..., ...}`` (``suite``: ``"robustness"``, ``"generalization"`` or ``"all"``; ``png(name)``
  a path or None; ``workers=None``: the suite's own choice) and ``markdown_table(results)``.
- ``eval_sizes``: default ``(robustness episodes per task, generalization levels)`` of ``run_suites``
  (``--episodes`` / ``--layouts``, the sweeps' ``eval_episodes`` / ``eval_layouts``); ``eval_size_names``:
  what the two numbers count, for help texts.
- ``policies``: reference policies for ``pathcl eval --env NAME --policy P``, ``{P: "module:factory"}``
  (``factory() -> policy``); the first is the default.
- ``bench``: a :class:`BenchSpec`, ``pathcl bench NAME``.
- ``sweep``: a :class:`SweepKnobs`, what the paper sweeps (:mod:`pathcl.experiments.paper_sweeps`) need of the
  environment.
- ``report``: a :class:`ReportSpec`, the environment's tables and figures in :mod:`pathcl.experiments.report`.

The two parts of ``run_suites`` are named after the paper's maze and walker suites; an environment fills them with
what it has and says so in its suites module. Leaper (``pathcl.evaluate.leaper``) has no hand-made robustness suite:
its ``"generalization"`` is the paper's headline, the solved rate on the 100 held-out test levels (10 sampled
episodes per level, also argmax: 1 episode per level, and by bucket tier), and its ``"robustness"`` the same
measurements on the 300 training levels. Its report reads the per-task values (the test levels' solved rate by
tier on each of the four bucket axes) from ``generalization`` (``ReportSpec.task_suite``) and shows both level
sets in the generalization table (``ReportSpec.generalization_sets``); the maze and walker keep the defaults.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol, runtime_checkable

from pathcl.entrypoints import resolve

__all__ = ["register_env", "TrainerModule", "TrainConfigType", "check_trainer", "EnvSpec", "BenchSpec", "BenchOption",
           "SweepKnobs", "ReportSpec", "register", "unregister", "get_env", "env_names", "report_spec", "resolve",
           "DEFAULT_ENV"]


@dataclass(frozen=True)
class BenchOption:
    """One extra option of ``pathcl bench NAME``, passed to the benchmark as ``kwarg=value`` when given.

    Attributes:
        flag: the option, e.g. ``"--vector"``; kwarg: the benchmark's keyword; choices: allowed values (None:
        any string); help: its help text. Not given (default None): the benchmark's own default.
    """

    flag: str
    kwarg: str
    choices: tuple[str, ...] | None = None
    help: str = ""


@dataclass(frozen=True)
class BenchSpec:
    """``pathcl bench NAME [--preset P] [--updates N] [options] [--json]``.

    Attributes:
        function: ``"module:function"``, called as ``function(preset, updates, **options)`` and returning a
            dict of figures (printed one per line, or as one JSON object).
        help: the subcommand's help text.
        updates: default of ``--updates`` (timed PPO updates); updates_help: its help text.
        options: extra :class:`BenchOption` s.
    """

    function: str
    help: str
    updates: int
    updates_help: str
    options: tuple[BenchOption, ...] = ()


@dataclass(frozen=True)
class SweepKnobs:
    """What the paper sweeps (:mod:`pathcl.experiments.paper_sweeps`) take from an environment.

    Attributes:
        cpu_updates: PPO updates per run of ``main`` at the cpu scale (the paper scale is 20k for every env).
        cpu_evals: evaluation points per run at the cpu scale.
        cpu_eval_sizes: ``eval_episodes`` / ``eval_layouts`` of every run at the cpu scale (empty: the suites'
            own :attr:`EnvSpec.eval_sizes`).
        early_stop: the ``early-stop`` paper sweep's PATH variants, ``(label, eps_es or None, eps_p, display)``.
        components_from_switch: None, or the fraction of the budget at which PATH switches in ``components``,
            where PATH:Random continues from PATH's checkpoint there (a dependent run, ``init_from``) instead of
            training from scratch (the paper's walker: 8k of 20k, 0.4).
    """

    cpu_updates: int
    cpu_evals: int
    early_stop: tuple[tuple[str, float | None, int, str], ...]
    cpu_eval_sizes: dict[str, int] = field(default_factory=dict)
    components_from_switch: float | None = None


@dataclass(frozen=True)
class ReportSpec:
    """An environment's tables and figures in ``pathcl report``.

    Attributes:
        task_key: the per-task dict in an evaluation's ``robustness`` (e.g. ``"solved_rate"`` per layout).
        task_name: what that number is, in captions ("solved rate"); task_noun: what a task is ("layout").
        digits: decimals of the robustness tables.
        normalized_scores: aggregate statistics on returns min-max normalized from [-100, 300] (the
            evaluation's ``robustness["normalized"]`` when present) instead of the task values themselves.
        score_name: the aggregate statistics' score, in the report's text.
        robustness_label / generalization_label: LaTeX labels of the robustness and generalization tables
            (the paper's, so :mod:`pathcl.experiments.paper_numbers` finds the reference values).
        paper_tables: labels of the paper's tables of this env in :data:`pathcl.experiments.paper_numbers.PAPER`
            (the robustness table first, if the paper has one).
        train_plot_keys: ``metrics.jsonl`` keys of the training-curve panels with titles; None: every logged
            ``level_*`` mean and the training return.
        radar_axes: ``(parameter, maximum)`` of the radar plot of solved generalization levels (from the
            evaluation's ``generalization["params"]``); None: no radar plot.
        task_suite: the evaluation part that holds the per-task dict ``task_key`` (default ``"robustness"``).
        task_title: what the per-task tables are called in the report ("Robustness").
        task_phrase: how captions name one per-task value; empty (default): "<task_title> test <task_name>"
            ("Robustness test solved rate"). Use :meth:`phrase`.
        generalization_sets: ``(evaluation part, row suffix)`` of the generalization table's rows (default: the
            walker's full-range and solvable-subspace sets, absent parts skipped).
        generalization_metrics: ``(key, row name)`` of the numbers of each set in the generalization table.
    """

    task_key: str = "solved_rate"
    task_name: str = "value"
    task_noun: str = "class"
    digits: int = 2
    normalized_scores: bool = True
    score_name: str = "normalized return ([-100, 300] -> [0, 1])"
    robustness_label: str = ""
    generalization_label: str = ""
    paper_tables: tuple[str, ...] = ()
    train_plot_keys: tuple[tuple[str, str], ...] | None = None
    radar_axes: tuple[tuple[str, float], ...] | None = None
    task_suite: str = "robustness"
    task_title: str = "Robustness"
    task_phrase: str = ""
    generalization_sets: tuple[tuple[str, str], ...] = (("generalization", ""),
                                                        ("generalization-solvable", " (solvable subspace)"))
    generalization_metrics: tuple[tuple[str, str], ...] = (("solved_rate", "Solved rate"),
                                                           ("mean_return", "Test return"))


    def phrase(self) -> str:
        """How captions name one per-task value (:attr:`task_phrase`, or "<task_title> test <task_name>")."""
        return self.task_phrase or f"{self.task_title} test {self.task_name}"

    def task_plural(self) -> str:
        """:attr:`task_noun` in the plural ("layouts", "classes", "bucket tiers"), for captions."""
        noun = self.task_noun
        return noun + ("es" if noun.endswith(("s", "x", "ch", "sh")) else "s")


@dataclass(frozen=True)
class EnvSpec:
    """What one environment provides to the commands (the module docstring says what each field must hold)."""

    name: str
    title: str
    family: str
    trainer: str
    curriculum_column: str
    suites: str
    eval_sizes: tuple[int, int]
    eval_size_names: tuple[str, str]
    policies: dict[str, str]
    bench: BenchSpec
    sweep: SweepKnobs
    report: ReportSpec
    presets: tuple[str, ...] = ("paper", "cpu")
    curriculum_table: str | None = None
    paper_budget: tuple[int, int] | None = None

    def trainer_module(self) -> Any:
        """The trainer module (imported now)."""
        return resolve(self.trainer)

    def suites_module(self) -> Any:
        """The evaluation module (imported now)."""
        return resolve(self.suites)

    def reference_policy(self, name: str) -> Any:
        """A new reference policy ``name``; ValueError naming the ones this env has."""
        if name not in self.policies:
            raise ValueError(f"policy {name!r} is not available for {self.title} ({self.name}); "
                             f"choose trained, {', '.join(self.policies)}")
        return resolve(self.policies[name])()


_REGISTRY: dict[str, EnvSpec] = {}


@runtime_checkable
class TrainConfigType(Protocol):
    """What the commands need of a trainer's ``TrainConfig`` class (a :class:`pathcl.train.config.RunConfig`)."""

    SUB_CONFIGS: ClassVar[dict[str, type]]
    CURRICULUM_COLUMN: ClassVar[str]

    @classmethod
    def from_preset(cls, preset: str = "paper", **fields: Any) -> Any: ...

    @classmethod
    def from_run_dir(cls, run_dir: Any) -> tuple[Any, Any]: ...

    def resolved(self) -> Any: ...

    def to_dict(self) -> dict[str, Any]: ...


@runtime_checkable
class TrainerModule(Protocol):
    """The trainer module an :class:`EnvSpec` names (``trainer``): what ``pathcl train|eval|sweep`` call.

    ``TrainConfig``: a :class:`TrainConfigType`; ``PRESETS``: ``{preset name: TrainConfig}`` (keys = ``presets``);
    ``make_network(config)``; ``init_train_state(config, network, key)``; ``train(config, out_dir, *, resume,
    evaluate_fn, progress)`` -> a result with ``counters`` and ``train_state.params`` (built on
    :func:`pathcl.train.loop.train_loop`); ``load_policy(run_dir) -> (config, network, params, counters)``. Optional:
    ``SECONDS_PER_UPDATE`` / ``SECONDS_PER_EVALUATION`` (the sweep's dry-run estimate)."""

    TrainConfig: type
    PRESETS: dict[str, Any]

    def make_network(self, config: Any) -> Any: ...

    def init_train_state(self, config: Any, network: Any, key: Any) -> Any: ...

    def train(self, config: Any, out_dir: Any, *, resume: bool = False, evaluate_fn: Any = None,
              progress: bool = True) -> Any: ...

    def load_policy(self, run_dir: Any) -> tuple[Any, Any, Any, Any]: ...


def check_trainer(module: Any, spec: EnvSpec | None = None) -> list[str]:
    """What ``module`` lacks of :class:`TrainerModule` (and, with ``spec``, how it disagrees with it); [] if none."""
    problems = [f"missing {name}" + (" (load_run is its deprecated old name: rename it)"
                                     if name == "load_policy" and hasattr(module, "load_run") else "")
                for name in ("TrainConfig", "PRESETS", "make_network", "init_train_state", "train", "load_policy")
                if not hasattr(module, name)]
    config = getattr(module, "TrainConfig", None)
    if config is not None:
        problems += [f"TrainConfig lacks {name}" for name in ("SUB_CONFIGS", "CURRICULUM_COLUMN", "from_preset",
                                                               "from_run_dir", "resolved", "to_dict")
                     if not hasattr(config, name)]
    if not problems and not isinstance(module, TrainerModule):
        problems.append("does not satisfy TrainerModule")
    if spec is not None and not problems:
        if set(module.PRESETS) != set(spec.presets):
            problems.append(f"PRESETS {sorted(module.PRESETS)} != the entry's presets {list(spec.presets)}")
        if config.CURRICULUM_COLUMN != spec.curriculum_column:
            problems.append(f"TrainConfig.CURRICULUM_COLUMN {config.CURRICULUM_COLUMN!r} != the entry's "
                            f"curriculum_column {spec.curriculum_column!r}")
        env = getattr(config, "env", None)  # None: the registry gives the name (commands.run_config)
        if env is not None and env != spec.name:
            problems.append(f"TrainConfig.env defaults to {env!r}, not the entry's name {spec.name!r} (leave it "
                            "None: the registry gives it)")
    return problems


def register_env(spec: EnvSpec | None = None, /, *, replace: bool = False, **fields: Any) -> EnvSpec:
    """Register an environment with the commands: ``register_env(EnvSpec(...))`` or ``register_env(name=..., ...)``
    with :class:`EnvSpec`'s fields (``bench``, ``sweep``, ``report`` may be left out: generic ones).

    Heavy parts are ``"module:attr"`` strings imported when a command uses them. A ``curriculum_column`` that is
    not one of the paper's needs ``curriculum_table`` and ``paper_budget`` (registered with
    :func:`pathcl.curricula.register_column`). Raises ValueError naming the problem: a taken name (unless
    ``replace``), a malformed name, an unknown column without a table, a missing paper budget.
    """
    if spec is None:
        fields.setdefault("bench", BenchSpec("pathcl.commands:no_benchmark", "no benchmark", 1, "updates"))
        fields.setdefault("sweep", SweepKnobs(cpu_updates=100, cpu_evals=2, early_stop=()))
        name = fields.get("name", "env")
        fields.setdefault("report", ReportSpec(robustness_label=f"tab:{name}_robustness",
                                               generalization_label=f"tab:{name}_generalization"))
        try:
            spec = EnvSpec(**fields)
        except TypeError as err:
            raise ValueError(f"register_env: {err}") from None
    elif fields:
        raise ValueError("register_env takes an EnvSpec or its fields, not both")
    if not isinstance(spec.name, str) or not re.fullmatch(r"[a-z][a-z0-9_-]*", spec.name):
        raise ValueError(f"environment name {spec.name!r}: lower-case letters, digits, '-' and '_', starting "
                         "with a letter")
    from pathcl.curricula.budget import PAPER_BUDGETS
    from pathcl.curricula.columns import COLUMNS

    if spec.curriculum_table is not None or spec.paper_budget is not None:
        if spec.curriculum_table is None or spec.paper_budget is None:
            raise ValueError(f"environment {spec.name!r}: a new curriculum column needs both curriculum_table and "
                             "paper_budget (the budget its values belong to)")
        from pathcl.curricula import register_column

        if spec.name in _REGISTRY and not replace:
            raise ValueError(f"environment {spec.name!r} is already registered")
        register_column(spec.curriculum_column, resolve(spec.curriculum_table), paper_budget=spec.paper_budget,
                        replace=replace)
    elif spec.curriculum_column not in COLUMNS:
        raise ValueError(f"environment {spec.name!r}: curriculum column {spec.curriculum_column!r} does not exist "
                         f"(the paper's: {', '.join(sorted(COLUMNS))}); give curriculum_table and paper_budget")
    if spec.curriculum_column not in PAPER_BUDGETS:
        raise ValueError(f"environment {spec.name!r}: curriculum column {spec.curriculum_column!r} has no paper "
                         "budget; give paper_budget=(workers, PPO updates)")
    return register(spec, replace=replace)


def register(spec: EnvSpec, *, replace: bool = False) -> EnvSpec:
    """Add ``spec`` under ``spec.name``; ValueError if the name is taken (unless ``replace``)."""
    if spec.name in _REGISTRY and not replace:
        raise ValueError(f"environment {spec.name!r} is already registered")
    _REGISTRY[spec.name] = spec
    return spec


def unregister(name: str) -> None:
    """Remove environment ``name`` (tests register fakes and take them out again)."""
    _REGISTRY.pop(name, None)


def env_names() -> tuple[str, ...]:
    """The registered environment names, in registration order."""
    return tuple(_REGISTRY)


def get_env(name: str) -> EnvSpec:
    """The :class:`EnvSpec` of ``name``; ValueError naming the registered environments."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown environment {name!r}; choose one of {', '.join(_REGISTRY)}") from None


def report_spec(name: str) -> ReportSpec:
    """The report settings of ``name``; an unregistered env (runs from another pathcl) gets generic ones."""
    spec = _REGISTRY.get(name)
    if spec is not None:
        return spec.report
    return ReportSpec(robustness_label=f"tab:{name}_robustness", generalization_label=f"tab:{name}_generalization")


# --- the environments -------------------------------------------------------------------------------------
register(EnvSpec(
    name="maze",
    title="the MiniGrid maze",
    family="pathcl.envs.maze:MazeFamily",
    trainer="pathcl.train.maze",
    curriculum_column="minigrid",
    suites="pathcl.evaluate.maze",
    eval_sizes=(100, 1000),  # Appendix C.1: 100 episodes per robustness layout, 1000 generalization layouts
    eval_size_names=("robustness episodes per layout", "generalization layouts"),
    policies={"oracle": "pathcl.evaluate.maze:oracle_policy", "random": "pathcl.evaluate.maze:random_policy"},
    bench=BenchSpec(function="pathcl.train.maze:benchmark",
                    help="maze training throughput (rollout + PPO update)",
                    updates=5, updates_help="timed updates after compilation"),
    sweep=SweepKnobs(
        # 1600 updates x 20 runs of main finish on 2 cores in about two hours (the measured arithmetic is in
        # pathcl.experiments.paper_sweeps); 1600 also divides into the paper sweeps' budgets (1/2, 1/4, 2/5, 1/20).
        # 5 evaluations per run (both suites: ~5 s, about 15 updates)
        cpu_updates=1600, cpu_evals=5,
        # the paper ablates the walker only; the same ratios around the maze defaults (eps_es 0.7, eps_p 25)
        early_stop=(("es0.7-p25", 0.7, 25, "PATH^25_0.7"), ("es0.7-p38", 0.7, 38, "PATH^38_0.7"),
                    ("es0.5-p25", 0.5, 25, "PATH^25_0.5"), ("es0.9-p25", 0.9, 25, "PATH^25_0.9"),
                    ("esnone-p25", None, 25, "PATH^25_None"))),
    report=ReportSpec(
        task_key="solved_rate", task_name="solved rate", task_noun="layout", digits=2, normalized_scores=False,
        score_name="solved rate", robustness_label="tab:mg_envwise_solved", generalization_label="tab:mg_solved_rates",
        paper_tables=("tab:mg_envwise_solved", "tab:mg_solved_rates", "tab:perturb_mg", "tab:mg_shortened"),
        train_plot_keys=(("level_blocks", "blocks (sampled levels)"),
                         ("level_shortest_path", "shortest path (sampled levels)"),
                         ("mean_return", "training return"))),
))

register(EnvSpec(
    name="bipedal",
    title="the bipedal walker",
    family="pathcl.envs.bipedal:BipedalFamily",
    trainer="pathcl.train.bipedal",
    curriculum_column="bipedal",
    suites="pathcl.evaluate.bipedal",
    eval_sizes=(128, 1000),  # Appendix C.2: 128 terrains per robustness class, 1000 generalization terrains
    eval_size_names=("robustness terrains per class", "generalization terrains"),
    policies={"random": "pathcl.evaluate.bipedal:random_policy", "zero": "pathcl.evaluate.bipedal:zero_policy"},
    bench=BenchSpec(function="pathcl.train.bipedal:benchmark",
                    help="walker throughput: raw env steps/s, training steps/s, update time",
                    updates=2, updates_help="timed updates after a warm-up update",
                    options=(BenchOption("--vector", "vector", ("sync", "async"),
                                         "vector env (default: the preset's, sync)"),)),
    sweep=SweepKnobs(
        # The walker's cpu trainer preset (8 workers x 2000 steps) takes ~3.8 s per update on the 2-core machine,
        # so 200 updates (3.2M env steps, 1/100 of the paper's budget) are ~13 min of training per run; each
        # evaluation (768 robustness + 2 x 1000 generalization episodes of up to 2000 steps, one process per run)
        # would cost up to ~12 min for a policy that survives the whole horizon, hence 2 evaluations per run
        # (half-way and the end) on smaller suites: 32 terrains per robustness class (not 128) and 200
        # generalization terrains per set (not 1000), at most ~600 episodes (~4 min of one core). A walker
        # main at cpu scale is still a ~3-4 h job on 2 cores (not measured end to end). 200 divides into the
        # paper sweeps' budgets (1/2, 1/4, 2/5, 1/20). At this budget the budget rule clamps the curricula's buffers
        # (BudgetWarning): the walker's cpu-scale sweeps are a smoke test, not a reproduction.
        cpu_updates=200, cpu_evals=2, cpu_eval_sizes={"eval_episodes": 32, "eval_layouts": 200},
        # Appendix "Hyperparameter ablation": eps_es 100/150/200, eps_p 20/30, no early stop
        early_stop=(("es150-p20", 150.0, 20, "PATH^20_150"), ("es150-p30", 150.0, 30, "PATH^30_150"),
                    ("es100-p20", 100.0, 20, "PATH^20_100"), ("es200-p20", 200.0, 20, "PATH^20_200"),
                    ("esnone-p20", None, 20, "PATH^20_None")),
        components_from_switch=0.4),  # the paper: PATH:Random continues PATH's switch checkpoint, 8k of 20k
    report=ReportSpec(
        task_key="mean_return", task_name="return", task_noun="class", digits=1, normalized_scores=True,
        score_name="normalized return ([-100, 300] -> [0, 1])", robustness_label="tab:bw_envwise_returns",
        generalization_label="tab:bw_general_results",
        paper_tables=("tab:bw_envwise_returns", "tab:bw_general_results", "tab:perturb_bw"),
        # the walker's exact terrain axes and their maxima (pathcl.envs.bipedal.suites.EXACT_AXES,
        # GENERALIZATION_UPPER), written out so a report needs no Box2D install
        radar_axes=(("roughness", 10.0), ("pit_gap", 10.0), ("stump_height", 5.0), ("stair_height", 5.0),
                    ("stair_steps", 9.0))),
))

register(EnvSpec(
    name="leaper",
    title="the Procgen Leaper",
    family="pathcl.envs.leaper:LeaperFamily",
    trainer="pathcl.train.leaper",
    curriculum_column="leaper",
    suites="pathcl.evaluate.leaper",
    # docs/leaper.md section 9: 10 sampled episodes per level (and 1 argmax), 100 test levels (and 300 training)
    eval_sizes=(10, 100),
    eval_size_names=("sampled episodes per level", "test levels (x3 training levels, at most 300)"),
    policies={"random": "pathcl.evaluate.leaper:random_policy", "scripted": "pathcl.evaluate.leaper:scripted_policy"},
    bench=BenchSpec(function="pathcl.train.leaper:benchmark",
                    help="Leaper throughput: raw env steps/s (32 envs, random actions, rendering included), "
                         "training steps/s, rollout and update time",
                    updates=3, updates_help="timed rollout + PPO updates after a warm-up update"),
    sweep=SweepKnobs(
        # the paper's own budget, 1000 PPO updates of 32 workers x 256 steps, also at the cpu scale (the cpu
        # trainer preset changes the student only); 5 evaluations per run on the full suites: 4400 episodes
        # (100 test + 300 training levels x 11), ~25 s of one core for a student that solves ~30% (60 s for one
        # that idles to the time limit); the 2026-12-16 cpu main sweep took ~7.3 min per run, ~4.7 of training
        cpu_updates=1000, cpu_evals=5,
        # around the paper's eps_es 10 / eps_p 20 (Appendix "Leaper"). Returns are 0 or 10 per episode, so a mean
        # return above 10 never happens: the thresholds go down (7.5, 5), not up; eps_p x1.5
        early_stop=(("es10-p20", 10.0, 20, "PATH^20_10"), ("es10-p30", 10.0, 30, "PATH^30_10"),
                    ("es7.5-p20", 7.5, 20, "PATH^20_7.5"), ("es5-p20", 5.0, 20, "PATH^20_5"),
                    ("esnone-p20", None, 20, "PATH^20_None"))),
    report=ReportSpec(
        task_key="tasks", task_name="solved rate", task_noun="bucket tier", digits=2, normalized_scores=False,
        score_name="test solved rate", robustness_label="tab:leaper_tiers",
        generalization_label="tab:leaper_results", paper_tables=("tab:leaper_results",),
        task_suite="generalization", task_title="Solved rate by bucket tier (test levels)",
        task_phrase="Sampled-policy solved rate on the 100 test levels",
        generalization_sets=(("generalization", " (100 test levels)"), ("robustness", " (training levels)")),
        generalization_metrics=(("solved_rate", "Solved rate (sampled, 10 episodes per level)"),
                                ("solved_rate_argmax", "Solved rate (argmax, 1 episode per level)"),
                                ("mean_return", "Return (sampled)")),
        train_plot_keys=(("level_depth", "bucket depth (sampled levels)"),
                         ("solved_rate", "training solved rate"), ("mean_return", "training return"))),
))

#: the environment of ``pathcl demo`` and the default ``--env`` of the paper sweeps (``pathcl sweep --preset``) and
#: ``pathcl reproduce``
DEFAULT_ENV = "maze"
