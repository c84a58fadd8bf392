"""pathcl: curriculum learning for RL over explicit curriculum DAGs (PATH and baselines).

What ``import pathcl`` loads, exactly: this module and, if it is installed, Gymnasium (which imports numpy), to
register the Gymnasium id ``pathcl/BipedalWalkerTerrain-v0`` once, by an entry-point string - no pathcl
subpackage, no environment code, no Box2D or pygame (they load at ``gymnasium.make``), no JAX. Without Gymnasium
the id is simply not registered.

The light core needs numpy and Gymnasium only (``pip install pathcl``): :mod:`pathcl.curricula`,
:mod:`pathcl.dag`, :mod:`pathcl.scores` and :mod:`pathcl.integrations`. The command line, the JAX environments
and trainers need the ``train`` extra (``pip install "pathcl[train]"``); the walker env alone needs the
``walker`` extra (Box2D, pygame-ce).
"""

__version__ = "0.1.0"

#: The Gymnasium id of the parametric BipedalWalker (:mod:`pathcl.envs.bipedal`), its entry point and step
#: limit; the same values as ``pathcl.envs.bipedal.family.ENV_ID`` / ``MAX_EPISODE_STEPS`` (a test checks),
#: written out here so that registering the id imports no environment module.
_WALKER_ID = "pathcl/BipedalWalkerTerrain-v0"
_WALKER_ENTRY_POINT = "pathcl.envs.bipedal.env:BipedalWalkerTerrain"
_WALKER_MAX_EPISODE_STEPS = 2000


def _register_gymnasium_ids() -> bool:
    """Register ``pathcl/BipedalWalkerTerrain-v0`` with Gymnasium unless it is registered already.

    Called once, by ``import pathcl``, so that ``import pathcl; gymnasium.make("pathcl/BipedalWalkerTerrain-v0")``
    works (Gymnasium >= 1.0 has no plug-in entry points; without importing pathcl,
    ``gymnasium.make("pathcl:pathcl/BipedalWalkerTerrain-v0")`` makes Gymnasium import it first). Returns False
    when Gymnasium is not installed.
    """
    try:
        import gymnasium
    except ImportError:
        return False
    if _WALKER_ID not in gymnasium.registry:
        gymnasium.register(id=_WALKER_ID, entry_point=_WALKER_ENTRY_POINT,
                           max_episode_steps=_WALKER_MAX_EPISODE_STEPS)
    return True


_register_gymnasium_ids()


def register_env(*args, **kwargs):
    """Register an environment with pathcl's commands (:func:`pathcl.registry.register_env`; imported on call)."""
    from pathcl.registry import register_env as _register_env

    return _register_env(*args, **kwargs)


__all__ = ["__version__", "register_env"]
