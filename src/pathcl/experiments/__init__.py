"""Experiments over many runs: sweeps (local processes or Ray), reports, plots and the paper sweeps.

- :mod:`pathcl.experiments.sweep`: the sweep config schema, grid expansion, backends, locking, resume.
- :mod:`pathcl.experiments.report`: run directories -> the paper's tables, rliable statistics, markdown, LaTeX.
- :mod:`pathcl.experiments.tasks`: the per-task numbers of one evaluation record (tables and figures read them).
- :mod:`pathcl.experiments.plots`: the report's figures.
- :mod:`pathcl.experiments.paper_sweeps`: the paper's experiments as sweep configs, ``main``, ``components``,
  ``early-stop``, ``perturbation``, ``short-horizon``, ``short-horizon-5k`` (``pathcl sweep --preset NAME``) at
  ``paper`` or ``cpu`` scale, for any registered environment (:mod:`pathcl.registry`).
- :mod:`pathcl.experiments.reproduce`: ``pathcl reproduce``, a paper sweep and its report beside the paper's.
- :mod:`pathcl.experiments.demo`: ``pathcl demo``.
- :mod:`pathcl.experiments.paper_numbers`: the paper's published numbers, as labelled reference values.

The command-line entry points (``add_*_arguments`` / ``*_main``) are imported lazily by :mod:`pathcl.cli`. Imports
point one way: ``reproduce`` -> ``sweep`` -> ``paper_sweeps``, ``reproduce`` / ``sweep`` -> ``report`` -> ``plots`` ->
``tasks``; everything here -> :mod:`pathcl.commands` -> trainers and suites -> :mod:`pathcl.envs`.
"""
