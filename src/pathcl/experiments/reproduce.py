"""``pathcl reproduce``: one of the paper's experiments (a paper sweep of :mod:`pathcl.experiments.paper_sweeps`,
``--preset NAME``) at the cpu or paper scale, then its report beside the paper's numbers, published under
``RESULTS/<env>-<scale>/<sweep>/``
(:func:`results_dir`) with its provenance and the small files of every run
(:func:`pathcl.experiments.report.copy_run_files`).
"""

from __future__ import annotations

import json
import shlex
import time
from pathlib import Path
from typing import Any

from pathcl.experiments import report, sweep
from pathcl.experiments.paper_sweeps import SCALES, paper_sweep
from pathcl.experiments.report import copy_run_files
from pathcl.experiments.sweep import add_backend_arguments
from pathcl.registry import DEFAULT_ENV, env_names
from pathcl.train.rundir import RunDir, is_run_dir, read_config_json

__all__ = ["REPRODUCE_SWEEPS", "REPRODUCE_CPU_SEEDS", "add_reproduce_arguments", "reproduce_main"]

#: the paper sweeps ``pathcl reproduce`` publishes, and the seeds each uses at the cpu scale (components: 3, not the
#: paper's 5, which would add two thirds to the sweep's runs; 3 show whether the phases differ, and the report says 3)
REPRODUCE_SWEEPS = ("main", "components", "short-horizon", "short-horizon-5k")
REPRODUCE_CPU_SEEDS = {"main": 5, "components": 3, "short-horizon": 3, "short-horizon-5k": 3}

def results_dir(results: str | Path, env: str, scale: str, sweep_name: str) -> Path:
    """Where ``pathcl reproduce`` publishes paper sweep ``sweep_name``: ``RESULTS/<env>-<scale>/<sweep_name>/``,
    except the paper-budget 5k column, whose budget is the paper's at every scale: ``RESULTS/<env>-paper-5k/`` for
    the cpu student."""
    if sweep_name == "short-horizon-5k" and scale == "cpu":
        return Path(results) / f"{env}-paper-5k"
    return Path(results) / f"{env}-{scale}" / sweep_name


def add_reproduce_arguments(parser: Any) -> None:
    """``pathcl reproduce [--env ENV] --scale cpu [--preset main] [--out ROOT] [--results DIR] [--report-only]``"""
    parser.add_argument("--env", default=DEFAULT_ENV,
                        help=f"a registered environment: {', '.join(env_names())} (default: {DEFAULT_ENV})")
    parser.add_argument("--scale", choices=SCALES, default="cpu")
    parser.add_argument("--preset", choices=REPRODUCE_SWEEPS, default="main", metavar="SWEEP",
                        help="which paper sweep (default: main): " + ", ".join(REPRODUCE_SWEEPS) + "; cpu-scale seeds: "
                             + ", ".join(f"{k} {v}" for k, v in REPRODUCE_CPU_SEEDS.items()))
    parser.add_argument("--out", default=None, help="sweep root (default: runs/reproduce-<env>-<scale>; the paper "
                                                    "sweeps may share one root: identical runs are trained once)")
    parser.add_argument("--results", default="results",
                        help="where the published report goes: RESULTS/<env>-<scale>/<sweep>/ (default: results)")
    add_backend_arguments(parser)
    parser.add_argument("--report-only", action="store_true", help="skip the sweep; report what is there")


def reproduce_main(args: Any) -> int:
    """Run a paper sweep, then write its report with the paper's numbers under ``RESULTS/<env>-<scale>/<sweep>/``
    (``report.md``, ``tables.tex``, ``summary.json``, PNGs and ``provenance.json``: the command, the pathcl commit of
    every run, the date; its ``"preset"`` is the paper sweep, as the command's flag names it); prints the comparison
    table."""
    name = getattr(args, "preset", "main")
    root = Path(args.out or f"runs/reproduce-{args.env}-{args.scale}")
    data = paper_sweep(name, args.scale, args.env)
    if args.scale == "cpu":
        data["sweep"]["seeds"] = REPRODUCE_CPU_SEEDS[name]
    cfg = sweep.parse_config(data, source=f"paper sweep {name}")
    status = 0
    if not args.report_only:
        status = sweep.summarize(sweep.run_sweep(cfg, root, backend=args.backend, workers=args.workers,
                                                 address=args.address), root)
    wanted = {spec.name for spec in sweep.expand(cfg)}
    # finished runs only: a run still training (or stopped) would be reported at whatever update it reached
    run_dirs = sorted(d for d in root.iterdir() if d.name in wanted and is_run_dir(d)
                      and RunDir(d).done_path.is_file()) if root.is_dir() else []
    if not run_dirs:
        raise FileNotFoundError(f"no runs of paper sweep {name!r} under {root}: run without --report-only first")
    out = results_dir(args.results, args.env, args.scale, name)
    md = report.write_report(run_dirs, out, paper=True)
    copy_run_files(run_dirs, out)
    commits = sorted({str(read_config_json(d).get("git_commit")) for d in run_dirs})
    provenance = {
        "command": " ".join(shlex.quote(a) for a in [
            "pathcl", "reproduce", "--env", args.env, "--scale", args.scale, "--preset", name, "--out", str(root),
            "--results", str(args.results)]),
        "preset": name, "env": args.env, "scale": args.scale, "seeds": cfg.seeds,
        "runs": [d.name for d in run_dirs], "missing_runs": sorted(wanted - {d.name for d in run_dirs}),
        "pathcl_commits": commits, "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    (out / "provenance.json").write_text(json.dumps(provenance, indent=2) + "\n")
    groups = [g for g in report.group_runs(report.read_runs(run_dirs)) if g.env == args.env]
    table = report.paper_comparison(groups)
    if table is not None:
        print(table.caption)
        print(table.markdown())
    for t in report.paper_summaries(groups):
        print()
        print(t.caption)
        print(t.markdown())
    print(f"\nreport: {md}")
    return status
