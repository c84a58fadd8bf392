"""The budget-scaling rule: how a buffer-based curriculum's settings follow the training budget.

The paper's hyperparameters (:mod:`pathcl.curricula.columns`) belong to the paper's budgets
(:data:`PAPER_BUDGETS`: B workers x U PPO updates). A run with a smaller budget that keeps them tests
something else: with the maze's N = 4000 pointers and a cpu run of 16 x 1600, a PATH:Random pointer is drawn
B * U / N = 6.4 times in the whole run instead of 160, so patience (eps_p = 25 draws) can never fire, no path
reaches a sink and T_switch is never met; PLR replays each buffer slot ~4 times instead of ~80-160.

**The rule** (:func:`scale_hparams`). Let ``f = (B * U) / (B_paper * U_paper)`` be the fraction of the paper's
rollouts (one rollout = one worker on one level for one PPO update) that the run has. Below the paper's budget
(``f < 1``):

- ``buffer_size``: ``N' = round(N * f)``, so the *draws per buffer slot* ``B * U / N`` - the number of times
  a PATH pointer is sampled, or a PLR / ACCEL level replayed, over the run - equal the paper's (maze: 160;
  walker: 320; times the replay rate for PLR-style replays). Per-draw rules (eps_es, eps_p, replay rate,
  temperature, staleness, edits) stay the paper's: a pointer then goes through the same number of
  patience windows, and a level is re-scored as often, as in the paper's run.
- ``switch_after`` (T_switch): ``round(T * N' / N)``, at least 1: with draws per pointer held fixed, the
  number of terminated paths grows in proportion to the number of pointers, so the switch comes at the
  same *fraction of the run* as it would at the paper's scale.
- ``switch_check_interval``: ``round(C * U / U_paper)``, at least 1 (Algorithm 2 checks every 1000 of 20k
  updates: every 1/20 of the run).
- ``top_k``: ``round(k * B / B_paper)``, at least 1, so each mastered anchor still dispatches B / k paths
  (the paper gives no k; pathcl's 8 of 32).

**The switch** (``switch_rule``). Holding T_switch / N at the paper's value keeps *Algorithm 2's trigger*, but
not where the paper's runs switched: at the cpu maze budget PATH then switches at 15-20% of the run, while the
paper reports that its MiniGrid PATH never switched within 20k updates (Appendix "Two-Phase Validation"), its
walker PATH switched at 8k of 20k and Leaper's at 500 of 1000. Two rules, ``switch_rule``:

- ``"count"`` (the default): Algorithm 2's count trigger, T_switch scaled as above. PATH is two-phase at any
  budget: this is the algorithm, and the right setting for a user's own budget and environment (the SB3 and
  CleanRL integrations, ``pathcl train``).
- ``"fraction"``: the paper's reported switch point as a fraction of the run (:data:`PAPER_SWITCH_POINTS`): no
  switch on the maze (PATH runs as PATH:Random, as the paper's did), a forced switch at 40% on the walker and at
  50% on Leaper. The paper sweeps (:mod:`pathcl.experiments.paper_sweeps`) ask for it, since they reproduce the
  paper's runs, not Algorithm 2 at another budget.

At the paper's budget both leave the paper's values as they are.

**Clamping.** ``N'`` never goes below ``min(N, 4 * B)``: a buffer of a few batches would replay nearly all of
itself every batch and PATH's B uniform draws would mostly repeat pointers. When the clamp binds, the run
cannot hold draws per slot at the paper's value (the resolved buffer in the run's ``config.json`` shows it).
For a paper sweep, which is meant as a smaller copy of the paper's runs, that makes it no reproduction, and
``pathcl sweep`` / ``pathcl reproduce`` say so (``scale_hparams(warn=True)``, a ``BudgetWarning``); the walker's
cpu scale (8 workers x 200 updates, ``f = 1/200``) is such a sweep. A user's own budget is their experiment: no
warning.

**The unit of U.** The rule counts U in *curriculum updates*: batches of B draws whose results are all in. With
one level per worker per rollout (``switch="rollout"``, pathcl's trainers) that is the PPO update count. With
per-episode switching (``switch="episode"``) every finished episode is a draw, and a batch completes once B episodes
are in, so a run makes ``total_steps / (B * mean episode length)`` of them: on MiniGrid MultiRoom (SB3, 8 envs,
``n_steps`` 128) about 15 per PPO update. Passing the PPO update count there sizes the buffer for 1/15 of the draws
(each slot drawn ~15 times the paper's 160) and spaces the switch checks 15 times too close, so PATH's count trigger
fires early in the run. :func:`curriculum_updates` gives U in either mode; in episode mode it needs the expected mean
episode length, which a short pilot run's ``stats()["num_updates"]`` (or its episode count) measures.

At or above the paper's budget, at a smaller budget at which the paper itself reports results
(:data:`PAPER_REPORTED_BUDGETS`: the maze's 32 x 10k and 32 x 5k of the shortened-horizon table), or without a
budget, the paper's values come back unchanged.

The measurement behind the rule is in ``results/maze-cpu/budget/`` (the README links it): a sensitivity
study at the cpu scale over buffer size and switch rule for PATH:Random, PATH and Robust PLR, and the
simulated student (:mod:`pathcl.sim`) at both scales.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

from pathcl.curricula.base import caller_stacklevel

__all__ = ["PAPER_BUDGETS", "PAPER_REPORTED_BUDGETS", "PAPER_SWITCH_POINTS", "SWITCH_RULES", "BudgetWarning",
           "register_paper_budget", "budget_fraction", "scale_hparams", "budget_invariants", "MIN_BUFFER_BATCHES",
           "curriculum_updates"]

#: (B workers, U PPO updates) of the paper's runs, per curriculum hyperparameter column.
PAPER_BUDGETS: dict[str, tuple[int, int]] = {
    "minigrid": (32, 20_000),  # Table "Hyperparameters": 32 workers; Section 4: 20k PPO updates
    "bipedal": (16, 20_000),  # Table "Hyperparameters": 16 workers; 20k updates
    "leaper": (32, 1_000),  # Appendix "Leaper": 32 workers, 1000 PPO updates
}

#: Budgets below :data:`PAPER_BUDGETS` at which the paper itself reports results, run with Table
#: ``tab:hyperparams``' values: the rule leaves those values unscaled there (a run at such a budget reproduces
#: the paper's setting, it is not a smaller one).
PAPER_REPORTED_BUDGETS: dict[str, tuple[tuple[int, int], ...]] = {
    # tab:mg_shortened: 32 workers x 10k updates (PATH switching at 5k), and its 5k column, the midpoint of those
    # runs; Appendix "Robustness to DAG Misspecification": 10k updates
    "minigrid": ((32, 10_000), (32, 5_000)),
}

#: Where the paper's PATH runs switched to PATH:Active, as a fraction of the run; None: never within the run.
PAPER_SWITCH_POINTS: dict[str, float | None] = {
    "minigrid": None,  # Appendix "Two-Phase Validation on MiniGrid": "never switches ... within 20k updates"
    "bipedal": 0.4,  # Section 4.3 / Appendix "Hyperparameter ablation": the switch at 8k of 20k updates
    "leaper": 0.5,  # Appendix "Leaper": "a phase shift after 500 PPO updates" of 1000
}

#: how a budget below the paper's sets PATH's switch (module docstring, "The switch")
SWITCH_RULES = ("fraction", "count")

#: the smallest scaled buffer, in batches (see the module docstring, "Clamping")
MIN_BUFFER_BATCHES = 4


class BudgetWarning(UserWarning):
    """A scaled curriculum setting had to be clamped: the run cannot keep the paper's draws per slot."""


def register_paper_budget(column: str, budget: tuple[int, int], *, replace: bool = False) -> None:
    """Record the ``(workers, PPO updates)`` a new column's hyperparameters belong to (``register_column``)."""
    if column in PAPER_BUDGETS and not replace and PAPER_BUDGETS[column] != tuple(budget):
        raise ValueError(f"column {column!r} already has the paper budget {PAPER_BUDGETS[column]}")
    ok = isinstance(budget, tuple | list) and len(budget) == 2 and all(
        isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in budget)
    if not ok:
        raise ValueError(f"a paper budget is (workers, PPO updates), two integers >= 1; got {budget!r}")
    PAPER_BUDGETS[column] = (int(budget[0]), int(budget[1]))


def budget_fraction(env: str, batch_size: int | None, updates: int | None) -> float:
    """``f = B * U / (B_paper * U_paper)`` for column ``env``; 1.0 when either is None.

    Raises ValueError when a budget is given for a column without a paper budget: scaling would silently be
    off (register one with :func:`register_paper_budget`, or ``pathcl.register_env(..., paper_budget=)``)."""
    if batch_size is None or updates is None:
        return 1.0
    if env not in PAPER_BUDGETS:
        raise ValueError(f"curriculum column {env!r} has no paper budget to scale from; known: "
                         f"{', '.join(sorted(PAPER_BUDGETS))}; pass paper_budget=(workers, updates) to "
                         "pathcl.register_env (or pathcl.curricula.register_column)")
    b0, u0 = PAPER_BUDGETS[env]
    for name, value in (("batch_size", batch_size), ("updates", updates)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1 or None, got {value!r}")
    return (batch_size * updates) / (b0 * u0)


def curriculum_updates(total_steps: int, batch_size: int, *, rollout_steps: int | None = None,
                       episode_steps: float | None = None) -> int:
    """U for :func:`scale_hparams` / ``paper_hparams(updates=)``: the curriculum updates of a run of
    ``total_steps`` environment steps (all workers together) on ``batch_size`` workers (module docstring, the unit
    of U).

    Give exactly one of ``rollout_steps`` (``switch="rollout"``: steps per worker per rollout, SB3's ``n_steps``;
    U is the PPO update count ``total_steps // (batch_size * rollout_steps)``) or ``episode_steps``
    (``switch="episode"``: the expected mean episode length in steps; U = ``total_steps // (batch_size *
    episode_steps)``, the number of completed batches of B episodes). At least 1.
    """
    if (rollout_steps is None) == (episode_steps is None):
        raise ValueError("give exactly one of rollout_steps (switch='rollout': steps per worker per rollout) or "
                         "episode_steps (switch='episode': the expected mean episode length in steps)")
    for name, value in (("total_steps", total_steps), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    per = rollout_steps if rollout_steps is not None else episode_steps
    name = "rollout_steps" if rollout_steps is not None else "episode_steps"
    if isinstance(per, bool) or not isinstance(per, int | float) or not per > 0 or not math.isfinite(per):
        raise ValueError(f"{name} must be a number > 0, got {per!r}")
    return max(1, int(total_steps // (batch_size * per)))


def scale_hparams(env: str, hparams: dict[str, Any], *, batch_size: int | None = None,
                  updates: int | None = None, warn: bool = False, switch_rule: str = "count") -> dict[str, Any]:
    """The paper's ``hparams`` for ``env`` scaled to a budget of ``batch_size`` x ``updates`` (module rule).

    ``switch_rule`` (PATH's switch below the paper's budget, module docstring "The switch"): ``"count"``
    (default) scales Algorithm 2's T_switch with the buffer; ``"fraction"`` holds the paper's reported switch point
    (:data:`PAPER_SWITCH_POINTS`) as a fraction of the run. A column without a reported point uses ``"count"``.
    The resolved rule is written into the result (``switch_rule``) for curricula that have a switch.

    Returns a new dict (keys the rule does not know unchanged). With ``warn=True``, warns with
    :class:`BudgetWarning` (at the caller's line) when the buffer floor binds: a paper sweep at the cpu scale asks
    for it, where the clamp means "not a reproduction" (:func:`pathcl.experiments.paper_sweeps.budget_notes`). A
    user's own budget is their experiment, not a smaller copy of the paper's: silent by default.
    :func:`budget_invariants` gives the record of a run.
    """
    out = dict(hparams)
    if switch_rule not in SWITCH_RULES:
        raise ValueError(f"switch_rule must be one of {', '.join(SWITCH_RULES)}, got {switch_rule!r}")
    f = budget_fraction(env, batch_size, updates)
    if f >= 1.0 or (batch_size, updates) in PAPER_REPORTED_BUDGETS.get(env, ()):
        return out
    b0, u0 = PAPER_BUDGETS[env]
    n0 = out.get("buffer_size")
    if n0 is not None:
        floor = min(n0, MIN_BUFFER_BATCHES * batch_size)
        n = max(round(n0 * f), floor, 1)
        if n == floor and round(n0 * f) < floor and warn:
            warnings.warn(
                f"{env}: the budget {batch_size} workers x {updates} updates is {f:.2%} of the paper's; the scaled "
                f"buffer ({n0} x {f:.4f} = {n0 * f:.1f}) is clamped to {n} ({MIN_BUFFER_BATCHES} batches), so each "
                f"slot is drawn {batch_size * updates / n:.0f} times instead of the paper's {b0 * u0 / n0:.0f}: "
                "not a reproduction of the paper's setting", BudgetWarning, stacklevel=caller_stacklevel())
        out["buffer_size"] = n
        if "switch_after" in out and out["switch_after"] is not None:
            out["switch_after"] = max(1, round(out["switch_after"] * n / n0)) if out["switch_after"] > 0 else 0
    if out.get("switch_check_interval") is not None:
        out["switch_check_interval"] = max(1, round(out["switch_check_interval"] * updates / u0))
    if out.get("top_k") is not None:
        out["top_k"] = max(1, round(out["top_k"] * batch_size / b0))
    if "switch_after" in out:
        rule = switch_rule if env in PAPER_SWITCH_POINTS else "count"
        if rule == "fraction":
            point = PAPER_SWITCH_POINTS[env]
            if point is None:  # the paper's runs never switched: neither does this one
                out["switch_after"] = None
            else:  # a forced switch at that fraction of the run: no terminated paths needed, first check there
                out["switch_after"], out["switch_check_interval"] = 0, max(1, round(point * updates))
        out["switch_rule"] = rule
    return out


def budget_invariants(hparams: dict[str, Any], *, batch_size: int, updates: int) -> dict[str, Any]:
    """The quantities the rule holds fixed, for a run's record and reports.

    ``draws_per_slot`` = B * U / N (PATH:Random pointer draws, or PLR-style replay draws at replay rate 1);
    ``replays_per_slot`` = that times ``replay_rate`` where the curriculum has one; ``switch_checks`` = U /
    switch_check_interval; ``switch_after_per_pointer`` = T_switch / N.
    """
    out: dict[str, Any] = {"batch_size": batch_size, "updates": updates}
    n = hparams.get("buffer_size")
    if n:
        out["draws_per_slot"] = batch_size * updates / n
        if hparams.get("replay_rate") is not None:
            out["replays_per_slot"] = out["draws_per_slot"] * hparams["replay_rate"]
        if hparams.get("switch_after") is not None:
            out["switch_after_per_pointer"] = hparams["switch_after"] / n
    if hparams.get("switch_check_interval"):
        out["switch_checks"] = updates / hparams["switch_check_interval"]
    if hparams.get("top_k"):
        out["paths_per_anchor"] = batch_size / hparams["top_k"]
    return {k: (round(v, 4) if isinstance(v, float) and math.isfinite(v) else v) for k, v in out.items()}
