"""What the run configurations of the three trainers (maze, walker, Leaper) share: the common fields, validation,
trainer presets, resolution, (de)serialization.

:class:`RunConfig` is a frozen dataclass with the fields every run has (declared and documented once, here); an
environment's ``TrainConfig`` subclasses it, adds its own fields and sub-config dataclasses (``ppo`` and the
rest, listed in ``SUB_CONFIGS``) and may change a default (Leaper's 1000 updates). A subclass does not name its
environment: ``env`` is the registry's name, given by whoever builds the config through the registry
(:func:`pathcl.commands.run_config`), so that the name is declared once. A subclass names the curriculum
hyperparameter column it resolves against (``CURRICULUM_COLUMN``, its environment object's ``curriculum_column``:
a column of :mod:`pathcl.curricula.columns`, ``"minigrid"``, ``"bipedal"`` or ``"leaper"``); its module defines
``PRESETS``, the trainer presets: name (``"paper"``, ``"cpu"``) -> config.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

__all__ = ["RunConfig", "json_safe", "check_fields"]

#: the instance attribute (not a dataclass field) that marks a config as :meth:`RunConfig.resolved`'s output
_RESOLVED = "_pathcl_resolved"


def json_safe(obj: Any) -> Any:
    """``obj`` with numpy scalars turned into Python numbers, tuples into lists and keys into strings."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def check_fields(klass: type, values: dict[str, Any]) -> None:
    """Raise ``ValueError`` naming any key of ``values`` that is not a field of the dataclass ``klass``."""
    allowed = {f.name for f in dataclasses.fields(klass)}
    bad = sorted(set(values) - allowed)
    if bad:
        raise ValueError(f"unknown {klass.__name__} field(s) {bad}; allowed: {sorted(allowed)}")


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """The fields every training run has; the base of ``pathcl.train.maze.TrainConfig``,
    ``pathcl.train.bipedal.TrainConfig`` and ``pathcl.train.leaper.TrainConfig`` (written out whole, with the
    subclass's fields, to ``config.json``).

    Attributes:
        preset: name of the trainer preset the other fields started from (``"paper"`` or ``"cpu"``); informative.
        env: the environment's registry name (the one place it is declared), written to ``config.json``;
            :func:`pathcl.commands.run_config` sets it, a trainer never names itself. None (the default) for a
            config built by hand, which training refuses: give ``env=``.
        curriculum: one of ``path``, ``path-random``, ``path-active``, ``dr``, ``plr``, ``robust-plr``, ``accel``.
        curriculum_hparams: keyword hyperparameters of the curriculum; :meth:`resolved` fills in the paper's
            (the column ``CURRICULUM_COLUMN`` of :mod:`pathcl.curricula.columns`) and then the curriculum's own
            defaults.
        seed: the one seed of the run, 0.
        updates: PPO updates to train in total, 20k (the paper's maze and walker, Section 4).
        log_interval: PPO updates per ``metrics.jsonl`` line, 10.
        eval_interval: PPO updates between evaluations (when an ``evaluate_fn`` is given); 0 = never. Default 1000
            (the paper evaluates every 1k updates).
        checkpoint_interval: PPO updates between checkpoints, 100 (also at the end and on Ctrl-C).
        p_perturb: DAG misspecification, 0.0: with this probability a successor draw (PATH's DAG edges) returns a
            uniform DR level instead (:class:`pathcl.dag.PerturbedFamily`; Appendix "Robustness to DAG
            Misspecification" uses 0.1, 0.3, 0.5). Curricula that never draw successors are unaffected.
    """

    preset: str = "paper"
    env: str | None = None
    curriculum: str = "path"
    curriculum_hparams: dict[str, Any] = dataclasses.field(default_factory=dict)
    seed: int = 0
    updates: int = 20_000
    log_interval: int = 10
    eval_interval: int = 1000
    checkpoint_interval: int = 100
    p_perturb: float = 0.0

    CURRICULUM_COLUMN: ClassVar[str]
    SUB_CONFIGS: ClassVar[dict[str, type]] = {}

    def __post_init__(self) -> None:
        self._check_common()

    @classmethod
    def presets(cls) -> dict[str, Any]:
        """The named presets: the ``PRESETS`` dict of the module that defines the subclass (built after the
        class, so it is looked up when asked for)."""
        import sys

        return sys.modules[cls.__module__].PRESETS

    def _check_common(self) -> None:
        """The checks of ``__post_init__`` for the shared fields."""
        name = type(self).__name__
        if self.env is not None and (not isinstance(self.env, str) or not self.env):
            raise ValueError(f"{name}.env must be the environment's registry name (pathcl.registry.env_names()) or "
                             f"None, got {self.env!r}")
        for field_name, low in (("seed", 0), ("updates", 1), ("log_interval", 1), ("eval_interval", 0),
                                ("checkpoint_interval", 1)):
            value = getattr(self, field_name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name}.{field_name} must be an integer >= {low}, got {value!r}")
        p = self.p_perturb
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            raise ValueError(f"{name}.p_perturb must be a number in [0, 1], got {p!r}")
        if not isinstance(self.curriculum_hparams, dict):
            raise ValueError(f"{name}.curriculum_hparams must be a dict, got {self.curriculum_hparams!r}")

    @classmethod
    def from_preset(cls, preset: str = "paper", **overrides: Any):
        """A preset with top-level fields replaced by ``overrides``; sub-config overrides may be dicts of the
        fields to change (e.g. ``ppo={"num_workers": 4}``)."""
        presets = cls.presets()
        if preset not in presets:
            raise ValueError(f"unknown trainer preset {preset!r}; choose one of {', '.join(presets)}")
        if "preset" in overrides:
            raise ValueError(f"give the preset as the first argument of {cls.__name__}.from_preset, not as an override")
        base = presets[preset]
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}; allowed: {sorted(known)}")
        for name, klass in cls.SUB_CONFIGS.items():
            if isinstance(overrides.get(name), dict):
                check_fields(klass, overrides[name])
                overrides[name] = dataclasses.replace(getattr(base, name), **overrides[name])
        return dataclasses.replace(base, preset=preset, **overrides)

    def resolved(self):
        """The same config with every curriculum hyperparameter written out: the paper's values in the column
        ``CURRICULUM_COLUMN`` (:func:`pathcl.curricula.paper_hparams`) scaled to this run's budget
        (``ppo.num_workers`` x ``updates``, the rule of :mod:`pathcl.curricula.budget`), then the curriculum's own
        defaults, under the explicit ones.

        Resolution happens once: a config that ``resolved()`` returned comes back as it is (``pathcl train``
        resolves in :func:`pathcl.commands.run_config`, and the trainer's ``train``, which resolves whatever it is
        given, then gets the same object back, with no second budget warning); ``dataclasses.replace`` of it is a
        new config and resolves anew.

        A resumed run that asks for more ``updates`` resolves against the larger budget; where that changes a
        scaled value, resuming fails with "differs from the saved one in curriculum_hparams" - give the saved
        values explicitly (``--set``) to extend such a run."""
        if self.is_resolved:
            return self
        out = dataclasses.replace(self, curriculum_hparams=json_safe(self._resolve_hparams()))
        object.__setattr__(out, _RESOLVED, True)  # not a field: equality, to_dict and config.json ignore it
        return out

    @property
    def is_resolved(self) -> bool:
        """Whether this config is :meth:`resolved`'s output (its curriculum hyperparameters written out)."""
        return bool(vars(self).get(_RESOLVED, False))

    def _resolve_hparams(self) -> dict[str, Any]:
        """The curriculum hyperparameters :meth:`resolved` writes out (the one place they are computed)."""
        from pathcl.curricula import hyperparameters
        from pathcl.curricula.columns import paper_hparams

        defaults = hyperparameters(self.curriculum)  # raises ValueError naming the allowed curricula
        unknown = sorted(set(self.curriculum_hparams) - set(defaults))
        if unknown:
            raise ValueError(
                f"unknown hyperparameter(s) {', '.join(unknown)} for curriculum {self.curriculum!r}; "
                f"allowed: {', '.join(defaults) or 'none'}"
            )
        # the paper's column scaled to this run's budget (pathcl.curricula.budget), under the explicit values
        rule = self.curriculum_hparams.get("switch_rule", "count")  # Algorithm 2; the paper sweeps set "fraction"
        scaled = paper_hparams(self.CURRICULUM_COLUMN, self.curriculum, batch_size=self.ppo.num_workers,
                               updates=self.updates, switch_rule=rule)
        return {**defaults, **scaled, **self.curriculum_hparams}

    def to_dict(self) -> dict[str, Any]:
        return json_safe(dataclasses.asdict(self))

    @classmethod
    def from_run_dir(cls, run_dir: Any):
        """``(RunDir, config)`` of an existing run directory's ``config.json`` (never modifies it).

        Raises:
            FileNotFoundError: no such directory, or no ``config.json`` in it; ValueError: a damaged one.
        """

        from pathcl.train.rundir import RunDir, read_config

        run = RunDir(run_dir)
        try:
            config = cls.from_dict(read_config(run.path))
        except TypeError as err:
            raise ValueError(f"{run.config_path} is not a valid run config ({err})") from None
        return run, config

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        """The config of ``to_dict``'s output (``config.json``); unknown fields are a ``ValueError``."""
        data = dict(data)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown {cls.__name__} field(s) {unknown}; allowed: {sorted(known)}")
        for name, klass in cls.SUB_CONFIGS.items():
            if name in data and isinstance(data[name], dict):
                check_fields(klass, data[name])
                data[name] = klass(**data[name])
        return cls(**data)
