"""The budget-scaling rule (pathcl.curricula.budget) and the baseline settings it feeds."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pathcl.curricula import NAMES, curriculum_updates, make_curriculum, paper_hparams
from pathcl.curricula.budget import BudgetWarning, budget_fraction, budget_invariants
from pathcl.curricula.columns import COLUMNS
from pathcl.dag import ExplicitDAG


@pytest.mark.parametrize("env", ["minigrid", "bipedal", "leaper"])
@pytest.mark.parametrize("curriculum", NAMES)
def test_paper_values_untouched_without_or_at_the_paper_budget(env, curriculum):
    paper = COLUMNS[env][curriculum]
    assert paper_hparams(env, curriculum) == paper
    b, u = {"bipedal": (16, 20_000), "leaper": (32, 1000)}.get(env, (32, 20_000))
    assert paper_hparams(env, curriculum, batch_size=b, updates=u) == paper
    assert paper_hparams(env, curriculum, batch_size=2 * b, updates=u) == paper  # above the budget: unchanged
    assert paper_hparams(env, curriculum, batch_size=b) == paper  # half a budget is no budget


def test_cpu_maze_budget_scales_buffers_switch_and_top_k():
    hp = paper_hparams("minigrid", "path", batch_size=16, updates=1600, switch_rule="count")
    # f = 16 * 1600 / (32 * 20000) = 0.04
    assert budget_fraction("minigrid", 16, 1600) == pytest.approx(0.04)
    assert hp["buffer_size"] == 160 and hp["switch_after"] == 8 and hp["switch_check_interval"] == 80
    assert hp["top_k"] == 4
    # per-draw rules stay the paper's
    for key in ("eps_es", "eps_p", "replay_rate", "temperature", "staleness"):
        assert hp[key] == COLUMNS["minigrid"]["path"][key]
    assert paper_hparams("minigrid", "robust-plr", batch_size=16, updates=1600)["buffer_size"] == 160
    assert paper_hparams("minigrid", "accel", batch_size=16, updates=1600)["buffer_size"] == 160


def test_invariants_equal_at_both_scales():
    paper = budget_invariants(paper_hparams("minigrid", "path"), batch_size=32, updates=20_000)
    cpu = budget_invariants(paper_hparams("minigrid", "path", batch_size=16, updates=1600, switch_rule="count"),
                            batch_size=16, updates=1600)
    for key in ("draws_per_slot", "replays_per_slot", "switch_after_per_pointer", "switch_checks", "paths_per_anchor"):
        assert cpu[key] == pytest.approx(paper[key]), key
    assert paper["draws_per_slot"] == 160


def test_path_switches_by_algorithm_2_by_default_and_at_the_papers_points_when_asked():
    # a user's budget (an SB3 run: 8 envs x 293 PPO updates): Algorithm 2's count trigger, T_switch scaled with N
    user = paper_hparams("minigrid", "path", batch_size=8, updates=293)
    assert user["switch_rule"] == "count" and user["switch_after"] >= 1 and user["switch_check_interval"] >= 1
    count = paper_hparams("minigrid", "path", batch_size=16, updates=1600)
    assert (count["switch_after"], count["switch_check_interval"], count["switch_rule"]) == (8, 80, "count")
    # the paper's reported points (the paper sweeps): the maze's PATH never switched within 20k updates
    hp = paper_hparams("minigrid", "path", batch_size=16, updates=1600, switch_rule="fraction")
    assert hp["switch_after"] is None and hp["switch_rule"] == "fraction"
    # walker: at 8k of 20k, Leaper: at 500 of 1000 - forced at that fraction of a shorter run
    walker = paper_hparams("bipedal", "path", batch_size=16, updates=5000, switch_rule="fraction")
    assert (walker["switch_after"], walker["switch_check_interval"]) == (0, 2000)
    leaper = paper_hparams("leaper", "path", batch_size=32, updates=500, switch_rule="fraction")
    assert (leaper["switch_after"], leaper["switch_check_interval"]) == (0, 250)
    for rule in ("fraction", "count"):
        paper = paper_hparams("minigrid", "path", batch_size=32, updates=20_000, switch_rule=rule)
        assert paper == COLUMNS["minigrid"]["path"]
    assert "switch_rule" not in paper_hparams("minigrid", "robust-plr", batch_size=16, updates=1600)  # no switch to set
    with pytest.raises(ValueError, match="switch_rule"):
        paper_hparams("minigrid", "path", batch_size=16, updates=1600, switch_rule="sometimes")


def test_a_path_that_never_switches_stays_random_draw_for_draw():
    g = chain(30)
    never = make_curriculum("path", g, batch_size=4, seed=3, buffer_size=8, eps_p=2, switch_after=None,
                            switch_check_interval=1)
    rand = make_curriculum("path-random", g, batch_size=4, seed=3, buffer_size=8, eps_p=2)
    rng = np.random.default_rng(0)
    for _ in range(200):
        a, b = never.sample(), rand.sample()
        assert a.levels == b.levels and list(a.slots) == list(b.slots)
        returns = rng.random(4)
        for cur, batch in ((never, a), (rand, b)):
            cur.update(batch, returns=returns, scores=returns, episodes=np.ones(4, dtype=int))
    assert never.stats()["phase"] == "random" and never.stats()["terminated_paths"] > 0


def test_the_run_config_takes_the_rule_from_set():
    from pathcl.train.maze import TrainConfig

    default = TrainConfig.from_preset("cpu", curriculum="path", updates=1600).resolved().curriculum_hparams
    assert (default["switch_after"], default["switch_rule"]) == (8, "count")
    paper = TrainConfig.from_preset("cpu", curriculum="path", updates=1600,
                                    curriculum_hparams={"switch_rule": "fraction"}).resolved().curriculum_hparams
    assert paper["switch_after"] is None and paper["switch_rule"] == "fraction"


def test_infeasible_budget_is_clamped_silently_unless_a_warning_is_asked_for_at_the_callers_line():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a user's own budget: no warning
        quiet = paper_hparams("bipedal", "path", batch_size=8, updates=200, switch_rule="count")
    with pytest.warns(BudgetWarning, match="not a reproduction") as caught:
        # f = 1/200: 1000 * f = 5 < 4 batches
        hp = paper_hparams("bipedal", "path", batch_size=8, updates=200, switch_rule="count", warn=True)
    assert caught[0].filename == __file__  # the caller's line, not pathcl's
    assert hp == quiet
    assert hp["buffer_size"] == 32 and hp["switch_after"] == max(1, round(200 * 32 / 1000))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paper_hparams("bipedal", "path", batch_size=8, updates=200, warn=False)
        paper_hparams("minigrid", "path", batch_size=16, updates=1600)  # feasible: no warning


def test_leaper_column_is_the_appendix_and_needs_no_scaling_at_its_budget():
    hp = paper_hparams("leaper", "path", batch_size=32, updates=1000)
    assert (hp["buffer_size"], hp["eps_es"], hp["eps_p"]) == (30, 10.0, 20)
    assert (hp["switch_after"], hp["switch_check_interval"]) == (0, 500)  # "a phase shift after 500 PPO updates"
    assert paper_hparams("leaper", "robust-plr")["buffer_size"] == 30
    assert paper_hparams("leaper", "accel")["generator"] == "uniform"  # the easy bucket alone cannot fill the buffer


def test_buffer_smaller_than_the_batch_replays():
    """Leaper's paper setting: 30 levels for 32 workers (draws with replacement)."""
    g = chain(100)
    cur = make_curriculum("robust-plr", g, batch_size=32, seed=0, buffer_size=30, replay_rate=1.0)
    kinds = []
    for _ in range(4):
        batch = cur.sample()
        kinds.append(batch.kind)
        cur.update(batch, returns=np.zeros(32), scores=np.random.default_rng(1).random(32),
                   episodes=np.ones(32, dtype=int))
    assert kinds[0] == "new" and "replay" in kinds and cur.fill == 30
    path = make_curriculum("path", g, batch_size=32, seed=0, **paper_hparams("leaper", "path"))
    batch = path.sample()
    assert len(batch.levels) == 32 and batch.slots.max() < 30


def test_bad_budget_is_a_value_error():
    with pytest.raises(ValueError, match="updates"):
        paper_hparams("minigrid", "path", batch_size=16, updates=0)


def test_run_config_records_the_scaled_values():
    from pathcl.train.maze import TrainConfig

    cfg = TrainConfig.from_preset("cpu", curriculum="path", updates=1600).resolved()
    assert cfg.curriculum_hparams["buffer_size"] == 160 and cfg.curriculum_hparams["switch_check_interval"] == 80
    explicit = TrainConfig.from_preset("cpu", curriculum="path", updates=1600,
                                       curriculum_hparams={"buffer_size": 640}).resolved()
    assert explicit.curriculum_hparams["buffer_size"] == 640  # explicit values win over the rule
    paper = TrainConfig.from_preset("paper", curriculum="path").resolved()
    assert paper.curriculum_hparams["buffer_size"] == 4000 and paper.curriculum_hparams["switch_after"] == 200


# --- baselines as dcd runs them -----------------------------------------------------------------------------
def chain(n: int) -> ExplicitDAG:
    return ExplicitDAG([(i, i + 1) for i in range(n)])


def test_plr_evicts_the_argmin_of_the_replay_distribution():
    """dcd's replay_support priority: a stale low-score entry can outlive a fresh one of the same score."""
    g = chain(1000)
    cur = make_curriculum("plr", g, batch_size=1, seed=0, buffer_size=3, replay_rate=0.0, staleness=0.5,
                          score_transform="rank")
    for level, score in [(5, 0.5), (6, 0.2), (7, 0.2)]:
        cur._insert(level, score)
    cur.last_sampled[:] = [3, 0, 9]  # level 6 is stale, level 7 was just sampled
    cur.clock = 10
    batch = cur.sample()
    assert batch.kind == "new"
    cur.update(batch, returns=np.zeros(1), scores=np.array([0.3]), episodes=np.ones(1, dtype=int))
    assert 7 not in cur.levels and 6 in cur.levels  # "score" eviction would have removed 6 (older tie)
    score_cur = make_curriculum("plr", g, batch_size=1, seed=0, buffer_size=3, replay_rate=0.0, staleness=0.5,
                                eviction="score")
    for level, score in [(5, 0.5), (6, 0.2), (7, 0.2)]:
        score_cur._insert(level, score)
    score_cur.last_sampled[:] = [3, 0, 9]
    score_cur.clock = 10
    batch = score_cur.sample()
    score_cur.update(batch, returns=np.zeros(1), scores=np.array([0.3]), episodes=np.ones(1, dtype=int))
    assert 6 not in score_cur.levels and 7 in score_cur.levels


def test_robust_plr_takes_no_gradient_on_new_levels():
    cur = make_curriculum("robust-plr", chain(1000), batch_size=2, seed=0, buffer_size=4, replay_rate=0.5)
    kinds = set()
    for _ in range(40):
        batch = cur.sample()
        kinds.add((batch.kind, batch.train))
        cur.update(batch, returns=np.zeros(2), scores=np.random.default_rng(0).random(2),
                   episodes=np.ones(2, dtype=int))
    assert kinds == {("new", False), ("replay", True)}


# the test fills the buffer by hand; built on a one-source chain, ACCEL rightly warns that it could not fill it
@pytest.mark.filterwarnings("ignore::pathcl.curricula.CurriculumWarning")
def test_accel_easy_edit_base_is_dcds_rule():
    """dcd adversarial_runner.py: the 4 replayed levels with the smallest (mean return - score), B/4 times."""
    g = ExplicitDAG([(i, i + 1) for i in range(100)])
    cur = make_curriculum("accel", g, batch_size=8, seed=0, buffer_size=8, replay_rate=1.0, edit_base="easy")
    levels = [10, 20, 30, 40, 50, 60, 70, 80]
    for lv in levels:
        cur._insert(lv, 0.5)
    batch = cur.sample()
    assert batch.kind == "replay"
    batch.slots = np.arange(8)
    batch.levels = list(levels)
    returns = np.array([0.9, 0.1, 0.8, 0.2, 0.7, 0.3, 0.6, 0.0])
    scores = np.zeros(8)
    cur.update(batch, returns=returns, scores=scores, episodes=np.ones(8, dtype=int))
    assert cur._to_edit == [80, 20, 40, 60] * 2
    assert COLUMNS["minigrid"]["accel"]["edit_base"] == "easy" and COLUMNS["bipedal"]["accel"]["edit_base"] == "easy"
    batch_base = make_curriculum("accel", g, batch_size=8, seed=0, buffer_size=8, replay_rate=1.0)
    assert batch_base.edit_base == "batch"  # the class default: dcd's argparse default, JaxUED


def test_budgets_the_paper_reports_keep_the_papers_values():
    from pathcl.curricula.budget import PAPER_REPORTED_BUDGETS

    assert (32, 10_000) in PAPER_REPORTED_BUDGETS["minigrid"] and (32, 5_000) in PAPER_REPORTED_BUDGETS["minigrid"]
    paper = paper_hparams("minigrid", "path")
    for updates in (5_000, 10_000):
        assert paper_hparams("minigrid", "path", batch_size=32, updates=updates) == paper
    # the same number of updates with other workers is another budget, and is scaled
    assert paper_hparams("minigrid", "path", batch_size=16, updates=10_000)["buffer_size"] == 1000


def test_curriculum_updates_counts_batches_of_draws_in_either_mode():
    """U is the curriculum's own updates: PPO updates per rollout, completed batches of B episodes per episode."""
    assert curriculum_updates(500_000, 8, rollout_steps=128) == 488
    assert curriculum_updates(500_000, 8, episode_steps=10) == 6250
    assert curriculum_updates(10, 8, episode_steps=10) == 1  # at least one
    # scaled for the episodes it will really see, the buffer keeps the paper's draws per slot (maze: 160)
    hp = paper_hparams("minigrid", "path", batch_size=8, updates=curriculum_updates(500_000, 8, episode_steps=10))
    assert hp["buffer_size"] == 312 and 6250 * 8 / hp["buffer_size"] == pytest.approx(160, rel=0.01)
    assert hp["switch_check_interval"] == 312  # every 1/20 of the run, as Algorithm 2's 1000 of 20k


@pytest.mark.parametrize("kwargs, match", [
    ({}, "exactly one of rollout_steps"),
    ({"rollout_steps": 128, "episode_steps": 10}, "exactly one of rollout_steps"),
    ({"episode_steps": 0}, "episode_steps must be a number > 0"),
    ({"rollout_steps": float("nan")}, "rollout_steps must be a number > 0"),
])
def test_curriculum_updates_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        curriculum_updates(1000, 8, **kwargs)
