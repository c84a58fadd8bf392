"""Experiments over many runs: sweeps (local processes or Ray), reports, plots and the paper's presets.

- :mod:`pathcl.experiments.sweep`: the sweep config schema, grid expansion, backends, locking, resume.
- :mod:`pathcl.experiments.report`: run directories -> the paper's tables, rliable statistics, markdown, LaTeX.
- :mod:`pathcl.experiments.tasks`: the per-task numbers of one evaluation record (tables and figures read them).
- :mod:`pathcl.experiments.plots`: the report's figures.
- :mod:`pathcl.experiments.presets`: ``main``, ``components``, ``early-stop``, ``perturbation``,
  ``short-horizon`` at ``paper`` or ``cpu`` scale, for any registered environment (:mod:`pathcl.registry`).
- :mod:`pathcl.experiments.reproduce`: ``pathcl reproduce``, a preset's sweep and its report beside the paper's.
- :mod:`pathcl.experiments.demo`: ``pathcl demo``.
- :mod:`pathcl.experiments.paper_numbers`: the paper's published numbers, as labelled reference values.

The command-line entry points (``add_*_arguments`` / ``*_main``) are imported lazily by :mod:`pathcl.cli`. Imports
point one way: ``reproduce`` -> ``sweep`` -> ``presets``, ``reproduce`` / ``sweep`` -> ``report`` -> ``plots`` ->
``tasks``; everything here -> :mod:`pathcl.commands` -> trainers and suites -> :mod:`pathcl.envs`.
"""
