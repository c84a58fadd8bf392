"""The parametric BipedalWalker (paper Section 4.2) as the commands see it; its parts live in
:mod:`pathcl.train.bipedal` (trainer), :mod:`pathcl.evaluate.bipedal` (suites) and :mod:`pathcl.envs.bipedal`
(Gymnasium environment and level family)."""

from __future__ import annotations

from pathcl.environments import BenchOption, BenchSpec, Environment, ReportSpec, SweepKnobs

__all__ = ["Bipedal"]


class Bipedal(Environment):
    """The bipedal walker on parametric terrain: dcd's MLP student, PATH over terrain-parameter DAG edges."""

    title = "the bipedal walker"
    trainer = "pathcl.train.bipedal"
    suites = "pathcl.evaluate.bipedal"
    curriculum_column = "bipedal"
    eval_sizes = (128, 1000)  # Appendix C.2: 128 terrains per robustness class, 1000 generalization terrains
    eval_size_names = ("robustness terrains per class", "generalization terrains")
    policies = {"random": "pathcl.evaluate.bipedal:random_policy", "zero": "pathcl.evaluate.bipedal:zero_policy"}
    # the paper's "components" experiment: PATH's 8k checkpoint continued with PATH:Random
    init_from = "continue"
    bench = BenchSpec(function="pathcl.train.bipedal:benchmark",
                      help="walker throughput: raw env steps/s, training steps/s, update time",
                      updates=2, updates_help="timed updates after a warm-up update",
                      options=(BenchOption("--vector", "vector", ("sync", "async"),
                                           "vector env (default: the preset's, sync)"),))
    sweep = SweepKnobs(
        # 200 updates of the cpu trainer preset (3.2M env steps, 1/100 of the paper's budget) keep a cpu-scale run
        # short; an evaluation at the paper's sizes (768 robustness + 2 x 1000 generalization episodes of up to
        # 2000 steps, one process per run) would cost about as much as the training for a policy that survives the
        # whole horizon, hence 2 evaluations per run (half-way and the end) on smaller suites: 32 terrains per
        # robustness class (not 128) and 200 generalization terrains per set (not 1000). The times are in
        # benchmarks/bipedal_throughput.py. 200 divides into the paper sweeps' budgets (1/2, 1/4, 2/5, 1/20). At
        # this budget the budget rule clamps the curricula's buffers (BudgetWarning): the walker's cpu-scale
        # sweeps are a smoke test, not a reproduction.
        cpu_updates=200, cpu_evals=2, cpu_eval_sizes={"eval_episodes": 32, "eval_layouts": 200},
        # Appendix "Hyperparameter ablation": eps_es 100/150/200, eps_p 20/30, no early stop
        early_stop=(("es150-p20", 150.0, 20, "PATH^20_150"), ("es150-p30", 150.0, 30, "PATH^30_150"),
                    ("es100-p20", 100.0, 20, "PATH^20_100"), ("es200-p20", 200.0, 20, "PATH^20_200"),
                    ("esnone-p20", None, 20, "PATH^20_None")),
        components_from_switch=0.4)  # the paper: PATH:Random continues PATH's switch checkpoint, 8k of 20k
    report = ReportSpec(
        task_key="mean_return", task_name="return", task_noun="class", digits=1, normalized_scores=True,
        score_name="normalized return ([-100, 300] -> [0, 1])", robustness_label="tab:bw_envwise_returns",
        generalization_label="tab:bw_general_results",
        paper_tables=("tab:bw_envwise_returns", "tab:bw_general_results", "tab:perturb_bw"),
        # the walker's exact terrain axes and their maxima (pathcl.envs.bipedal.suites.EXACT_AXES,
        # GENERALIZATION_UPPER), written out so a report needs no Box2D install
        radar_axes=(("roughness", 10.0), ("pit_gap", 10.0), ("stump_height", 5.0), ("stair_height", 5.0),
                    ("stair_steps", 9.0)))
    #: wall seconds per PPO update of one cpu-preset run, for ``pathcl sweep --dry-run``'s estimate (measured by
    #: ``benchmarks/bipedal_throughput.py``; its docstring says where)
    seconds_per_update = {"cpu": 3.8}
