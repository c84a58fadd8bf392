"""Experiments over many runs: sweeps (local processes or Ray), reports, plots and the paper's presets.

- :mod:`pathcl.experiments.sweep`: the sweep config schema, grid expansion, backends, locking, resume.
- :mod:`pathcl.experiments.report`: run directories -> the paper's tables, rliable statistics, markdown, LaTeX.
- :mod:`pathcl.experiments.plots`: the report's figures.
- :mod:`pathcl.experiments.presets`: ``main``, ``components``, ``early-stop``, ``perturbation``,
  ``short-horizon`` at ``paper`` or ``cpu`` scale, and ``pathcl reproduce``.
- :mod:`pathcl.experiments.paper_numbers`: the paper's published numbers, as labelled reference values.

The command-line entry points (``add_*_arguments`` / ``*_main``) are imported lazily by :mod:`pathcl.cli`.
"""
