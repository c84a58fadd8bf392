"""Leaper's suites (pathcl.evaluate.leaper) and every command on Leaper through the registry, at tiny sizes."""

from __future__ import annotations

import json

import pytest

from pathcl.cli import main
from pathcl.envs.leaper import LeaperFamily, LeaperParams
from pathcl.evaluate import leaper as L

# tiny runs sit far below the paper's budget: the curriculum columns' values clamp and say so (a smoke test, known)
pytestmark = pytest.mark.filterwarnings("ignore::pathcl.curricula.budget.BudgetWarning")


def test_scripted_planner_solves_the_source_bucket_and_random_is_a_floor():
    family = LeaperFamily()
    source = list(family.pools[(0, 0, 0, 0)])
    buckets = [family.bucket(lv) for lv in source]
    planner = L.scripted_policy(LeaperParams(max_episode_steps=300))  # it solves in ~50 steps
    res = L.evaluate_levels(planner, source, buckets, episodes=1)
    assert res["solved_rate"] >= 0.75 and res["solved_rate_argmax"] >= 0.75
    assert res["solved_rate_by_tier"]["n_road"] == {"0": res["solved_rate"]}  # one tier: the source bucket
    rnd = L.run_suites(L.random_policy(), "generalization", episodes=2, layouts=8, max_steps=300)["generalization"]
    assert rnd["solved_rate"] <= 0.25 and rnd["levels"] == 8 and rnd["episodes_per_level"] == 2
    assert rnd["mean_return"] == pytest.approx(10 * rnd["solved_rate"])


def test_the_scripted_planner_plays_one_episode_per_level_with_the_numbers_of_all():
    """Its episodes on a level are all the same one, so the evaluation plays one per level (issue 25 item 6)."""
    from dataclasses import replace

    import numpy as np

    from pathcl.envs.leaper import paper_dataset

    levels = list(paper_dataset().test[:2])
    planner = L.scripted_policy(LeaperParams(max_episode_steps=60))
    assert planner.same_every_episode and not L.random_policy().same_every_episode
    once = L.play(planner, levels, 3)  # the batched planner path (play_planner_levels)
    # 3 sampled + 1 argmax per level in the per-step pool with the plainly written planner
    reference = L.scripted_policy(LeaperParams(max_episode_steps=60), reference=True)
    every = L.play(replace(reference, same_every_episode=False), levels, 3)
    assert once.keys() == every.keys() and once["success"].shape == (2, 3)
    for k in once:
        np.testing.assert_array_equal(once[k], every[k], err_msg=k)


def test_the_prefix_tree_planner_scores_every_candidate_as_the_plain_one():
    """planner_action's prefix tree with shared spawn draws gives each candidate the score, to the bit, of
    planner_action_reference's candidate-by-candidate simulation: on start states, mid-hop states, states after
    deaths and resets (random actions), and states whose 24-step horizon crosses the time limit (30 steps)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from pathcl.envs.leaper import build_level_arrays, paper_dataset, transition
    from pathcl.envs.leaper import policies as P
    from pathcl.envs.leaper.env import _start_state

    params = LeaperParams(max_episode_steps=30)
    data = paper_dataset()
    arrays = build_level_arrays(list(data.train[:6]) + list(data.test[:6]))
    cands = jnp.asarray(P._candidates(4))

    @jax.jit
    def both(states):
        ref = jax.vmap(lambda s: jax.vmap(P._score, in_axes=(None, None, 0))(params, s, cands))(states)
        tree = jax.vmap(lambda s: P._tree_scores(params, s, 4))(states)
        acts = (jax.vmap(P.planner_action_reference, in_axes=(None, 0))(params, states),
                jax.vmap(P.planner_action, in_axes=(None, 0))(params, states))
        return ref, tree, acts

    @jax.jit
    def advance(states, key):  # 5 random steps: new times, hops under way, some episodes ended and reset
        def body(s, k):
            a = jax.random.randint(k, s.t.shape, 0, 15)
            return jax.vmap(transition, in_axes=(None, 0, 0))(params, s, a)[0], None
        return jax.lax.scan(body, states, jax.random.split(key, 5))[0]

    states = jax.vmap(_start_state)(arrays)
    key = jax.random.PRNGKey(3)
    seen_t, mid_hop = set(), 0
    for _ in range(6):
        ref, tree, (a_ref, a_tree) = both(states)
        np.testing.assert_array_equal(np.asarray(tree), np.asarray(ref))
        np.testing.assert_array_equal(np.asarray(a_tree), np.asarray(a_ref))
        seen_t |= set(np.asarray(states.t).tolist())
        mid_hop += int(np.sum((np.asarray(states.vx) != 0) | (np.asarray(states.vy) != 0)))
        key, k = jax.random.split(key)
        states = advance(states, k)
    assert max(seen_t) + 24 > params.max_episode_steps and mid_hop > 0  # the horizon crossed the limit


#: run_suites' 400 levels are the 300 training levels then the 100 test levels; these five, at the default time
#: limit (1000 steps): the longest episode of the 400, three that die, a short one. (success, return, length)
#: of the per-step pool with planner_action_reference, computed once (it costs minutes of CPU)
_REFERENCE_EPISODES = {("test", 8): (True, 10.0, 561), ("test", 17): (False, 0.0, 109),
                       ("train", 128): (False, 0.0, 53), ("train", 233): (False, 0.0, 275),
                       ("test", 9): (True, 10.0, 68)}


def test_the_batched_planner_evaluation_has_the_reference_episodes():
    """play_planner_levels (what run_suites uses for the scripted policy) gives, level by level, the success,
    return and length of the per-step pool with the plainly written planner, at the full time limit."""
    from pathcl.envs.leaper import paper_dataset

    data = paper_dataset()
    levels = [getattr(data, part)[i] for part, i in _REFERENCE_EPISODES]
    res = L.play(L.scripted_policy(), levels, 2)
    got = [(bool(s), float(r), int(n)) for s, r, n in zip(res["success"][:, 0], res["returns"][:, 0],
                                                           res["lengths"][:, 0], strict=True)]
    assert got == list(_REFERENCE_EPISODES.values())
    assert (res["success"][:, 1] == res["success"][:, 0]).all()
    assert (res["argmax_success"] == res["success"][:, 0]).all()


def test_results_shape_json_markdown_and_png(tmp_path):
    res = L.run_suites(L.random_policy(), "all", episodes=1, layouts=2, max_steps=50,
                       png=lambda name: tmp_path / f"{name}.png")
    assert set(res) == {"robustness", "generalization"}
    gen, rob = res["generalization"], res["robustness"]
    assert (gen["set"], gen["levels"], rob["set"], rob["levels"]) == ("paper-test", 2, "paper-train", 6)
    for part in (gen, rob):
        assert set(part["solved_rate_by_tier"]) == {"max_car_speed", "max_log_speed", "n_road", "n_water"}
        assert all(0 <= v <= 1 for v in part["tasks"].values())
        assert len(part["per_level"]["bucket"]) == part["levels"] and max(part["per_level"]["solved"]) <= 1
    assert (tmp_path / "generalization.png").is_file() and gen["png"].endswith("generalization.png")
    json.loads(json.dumps(res))
    md = L.markdown_table(res)
    assert "Test levels" in md and "Training levels" in md and "| water lanes |" in md and "Green frame" in md
    assert L.run_suites(L.random_policy(), "robustness", episodes=1, layouts=1, max_steps=20).keys() == {"robustness"}
    with pytest.raises(ValueError, match="100 test levels"):
        L.run_suites(L.random_policy(), "generalization", layouts=101)


def _tiny_cpu_preset(monkeypatch):
    """The cli runs the real cpu preset path; only the student and the rollout are made tiny."""
    from pathcl.train import leaper as T

    tiny = T.TrainConfig.from_preset(
        "cpu", log_interval=1, eval_interval=1, checkpoint_interval=1,
        ppo={"num_workers": 4, "rollout_len": 16, "epochs": 1, "minibatches": 2},
        network={"channels": (4,), "hidden": 16, "blocks": 1, "downsample": 1}, leaper={"obs_size": 9})
    monkeypatch.setitem(T.PRESETS, "cpu", tiny)


def test_commands_on_leaper(monkeypatch, tmp_path, capsys):
    _tiny_cpu_preset(monkeypatch)
    run = tmp_path / "run"
    assert main(["train", "leaper", "--curriculum", "dr", "--updates", "2", "--preset", "cpu", "--out", str(run),
                 "--eval-episodes", "1", "--eval-layouts", "2"]) == 0
    final = json.loads((run / "eval" / "update_2.json").read_text())
    assert final["env"] == "leaper" and final["generalization"]["levels"] == 2
    assert (run / "eval" / "update_1.json").is_file()
    capsys.readouterr()
    assert main(["eval", str(run), "--episodes", "1", "--layouts", "2", "--max-steps", "50", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["policy"] == "trained" and res["generalization"]["policy"] == "trained"
    # kept under the evaluation's own name (checkpoint update and settings), beside its JSON and markdown
    assert len(list((run / "eval").glob("final_update_2_*_generalization.png"))) == 1
    assert main(["eval", "--env", "leaper", "--episodes", "1", "--layouts", "1", "--max-steps", "20", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["policy"] == "random" and res["robustness"]["levels"] == 3  # the first policy is the default
    assert main(["eval", "--env", "leaper", "--policy", "scripted", "--suite", "generalization", "--episodes", "1",
                 "--layouts", "1", "--max-steps", "10"]) == 0
    assert "scripted policy, 1 levels" in capsys.readouterr().out
    assert main(["bench", "leaper", "--preset", "cpu", "--updates", "1", "--json"]) == 0
    bench = json.loads(capsys.readouterr().out)
    assert bench["raw_env_steps_per_s"] > 0 and bench["train_env_steps_per_s"] > 0 and bench["num_workers"] == 4
    out = tmp_path / "report"
    assert main(["report", str(run), "--out", str(out), "--paper", "--no-plots"]) == 0
    md = (out / "report.md").read_text()
    assert "## leaper" in md and "### Solved rate by bucket tier (test levels)" in md
    assert "Solved rate (sampled, 10 episodes per level) (100 test levels)" in md
    assert "Solved rate (sampled, 10 episodes per level) (training levels)" in md
    assert "tab:leaper_results" in md and "| DR | " in md  # ours beside the paper's DR 0.57
    assert "0.57 ± 0.13" in md


def test_paper_sweeps_dry_run(tmp_path, capsys):
    for preset, runs in (("main", 20), ("components", 15), ("short-horizon", 30), ("early-stop", 25)):
        assert main(["sweep", "--preset", preset, "--env", "leaper", "--scale", "cpu", "--dry-run", "--out",
                     str(tmp_path / preset)]) == 0
        text = capsys.readouterr().out
        assert f"{runs} runs" in text, text
        assert not (tmp_path / preset).exists()
    from pathcl.experiments import paper_sweeps

    main_cfg = paper_sweeps.paper_sweep("main", "cpu", "leaper")["sweep"]
    assert (main_cfg["updates"], main_cfg["eval_interval"], main_cfg["preset"]) == (1000, 200, "cpu")
    assert paper_sweeps.paper_sweep("short-horizon", "cpu", "leaper")["sweep"]["updates"] == 500


@pytest.mark.parametrize("argv, words", [
    (["eval", "--env", "leaper", "--layouts", "101"], "100 test levels"),
    (["eval", "--env", "leaper", "--policy", "oracle"], "choose trained, random, scripted"),
    (["train", "leaper", "--curriculum", "nosuch", "--updates", "2", "--out", "X"], "unknown curriculum"),
    (["eval", "NOSUCHDIR"], "does not exist"),
])
def test_bad_input_is_one_line_and_exit_2(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "X").exists()

