"""``pathcl sweep``: the command-line arguments and the command."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from pathcl.experiments.sweep.config import SweepConfig, expand, load_config, parse_config
from pathcl.experiments.sweep.driver import run_sweep
from pathcl.experiments.sweep.live import summarize
from pathcl.registry import DEFAULT_ENV, env_names


# --- command line (wired into pathcl.cli by the lead) -------------------------------------------------------
def add_backend_arguments(parser: Any) -> None:
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local: processes on this machine (at most one per core); ray: Ray tasks")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (host:port, ray://host:port or auto); default: start a local Ray")
    parser.add_argument("--workers", type=int, default=None,
                        help="runs at once (default: the number of cores, or the Ray cluster's CPUs)")


def add_sweep_arguments(parser: Any) -> None:
    """``pathcl sweep [CONFIG.toml | --preset NAME --scale paper|cpu] --out ROOT ...``"""
    from pathcl.experiments.paper_sweeps import PAPER_SWEEPS

    parser.add_argument("config", nargs="?", help="sweep config (TOML); or use --preset")
    parser.add_argument("--preset", default=None, metavar="SWEEP",
                        help=f"a paper sweep (pathcl.experiments.paper_sweeps): {', '.join(PAPER_SWEEPS)}")
    parser.add_argument("--scale", choices=("paper", "cpu"), default="cpu",
                        help="with --preset: paper budgets (20k updates, 5 seeds) or the 2-core cpu scale")
    parser.add_argument("--env", default=DEFAULT_ENV,
                        help=f"with --preset: a registered environment, {', '.join(env_names())} "
                             f"(default: {DEFAULT_ENV})")
    parser.add_argument("--seeds", type=int, default=None,
                        help="with --preset: seeds 0..N-1 instead of the paper sweep's 5 (e.g. 3 for a shorter "
                             "study)")
    parser.add_argument("--out", default=None, help="sweep root: one run directory per run (required unless --dry-run)")
    add_backend_arguments(parser)
    parser.add_argument("--dry-run", action="store_true",
                        help="list the runs, their state (all new without --out) and an estimated wall time; write "
                             "nothing")


def config_from_args(args: Any) -> SweepConfig:
    if (args.config is None) == (args.preset is None):
        raise ValueError("give either a sweep config file or --preset NAME")
    if args.config is not None:
        return load_config(args.config)
    from pathcl.experiments.paper_sweeps import NOTES, budget_notes, paper_sweep

    data = paper_sweep(args.preset, args.scale, args.env)
    if getattr(args, "seeds", None) is not None:
        if args.seeds < 1:
            raise ValueError(f"--seeds must be an integer >= 1, got {args.seeds}")
        data["sweep"]["seeds"] = args.seeds
    cfg = parse_config(data, source=f"paper sweep {args.preset}")
    for note in NOTES:
        print(f"pathcl sweep: note: {note}", file=sys.stderr)
    for note in budget_notes(expand(cfg)):  # a paper sweep whose budget the rule cannot hold: not a reproduction
        print(f"pathcl sweep: warning: {note}", file=sys.stderr)
    return cfg


def sweep_main(args: Any) -> int:
    cfg = config_from_args(args)
    outcomes = run_sweep(cfg, args.out, backend=args.backend, workers=args.workers, address=args.address,
                         dry_run=args.dry_run)
    return 0 if args.dry_run else summarize(outcomes, Path(args.out))
