"""The contextual Procgen Leaper (paper Appendix "Leaper") as the commands see it; its parts live in
:mod:`pathcl.train.leaper` (trainer), :mod:`pathcl.evaluate.leaper` (suites) and :mod:`pathcl.envs.leaper`
(environment and level family)."""

from __future__ import annotations

from pathcl.environments import BenchSpec, Environment, ReportSpec, SweepKnobs

__all__ = ["Leaper"]


class Leaper(Environment):
    """Leaper: the PLR paper's Procgen student, PATH over bucket-tier DAG edges of the shipped training levels.

    Its suites have no hand-made robustness suite: ``"generalization"`` is the paper's headline, the solved rate
    on the 100 held-out test levels (10 sampled episodes per level, also argmax: 1 episode per level, and by bucket
    tier), and ``"robustness"`` the same measurements on the 300 training levels. Its report reads the per-task
    values (the test levels' solved rate by tier on each of the four bucket axes) from ``generalization``
    (``ReportSpec.task_suite``) and shows both level sets in the generalization table."""

    title = "the Procgen Leaper"
    trainer = "pathcl.train.leaper"
    suites = "pathcl.evaluate.leaper"
    curriculum_column = "leaper"
    # docs/leaper.md section 9: 10 sampled episodes per level (and 1 argmax), 100 test levels (and 300 training)
    eval_sizes = (10, 100)
    eval_size_names = ("sampled episodes per level", "test levels (x3 training levels, at most 300)")
    policies = {"random": "pathcl.evaluate.leaper:random_policy", "scripted": "pathcl.evaluate.leaper:scripted_policy"}
    bench = BenchSpec(function="pathcl.train.leaper:benchmark",
                      help="Leaper throughput: raw env steps/s (32 envs, random actions, rendering included), "
                           "training steps/s, rollout and update time",
                      updates=3, updates_help="timed rollout + PPO updates after a warm-up update")
    sweep = SweepKnobs(
        # the paper's own budget, 1000 PPO updates of 32 workers x 256 steps, also at the cpu scale (the cpu
        # trainer preset changes the student only); 5 evaluations per run on the full suites, 4400 episodes
        # (100 test + 300 training levels x 11): with the frog-window student they cost a fraction of the training
        # (seconds_per_evaluation below)
        cpu_updates=1000, cpu_evals=5,
        # around the paper's eps_es 10 / eps_p 20 (Appendix "Leaper"). Returns are 0 or 10 per episode, so a mean
        # return above 10 never happens: the thresholds go down (7.5, 5), not up; eps_p x1.5
        early_stop=(("es10-p20", 10.0, 20, "PATH^20_10"), ("es10-p30", 10.0, 30, "PATH^30_10"),
                    ("es7.5-p20", 7.5, 20, "PATH^20_7.5"), ("es5-p20", 5.0, 20, "PATH^20_5"),
                    ("esnone-p20", None, 20, "PATH^20_None")))
    report = ReportSpec(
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
                         ("solved_rate", "training solved rate"), ("mean_return", "training return")))
    #: wall seconds per PPO update of one cpu-preset run (the frog-window student), one run per core, for ``pathcl
    #: sweep --dry-run``'s estimate, from the cpu-scale ``main`` sweep (``results/leaper-cpu/main/README.md``, "Cost")
    seconds_per_update = {"cpu": 0.3}
    #: wall seconds of one evaluation (100 test + 300 training levels x 11 episodes, one core) in that sweep, of a
    #: student that solves about a third of its episodes; one that idles plays every episode to the 1000-step limit
    #: and takes more than twice as long
    seconds_per_evaluation = 25.0
