"""What the buffer-based baselines train on, side by side: evaluations and training dynamics of maze runs at
chosen PPO updates (the issue on the paper's baselines as dcd ran them; published under results/maze-paper-5k/).

Usage::

    python examples/baseline_dynamics.py RUN_DIR_OR_SWEEP_ROOT ... [--at 500 1000 1500 2000] [--window 100]
        [--layouts] [--json]

For each run and each update U of ``--at`` (runs that have not reached U are left out there):

- ``robust``: the robustness suite's mean solved rate (10 layouts, stochastic policy), ``gen``: the
  generalization suite's (1000 layouts, argmax policy), from ``eval/update_U.json`` (``--layouts``: a second
  table with the robustness suite per layout);
- from ``metrics.jsonl``, averaged over the log lines of the ``--window`` updates up to U: ``solved``, the
  training batches' solved rate (Robust PLR and ACCEL train on replay batches only) and ``explore``, the
  exploratory batches' (new and edited levels), both per worker slot with a completed episode; ``entropy``,
  the policy entropy of the PPO updates; ``score`` / ``max``, the buffer's mean and largest score (positive value
  loss); ``blocks`` / ``path``, the mean blocks and shortest path of the training batches' levels
  (``train_level_*``; older runs without them: of every level sampled, marked ``*``); ``distinct``, distinct
  levels per training batch (``-`` where the run predates the key) and ``eps``, episodes per worker slot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from pathcl.experiments.report import find_run_dirs, read_evals
from pathcl.train.rundir import read_config, read_metrics

LAYOUT_ABBREV = {"NineRooms": "9R", "NineRoomsFewerDoors": "9RFD", "SixteenRooms": "16R",
                 "SixteenRoomsFewerDoors": "16RFD", "SmallCorridor": "SC", "Labyrinth": "Lab", "Labyrinth2": "Lab2",
                 "Maze": "Mz", "Maze2": "Mz2", "Maze3": "Mz3"}


def _window_mean(rows: list[dict], key: str, lo: int, hi: int, sub: str | None = None) -> float | None:
    values = []
    for r in rows:
        if lo < r["update"] <= hi:
            v = r.get(sub, {}).get(key) if sub else r.get(key)
            if v is not None:
                values.append(float(v))
    return float(np.mean(values)) if values else None


def dynamics(run_dir: Path, at: list[int], window: int) -> list[dict]:
    """One dict per update of ``at`` that the run reached (module docstring for the keys)."""
    rows = read_metrics(run_dir)
    evals = read_evals(run_dir)
    out = []
    for u in at:
        if not rows or rows[-1]["update"] < u:
            continue
        lo = u - window
        has_train = any("train_level_blocks" in r for r in rows)
        ev = evals.get(u, {})
        rob = ev.get("robustness", {})
        out.append({
            "update": u,
            "robust": rob.get("mean_solved_rate"),
            "gen": ev.get("generalization", {}).get("solved_rate"),
            "layouts": rob.get("solved_rate", {}),
            "solved": _window_mean(rows, "solved_rate", lo, u),
            "explore": _window_mean(rows, "explore_solved_rate", lo, u),
            "entropy": _window_mean(rows, "entropy", lo, u),
            "score": _window_mean(rows, "score_mean", lo, u, sub="curriculum"),
            "max": _window_mean(rows, "score_max", lo, u, sub="curriculum"),
            "blocks": _window_mean(rows, "train_level_blocks" if has_train else "level_blocks", lo, u),
            "path": _window_mean(rows, "train_level_shortest_path" if has_train else "level_shortest_path", lo, u),
            "levels_of": "train" if has_train else "all",
            "distinct": _window_mean(rows, "distinct_levels", lo, u),
            "eps": _window_mean(rows, "episodes_per_slot", lo, u),
        })
    return out


def _label(run_dir: Path) -> str:
    cfg = read_config(run_dir, missing_ok=True) or {}
    name = run_dir.name
    commit = ""
    try:
        commit = json.loads((run_dir / "config.json").read_text()).get("git_commit", "")[:7]
    except (OSError, json.JSONDecodeError):
        pass
    hp = cfg.get("curriculum_hparams", {})
    return f"{name} (N {hp.get('buffer_size', '?')}, {commit})" if hp else name


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="run directories or sweep roots")
    ap.add_argument("--at", type=int, nargs="+", default=[500, 1000, 1500, 2000], help="PPO updates to report")
    ap.add_argument("--window", type=int, default=100, help="updates averaged for the training numbers (100)")
    ap.add_argument("--layouts", action="store_true", help="also the robustness suite per layout")
    ap.add_argument("--json", action="store_true", help="print JSON instead of markdown tables")
    args = ap.parse_args(argv)
    try:
        runs = find_run_dirs(args.runs)
    except (ValueError, FileNotFoundError, NotADirectoryError) as err:
        print(f"baseline_dynamics: error: {err}", file=sys.stderr)
        return 2
    table = {str(r): {"label": _label(r), "points": dynamics(r, args.at, args.window)} for r in runs}
    if args.json:
        print(json.dumps(table, indent=1))
        return 0
    print("| run | update | robust | gen | solved | explore | entropy | score | max | blocks | path | distinct | eps |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for entry in table.values():
        for p in entry["points"]:
            star = "" if p["levels_of"] == "train" else "*"
            print(f"| {entry['label']} | {p['update']} | {_fmt(p['robust'])} | {_fmt(p['gen'])} | "
                  f"{_fmt(p['solved'], 2)} | {_fmt(p['explore'], 2)} | {_fmt(p['entropy'], 2)} | "
                  f"{_fmt(p['score'], 4)} | "
                  f"{_fmt(p['max'], 4)} | {_fmt(p['blocks'], 1)}{star} | {_fmt(p['path'], 1)}{star} | "
                  f"{_fmt(p['distinct'], 1)} | {_fmt(p['eps'], 1)} |")
    if args.layouts:
        names = list(LAYOUT_ABBREV)
        print("\n| run | update | " + " | ".join(LAYOUT_ABBREV[n] for n in names) + " | mean |")
        print("|---|---|" + "---|" * (len(names) + 1))
        for entry in table.values():
            for p in entry["points"]:
                if p["layouts"]:
                    cells = " | ".join(_fmt(p["layouts"].get(n), 2) for n in names)
                    print(f"| {entry['label']} | {p['update']} | {cells} | {_fmt(p['robust'])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
