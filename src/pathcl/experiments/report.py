"""Reports over run directories: the paper's tables, rliable aggregate statistics, markdown, LaTeX and plots.

``write_report(paths, out)`` reads only run directories (``config.json``, ``metrics.jsonl``, ``eval/``, and
the sweep's ``run.json`` for a group label when present), groups runs by (env, curriculum, label) across
seeds and writes ``report.md``, ``tables.tex`` and PNGs into ``out``.

Per-task values are generic: a run's evaluation file holds a dict of per-task numbers under
``robustness`` -- maze: ``solved_rate`` per layout; walker: ``mean_return`` per class -- and scalar
``generalization`` numbers (``solved_rate``, ``mean_return``). Tables give mean +- standard error over
seeds, bold where a mean is within one standard error (of the best entry) of the best mean, as in the
paper. The paper's "Mean" rows give the standard error over tasks; we write that row and a second one with
the standard error over seeds. Aggregate statistics follow rliable: IQM and mean over all (run, task)
scores with 95% stratified-bootstrap confidence intervals, and the probability of improvement of PATH over
each other group (:mod:`pathcl.evaluate.metrics`). Scores are solved rates (maze) or returns min-max
normalized from [-100, 300] (walker).
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pathcl import __version__
from pathcl.curricula import CURRICULA, NAMES
from pathcl.experiments.tasks import score_values, task_values
from pathcl.registry import report_spec
from pathcl.train.rundir import (
    CONFIG_NAME,
    DONE_NAME,
    EVAL_DIR,
    METRICS_NAME,
    REQUEST_NAME,
    is_run_dir,
    last_update,
    read_evals,
    read_json,
    read_metrics,
)

__all__ = ["RunData", "Group", "Table", "read_run", "read_runs", "group_runs", "robustness_table", "RUN_FILES",
           "copy_run_files", "find_run_dirs", "count_rule_settings", "count_rule_switch", "generalization_table",
           "over_updates_table", "frontier_lines", "aggregate_stats", "write_report", "DISPLAY", "read_config",
           "read_evals", "read_metrics_tolerant", "last_update", "check_version", "task_values", "score_values"]

#: Column names as the paper writes them (each curriculum class's ``display_name``).
DISPLAY = {name: cls.display_name for name, cls in CURRICULA.items()}
_PATH_COLUMNS = ("path-active", "path-random", "path")  # the paper's tables put PATH:Active before PATH:Random
_ORDER = (*(n for n in NAMES if n not in _PATH_COLUMNS), *_PATH_COLUMNS)


# --- reading run directories (docs/design.md: reports read only these files) --------------------------------
# the files' names and readers are pathcl.train.rundir's (the one module that names them); kept here under the
# names reports and sweeps import
CONFIG, METRICS, REQUEST = CONFIG_NAME, METRICS_NAME, REQUEST_NAME  # REQUEST, a sweep's: the group label


def _version_key(version: str) -> tuple[int, ...]:
    parts = re.findall(r"\d+", str(version))[:2]
    return tuple(int(p) for p in parts)


def check_version(config: dict, where: Path) -> None:
    """Refuse a run written by an incompatible pathcl: another major version (for 0.x: another minor)."""
    version = config.get("version", config.get("pathcl_version", config.get("package_version")))
    if version is None:
        return  # hand-made or foreign runs carry no version; their files are checked as they are read
    mine, theirs = _version_key(__version__), _version_key(version)
    compatible = theirs[:1] == mine[:1] and (mine[0] != 0 or theirs[:2] == mine[:2])
    if not compatible:
        raise ValueError(f"run directory {where} was written by pathcl {version}, incompatible with this "
                         f"pathcl {__version__}; re-run it, or report it with pathcl {version}")


def read_config(run_dir: Path) -> dict:
    """The resolved configuration in ``config.json``, version-checked; FileNotFoundError names the directory."""
    from pathcl.train.rundir import read_config_json

    run_dir = Path(run_dir)
    outer = read_config_json(run_dir)
    check_version(outer, run_dir)
    # the trainer writes {"config": resolved, "pathcl_version", "git_commit", ...}; hand-made runs may be flat
    config = dict(outer["config"]) if isinstance(outer.get("config"), dict) else dict(outer)
    config.setdefault("pathcl_version", outer.get("pathcl_version"))
    return config


def read_metrics_tolerant(run_dir: Path) -> list[dict]:
    """The lines of ``metrics.jsonl`` (a torn last line of a killed run is dropped; no file: none)."""
    return read_metrics(Path(run_dir), tolerant=True)


# --- loading ----------------------------------------------------------------------------------------------
@dataclass
class RunData:
    path: Path
    name: str
    env: str
    curriculum: str
    label: str
    display: str
    seed: int
    config: dict
    metrics: list[dict]
    evals: dict[int, dict]


def _find_runs(path: Path) -> list[Path]:
    path = Path(path)
    if is_run_dir(path):
        return [path]
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if is_run_dir(p))
        if found:
            return found
    read_config(path)  # raises FileNotFoundError naming what is missing
    return []


def _label(d: Path, config: dict) -> tuple[str, str]:
    req = d / REQUEST
    if req.is_file():
        r = read_json(req)
        return str(r.get("label", "")), str(r.get("display", ""))
    if config.get("label"):
        return str(config["label"]), ""
    ov = config.get("overrides") or {}
    return ",".join(f"{k}={ov[k]}" for k in sorted(ov)), ""


def read_run(d: Path) -> RunData:
    """What a report reads of one run directory: its ``config.json``, ``run.json`` label, ``metrics.jsonl`` and
    ``eval/*.json`` (never a checkpoint: a trainer module's ``load_policy`` loads the trained policy)."""
    config = read_config(d)
    for key in ("env", "curriculum"):
        if key not in config:
            raise ValueError(f"{d / CONFIG}: missing key {key!r} (not a pathcl run directory?)")
    label, display = _label(d, config)
    return RunData(path=d, name=d.name, env=str(config["env"]), curriculum=str(config["curriculum"]), label=label,
                   display=display, seed=int(config.get("seed", 0)), config=config, metrics=read_metrics_tolerant(d),
                   evals=read_evals(d))


def find_run_dirs(paths: list[str | Path]) -> list[Path]:
    """The run directories among ``paths`` (a run directory, or a sweep root holding run directories), each once,
    in order; what is neither is skipped with a note on stderr (unless it is the only path: then an error)."""
    if not paths:
        raise ValueError("no run directories given")
    found: dict[Path, list[Path]] = {}
    skipped = []
    for p in paths:
        try:
            found[Path(p)] = _find_runs(Path(p))
        except (FileNotFoundError, NotADirectoryError) as err:
            if len(paths) == 1:
                raise
            skipped.append(f"{p} ({err})")
    if skipped:  # e.g. a shell glob over a sweep root also matches the sweep's own files
        print(f"pathcl report: skipping what is not a run directory: {'; '.join(skipped)}", file=sys.stderr)
    if not found:
        raise FileNotFoundError(f"none of the {len(paths)} paths is a run directory or a sweep root holding them")
    seen, dirs = set(), []
    for group in found.values():
        for d in group:
            key = d.resolve()
            if key not in seen:
                seen.add(key)
                dirs.append(d)
    return dirs


def read_runs(paths: list[str | Path]) -> list[RunData]:
    """Every run directory among ``paths`` (a run directory, or a sweep root holding run directories)."""
    return [read_run(d) for d in find_run_dirs(list(paths))]


@dataclass
class Group:
    env: str
    curriculum: str
    label: str
    name: str
    runs: list[RunData] = field(default_factory=list)

    @property
    def key(self) -> str:
        """``curriculum`` or ``curriculum[label]``: the key of :mod:`pathcl.experiments.paper_numbers`."""
        return self.curriculum + (f"[{self.label}]" if self.label else "")


def group_runs(runs: list[RunData]) -> list[Group]:
    """Runs grouped by (env, curriculum, label), groups in the paper's column order, runs by seed."""
    groups: dict[tuple[str, str, str], Group] = {}
    for r in runs:
        k = (r.env, r.curriculum, r.label)
        if k not in groups:
            name = r.display or DISPLAY.get(r.curriculum, r.curriculum) + (f" [{r.label}]" if r.label else "")
            groups[k] = Group(r.env, r.curriculum, r.label, name)
        groups[k].runs.append(r)
    order = {c: i for i, c in enumerate(_ORDER)}
    out = sorted(groups.values(), key=lambda g: (g.env, order.get(g.curriculum, len(order)), g.curriculum,
                                                 g.label != "", g.label))
    for g in out:
        g.runs.sort(key=lambda r: (r.seed, r.name))
    return out


# --- per-run values ---------------------------------------------------------------------------------------
def final_eval(run: RunData, at: int | None = None) -> tuple[int, dict] | None:
    """(update, eval) at update ``at`` (the largest evaluated update <= at), or the last one."""
    ups = [u for u in run.evals if at is None or u <= at]
    return (ups[-1], run.evals[ups[-1]]) if ups else None


def _tasks(groups: list[Group], at: int | None) -> list[str]:
    tasks: list[str] = []
    for g in groups:
        for r in g.runs:
            fe = final_eval(r, at)
            if fe is not None:
                tasks += [t for t in task_values(g.env, fe[1]) if t not in tasks]
    return tasks


# --- tables -----------------------------------------------------------------------------------------------
Cell = tuple[float, float, int] | None  # mean, s.e., n
#: The caption's note on cells of a single value (one seed): no standard error to show.
NA_NOTE = "± n/a: a single value (one seed), no standard error."


@dataclass
class Table:
    label: str
    caption: str
    corner: str
    rows: list[str]
    cols: list[str]
    cells: list[list[Cell]]
    digits: int = 2
    bold_axis: int = 1  # 1: best within each row (columns compete); 0: within each column
    bold_rows: tuple[int, ...] | None = None  # rows where bold applies (None: all)

    def __post_init__(self):
        if any(c is not None and c[2] < 2 for row in self.cells for c in row) and NA_NOTE not in self.caption:
            self.caption = f"{self.caption} {NA_NOTE}"

    def bold(self) -> list[list[bool]]:
        out = [[False] * len(self.cols) for _ in self.rows]
        lines = (range(len(self.rows)) if self.bold_axis == 1 else range(len(self.cols)))
        for i in lines:
            idx = ([(i, j) for j in range(len(self.cols))] if self.bold_axis == 1
                   else [(r, i) for r in range(len(self.rows))])
            if self.bold_axis == 1 and self.bold_rows is not None and i not in self.bold_rows:
                continue
            if self.bold_axis == 0 and self.bold_rows is not None:
                idx = [(r, c) for r, c in idx if r in self.bold_rows]
            live = [(r, c) for r, c in idx if self.cells[r][c] is not None]
            if len(live) < 2:
                continue
            best = max(live, key=lambda rc: self.cells[rc[0]][rc[1]][0])
            bm, bse = self.cells[best[0]][best[1]][:2]
            for r, c in live:
                out[r][c] = self.cells[r][c][0] >= bm - bse - 1e-12
        return out

    def fmt(self, cell: Cell) -> str:
        if cell is None:
            return "-"
        se = "n/a" if cell[2] < 2 else f"{cell[1]:.{self.digits}f}"
        return f"{cell[0]:.{self.digits}f} ± {se}"

    def markdown(self) -> str:
        bold = self.bold()
        lines = [f"| {self.corner} | " + " | ".join(self.cols) + " |", "|---" * (len(self.cols) + 1) + "|"]
        for i, row in enumerate(self.rows):
            cells = [f"**{self.fmt(c)}**" if bold[i][j] else self.fmt(c) for j, c in enumerate(self.cells[i])]
            lines.append(f"| {row} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def latex(self) -> str:
        bold = self.bold()

        def tex(cell: Cell, b: bool) -> str:
            if cell is None:
                return "--"
            s = f"{cell[0]:.{self.digits}f}" + ("" if cell[2] < 2 else f" \\pm {cell[1]:.{self.digits}f}")
            out = f"$\\mathbf{{{s}}}$" if b else f"${s}$"
            return out + (" (n/a)" if cell[2] < 2 else "")

        esc = str.maketrans({"_": r"\_", "%": r"\%", "&": r"\&", "#": r"\#"})
        caption = self.caption.translate(esc).replace("±", r"$\pm$")
        lines = ["\\begin{table}[t]", "\\centering", f"\\caption{{{caption}}}",
                 f"\\label{{{self.label}}}", "\\begin{small}", "\\begin{tabular}{l|" + "c" * len(self.cols) + "}",
                 "\\toprule", f"{self.corner.translate(esc)} & " + " & ".join(c.translate(esc) for c in self.cols)
                 + " \\\\", "\\midrule"]
        for i, row in enumerate(self.rows):
            if row.startswith("Mean") and (i == 0 or not self.rows[i - 1].startswith("Mean")):
                lines.append("\\midrule")
            lines.append(row.translate(esc) + " & " + " & ".join(tex(c, bold[i][j]) for j, c in
                                                                  enumerate(self.cells[i])) + " \\\\")
        lines += ["\\bottomrule", "\\end{tabular}", "\\end{small}", "\\end{table}"]
        return "\n".join(lines)


def _cell(values: list[float]) -> Cell:
    if not values:
        return None
    from pathcl.evaluate.metrics import mean_and_se  # scipy: imported when a report is made, not by the CLI

    m, se = mean_and_se(np.asarray(values))
    return (m, se, len(values))


def _seed_matrix(g: Group, tasks: list[str], at: int | None, fn=task_values) -> np.ndarray:
    """(runs, tasks) per-task values of the group's evaluated runs (NaN where a task is missing)."""
    rows = []
    for r in g.runs:
        fe = final_eval(r, at)
        if fe is not None:
            vals = fn(g.env, fe[1])
            rows.append([vals.get(t, np.nan) for t in tasks])
    return np.asarray(rows, dtype=np.float64).reshape(len(rows), len(tasks))


def robustness_table(groups: list[Group], at: int | None = None) -> Table | None:
    """Per-task robustness (rows) by group (columns), mean +- s.e. over seeds; two mean rows."""
    if not groups:
        return None
    env = groups[0].env
    tasks = _tasks(groups, at)
    if not tasks:
        return None
    spec = report_spec(env)
    mats = [_seed_matrix(g, tasks, at) for g in groups]
    cells = [[_cell([v for v in m[:, t] if np.isfinite(v)]) if len(m) else None for m in mats]
             for t in range(len(tasks))]
    over_tasks, over_seeds = [], []
    for m in mats:
        if len(m) == 0 or not np.all(np.isfinite(m)):
            over_tasks.append(None)
            over_seeds.append(None)
            continue
        over_tasks.append(_cell(list(m.mean(axis=0))))
        over_seeds.append(_cell(list(m.mean(axis=1))))
    seeds = sorted({len(m) for m in mats})
    ups = _eval_updates(groups, at)
    caption = (f"{spec.phrase()} per {spec.task_noun} at {ups} PPO updates "
               f"(mean ± standard error over {'/'.join(map(str, seeds))} seeds). Bold: within one standard "
               f"error of the best mean. 'Mean (tasks)': ± s.e. over tasks, as in the paper; 'Mean (seeds)': "
               f"± s.e. over seeds.")
    return Table(spec.robustness_label, caption, "", tasks + ["Mean (tasks)", "Mean (seeds)"], [g.name for g in groups],
                 cells + [over_tasks, over_seeds], spec.digits)


def _eval_updates(groups: list[Group], at: int | None) -> str:
    ups = sorted({fe[0] for g in groups for r in g.runs if (fe := final_eval(r, at)) is not None})
    return "/".join(map(str, ups)) if ups else "?"


def generalization_table(groups: list[Group], at: int | None = None) -> Table | None:
    """Generalization solved rate and test return (rows) by group (columns), mean +- s.e. over seeds."""
    rows, cells = [], []
    # ReportSpec.generalization_sets: by default the walker's second set, the cropped solvable subspace (Table
    # tab:bw_cropped of the paper), is a second block of rows
    spec = report_spec(groups[0].env) if groups else report_spec("")
    sets, metrics = spec.generalization_sets, spec.generalization_metrics
    for (suite, suffix), (key, name) in ((s, m) for s in sets for m in metrics):
        row = []
        for g in groups:
            vals = []
            for r in g.runs:
                fe = final_eval(r, at)
                gen = (fe[1].get(suite) or {}) if fe else {}
                if isinstance(gen.get(key), int | float):
                    vals.append(float(gen[key]))
            row.append(_cell(vals))
        if any(c is not None for c in row):
            rows.append(name + suffix)
            cells.append(row)
    if not rows:
        return None
    caption = (f"Generalization test at {_eval_updates(groups, at)} PPO updates (mean ± standard error over "
               f"seeds). Bold: within one standard error of the best mean.")
    return Table(report_spec(groups[0].env).generalization_label, caption, "Metric", rows, [g.name for g in groups],
                 cells, 2)


def over_updates_table(groups: list[Group], max_cols: int = 6) -> Table | None:
    """Mean robustness (mean over tasks) at evaluation points (columns) by group (rows), like the paper's
    "two-phase validation" table; at most ``max_cols`` evenly spaced points, always the last one."""
    ups = sorted({u for g in groups for r in g.runs for u in r.evals})
    if not ups:
        return None
    if len(ups) > max_cols:
        idx = np.unique(np.linspace(0, len(ups) - 1, max_cols).round().astype(int))
        ups = [ups[i] for i in idx]
    cells = []
    for g in groups:
        row = []
        for u in ups:
            vals = [float(np.mean(list(v.values()))) for r in g.runs if u in r.evals
                    and (v := task_values(g.env, r.evals[u]))]
            row.append(_cell(vals))
        cells.append(row)
    env = groups[0].env
    spec = report_spec(env)
    phrase = spec.phrase()
    caption = (f"Mean {phrase[0].lower() + phrase[1:]} over {spec.task_plural()}, over training (mean ± "
               f"standard error over seeds).")
    return Table(f"tab:{env}_robustness_over_updates", caption, "Updates", [g.name for g in groups],
                 [str(u) for u in ups], cells, spec.digits, bold_axis=0)


# --- aggregate statistics ---------------------------------------------------------------------------------
def reference_group(groups: list[Group]) -> Group | None:
    """PATH without a label, else the first PATH-family group: the 'X' of P(X > Y)."""
    for g in groups:
        if g.curriculum == "path" and not g.label:
            return g
    return next((g for g in groups if g.curriculum == "path"), None)


def aggregate_stats(groups: list[Group], at: int | None = None, reps: int = 2000) -> list[dict[str, Any]]:
    """Per group: IQM and mean of all (run, task) scores with 95% stratified-bootstrap CIs; P(PATH > group)."""
    from pathcl.evaluate.metrics import iqm, probability_of_improvement
    from pathcl.evaluate.metrics import stratified_bootstrap_ci as _ci

    tasks = _tasks(groups, at)
    if not tasks:
        return []
    mats = {g.name: _seed_matrix(g, tasks, at, score_values) for g in groups}
    ref = reference_group(groups)
    out = []
    for g in groups:
        m = mats[g.name]
        if len(m) == 0 or not np.all(np.isfinite(m)):
            continue
        row: dict[str, Any] = {"group": g.name, "runs": len(m), "tasks": len(tasks),
                               "iqm": iqm(m), "iqm_ci": _ci(m, iqm, reps=reps),
                               "mean": float(np.mean(m)), "mean_ci": _ci(m, lambda s: float(np.mean(s)), reps=reps)}
        if ref is not None and g is not ref and np.all(np.isfinite(mats[ref.name])) and len(mats[ref.name]):
            row["poi_ref"] = ref.name
            row["poi"] = probability_of_improvement(mats[ref.name], m)
        out.append(row)
    return out


def _stats_markdown(stats: list[dict[str, Any]], env: str) -> str:
    ref = next((s["poi_ref"] for s in stats if "poi_ref" in s), None)
    spec = report_spec(env)
    head = f"| Group | Runs | IQM [95% CI] | Mean [95% CI] |{f' P({ref} > group) |' if ref else ''}"
    what = spec.task_phrase or f"{spec.task_title[0].lower() + spec.task_title[1:]} {spec.score_name}"
    lines = [f"Scores: {what} per (run, {spec.task_noun}); 95% stratified-bootstrap confidence intervals.", "",
             head, "|---" * (5 if ref else 4) + "|"]
    def ci(s: dict[str, Any], key: str) -> str:
        if s["runs"] < 2:  # resampling one run per task gives the point estimate back: no interval to show
            return "[n/a]"
        return f"[{s[key][0]:.3f}, {s[key][1]:.3f}]"

    for s in stats:
        poi = f" {s['poi']:.2f} |" if "poi" in s else (" - |" if ref else "")
        lines.append(f"| {s['group']} | {s['runs']} | {s['iqm']:.3f} {ci(s, 'iqm_ci')} "
                     f"| {s['mean']:.3f} {ci(s, 'mean_ci')} |{poi}")
    if any(s["runs"] < 2 for s in stats):
        lines += ["", "[n/a]: one run, no confidence interval (the bootstrap resamples runs)."]
    return "\n".join(lines)


# --- the paper's numbers next to ours ---------------------------------------------------------------------
#: resolved curriculum settings shown per group (those a curriculum does not take are left blank)
_SETTINGS = ("buffer_size", "replay_rate", "eps_es", "eps_p", "switch_rule", "switch_after", "switch_check_interval",
             "top_k", "new_weight_rule", "fresh_branch", "mastered_pointer", "eviction", "edit_base", "num_edits")


def _same(values: list[Any]) -> str:
    """One value, or ``a/b`` when the seeds of a group differ."""
    out = []
    for v in values:
        text = "-" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))
        if text not in out:
            out.append(text)
    return "/".join(out) if out else "-"


def _mean_text(values: list[Any]) -> str:
    """Mean over seeds with the range, of the values that are numbers."""
    x = [float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if not x:
        return "-"
    return f"{np.mean(x):.3g}" if len(x) == 1 or min(x) == max(x) else f"{np.mean(x):.3g} [{min(x):.3g}, {max(x):.3g}]"


#: curricula that draw as PATH:Random for (part of) a run: the count rule's switch point can be read from them
_RANDOM_PHASE = ("path-random", "path")


def curriculum_settings_lines(groups: list[Group]) -> list[str]:
    """Markdown: each group's resolved curriculum hyperparameters and budget (from ``config.json``), the budget
    invariants of :mod:`pathcl.curricula.budget`, and what the curriculum did (the last metrics line)."""
    from pathcl.curricula.budget import budget_invariants

    if not groups:
        return []
    used = [k for k in _SETTINGS if any(k in (r.config.get("curriculum_hparams") or {}) for g in groups
                                        for r in g.runs)]
    head = ["Group", "B x U", *used, "draws/slot", "phase at end (switch update)", "terminated paths",
            "train solved rate (last log; mean [min, max])", "sampled blocks (last log)"]
    random_phase = any(g.curriculum in _RANDOM_PHASE for g in groups)
    if random_phase:
        head.insert(head.index("terminated paths") + 1, "PATH's count rule met at")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups:
        cells = [g.name]
        budgets, inv, phases, paths, solved, blocks = [], [], [], [], [], []
        for r in g.runs:
            hp = r.config.get("curriculum_hparams") or {}
            b, u = run_budget(r)
            b, u = b or None, u or None
            budgets.append(f"{b} x {u}")
            if b and u:
                inv.append(budget_invariants(hp, batch_size=b, updates=u).get("draws_per_slot"))
            last = r.metrics[-1] if r.metrics else {}
            cur = last.get("curriculum") or {}
            sw = cur.get("switched_at")
            phases.append(f"{last.get('phase', '-')}" + (f" ({sw})" if sw is not None else ""))
            paths.append(last.get("terminated_paths"))
            solved.append(last.get("solved_rate"))
            blocks.append(last.get("level_blocks"))
        cells.append(_same(budgets))
        for k in used:
            cells.append(_same([(r.config.get("curriculum_hparams") or {}).get(k) for r in g.runs]))
        cells += [_same(inv), _same(phases), _mean_text(paths)]
        if random_phase:
            cells.append(_same([count_rule_switch(r) for r in g.runs]) if g.curriculum in _RANDOM_PHASE else "-")
        cells += [_mean_text(solved), _mean_text(blocks)]
        lines.append("| " + " | ".join(cells) + " |")
    if random_phase:
        lines += ["", "PATH's count rule met at (PATH:Random runs, and PATH runs up to their switch): the first switch "
                  "check (every `switch_check_interval` updates) at which the run had `switch_after` (T_switch) "
                  "terminated paths, i.e. where PATH with these settings would have switched under Algorithm 2's "
                  "rule; exact, because PATH draws as PATH:Random does until its switch. Under `switch_rule=fraction` "
                  "(no switch where the paper's runs never switched, or one forced at their point) T_switch and the "
                  "interval are those `switch_rule=count` gives at the run's budget. `none by U`: not met by the last "
                  "logged update U (for PATH that switched, by its switch)."]
    return lines


#: the training-log measures of the curriculum's frontier: (metrics key or prefix, what the table calls it)
_FRONTIER = (("train_level_", "training levels' mean {}"), ("solved_rate", "training solved rate"),
             ("terminated_paths", "terminated paths (so far)"),
             ("curriculum.depth_mean", "buffer entries' mean DAG depth"),
             ("phase", "share of seeds in the active phase"))


def frontier_lines(groups: list[Group], window: int = 100) -> list[str]:
    """Markdown: what each curriculum trained on over the run, at every evaluation point U: the mean of the
    training log over updates (U - ``window``, U] per run (``train_level_<key>``: the training batches' level
    complexity, e.g. the maze's blocks and shortest path; the training solved rate), the terminated paths by U, and
    for PATH the share of its seeds past the switch; each cell the mean over seeds with their range. Shows what
    PATH's active phase did after its switch beside PATH:Random's random phase."""
    ups = sorted({u for g in groups for r in g.runs for u in r.evals})
    keys = sorted({k for g in groups for r in g.runs for m in r.metrics[-1:] for k in m
                   if k.startswith("train_level_")})
    if not ups or not any(r.metrics for g in groups for r in g.runs):
        return []
    measures = [(k, _FRONTIER[0][1].format(k.removeprefix("train_level_").replace("_", " "))) for k in keys]
    measures += list(_FRONTIER[1:])
    lines = []
    for key, title in measures:
        rows = []
        for g in groups:
            cells = []
            for u in ups:
                per_run = []
                for r in g.runs:
                    logs = [m for m in r.metrics if u - window < m.get("update", -1) <= u]
                    if key == "phase":
                        if logs and g.curriculum == "path":
                            per_run.append(float(logs[-1].get("phase") == "active"))
                        continue
                    if key.startswith("curriculum."):
                        logs = [m.get("curriculum") or {} for m in logs]
                    k = key.removeprefix("curriculum.")
                    vals = [m[k] for m in logs if isinstance(m.get(k), int | float) and not isinstance(m[k], bool)]
                    if vals:
                        per_run.append(float(vals[-1] if key == "terminated_paths" else np.mean(vals)))
                cells.append(_mean_text(per_run))
            if any(c != "-" for c in cells):
                rows.append(f"| {g.name} | " + " | ".join(cells) + " |")
        if rows:
            lines += [f"**{title[0].upper() + title[1:]}**", "", "| Group | " + " | ".join(map(str, ups)) + " |",
                      "|---" * (len(ups) + 1) + "|", *rows, ""]
    return lines


def count_rule_settings(run: RunData) -> tuple[int | None, int | None]:
    """``(T_switch, check interval)`` of Algorithm 2's count rule for a PATH-family run: the run's own, or, when
    the run resolved ``switch_rule="fraction"`` (no switch, or a switch forced at the paper's point), the ones
    ``switch_rule="count"`` gives at the run's budget (:mod:`pathcl.curricula.budget`). ``(None, None)`` when
    neither is known."""
    hp = run.config.get("curriculum_hparams") or {}
    need, every = hp.get("switch_after"), hp.get("switch_check_interval")
    if hp.get("switch_rule") == "fraction":
        from pathcl.curricula import paper_hparams
        from pathcl.registry import get_env

        b, u = run_budget(run)
        if not (b and u):  # a budget the run does not record: the count rule's values at it are unknown
            return None, None
        try:
            count = paper_hparams(get_env(run.env).curriculum_column, "path", batch_size=b, updates=u, warn=False,
                                  switch_rule="count")
        except ValueError:  # an environment or column this installation does not know: nothing to say
            return None, None
        need, every = count.get("switch_after"), count.get("switch_check_interval")
    return need, every


def count_rule_switch(run: RunData) -> str:
    """For a run that drew as PATH:Random (a PATH:Random run, or a PATH run before its switch): the update at
    which PATH would have switched under the count rule (:func:`count_rule_settings`; the first check with
    ``terminated_paths >= switch_after``), as text; ``"none by U"`` if not met by the last logged update U (for a
    PATH run that switched otherwise, by its switch), ``"-"`` when the run does not say (no ``switch_after``, or no
    metrics at the check updates)."""
    need, every = count_rule_settings(run)
    if need is None or not every:
        return "-"
    switched = next((m["curriculum"]["switched_at"] for m in reversed(run.metrics)
                     if (m.get("curriculum") or {}).get("switched_at") is not None), None)
    last, checks = None, 0
    for m in run.metrics:
        u, n = m.get("update"), m.get("terminated_paths")
        if u is None or n is None or (switched is not None and int(u) > int(switched)):
            continue  # after a switch PATH no longer draws as PATH:Random
        last = int(u)
        if last % int(every) == 0:
            checks += 1
            if int(n) >= int(need):
                return str(last)
    return "-" if not checks else f"none by {last}"


def paper_comparison(groups: list[Group], at: int | None = None) -> Table | None:
    """Our robustness table's columns interleaved with the paper's reference values (labelled as such)."""
    from pathcl.experiments.paper_numbers import PAPER

    if not groups:
        return None
    label = report_spec(groups[0].env).robustness_label
    ours = robustness_table(groups, at)
    if label not in PAPER or ours is None:
        return None
    ref = PAPER[label]["values"]
    cols, cells = [], []
    rows = [r for r in ours.rows if r != "Mean (seeds)"]
    for j, g in enumerate(groups):
        cols.append(f"{g.name} (ours)")
        cells.append([ours.cells[ours.rows.index(r)][j] for r in rows])
        if g.key in ref:
            cols.append(f"{DISPLAY.get(g.curriculum, g.curriculum)} (paper)")
            paper = ref[g.key]
            cells.append([(*paper[r.replace(' (tasks)', '')], 5) if r.replace(' (tasks)', '') in paper else None
                          for r in rows])
    transposed = [[cells[j][i] for j in range(len(cols))] for i in range(len(rows))]
    return Table(label + ":vs-paper", f"Ours next to the paper's {label} (reference values, not results).", "",
                 rows, cols, transposed, ours.digits, bold_rows=())


def _mean_robustness_at(g: Group, fraction: float | None, update: int | None = None) -> Cell:
    """Mean (over tasks) robustness of each run at ``fraction`` of its budget (None: last eval), or at PPO update
    ``update`` when given, over seeds."""
    vals = []
    for r in g.runs:
        at = None if fraction is None else int(round(fraction * int(r.config.get("updates", 0))))
        if update is not None:
            at = update
        fe = final_eval(r, at)
        if fe is not None and (v := task_values(g.env, fe[1])):
            vals.append(float(np.mean(list(v.values()))))
    return _cell(vals)


def paper_summaries(groups: list[Group]) -> list[Table]:
    """Ours next to the paper's one-number tables: generalization (``tab:mg_solved_rates``,
    ``tab:bw_general_results``), DAG perturbation and the two-phase validation (mean robustness; the paper's
    update columns are read as fractions of the budget, e.g. 5k of 10k -> half of ours)."""
    from pathcl.experiments.paper_numbers import PAPER

    if not groups:
        return []
    spec, out = report_spec(groups[0].env), []
    for label, table in PAPER.items():
        if label not in spec.paper_tables or label == spec.robustness_label:
            continue
        ref = table["values"]
        present = [g for g in groups if g.key in ref]
        keys = list(next(iter(ref.values())))
        # a sweep at the paper's own update count (short-horizon-5k: 5000) is read at the paper's updates; others
        # at the same fractions of their budget
        ours = {int(r.config.get("updates", 0)) for g in present for r in g.runs}
        absolute = table["suite"] == "robustness" and any(k.isdigit() and int(k) in ours for k in keys)
        if not present or (table["suite"] == "robustness" and not absolute
                           and not any("[" in g.key for g in present)):
            continue  # the ablation tables only for sweeps that ran their PATH variants
        cols, rows = [], []
        for k in keys:
            cols += [f"{k} (ours)", f"{k} (paper)"]
        for g in present:
            row: list[Cell] = []
            for k in keys:
                if table["suite"] == "generalization":
                    vals = [float(fe[1]["generalization"][k]) for r in g.runs if (fe := final_eval(r)) is not None
                            and isinstance((fe[1].get("generalization") or {}).get(k), int | float)]
                    row.append(_cell(vals))
                elif absolute:
                    reached = k.isdigit() and int(k) <= min(ours)
                    row.append(_mean_robustness_at(g, None, int(k)) if reached else None)
                else:
                    row.append(_mean_robustness_at(g, None if k == "Mean" else int(k) / table["updates"]))
                row.append((*ref[g.key][k], 5) if k in ref[g.key] else None)
            rows.append(row)
        when = (" Columns: PPO updates, ours read at the same update (the paper's own budget)." if absolute else
                "")
        out.append(Table(label + ":vs-paper", f"Ours next to the paper's {label} (reference values, not results)."
                         + when,
                         "", [g.name for g in present], cols, rows, 3 if label == "tab:mg_solved_rates" else 2,
                         bold_rows=()))
    return out


# --- the report -------------------------------------------------------------------------------------------
def run_budget(r: RunData) -> tuple[int | None, int]:
    """``(workers, updates)`` of a run: the budget of the curriculum (``ppo.num_workers`` x ``updates``)."""
    ppo = r.config.get("ppo") if isinstance(r.config.get("ppo"), dict) else {}
    workers = ppo.get("num_workers")
    return (None if workers is None else int(workers), int(r.config.get("updates", 0)))


def budget_warning(groups: list[Group]) -> str | None:
    """A sentence when the runs compared (one env) were trained with different budgets, else None."""
    budgets: dict[tuple[int | None, int], list[str]] = {}
    for g in groups:
        for r in g.runs:
            budgets.setdefault(run_budget(r), []).append(f"{g.name} s{r.seed}")
    if len(budgets) < 2:
        return None
    parts = [f"{'?' if w is None else w} x {u} ({', '.join(names)})" for (w, u), names in sorted(
        budgets.items(), key=lambda kv: (kv[0][0] or 0, kv[0][1]))]
    env = groups[0].env
    return (f"the {env} runs compared have different budgets (workers x updates): {'; '.join(parts)}; their "
            "numbers are not comparable as they stand (use --at-update, or runs of one budget)")


def write_report(paths: list[str | Path], out: str | Path, *, at: int | None = None, paper: bool = False,
                 plots: bool = True, reps: int = 2000) -> Path:
    """Read the run directories in ``paths`` and write ``out/report.md``, ``out/tables.tex``, ``out/*.png``
    and ``out/summary.json`` (the numbers of every table). Returns the path of ``report.md``.

    Args:
        at: report the evaluation at this PPO update (the largest one <= at) instead of each run's last.
        paper: add the paper's published numbers next to ours, labelled as reference values.
        reps: bootstrap resamples for the confidence intervals (rliable: 2000 or more).
    """
    runs = read_runs(list(paths))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    groups = group_runs(runs)
    envs = sorted({g.env for g in groups})
    md = ["# pathcl report", "", f"{len(runs)} runs in {len(groups)} groups (env, curriculum, label).", ""]
    md += ["| Env | Group | Seeds | Updates | Last evaluation |", "|---|---|---|---|---|"]
    for g in groups:
        last = [fe[0] for r in g.runs if (fe := final_eval(r, at)) is not None]
        updates = sorted({int(r.config.get("updates", 0)) for r in g.runs})
        md.append(f"| {g.env} | {g.name} | {', '.join(str(r.seed) for r in g.runs)} | "
                  f"{'/'.join(map(str, updates))} | {'/'.join(map(str, sorted(set(last)))) or 'none'} |")
    md.append("")
    for env in envs:
        warning = budget_warning([g for g in groups if g.env == env])
        if warning:
            print(f"pathcl report: warning: {warning}", file=sys.stderr)
            md += [f"**Warning:** {warning}", ""]
    tex, summary = [], {"groups": [], "tables": {}, "aggregate": {}}
    for g in groups:
        summary["groups"].append({"env": g.env, "curriculum": g.curriculum, "label": g.label, "name": g.name,
                                  "runs": [r.name for r in g.runs]})
    for env in envs:
        eg = [g for g in groups if g.env == env]
        md += [f"## {env}", ""]
        task_title = report_spec(env).task_title
        for title, table in ((task_title, robustness_table(eg, at)),
                             ("Generalization", generalization_table(eg, at)),
                             (f"{task_title} over training", over_updates_table(eg))):
            if table is None:
                continue
            md += [f"### {title}", "", table.caption, "", table.markdown(), ""]
            tex.append(table.latex())
            summary["tables"][table.label] = _table_json(table)
        settings = curriculum_settings_lines(eg)
        if settings:
            md += ["### Curriculum settings (resolved) and dynamics", "",
                   "Every curriculum hyperparameter as the run resolved it (the paper's values, scaled below the "
                   "paper's budget by the rule of `pathcl.curricula.budget`), the draws per buffer slot B x U / N "
                   "that the rule holds at the paper's value, and what the curriculum did by the end of the run "
                   "(values of different seeds separated by /; `-`: not applicable).", "", *settings, ""]
        frontier = frontier_lines(eg)
        if frontier:
            md += ["### What the curricula trained on", "",
                   "From the training log: per evaluation point U, the mean over the 100 updates up to U of each run "
                   "(terminated paths: the count by U), then the mean over seeds with their range in brackets.", "",
                   *frontier]
        stats = aggregate_stats(eg, at, reps)
        if stats:
            md += [f"### Aggregate {task_title[0].lower() + task_title[1:]} statistics (rliable)", "",
                   _stats_markdown(stats, env), ""]
            summary["aggregate"][env] = stats
        if plots:
            from pathcl.experiments import plots as P

            pngs = P.all_plots(eg, stats, out, env)
            if pngs:
                md += ["### Plots", ""] + [f"![{name}]({png.name})" for name, png in pngs] + [""]
        if paper:
            tables = [t for t in [paper_comparison(eg, at), *paper_summaries(eg)] if t is not None]
            if tables:
                md += ["### Reference values from the paper (not results of these runs)", ""]
                for t in tables:
                    md += [t.caption, "", t.markdown(), ""]
    missing = [r.name for r in runs if not r.evals]
    if missing:
        md += ["Runs without evaluations (left out of the tables): " + ", ".join(missing), ""]
    (out / "report.md").write_text("\n".join(md))
    (out / "tables.tex").write_text("% written by pathcl report; needs \\usepackage{booktabs}\n\n"
                                    + "\n\n".join(tex) + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True, default=float) + "\n")
    return out / "report.md"


def _table_json(t: Table) -> dict[str, Any]:
    return {"rows": t.rows, "cols": t.cols, "caption": t.caption,
            "cells": [[None if c is None else {"mean": c[0], "se": c[1], "n": c[2]} for c in row] for row in t.cells],
            "bold": t.bold()}


# --- command line (wired into pathcl.cli by the lead) -------------------------------------------------------
def add_report_arguments(parser: Any) -> None:
    """``pathcl report RUN_DIR... --out DIR [--at-update N] [--paper] [--no-plots] [--run-files]``"""
    parser.add_argument("run_dirs", nargs="+", help="run directories, or sweep roots holding them")
    parser.add_argument("--out", required=True, help="where report.md, tables.tex and the PNGs go")
    parser.add_argument("--at-update", type=int, default=None,
                        help="use the evaluation at this PPO update (largest <= it); default: each run's last")
    parser.add_argument("--paper", action="store_true",
                        help="add the paper's published numbers next to ours, labelled as reference values")
    parser.add_argument("--no-plots", action="store_true", help="tables only")
    parser.add_argument("--run-files", action="store_true",
                        help=f"also copy each run's {', '.join(RUN_FILES)} and {EVAL_DIR}/*.json to OUT/runs/<run>/ "
                             "(what a published report carries, so a re-run can be compared)")


def report_main(args: Any) -> int:
    dirs = find_run_dirs(list(args.run_dirs))
    if args.run_files:
        check_run_names(dirs)  # before anything is written
    path = write_report(dirs, args.out, at=args.at_update, paper=args.paper, plots=not args.no_plots)
    if args.run_files:
        copy_run_files(dirs, Path(args.out))
    print(path)
    return 0


#: the small files of every published run, copied beside its report (``runs/<name>/``) so that a re-run can be
#: compared line by line and a sweep root can be rebuilt from them (``done.json`` + ``run.json``: the sweep skips
#: the run); checkpoints and TensorBoard events stay out (large, and nothing reads them to compare)
RUN_FILES = (CONFIG_NAME, REQUEST, DONE_NAME, METRICS_NAME)


def check_run_names(run_dirs: list[Path]) -> None:
    """Raise ``ValueError`` if two runs share a name: their files would overwrite each other under ``runs/``."""
    names = [Path(d).name for d in run_dirs]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:
        raise ValueError(f"runs of the same name from different directories ({', '.join(clash)}) would overwrite "
                         "each other under runs/; report them without --run-files, or rename one")


def copy_run_files(run_dirs: list[Path], out: Path) -> list[str]:
    """Copy :data:`RUN_FILES` and ``eval/*.json`` of each run to ``out/runs/<run>/``; returns the copied paths.

    Raises:
        ValueError: two runs of the same name (from different sweep roots) would overwrite each other's files.
    """
    import shutil

    check_run_names(run_dirs)
    copied = []
    for d in map(Path, run_dirs):
        dest = out / "runs" / d.name
        (dest / EVAL_DIR).mkdir(parents=True, exist_ok=True)
        for name in RUN_FILES:
            if (d / name).is_file():
                shutil.copy2(d / name, dest / name)
                copied.append(str(dest / name))
        for f in sorted((d / EVAL_DIR).glob("*.json")):
            shutil.copy2(f, dest / EVAL_DIR / f.name)
            copied.append(str(dest / EVAL_DIR / f.name))
    return copied
