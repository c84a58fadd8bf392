"""What an environment is to the commands: one :class:`Environment` object per environment (Gymnasium's shape),
named by one ``"module:attr"`` entry point in :mod:`pathcl.registry`.

An environment object holds what only that environment knows, as plain class attributes: its title, its
curriculum column, its evaluation sizes and reference policies, its benchmark, sweep and report hints
(:class:`BenchSpec`, :class:`SweepKnobs`, :class:`ReportSpec`), what its trainer can do (``init_from``) and the two
dotted modules of its heavy parts - the trainer module (``TrainConfig`` and ``PRESETS``, the level family, the
network, the rollout and the PPO update: :class:`pathcl.registry.TrainerModule`) and the suites module - imported
only when a command uses them. Training, loading a trained policy and benchmarking are the same for every
environment (:mod:`pathcl.train.generic`); an environment brings only its parts.

This package imports nothing of pathcl but :mod:`pathcl.entrypoints` (the registry, the CLI's help texts and the
reports read these objects without JAX): the built-in three are :mod:`pathcl.environments.maze`,
:mod:`pathcl.environments.bipedal` and :mod:`pathcl.environments.leaper`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

from pathcl.entrypoints import resolve

__all__ = ["Environment", "BenchSpec", "BenchOption", "SweepKnobs", "ReportSpec", "INIT_FROM_MODES"]

#: what an environment's trainer does with ``init_from`` (:attr:`Environment.init_from`): ``"branch"``, the run
#: this config would have trained from scratch (same settings, history copied;
#: :func:`pathcl.train.loop.branch_mismatch`), or ``"continue"``, a new run continuing another's kept checkpoint
#: (parameters, optimizer, counters, the curriculum when compatible: :func:`pathcl.train.loop.adopt_curriculum`)
INIT_FROM_MODES = ("branch", "continue")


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
            own :attr:`Environment.eval_sizes`).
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


class Environment:
    """One environment: subclass it, set the class attributes, register the subclass
    (``pathcl.register_env(name, "pkg.mod:MyEnv")``); the registry makes one instance per name.

    Attributes:
        name: the registry's name for it (``pathcl train NAME``, the ``env`` of its run configs), given by the
            registry (:func:`pathcl.registry.get_env`), never by the environment itself.
        title: a few words for help texts and errors ("the MiniGrid maze").
        trainer: ``"package.module"`` of its trainer module (:class:`pathcl.registry.TrainerModule`).
        suites: ``"package.module"`` of its evaluation module: ``policy_of_run(config, network, params) -> policy``,
            ``run_suites(policy, suite, *, episodes, layouts, max_steps, png, workers) -> {"robustness": ...,
            "generalization": ..., ...}`` (``suite``: ``"robustness"``, ``"generalization"`` or ``"all"``;
            ``png(name)`` a path or None; ``workers=None``: the suite's own choice) and ``markdown_table(results)``.
        curriculum_column: the column of :func:`pathcl.curricula.paper_hparams` its curricula resolve against (the
            paper's ``"minigrid"``, ``"bipedal"``, ``"leaper"``, or a new one given by ``curriculum_table`` =
            ``"module:attr"`` of a ``{curriculum: hyperparameters}`` dict with ``paper_budget`` = ``(workers, PPO
            updates)``, the budget its values belong to); its ``TrainConfig.CURRICULUM_COLUMN`` refers to it.
        eval_sizes: default ``(robustness episodes per task, generalization levels)`` of ``run_suites``
            (``--episodes`` / ``--layouts``, the sweeps' ``eval_episodes`` / ``eval_layouts``); ``eval_size_names``:
            what the two numbers count, for help texts.
        policies: reference policies for ``pathcl eval --env NAME --policy P``, ``{P: "module:factory"}``
            (``factory() -> policy``); the first is the default.
        bench: :class:`BenchSpec` of ``pathcl bench NAME``; default: none.
        sweep: :class:`SweepKnobs`, what the paper sweeps (:mod:`pathcl.experiments.paper_sweeps`) need of it.
        report: :class:`ReportSpec`, its tables and figures in :mod:`pathcl.experiments.report`; default: generic
            ones labelled ``tab:<name>_robustness`` / ``tab:<name>_generalization``.
        init_from: what its trainer does with ``init_from`` (``pathcl train --from RUN``): one of
            :data:`INIT_FROM_MODES`, or None (default: refused).
        seconds_per_update: measured wall seconds per PPO update of one run, by trainer preset (``pathcl sweep
            --dry-run``'s estimate; presets without a figure are left out of it), empty by default.
        seconds_per_evaluation: wall seconds of one evaluation for that estimate; None: the sweep's default.
    """

    title: ClassVar[str]
    trainer: ClassVar[str]
    suites: ClassVar[str]
    curriculum_column: ClassVar[str]
    eval_sizes: ClassVar[tuple[int, int]]
    eval_size_names: ClassVar[tuple[str, str]]
    policies: ClassVar[dict[str, str]] = {}
    curriculum_table: ClassVar[str | None] = None
    paper_budget: ClassVar[tuple[int, int] | None] = None
    bench: ClassVar[BenchSpec] = BenchSpec("pathcl.commands:no_benchmark", "no benchmark", 1, "updates")
    sweep: ClassVar[SweepKnobs] = SweepKnobs(cpu_updates=100, cpu_evals=2, early_stop=())
    report: ReportSpec  # the instance gets generic ones when the class sets none
    init_from: ClassVar[str | None] = None
    seconds_per_update: ClassVar[dict[str, float]] = {}
    seconds_per_evaluation: ClassVar[float | None] = None

    def __init__(self, name: str) -> None:
        self.name = name
        if not hasattr(type(self), "report"):
            self.report = ReportSpec(robustness_label=f"tab:{name}_robustness",
                                     generalization_label=f"tab:{name}_generalization")

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name!r}>"

    @classmethod
    def trainer_module(cls) -> Any:
        """The trainer module (imported now)."""
        return resolve(cls.trainer)

    @classmethod
    def suites_module(cls) -> Any:
        """The evaluation module (imported now)."""
        return resolve(cls.suites)

    @property
    def presets(self) -> tuple[str, ...]:
        """The trainer preset names (``--preset``), the keys of the trainer module's ``PRESETS`` (imported now)."""
        return tuple(self.trainer_module().PRESETS)

    def reference_policy(self, name: str) -> Any:
        """A new reference policy ``name``; ValueError naming the ones this env has."""
        if name not in self.policies:
            raise ValueError(f"policy {name!r} is not available for {self.title} ({self.name}); "
                             f"choose trained, {', '.join(self.policies)}")
        return resolve(self.policies[name])()
