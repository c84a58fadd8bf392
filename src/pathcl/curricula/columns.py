"""The curriculum hyperparameter columns: the paper's curriculum hyperparameters (Table "Hyperparameters for RL
training and curriculum algorithms", Appendix B.4), one column per environment ("minigrid", "bipedal", "leaper",
and those :func:`register_column` adds), one row per curriculum, as keyword arguments of ``make_curriculum``.

PLR's temperature and staleness are not in the table; they are dcd's defaults, the same as ACCEL's row.
PATH's ``top_k`` is not given by the paper (our choice, see :mod:`pathcl.curricula.path`).

ACCEL's ``edit_base="easy"`` is dcd's rule (``envs/runners/adversarial_runner.py``), the setting of the
configurations the ACCEL paper shipped and the PATH paper took its baselines from
(``train_scripts/grid_configs/minigrid/60_blocks_uniform/mg_60b_uni_accel_empty.json`` and
``train_scripts/grid_configs/bipedal/bipedal_accel.json``: ``"base_levels": ["easy"]``).

Below the paper's budget, :func:`paper_hparams` scales the budget-dependent values by the rule of
:mod:`pathcl.curricula.budget`.
"""

from __future__ import annotations

from typing import Any

from pathcl.curricula.budget import scale_hparams

_MINIGRID_PLR = {"buffer_size": 4000, "replay_rate": 0.5, "temperature": 0.3, "staleness": 0.3,
                 "score_transform": "rank"}
_MINIGRID_PATH = {"buffer_size": 4000, "eps_es": 0.7, "eps_p": 25, "switch_after": 200,
                  "switch_check_interval": 1000, "replay_rate": 0.8, "temperature": 0.3, "staleness": 0.3,
                  "score_transform": "rank", "top_k": 8}
_BIPEDAL_PLR = {"buffer_size": 1000, "replay_rate": 0.5, "temperature": 0.1, "staleness": 0.5,
                "score_transform": "rank"}
_BIPEDAL_PATH = {"buffer_size": 1000, "eps_es": 150.0, "eps_p": 20, "switch_after": 200,
                 "switch_check_interval": 1000, "replay_rate": 0.9, "temperature": 0.1, "staleness": 0.5,
                 "score_transform": "rank", "top_k": 8}

# Appendix "Leaper" ("Experiment Configuration and results"): 32 workers, 1000 PPO updates, "replay buffer size 30,
# early-stop threshold 10.0, patience 20 updates, and a phase shift after 500 PPO updates for PATH" - a switch at a
# fixed update, i.e. T_switch = 0 checked at update 500. The buffer of 30 is read as every buffered curriculum's
# ("replay buffer"); the paper gives no replay rates, temperatures, staleness, top-k or edit counts for Leaper:
# those are the MiniGrid column's (the other sparse-reward, discrete-action benchmark).
_LEAPER_PLR = {**_MINIGRID_PLR, "buffer_size": 30}
_LEAPER_PATH = {**_MINIGRID_PATH, "buffer_size": 30, "eps_es": 10.0, "eps_p": 20, "switch_after": 0,
                "switch_check_interval": 500}

#: column -> curriculum -> keyword hyperparameters, at the column's paper budget
#: (:data:`pathcl.curricula.budget.PAPER_BUDGETS`)
COLUMNS: dict[str, dict[str, dict[str, Any]]] = {
    "minigrid": {
        "dr": {},
        "plr": dict(_MINIGRID_PLR),
        "robust-plr": dict(_MINIGRID_PLR),
        "accel": {**_MINIGRID_PLR, "replay_rate": 0.8, "num_edits": 5, "edit_base": "easy"},
        "path": dict(_MINIGRID_PATH),
        "path-random": dict(_MINIGRID_PATH),
        "path-active": dict(_MINIGRID_PATH),
    },
    "bipedal": {
        "dr": {},
        "plr": dict(_BIPEDAL_PLR),
        "robust-plr": dict(_BIPEDAL_PLR),
        "accel": {**_BIPEDAL_PLR, "replay_rate": 0.9, "num_edits": 3, "edit_base": "easy"},
        "path": dict(_BIPEDAL_PATH),
        "path-random": dict(_BIPEDAL_PATH),
        "path-active": dict(_BIPEDAL_PATH),
    },
}
COLUMNS["leaper"] = {
    "dr": {},
    "plr": dict(_LEAPER_PLR),
    "robust-plr": dict(_LEAPER_PLR),
    # generator "uniform": Leaper's easy levels (bucket [0,0,0,0]) are a handful of the 300, so an easy-level generator
    # could never fill the 30-level buffer to its replay threshold, and without replays ACCEL never edits (deadlock)
    "accel": {**_LEAPER_PLR, "replay_rate": 0.8, "num_edits": 5, "edit_base": "easy", "generator": "uniform"},
    "path": dict(_LEAPER_PATH),
    "path-random": dict(_LEAPER_PATH),
    "path-active": dict(_LEAPER_PATH),
}


def register_column(column: str, table: dict[str, dict[str, Any]], *, paper_budget: tuple[int, int],
                    replace: bool = False) -> None:
    """Add a hyperparameter column for an environment outside the paper (``pathcl.register_env`` calls it).

    Args:
        column: the column's name (what :func:`paper_hparams` and a trainer's ``CURRICULUM_COLUMN`` name).
        table: ``{curriculum name: keyword hyperparameters}``; curricula left out get their class defaults.
        paper_budget: ``(workers, PPO updates)`` the table's values belong to: the budget rule scales smaller
            runs from it (:mod:`pathcl.curricula.budget`).
        replace: allow replacing an existing column (ValueError otherwise).
    """
    from pathcl.curricula.budget import register_paper_budget

    if column in COLUMNS and not replace:
        raise ValueError(f"curriculum column {column!r} already exists; pass replace=True to replace it")
    names = list(COLUMNS["minigrid"])  # the paper's table has a row for every curriculum
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise ValueError(f"column {column!r}: unknown curricula {', '.join(unknown)}; allowed: {', '.join(names)}")
    register_paper_budget(column, paper_budget, replace=replace)
    COLUMNS[column] = {name: dict(table.get(name, {})) for name in names}


def paper_hparams(column: str, curriculum: str, *, batch_size: int | None = None, updates: int | None = None,
                 warn: bool = False, switch_rule: str = "count") -> dict[str, Any]:
    """The paper's hyperparameters for ``curriculum`` in ``column`` ("minigrid", "bipedal", "leaper", or one
    added by :func:`register_column`), scaled to a budget of ``batch_size`` workers x ``updates`` PPO updates.

    Without a budget, or at or above the paper's (maze 32 x 20k, walker 16 x 20k), exactly the paper's
    values; below it, the values of :func:`pathcl.curricula.budget.scale_hparams` (buffer size, T_switch,
    switch check interval, top-k); ``warn=True``: a ``BudgetWarning`` when a value had to be clamped (the paper
    sweeps ask for it; a user's own budget is silent); ``switch_rule``:
    how PATH's switch follows the budget (``"count"``, the default: Algorithm 2's trigger, T_switch scaled with the
    buffer; or ``"fraction"``, the paper's reported switch point, as the paper sweeps use;
    :mod:`pathcl.curricula.budget`).
    """
    if column not in COLUMNS:
        raise ValueError(f"unknown curriculum column {column!r}; choose one of {', '.join(sorted(COLUMNS))} (an "
                         "environment outside the paper adds its own with pathcl.register_env)")
    table = COLUMNS[column]
    if curriculum not in table:
        raise ValueError(f"unknown curriculum {curriculum!r}; choose one of {', '.join(table)}")
    return scale_hparams(column, table[curriculum], batch_size=batch_size, updates=updates, warn=warn,
                         switch_rule=switch_rule)
