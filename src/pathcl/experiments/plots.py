"""The report's figures (PNG), drawn with matplotlib's object API (no pyplot: no global backend state).

- ``robustness.png``: mean robustness over PPO updates, mean +- s.e. over seeds, one panel per task too.
- ``training.png``: complexity of the sampled levels (``ReportSpec.train_plot_keys``, e.g. the maze's blocks and
  shortest path; else every logged ``level_*`` mean, e.g. the walker's terrain parameters) and training return
  over updates (the paper's Figures "emergent complexity" and "Ablation results on PitGap").
- ``radar.png``: level parameters of the solved generalization levels, one run per group (environments with
  ``ReportSpec.radar_axes``: the walker).
- ``aggregate.png``: IQM and mean with 95% stratified-bootstrap CIs per group (rliable's interval plot).

Every function returns None (and writes nothing) when the runs hold no data for its figure.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from pathcl.experiments.tasks import task_values
from pathcl.registry import report_spec

__all__ = ["robustness_curves", "training_curves", "radar", "aggregate_intervals", "all_plots"]

def _mean_se(mat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = mat.mean(axis=0)
    se = mat.std(axis=0, ddof=1) / np.sqrt(len(mat)) if len(mat) > 1 else np.zeros_like(m)
    return m, se


def _curve(ax: Any, x: np.ndarray, mat: np.ndarray, label: str, color: Any) -> None:
    """Mean +- s.e. over seeds; markers where there are few points (a single point would draw nothing), an
    error bar for a single point with several seeds."""
    m, se = _mean_se(mat)
    if len(x) == 1:
        ax.errorbar(x, m, yerr=se if len(mat) > 1 else None, label=label, color=color, fmt="o", ms=5, capsize=3)
        return
    ax.plot(x, m, label=label, color=color, lw=1.5, marker="o" if len(x) <= 5 else None, ms=4)
    ax.fill_between(x, m - se, m + se, color=color, alpha=0.2, lw=0)


def _colors(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(n)]


def _grid(n: int) -> tuple[int, int]:
    cols = min(n, 4)
    return (n + cols - 1) // cols, cols


def robustness_curves(groups: list, out: Path) -> Path | None:
    """Robustness (mean over tasks, then per task) over PPO updates, mean +- s.e. over seeds per group."""
    series = []  # (group, updates, {task: (runs, updates) matrix})
    for g in groups:
        runs = [r for r in g.runs if r.evals]
        if not runs:
            continue
        ups = sorted(set.intersection(*(set(r.evals) for r in runs)))
        if not ups:
            continue
        per = [[task_values(g.env, r.evals[u]) for u in ups] for r in runs]
        tasks = list(per[0][0])
        mats = {t: np.array([[p[i].get(t, np.nan) for i in range(len(ups))] for p in per]) for t in tasks}
        mats = {"mean over tasks": np.nanmean(np.stack(list(mats.values())), axis=0), **mats} if mats else {}
        series.append((g, np.array(ups), mats))
    if not series:
        return None
    panels = list(series[0][2])
    rows, cols = _grid(len(panels))
    fig = Figure(figsize=(max(6.0, 3.6 * cols), 2.7 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    colors = _colors(len(series))
    what = report_spec(series[0][0].env).task_name
    for k, name in enumerate(panels):
        ax = axes[k]
        for (g, x, mats), c in zip(series, colors, strict=True):
            if name in mats:
                _curve(ax, x, mats[name], g.name, c)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("PPO updates", fontsize=8)
        ax.set_ylabel(what, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{report_spec(series[0][0].env).task_title} over training (mean ± s.e. over seeds)", fontsize=10)
    path = Path(out) / "robustness.png"
    fig.savefig(path, dpi=110)
    return path


def _train_keys(groups: list) -> list[tuple[str, str]]:
    env = groups[0].env
    present = {k for g in groups for r in g.runs for row in r.metrics[:3] for k in row}
    keys = [(k, t) for k, t in report_spec(env).train_plot_keys or () if k in present]
    if not keys:  # generic (the walker's terrain parameters): every sampled-level mean logged, then the return
        keys = [(k, k.removeprefix("level_").removesuffix("_mean").replace("_", " ") + " (sampled levels)")
                for k in sorted(present) if k.startswith("level_") and k != "level_solvable"]
        keys += [("mean_return", "training return")] if "mean_return" in present else []
    return keys


def training_curves(groups: list, out: Path, name: str = "training.png") -> Path | None:
    """Sampled-level complexity and training return over updates (metrics.jsonl), mean +- s.e. over seeds."""
    keys = _train_keys(groups) if groups else []
    if not keys:
        return None
    rows, cols = _grid(len(keys))
    fig = Figure(figsize=(max(6.0, 3.8 * cols), 2.8 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for g, c in zip(groups, _colors(len(groups)), strict=True):
        runs = [r for r in g.runs if r.metrics]
        if not runs:
            continue
        for ax, (key, title) in zip(axes, keys, strict=False):
            per = [{int(row["update"]): row[key] for row in r.metrics if key in row and row.get(key) is not None}
                   for r in runs]
            ups = sorted(set.intersection(*(set(p) for p in per)))
            if ups:
                _curve(ax, np.array(ups), np.array([[float(p[u]) for u in ups] for p in per]), g.name, c)
            ax.set_title(title, fontsize=9)
            ax.set_xlabel("PPO updates", fontsize=8)
            ax.tick_params(labelsize=7)
    for ax in axes[len(keys):]:
        ax.set_visible(False)
    axes[0].legend(fontsize=7)
    fig.suptitle("Sampled levels and training return (mean ± s.e. over seeds)", fontsize=10)
    path = Path(out) / name
    fig.savefig(path, dpi=110)
    return path


def _solved_params(ev: dict, axes: tuple[tuple[str, float], ...]) -> list[list[float]]:
    gen = ev.get("generalization") or {}
    solved, params = gen.get("solved"), gen.get("params")
    if not isinstance(solved, list) or not isinstance(params, list) or len(solved) != len(params):
        return []
    out = []
    for ok, p in zip(solved, params, strict=True):
        if not ok:
            continue
        if isinstance(p, dict):
            vec = [p.get(a) for a, _ in axes]
            if any(v is None for v in vec):
                return []
        elif isinstance(p, list | tuple) and len(p) == len(axes):
            vec = list(p)
        else:
            return []
        out.append([float(v) for v in vec])
    return out


def radar(groups: list, out: Path, axes: tuple[tuple[str, float], ...] | None = None) -> Path | None:
    """Radar plots of the solved generalization levels, one run (the first seed) per group; ``axes``:
    ``(parameter, maximum)`` per spoke (default: the env's ``ReportSpec.radar_axes``; None there: no plot)."""
    if axes is None:
        axes = report_spec(groups[0].env).radar_axes if groups else None
    if not axes:
        return None
    data = []
    for g in groups:
        for r in g.runs:
            if r.evals:
                solved = _solved_params(r.evals[max(r.evals)], axes)
                if solved or (r.evals[max(r.evals)].get("generalization") or {}).get("params") is not None:
                    data.append((g, r, solved))
                    break
    if not data:
        return None
    angles = np.linspace(0, 2 * np.pi, len(axes), endpoint=False)
    closed = np.append(angles, angles[0])
    fig = Figure(figsize=(3.2 * len(data), 3.4), layout="constrained")
    for k, (g, r, solved) in enumerate(data):
        ax = fig.add_subplot(1, len(data), k + 1, projection="polar")
        ax.set_theta_offset(np.pi / 2)
        ax.set_theta_direction(-1)  # clockwise from 12 o'clock, as in the paper's figure
        for vec in solved:
            v = np.array([x / m for x, (_, m) in zip(vec, axes, strict=True)])
            ax.plot(closed, np.append(v, v[0]), lw=0.6, alpha=0.5)
        ax.set_xticks(angles, [f"{a} ({m:g})" for a, m in axes], fontsize=6)
        ax.set_ylim(0, 1)
        ax.set_yticklabels([])
        ax.set_title(f"{g.name} (seed {r.seed}): {len(solved)} solved", fontsize=8)
    path = Path(out) / "radar.png"
    fig.savefig(path, dpi=110)
    return path


def aggregate_intervals(stats: list[dict[str, Any]], out: Path, title: str = "") -> Path | None:
    """rliable's interval plot: IQM and mean, point estimate and 95% bootstrap CI per group."""
    if not stats:
        return None
    fig = Figure(figsize=(7.0, 0.5 + 0.45 * len(stats)), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    colors = _colors(len(stats))
    y = np.arange(len(stats))[::-1]
    for ax, key, name in ((axes[0], "iqm", "IQM"), (axes[1], "mean", "Mean")):
        for yi, s, c in zip(y, stats, colors, strict=True):
            lo, hi = s[f"{key}_ci"]
            if s.get("runs", 2) >= 2:  # one run: no interval (the bootstrap would return the point)
                ax.barh(yi, hi - lo, left=lo, height=0.6, color=c, alpha=0.6)
            ax.vlines(s[key], yi - 0.3, yi + 0.3, color="k", lw=1.5)
        ax.set_title(name, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, [s["group"] + (" (1 run: CI n/a)" if s.get("runs", 2) < 2 else "") for s in stats],
                       fontsize=8)
    fig.suptitle(title or "Aggregate robustness (95% stratified-bootstrap CIs)", fontsize=10)
    path = Path(out) / "aggregate.png"
    fig.savefig(path, dpi=110)
    return path


def all_plots(groups: list, stats: list[dict[str, Any]], out: Path, env: str) -> list[tuple[str, Path]]:
    """Every figure that the runs have data for, as (title, path); file names carry the env."""
    out = Path(out)
    made = []
    task_title = report_spec(env).task_title
    agg = f"Aggregate {task_title[0].lower() + task_title[1:]}"
    for title, fn in ((f"{task_title} over training", lambda: robustness_curves(groups, out)),
                      ("Sampled levels and training return", lambda: training_curves(groups, out)),
                      ("Solved generalization terrains", lambda: radar(groups, out, report_spec(env).radar_axes)),
                      (f"{agg} statistics",
                       lambda: aggregate_intervals(stats, out, title=f"{agg} (95% stratified-bootstrap CIs)"))):
        path = fn()
        if path is not None:
            final = path.with_name(f"{env}_{path.name}")
            path.replace(final)
            made.append((title, final))
    return made
