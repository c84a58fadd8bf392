"""pathcl: curriculum learning for RL over explicit curriculum DAGs (PATH and baselines)."""

__version__ = "0.1.0"
