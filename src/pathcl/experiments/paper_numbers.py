"""The paper's published numbers, as labelled *reference values* for reports (never as results).

Each entry is keyed by the LaTeX label of the table it is copied from in
``PATH-active-curriculum-refinement.tex`` (an environment's registry entry lists its tables,
:attr:`pathcl.registry.ReportSpec.paper_tables`); values are ``(mean, standard error)`` pairs exactly as printed
(5 seeds, 20k PPO updates unless the table says otherwise; Leaper: 1000). Reports show them in a column or section
marked "paper (reference)", next to -- never instead of -- what the run directories hold.

Note on the tables' "Mean" rows: the printed standard error there is over the layouts / classes (the
spread of the per-task means), not over seeds; ``pathcl report`` writes both kinds of mean row.
"""

from __future__ import annotations

__all__ = ["PAPER", "CURRICULUM_COLUMNS", "reference"]

# Paper column names -> our curriculum names. The paper's "PLR" is Robust PLR (PLR-perp): it cites the robust-PLR
# paper and takes its baseline settings from the ACCEL paper, whose MiniGrid PLR configuration in
# facebookresearch/dcd (train_scripts/grid_configs/minigrid/60_blocks_uniform/mg_60b_uni_robust_plr.json) sets
# "no_exploratory_grad_updates": true, and its PLR runs cost twice DR's time (Appendix, compute: 100 h vs 50 h),
# what one scoring rollout per training rollout costs.
CURRICULUM_COLUMNS = {"DR": "dr", "PLR": "robust-plr", "ACCEL": "accel", "PATH": "path",
                      "PATH:ACTIVE": "path-active", "PATH:RANDOM": "path-random"}

_MG_LAYOUTS = ("NineRooms", "NineRoomsFewerDoors", "SixteenRooms", "SixteenRoomsFewerDoors", "SmallCorridor",
               "Labyrinth", "Labyrinth2", "Maze", "Maze2", "Maze3")
_MG_SOLVED = {  # columns: DR, PLR, ACCEL, PATH
    "NineRooms": ((1.00, 0.00), (0.88, 0.12), (1.00, 0.00), (1.00, 0.00)),
    "NineRoomsFewerDoors": ((0.58, 0.17), (0.99, 0.01), (0.88, 0.12), (1.00, 0.00)),
    "SixteenRooms": ((0.84, 0.16), (0.98, 0.02), (0.98, 0.02), (1.00, 0.00)),
    "SixteenRoomsFewerDoors": ((0.42, 0.18), (0.61, 0.18), (0.28, 0.19), (0.87, 0.13)),
    "SmallCorridor": ((1.00, 0.00), (0.99, 0.01), (1.00, 0.00), (1.00, 0.00)),
    "Labyrinth": ((0.60, 0.24), (1.00, 0.00), (0.58, 0.22), (1.00, 0.00)),
    "Labyrinth2": ((0.82, 0.18), (0.55, 0.23), (0.99, 0.01), (0.94, 0.06)),
    "Maze": ((0.33, 0.19), (0.60, 0.24), (0.79, 0.19), (1.00, 0.00)),
    "Maze2": ((0.23, 0.14), (0.59, 0.19), (1.00, 0.00), (1.00, 0.00)),
    "Maze3": ((0.80, 0.19), (0.75, 0.15), (0.86, 0.11), (0.99, 0.01)),
    "Mean": ((0.66, 0.09), (0.79, 0.06), (0.84, 0.07), (0.98, 0.01)),
}
_BW_RETURNS = {  # columns: DR, PLR, ACCEL, PATH
    "Basic": ((265.2, 27.2), (311.5, 2.2), (312.5, 4.9), (321.6, 1.1)),
    "Hardcore": ((31.5, 10.1), (81.8, 11.0), (183.6, 10.1), (240.5, 9.0)),
    "Roughness": ((66.8, 20.9), (123.5, 16.1), (230.6, 14.5), (266.9, 5.2)),
    "PitGap": ((21.5, 8.1), (38.1, 7.3), (39.1, 12.0), (229.6, 21.8)),
    "Stairs": ((37.5, 7.6), (44.2, 5.1), (53.7, 11.9), (177.6, 23.7)),
    "Stump": ((-19.9, 8.0), (19.5, 8.0), (93.4, 31.7), (238.9, 15.7)),
    "Mean": ((67.1, 41.3), (103.1, 44.3), (152.2, 44.3), (245.8, 19.3)),
}
_COLS4 = ("dr", "robust-plr", "accel", "path")


def _by_column(rows: dict[str, tuple]) -> dict[str, dict[str, tuple[float, float]]]:
    return {cur: {task: vals[i] for task, vals in rows.items()} for i, cur in enumerate(_COLS4)}


PAPER: dict[str, dict] = {
    # Appendix C.1.1: maze robustness solved rate per layout, 20k updates, 100 stochastic episodes per layout.
    "tab:mg_envwise_solved": {
        "suite": "robustness", "metric": "solved_rate", "updates": 20000,
        "values": _by_column(_MG_SOLVED)},
    # Section 4.1: maze generalization solved rate, 1000 uniform valid layouts, deterministic policy.
    "tab:mg_solved_rates": {
        "suite": "generalization", "metric": "solved_rate", "updates": 20000,
        "values": {"dr": {"solved_rate": (0.950, 0.0)}, "robust-plr": {"solved_rate": (0.977, 0.0)},
                   "accel": {"solved_rate": (0.976, 0.0)}, "path": {"solved_rate": (0.994, 0.0)}}},
    # Appendix C.2.1: BipedalWalker robustness mean return per class, 128 terrains per class.
    "tab:bw_envwise_returns": {
        "suite": "robustness", "metric": "mean_return", "updates": 20000,
        "values": _by_column(_BW_RETURNS)},
    # Section 4.2: BipedalWalker generalization, 1000 uniform terrains.
    "tab:bw_general_results": {
        "suite": "generalization", "metric": "mean_return", "updates": 20000,
        "values": {"dr": {"mean_return": (9.94, 5.75), "solved_rate": (0.01, 0.00)},
                   "robust-plr": {"mean_return": (15.39, 2.84), "solved_rate": (0.02, 0.00)},
                   "accel": {"mean_return": (18.14, 5.31), "solved_rate": (0.04, 0.00)},
                   "path": {"mean_return": (42.95, 1.31), "solved_rate": (0.11, 0.01)}}},
    # Appendix "Robustness to DAG Misspecification": mean robustness at 10k updates, PATH switching at 5k.
    "tab:perturb_mg": {
        "suite": "robustness", "metric": "mean_solved_rate", "updates": 10000,
        "values": {"dr": {"Mean": (0.18, 0.1)}, "robust-plr": {"Mean": (0.34, 0.0)}, "accel": {"Mean": (0.56, 0.1)},
                   "path[perturb0.5]": {"Mean": (0.43, 0.1)}, "path[perturb0.3]": {"Mean": (0.53, 0.1)},
                   "path[perturb0.1]": {"Mean": (0.67, 0.1)}, "path[switch-half]": {"Mean": (0.76, 0.0)}}},
    "tab:perturb_bw": {
        "suite": "robustness", "metric": "mean_return", "updates": 10000,
        "values": {"dr": {"Mean": (51.60, 10.4)}, "robust-plr": {"Mean": (69.47, 4.7)},
                   "accel": {"Mean": (142.31, 9.7)},
                   "path[perturb0.5]": {"Mean": (139.06, 12.3)}, "path[perturb0.3]": {"Mean": (168.24, 8.1)},
                   "path[perturb0.1]": {"Mean": (184.63, 7.3)}, "path[switch-half]": {"Mean": (198.12, 9.7)}}},
    # Appendix "Two-Phase Validation on MiniGrid": mean robustness solved rate at 5k and 10k updates.
    "tab:mg_shortened": {
        "suite": "robustness", "metric": "mean_solved_rate", "updates": 10000,
        "values": {"dr": {"5000": (0.17, 0.1), "10000": (0.18, 0.1)},
                   "robust-plr": {"5000": (0.19, 0.1), "10000": (0.38, 0.0)},
                   "accel": {"5000": (0.30, 0.1), "10000": (0.56, 0.1)},
                   "path-active": {"5000": (0.33, 0.1), "10000": (0.59, 0.1)},
                   "path-random": {"5000": (0.35, 0.0), "10000": (0.70, 0.1)},
                   "path[switch-half]": {"5000": (0.35, 0.0), "10000": (0.76, 0.0)}}},
    # Appendix "Leaper": solved rate of the 100 held-out test levels, 1000 PPO updates, 5 seeds ("PLR" as above)
    "tab:leaper_results": {
        "suite": "generalization", "metric": "solved_rate", "updates": 1000,
        "values": {"dr": {"solved_rate": (0.57, 0.13)}, "robust-plr": {"solved_rate": (0.45, 0.08)},
                   "accel": {"solved_rate": (0.51, 0.16)}, "path": {"solved_rate": (0.66, 0.04)}}},
}

MAZE_LAYOUTS = _MG_LAYOUTS


def reference(label: str) -> dict:
    """The paper's table ``label`` (e.g. ``"tab:mg_envwise_solved"``): suite, metric, updates, values
    (which environment's table it is: :attr:`pathcl.registry.ReportSpec.paper_tables`).

    ``values`` maps a group key (``curriculum`` or ``curriculum[label]``) to ``{task: (mean, se)}``.
    """
    if label not in PAPER:
        raise ValueError(f"no paper table {label!r}; known: {', '.join(PAPER)}")
    return PAPER[label]
