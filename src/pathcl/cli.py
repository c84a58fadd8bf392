"""The ``pathcl`` command line: argument parsing and error messages only.

Every subcommand's work lives in the library; this module turns user mistakes (``ValueError``,
``FileNotFoundError``, ``FileExistsError``) and a missing optional dependency (the ``train`` extra: JAX, ...) into
one line on stderr and exit code 2, and prints each warning of a command once, as one line
(``pathcl: warning: ...``), without its Python source line.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

from pathcl.train import interrupts

EXIT_USAGE = 2

#: Top-level modules of the optional dependencies -> the extra that installs them (``pip install "pathcl[EXTRA]"``).
#: The light core (``pip install pathcl``) has numpy and Gymnasium only; every command that trains, evaluates or
#: plots needs ``train``.
EXTRA_OF_MODULE = {
    **dict.fromkeys(("jax", "jaxlib", "flax", "optax", "tensorboardX", "scipy", "matplotlib", "tqdm"), "train"),
    **dict.fromkeys(("Box2D", "pygame"), "train"),  # the walker env alone: the `walker` extra
    "ray": "ray",
    **dict.fromkeys(("torch", "stable_baselines3"), "sb3"),
}


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), like every other pathcl error."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _nonneg_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return value


def _one_of(names: Sequence[str]) -> str:
    """``("a", "b", "c")`` -> ``"a, b or c"``."""
    return " or ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else list(names))


def _add_bench(sub) -> None:
    from pathcl.registry import env_names, get_env

    bench = sub.add_parser("bench", help="benchmarks: curricula coverage, curriculum overhead, "
                                         f"{', '.join(env_names())} throughput")
    which = bench.add_subparsers(dest="bench", required=True, parser_class=_Parser)
    from pathcl.experiments.coverage import add_bench_curricula_arguments
    from pathcl.overhead import add_bench_overhead_arguments

    add_bench_curricula_arguments(which.add_parser(
        "curricula", help="simulated-student testbed: coverage vs budget for all seven curricula"))
    add_bench_overhead_arguments(which.add_parser(
        "overhead", help="time one sample()+update() per curriculum (N=4000, B=32)"))
    for name in env_names():  # one subcommand per registered environment (Environment.bench)
        spec = get_env(name)
        env = which.add_parser(name, help=spec.bench.help)
        # the trainer's PRESETS are the one list of names (the trainer is imported only when the command runs)
        env.add_argument("--preset", default=None, help="a trainer preset, paper or cpu (default: paper)")
        env.add_argument("--updates", type=_positive_int, default=spec.bench.updates, help=spec.bench.updates_help)
        for opt in spec.bench.options:
            env.add_argument(opt.flag, choices=opt.choices, default=None, help=opt.help)
        env.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def _sizes_help(index: int) -> str:
    """``--episodes`` / ``--layouts`` help: what the number counts in each environment, and its default."""
    from pathcl.registry import env_names, get_env

    return "; ".join(f"{n} {get_env(n).eval_size_names[index]} ({get_env(n).eval_sizes[index]})" for n in env_names())


def _add_train(sub) -> None:
    from pathcl.curricula import CURRICULA
    from pathcl.registry import env_names

    train = sub.add_parser("train", help="train a student with a curriculum; writes a run directory")
    train.add_argument("env", help=f"environment: {_one_of(env_names())}")
    train.add_argument("--curriculum", default=None,
                       help=f"{_one_of(tuple(CURRICULA))} (required unless --resume)")
    train.add_argument("--updates", type=_positive_int, default=None,
                       help="total PPO updates (required unless --resume; may grow on resume to extend a run)")
    train.add_argument("--seed", type=_nonneg_int, default=None, help="default 0")
    train.add_argument("--out", required=True, help="run directory (must not exist, unless --resume)")
    train.add_argument("--preset", default=None,
                       help="paper (default): Table 7 hyperparameters; cpu: a smaller student for a laptop CPU")
    train.add_argument("--resume", action="store_true",
                       help="continue the run in --out (up to --updates): flags not given are taken from its saved "
                            "configuration, flags given must equal it")
    train.add_argument("--eval-interval", type=_nonneg_int, default=None,
                       help="evaluate every k PPO updates (0: only at the end); default from the preset")
    train.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a curriculum hyperparameter (--set eps_es=0.5) or a trainer field, top-level "
                            "(--set log_interval=5) or dotted (--set ppo.num_workers=4, network.lstm_features=32); "
                            "repeatable")
    train.add_argument("--eval-episodes", type=_positive_int, default=None, help=f"evaluation size: {_sizes_help(0)}")
    train.add_argument("--eval-layouts", type=_positive_int, default=None, help=f"evaluation size: {_sizes_help(1)}")
    train.add_argument("--from", dest="branch_from", default=None, metavar="RUN_DIR",
                       help="branch a new run from another run's checkpoint (with --at: the one kept at that update; "
                            "else its latest): the run this configuration would have trained from scratch, e.g. "
                            "--curriculum path from a path-random run (PATH draws as PATH:Random until its switch)")
    train.add_argument("--at", type=_positive_int, default=None, metavar="UPDATE",
                       help="with --from: the update to branch at (a checkpoint kept at an evaluation)")


def _add_eval(sub) -> None:
    from pathcl.registry import env_names, get_env

    policies = ["trained"] + list(dict.fromkeys(p for n in env_names() for p in get_env(n).policies))
    ev = sub.add_parser("eval", help="evaluate a run (or a reference policy) on the test suites; each result is kept "
                                     "in RUN_DIR/eval/ under a name of its checkpoint and settings")
    ev.add_argument("run_dir", nargs="?", help="run directory written by `pathcl train`")
    ev.add_argument("--env", help=f"evaluate a reference policy without a run ({_one_of(env_names())})")
    ev.add_argument("--suite", choices=("robustness", "generalization", "all"), default="all")
    ev.add_argument("--policy", choices=policies, default=None,
                    help="default: trained with a run directory; with --env the first of the env's reference "
                         "policies: " + "; ".join(f"{n}: {', '.join(get_env(n).policies)}" for n in env_names()))
    ev.add_argument("--episodes", type=_positive_int, default=None, help=_sizes_help(0))
    ev.add_argument("--layouts", type=_positive_int, default=None, help=_sizes_help(1))
    ev.add_argument("--max-steps", type=_positive_int, default=None,
                    help="override the robustness layouts' own step limits")
    ev.add_argument("--checkpoint", type=_nonneg_int, default=None, metavar="UPDATE",
                    help="evaluate the run's checkpoint at this PPO update (its latest, or one it kept) instead of "
                         "the latest")
    ev.add_argument("--json", action="store_true", help="print the results as one JSON object on stdout")


def _add_demo(sub) -> None:
    from pathcl.registry import DEFAULT_ENV, get_env

    demo = sub.add_parser("demo", help=f"train PATH on {get_env(DEFAULT_ENV).title} (cpu preset), evaluate, "
                                       "write a report")
    demo.add_argument("--out", default="runs/demo")
    demo.add_argument("--updates", type=_positive_int, default=None, help="default: the cpu preset's demo budget")
    demo.add_argument("--seed", type=_nonneg_int, default=0)


def _add_experiments(sub) -> None:
    from pathcl.experiments.report import add_report_arguments
    from pathcl.experiments.reproduce import add_reproduce_arguments
    from pathcl.experiments.sweep import add_sweep_arguments

    add_sweep_arguments(sub.add_parser("sweep", help="a grid of training runs (local processes or Ray)"))
    add_report_arguments(sub.add_parser("report", help="tables, rliable statistics and plots from run directories"))
    add_reproduce_arguments(sub.add_parser(
        "reproduce", help="the main sweep at cpu or paper scale and its report next to the paper's numbers"))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pathcl", description="Curriculum learning over explicit curriculum DAGs (PATH).")
    from pathcl import __version__

    parser.add_argument("--version", action="version", version=f"pathcl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_bench(sub)
    _add_train(sub)
    _add_eval(sub)
    _add_demo(sub)
    _add_experiments(sub)
    return parser


def _run(args: argparse.Namespace) -> int:
    if args.command == "bench":
        if args.bench == "curricula":
            from pathcl.experiments.coverage import bench_curricula_main

            return bench_curricula_main(args) or 0
        if args.bench == "overhead":
            from pathcl.overhead import bench_overhead_main

            return bench_overhead_main(args) or 0
        from pathcl.commands import bench

        return bench(args)
    if args.command in ("sweep", "report", "reproduce"):
        from pathcl.experiments import report, reproduce, sweep

        run = {"sweep": sweep.sweep_main, "report": report.report_main, "reproduce": reproduce.reproduce_main}
        return run[args.command](args)
    if args.command == "demo":
        from pathcl.experiments.demo import demo_main

        return demo_main(args)
    from pathcl import commands

    return {"train": commands.train, "eval": commands.evaluate}[args.command](args)


def missing_extra(err: ImportError) -> tuple[str, str] | None:
    """``(module, extra)`` when ``err`` (or an import error it was raised from, like Gymnasium's
    ``DependencyNotInstalled`` for Box2D) is a missing optional dependency of :data:`EXTRA_OF_MODULE`, else None."""
    seen: set[int] = set()
    cause: BaseException | None = err
    while cause is not None and id(cause) not in seen:
        seen.add(id(cause))
        if isinstance(cause, ImportError) and cause.name:
            top = cause.name.split(".")[0]
            if top in EXTRA_OF_MODULE:
                return top, EXTRA_OF_MODULE[top]
        cause = cause.__cause__ or cause.__context__
    return None


def _command_env(args: argparse.Namespace) -> str | None:
    """The environment as the user named it on the command line (``pathcl train maze``), if the command has one."""
    if args.command == "demo":
        from pathcl.registry import DEFAULT_ENV

        return DEFAULT_ENV
    name = getattr(args, "env", None) or (getattr(args, "bench", None) if args.command == "bench" else None)
    return name if isinstance(name, str) else None


@contextmanager
def one_line_warnings(env: str | None = None) -> Iterator[None]:
    """Show each distinct warning of a command once, as ``pathcl: warning: MESSAGE`` on stderr (no category, no
    source line; a repeat is dropped whatever code raised it).

    ``env``: the environment as the user named it; a message that starts with the name of its curriculum
    hyperparameter column (``"minigrid: ..."`` for ``maze``) names ``env`` instead. The warning filters still apply
    (``PYTHONWARNINGS=ignore`` silences them)."""
    column = None
    if env is not None:
        try:
            from pathcl.registry import get_env

            column = get_env(env).curriculum_column
        except ValueError:
            column = None
    shown: set[str] = set()

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        text = " ".join(str(message).split())
        if column and column != env and text.startswith(f"{column}: "):
            text = f"{env}: {text[len(column) + 2:]}"
        if text in shown:
            return
        shown.add(text)
        print(f"pathcl: warning: {text}", file=sys.stderr if file is None else file, flush=True)

    with warnings.catch_warnings():
        warnings.showwarning = show
        yield


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    guard = interrupts.SigtermAsInterrupt()
    try:
        with guard, one_line_warnings(_command_env(args)):
            code = _run(args)
            interrupts.raise_pending()  # a signal whose exception was swallowed (see pathcl.train.interrupts)
        return code
    except ImportError as err:
        missing = missing_extra(err)
        if missing is None:
            raise
        module, extra = missing
        print(f"pathcl: error: `pathcl {args.command}` needs the {extra!r} extra ({module} is not installed): "
              f'pip install "pathcl[{extra}]"', file=sys.stderr)
        return EXIT_USAGE
    except (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError) as err:
        msg = str(err) if not isinstance(err, OSError) or not err.filename else f"{err.strerror}: {err.filename}"
        print(f"pathcl: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as err:
        # 128 + signal number, as a shell reports a signal's death: 130 for Ctrl-C, 143 for SIGTERM
        signum = getattr(err, "signum", signal.SIGINT)
        kept = f". Kept: {guard.kept}" if guard.kept else ""  # as the watchdog's line says it
        print(f"pathcl: interrupted ({signal.Signals(signum).name}){kept}", file=sys.stderr)
        if argv is None:  # the program (``pathcl``, ``python -m pathcl``), not a call from Python
            _exit_now(128 + int(signum))
        return 128 + int(signum)


def _exit_now(code: int) -> None:
    """End an interrupted command's process at once, past the interpreter's teardown: that waits for an XLA
    compilation still under way (tens of seconds after a SIGTERM during start-up) and has crashed in it (exit
    -11). The command has closed what it wrote by now; only the standard streams are flushed."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
