"""The MiniGrid maze (paper Section 4.1) as the commands see it; its parts live in :mod:`pathcl.train.maze`
(trainer), :mod:`pathcl.evaluate.maze` (suites) and :mod:`pathcl.envs.maze` (environment and level family)."""

from __future__ import annotations

from pathcl.environments import BenchSpec, Environment, ReportSpec, SweepKnobs

__all__ = ["Maze"]


class Maze(Environment):
    """The MiniGrid maze: the student of dcd / JaxUED, PATH over block-adding DAG edges."""

    title = "the MiniGrid maze"
    trainer = "pathcl.train.maze"
    suites = "pathcl.evaluate.maze"
    curriculum_column = "minigrid"
    eval_sizes = (100, 1000)  # Appendix C.1: 100 episodes per robustness layout, 1000 generalization layouts
    eval_size_names = ("robustness episodes per layout", "generalization layouts")
    policies = {"oracle": "pathcl.evaluate.maze:oracle_policy", "random": "pathcl.evaluate.maze:random_policy"}
    # checkpoints are kept at every evaluation and phase change: the points other runs branch from
    init_from = "branch"
    bench = BenchSpec(function="pathcl.train.maze:benchmark", help="maze training throughput (rollout + PPO update)",
                      updates=5, updates_help="timed updates after compilation")
    sweep = SweepKnobs(
        # 1600 updates keep the 20 runs of a cpu-scale main within an afternoon of a 2-core CPU (the measured
        # times: results/maze-cpu/main); 1600 also divides into the paper sweeps' budgets (1/2, 1/4, 2/5, 1/20).
        # 5 evaluations per run: both suites cost about as much as 15 updates, so the curve is cheap to draw
        cpu_updates=1600, cpu_evals=5,
        # the paper ablates the walker only; the same ratios around the maze defaults (eps_es 0.7, eps_p 25)
        early_stop=(("es0.7-p25", 0.7, 25, "PATH^25_0.7"), ("es0.7-p38", 0.7, 38, "PATH^38_0.7"),
                    ("es0.5-p25", 0.5, 25, "PATH^25_0.5"), ("es0.9-p25", 0.9, 25, "PATH^25_0.9"),
                    ("esnone-p25", None, 25, "PATH^25_None")))
    report = ReportSpec(
        task_key="solved_rate", task_name="solved rate", task_noun="layout", digits=2, normalized_scores=False,
        score_name="solved rate", robustness_label="tab:mg_envwise_solved", generalization_label="tab:mg_solved_rates",
        paper_tables=("tab:mg_envwise_solved", "tab:mg_solved_rates", "tab:perturb_mg", "tab:mg_shortened"),
        train_plot_keys=(("level_blocks", "blocks (sampled levels)"),
                         ("level_shortest_path", "shortest path (sampled levels)"),
                         ("mean_return", "training return")))
    #: wall seconds per PPO update of one cpu-preset run, one run per core, for ``pathcl sweep --dry-run``'s
    #: estimate (measured by ``benchmarks/maze_throughput.py``; its docstring says where)
    seconds_per_update = {"cpu": 0.3}
