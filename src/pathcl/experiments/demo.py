"""``pathcl demo``: PATH on the maze (:data:`pathcl.registry.DEFAULT_ENV`) with the cpu preset, both test
suites, and a short report.

Re-running the demo continues the run already in ``--out`` (nothing is overwritten); on a finished demo it says
so and where the report is, and trains nothing.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pathcl.registry import DEFAULT_ENV, get_env

#: PPO updates of the demo: the cpu preset's budget, minutes of training on a laptop CPU (README.md gives the
#: measured times)
DEMO_UPDATES = 2000

def learning_curve_png(metrics: list[dict[str, Any]], evals: list[dict[str, Any]], path: Path) -> Path:
    """Training return / solved rate, sampled-level complexity and robustness over PPO updates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def series(key: str) -> tuple[np.ndarray, np.ndarray]:
        rows = [(m["update"], m[key]) for m in metrics if m.get(key) is not None]
        return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows])) if rows else (np.zeros(0),) * 2

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for key, label in (("mean_return", "mean return"), ("solved_rate", "solved rate")):
        x, y = series(key)
        axes[0].plot(x, y, label=label)
    axes[0].set_title("training levels")
    for key, label in (("level_blocks", "blocks"), ("level_shortest_path", "shortest path")):
        x, y = series(key)
        axes[1].plot(x, y, label=label)
    axes[1].set_title("complexity of sampled levels")
    if evals:
        x = [e["update"] for e in evals]
        axes[2].plot(x, [e["robustness"]["mean_solved_rate"] for e in evals], "o-", label="robustness (mean)")
        axes[2].plot(x, [e["generalization"]["solved_rate"] for e in evals], "s-", label="generalization")
        axes[2].set_ylim(0, 1.02)
    axes[2].set_title("test suites: solved rate")
    for ax in axes:
        ax.set_xlabel("PPO updates")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(run: Path, trained: dict, references: dict[str, dict]) -> Path:
    from pathcl.experiments.paper_numbers import reference
    from pathcl.train.rundir import DONE_NAME, read_config_json, read_done, read_evals, read_metrics

    # the paper's PATH after 20k updates with the paper preset: a reference, not a result of this run
    labels = get_env(DEFAULT_ENV).report
    paper_rob = reference(labels.robustness_label)["values"]["path"]["Mean"][0]
    paper_gen = reference(labels.generalization_label)["values"]["path"]["solved_rate"][0]

    config = read_config_json(run)
    metrics = read_metrics(run)
    evals = sorted(read_evals(run).values(), key=lambda e: e["update"])
    learning_curve_png(metrics, evals, run / "learning_curve.png")
    last = metrics[-1] if metrics else {}
    done = read_done(run)
    if done is None:
        raise FileNotFoundError(f"{run} has not finished (no {DONE_NAME}): train it before writing its report")
    cfg = config["config"]
    rob = {"trained": trained["robustness"], **{k: v["robustness"] for k, v in references.items()}}
    gen = {"trained": trained["generalization"], **{k: v["generalization"] for k, v in references.items()}}
    cols = list(rob)
    lines = [
        f"# pathcl demo: PATH on {get_env(DEFAULT_ENV).title} (cpu preset)",
        "",
        f"- curriculum `{cfg['curriculum']}`, preset `{cfg['preset']}`, seed {cfg['seed']}, "
        f"{done['counters']['update']} PPO updates, {done['counters']['env_steps']:,} environment steps, "
        f"training wall time {done['wall_s'] / 60:.1f} min (pathcl {config.get('pathcl_version')}, "
        f"commit {config.get('git_commit')})",
        f"- last logged interval: mean training return {last.get('mean_return', float('nan')):.3f}, "
        f"phase {last.get('phase')}, terminated paths {last.get('terminated_paths')}",
        "",
        "![learning curve](learning_curve.png)",
        "",
        "## Robustness: solved rate on the 10 layouts (100 stochastic episodes each)",
        "",
        "| Layout | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for name in rob["trained"]["solved_rate"]:
        lines.append(f"| {name} | " + " | ".join(f"{rob[c]['solved_rate'][name]:.2f}" for c in cols) + " |")
    lines.append("| **Mean** | " + " | ".join(f"**{rob[c]['mean_solved_rate']:.3f}**" for c in cols) + " |")
    lines += [
        "",
        "## Generalization: solved rate on 1000 uniform valid layouts (deterministic, one episode each)",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
        "| " + " | ".join(f"{gen[c]['solved_rate']:.3f}" for c in cols) + " |",
        "",
        f"Reference, not a result of this run: the paper's PATH after 20k updates with the paper preset "
        f"solves {paper_rob:.2f} of the robustness episodes on average and "
        f"{paper_gen:.3f} of the generalization layouts. `random` is the floor, `oracle` "
        "(BFS with full knowledge) the ceiling.",
        "",
        "## Layouts (final policy; green frame: solved rate >= 0.5)",
        "",
    ]
    for png in trained.get("files", {}).get("png", []):
        lines += [f"![{Path(png).stem.rsplit('_', 1)[-1]} layouts](eval/{Path(png).name})", ""]
    path = run / "report.md"
    path.write_text("\n".join(lines))
    return path


def finished_demo(out: Path, updates: int | None, seed: int) -> int | None:
    """The PPO updates of the finished demo in ``out`` when it is the run that ``pathcl demo`` asks for (same
    seed, and ``updates`` None or equal to them), else None (nothing there yet, a run to continue or extend, or
    one that differs, whose resume then says how)."""
    from pathcl.train.rundir import read_config_json, read_done

    try:
        done = read_done(out)
        config = read_config_json(out)["config"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if done is None:
        return None
    finished = done.get("updates")
    if not isinstance(finished, int) or config.get("seed") != seed or config.get("curriculum") != "path":
        return None
    return finished if updates in (None, finished) else None


def run_demo(out: Path, updates: int | None = None, seed: int = 0) -> int:
    """Train (or continue) the demo run in ``out``, evaluate it and the reference policies, write ``report.md``.

    ``updates``: PPO updates (default :data:`DEMO_UPDATES`; a larger number extends a finished demo). A demo that
    is already finished with these settings is not trained or evaluated again: with its ``report.md`` this only
    says where the report is; without one it writes the report (evaluating the final policy again)."""
    from pathcl.commands import evaluate_policy, train_run

    env = get_env(DEFAULT_ENV)
    env.trainer_module()  # the training stack first: without the `train` extra, the one-line error comes before any
    finished = finished_demo(out, updates, seed)  # other line
    report = out / "report.md"
    if finished is not None and report.exists():
        print(f"pathcl demo: {out} is already a finished demo ({finished} PPO updates, seed {seed}); nothing to do. "
              f"report: {report}  (to train again pass another --out or delete {out}; --updates N > {finished} "
              "extends it)")
        return 0
    if finished is not None:
        print(f"pathcl demo: {out} is already a finished demo ({finished} PPO updates, seed {seed}) without a "
              "report; writing the report only")
    else:
        updates = updates or DEMO_UPDATES
        resume = out.exists() and any(out.iterdir())
        print(f"pathcl demo: training PATH on the {env.name}, cpu preset, {updates} PPO updates -> {out}")
        train_run(env.name, "path", updates, seed, out, preset="cpu", resume=resume)
    print("evaluating the final policy and the reference policies on both suites ...")
    trained = evaluate_policy(env.name, "trained", out, "all")
    references = {name: evaluate_policy(env.name, name, out, "all") for name in ("random", "oracle")}
    report = write_report(out, trained, references)
    rob, gen = trained["robustness"], trained["generalization"]
    print(f"robustness mean solved rate {rob['mean_solved_rate']:.3f} "
          f"(random {references['random']['robustness']['mean_solved_rate']:.3f}); "
          f"generalization solved rate {gen['solved_rate']:.3f} "
          f"(random {references['random']['generalization']['solved_rate']:.3f})")
    print(f"report: {report}")
    return 0


def demo_main(args: Any) -> int:
    """``pathcl demo [--out DIR] [--updates N] [--seed S]``"""
    return run_demo(out=Path(args.out), updates=args.updates, seed=args.seed)
