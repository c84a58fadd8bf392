"""Coverage of the curriculum graph versus training budget, all seven curricula (paper Section 3.4).

Runs :func:`pathcl.experiments.coverage.coverage_benchmark` on the simulated-student testbed and prints the table
(mean +- standard error over seeds); writes the figure (default ``curricula_coverage.png``). Same options as
``pathcl bench curricula``; e.g.::

    PYTHONPATH=src python3 benchmarks/curricula_coverage.py                      # defaults, ~1.5 min
    PYTHONPATH=src python3 benchmarks/curricula_coverage.py --graph grid --workers 2
    PYTHONPATH=src python3 benchmarks/curricula_coverage.py --json > coverage.json
"""

from __future__ import annotations

import argparse
import sys

from pathcl.experiments.coverage import add_bench_curricula_arguments, bench_curricula_main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bench_curricula_arguments(parser)
    try:
        return bench_curricula_main(parser.parse_args(argv))
    except ValueError as err:  # the CLI convention: one line on stderr, exit code 2
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
