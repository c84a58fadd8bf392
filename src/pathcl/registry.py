"""The environment registry: environment names and the entry points of their environment objects.

``pathcl train|eval|bench|sweep|report|reproduce`` look an environment up here (:func:`get_env`) and never
branch on its name. Each name maps to one ``"module:attr"`` entry point of an
:class:`~pathcl.environments.Environment` subclass (Gymnasium's ``register(id, entry_point)``), which holds what
only that environment knows (its title, curriculum column, suites and sizes, reference policies, benchmark, sweep
and report hints, ``init_from`` capability) and names its trainer and suites modules by dotted paths, imported
only when a command uses them. Importing this module (and ``pathcl``, and the light core) imports no JAX and no
environment code (``import pathcl`` itself imports only Gymnasium, when installed, to register the walker's id by
an entry-point string: see :mod:`pathcl`).

This module is the composition root: it sits above ``environments/``, ``envs/``, ``train/`` and ``evaluate/`` and
names their code by strings; only the commands (``pathcl.cli``, ``pathcl.commands``, ``pathcl.experiments``)
import it. The name is declared here only: the registry gives it to the environment object (``Environment.name``)
and :func:`pathcl.commands.run_config` writes it into the run's ``TrainConfig.env``.

Adding an environment, from any package: ``pathcl.register_env("name", "pkg.mod:MyEnv")`` at import time of that
package (``tests/test_plugin_env.py`` is a whole one); the built-in three are the entries of ``_REGISTRY`` below.
A column of curriculum hyperparameters outside the paper's comes with the environment (``curriculum_table`` and
``paper_budget``: the budget rule needs the budget the values belong to; an environment without one is refused at
registration, never silently unscaled). Its trainer module's contract is :class:`TrainerModule`
(:func:`check_trainer` lists what a module lacks); training, loading and benchmarking are
:mod:`pathcl.train.generic`'s.
"""

from __future__ import annotations

import re
from typing import Any, ClassVar, Protocol, runtime_checkable

from pathcl.entrypoints import resolve
from pathcl.environments import BenchOption, BenchSpec, Environment, ReportSpec, SweepKnobs

__all__ = ["register_env", "TrainerModule", "TrainConfigType", "check_trainer", "Environment", "BenchSpec",
           "BenchOption", "SweepKnobs", "ReportSpec", "unregister", "get_env", "env_names", "report_spec", "resolve",
           "DEFAULT_ENV"]


#: the built-in environments: name -> the entry point of its :class:`~pathcl.environments.Environment` (plug-ins add
#: theirs with :func:`register_env`); imported when a command looks the name up
_REGISTRY: dict[str, str | type[Environment]] = {
    "maze": "pathcl.environments.maze:Maze",
    "bipedal": "pathcl.environments.bipedal:Bipedal",
    "leaper": "pathcl.environments.leaper:Leaper",
}
_LOADED: dict[str, Environment] = {}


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
    """The trainer module an environment names (``Environment.trainer``): its parts, which
    :mod:`pathcl.train.generic` (``train``, ``load_policy``, ``benchmark``) puts together.

    ``TrainConfig``: a :class:`TrainConfigType` (a :class:`pathcl.train.config.RunConfig` subclass whose
    ``CURRICULUM_COLUMN`` is its environment's ``curriculum_column``); ``PRESETS``: ``{preset name: TrainConfig}``;
    ``make_family(config)``: the level family (:class:`pathcl.dag.LevelFamily`; with ``config.p_perturb``,
    :func:`pathcl.train.generic.perturbed`); ``make_network(config)``; ``init_train_state(config, network, key)``;
    ``make_hooks(config, network, curriculum) -> pathcl.train.loop.Hooks`` (the rollout, the PPO update, what is
    carried between batches; ``curriculum`` is None in a benchmark)."""

    TrainConfig: type
    PRESETS: dict[str, Any]

    def make_family(self, config: Any) -> Any: ...

    def make_network(self, config: Any) -> Any: ...

    def init_train_state(self, config: Any, network: Any, key: Any) -> Any: ...

    def make_hooks(self, config: Any, network: Any, curriculum: Any) -> Any: ...


def check_trainer(module: Any, env: Environment | None = None) -> list[str]:
    """What ``module`` lacks of :class:`TrainerModule` (and, with ``env``, how it disagrees with it); [] if none."""
    problems = [f"missing {name}" for name in ("TrainConfig", "PRESETS", "make_family", "make_network",
                                               "init_train_state", "make_hooks") if not hasattr(module, name)]
    config = getattr(module, "TrainConfig", None)
    if config is not None:
        problems += [f"TrainConfig lacks {name}" for name in ("SUB_CONFIGS", "CURRICULUM_COLUMN", "from_preset",
                                                               "from_run_dir", "resolved", "to_dict")
                     if not hasattr(config, name)]
    if not problems and not isinstance(module, TrainerModule):
        problems.append("does not satisfy TrainerModule")
    if env is not None and not problems:
        if config.CURRICULUM_COLUMN != env.curriculum_column:
            problems.append(f"TrainConfig.CURRICULUM_COLUMN {config.CURRICULUM_COLUMN!r} != the environment's "
                            f"curriculum_column {env.curriculum_column!r} (refer to it: "
                            "CURRICULUM_COLUMN = MyEnv.curriculum_column)")
        default_env = getattr(config, "env", None)  # None: the registry gives the name (commands.run_config)
        if default_env is not None and default_env != env.name:
            problems.append(f"TrainConfig.env defaults to {default_env!r}, not the registry's name {env.name!r} "
                            "(leave it None: the registry gives it)")
    return problems


def register_env(name: str, entry_point: str | type[Environment] | None = None, *, replace: bool = False,
                 **attributes: Any) -> Environment:
    """Register an environment with the commands: ``register_env("name", "pkg.mod:MyEnv")`` (Gymnasium's shape: the
    entry point of an :class:`~pathcl.environments.Environment` subclass, or the class itself), or
    ``register_env(name="name", title=..., trainer=..., ...)`` with the class attributes (an environment class is
    made of them). Returns the environment object.

    A ``curriculum_column`` that is not one of the paper's needs ``curriculum_table`` and ``paper_budget``
    (registered with :func:`pathcl.curricula.register_column`). Raises ValueError naming the problem: a taken name
    (unless ``replace``), a malformed name, an entry point that is no environment, an unknown column without a
    table, a missing paper budget. The level family is checked later, when a command first makes one
    (:func:`pathcl.train.generic.checked_family`): making it here would import the trainer module.
    """
    if entry_point is None:
        if not attributes:
            raise ValueError("register_env needs an entry point (\"module:Class\") or the environment's attributes")
        entry_point = type(f"{name.title()}Environment", (Environment,), {"__module__": __name__, **attributes})
    elif attributes:
        raise ValueError("register_env takes an entry point or the environment's attributes, not both")
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_-]*", name):
        raise ValueError(f"environment name {name!r}: lower-case letters, digits, '-' and '_', starting "
                         "with a letter")
    if name in _REGISTRY and not replace:
        raise ValueError(f"environment {name!r} is already registered")
    env = _instance(name, entry_point)
    for attr in ("title", "trainer", "suites", "curriculum_column", "eval_sizes", "eval_size_names"):
        if not hasattr(env, attr):
            raise ValueError(f"environment {name!r}: {type(env).__name__} lacks {attr}")
    from pathcl.curricula.budget import PAPER_BUDGETS
    from pathcl.curricula.columns import COLUMNS

    if env.curriculum_table is not None or env.paper_budget is not None:
        if env.curriculum_table is None or env.paper_budget is None:
            raise ValueError(f"environment {name!r}: a new curriculum column needs both curriculum_table and "
                             "paper_budget (the budget its values belong to)")
        from pathcl.curricula import register_column

        register_column(env.curriculum_column, resolve(env.curriculum_table), paper_budget=env.paper_budget,
                        replace=replace)
    elif env.curriculum_column not in COLUMNS:
        raise ValueError(f"environment {name!r}: curriculum column {env.curriculum_column!r} does not exist "
                         f"(the paper's: {', '.join(sorted(COLUMNS))}); give curriculum_table and paper_budget")
    if env.curriculum_column not in PAPER_BUDGETS:
        raise ValueError(f"environment {name!r}: curriculum column {env.curriculum_column!r} has no paper "
                         "budget; give paper_budget=(workers, PPO updates)")
    _REGISTRY[name] = entry_point
    _LOADED[name] = env
    return env


def _instance(name: str, entry_point: str | type[Environment]) -> Environment:
    """The environment object of ``name``: its class (imported now) made with the registry's name."""
    klass = resolve(entry_point, attribute=True) if isinstance(entry_point, str) else entry_point
    if not (isinstance(klass, type) and issubclass(klass, Environment)):
        raise ValueError(f"environment {name!r}: {entry_point!r} is not a pathcl.environments.Environment subclass")
    return klass(name)


def unregister(name: str) -> None:
    """Remove environment ``name`` (tests register fakes and take them out again)."""
    _REGISTRY.pop(name, None)
    _LOADED.pop(name, None)


def env_names() -> tuple[str, ...]:
    """The registered environment names, in registration order."""
    return tuple(_REGISTRY)


def get_env(name: str) -> Environment:
    """The environment object of ``name`` (its module imported on first use); ValueError naming the registered
    environments."""
    if name in _LOADED:
        return _LOADED[name]
    try:
        entry_point = _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown environment {name!r}; choose one of {', '.join(_REGISTRY)}") from None
    env = _LOADED[name] = _instance(name, entry_point)
    return env


def report_spec(name: str) -> ReportSpec:
    """The report settings of ``name``; an unregistered env (runs from another pathcl) gets generic ones."""
    if name in _REGISTRY:
        return get_env(name).report
    return ReportSpec(robustness_label=f"tab:{name}_robustness", generalization_label=f"tab:{name}_generalization")


#: the environment of ``pathcl demo`` and the default ``--env`` of the paper sweeps (``pathcl sweep --preset``) and
#: ``pathcl reproduce``
DEFAULT_ENV = "maze"
