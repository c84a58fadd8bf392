"""Curriculum overhead: median milliseconds of one ``sample()`` + ``update()`` per curriculum.

Runs :func:`pathcl.overhead.measure_overhead` at the paper's MiniGrid scale (N = 4000, B = 32), PATH in
both phases, with uniform random returns and scores in [0, 1], on two level families - ``layered``
(:class:`pathcl.sim.LayeredDAG`, 10^5 nodes) and ``explicit`` (an ``ExplicitDAG`` of 40k int nodes, 20 layers x
2000, 3 edges each to the next layer) - and prints a table for each (or ``--json``: family -> curriculum ->
figures). Same options as ``pathcl bench overhead``; e.g.::

    PYTHONPATH=src python3 benchmarks/curriculum_overhead.py
    PYTHONPATH=src python3 benchmarks/curriculum_overhead.py --families explicit --json --repeats 1000
"""

from __future__ import annotations

import argparse
import sys

from pathcl.overhead import add_bench_overhead_arguments, bench_overhead_main


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_bench_overhead_arguments(parser)
    try:
        return bench_overhead_main(parser.parse_args(argv))
    except ValueError as err:  # the CLI convention: one line on stderr, exit code 2
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
