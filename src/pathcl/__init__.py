"""pathcl: curriculum learning for RL over explicit curriculum DAGs (PATH and baselines)."""

__version__ = "0.1.0"


def _register_gymnasium_ids() -> None:
    # `import pathcl; gymnasium.make("pathcl/BipedalWalkerTerrain-v0")` works. The id is registered with an
    # entry-point string, so this imports Gymnasium and the walker's numpy-only level modules, never Box2D or
    # pygame (they load at make). Gymnasium >= 1.0 has no plug-in entry points any more; without importing
    # pathcl, "pathcl:pathcl/BipedalWalkerTerrain-v0" makes Gymnasium import it first.
    from pathcl.envs.bipedal import register

    register()  # idempotent; a no-op without Gymnasium


_register_gymnasium_ids()
