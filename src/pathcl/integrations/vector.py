"""A Gymnasium vector-env wrapper that runs a pathcl curriculum inside any training loop.

The loop (``tests/test_integrations.py`` runs this very code with a stand-in policy and PPO update)::

    envs = CurriculumVectorEnv(gymnasium.vector.SyncVectorEnv([make_env] * B), curriculum)
    for iteration in range(num_iterations):
        obs, info = envs.start_rollout()             # curriculum.sample(); sub-env b resets onto batch.levels[b]
        values = []
        for t in range(T):
            action, value = policy(obs)              # the trainer's own policy and critic, value: (B,)
            values.append(value)
            obs, reward, terminated, truncated, info = envs.step(action)   # info["level"]: each sub-env's level
        last_value = policy(obs)[1]
        envs.end_rollout(values=np.stack(values), last_value=last_value)  # regret score -> curriculum.update
        if envs.batch.train:                         # Robust PLR / ACCEL exploratory batches: no gradient step
            ppo_update()

``envs.batch`` is the rollout's batch until the next ``start_rollout()``, so it can be read after ``end_rollout``.

The sub-envs follow :mod:`pathcl.integrations.levels`: a ``level`` attribute, kept across autoresets (the walker
does natively; wrap any env whose ``reset`` takes ``options={"level": ...}`` in
:class:`~pathcl.integrations.levels.StickyLevel`). After each rollout the wrapper reads the sub-envs' ``level``
back and raises if one is not the level it was given (something reassigned it).

Switching (``switch=``, :class:`~pathcl.integrations.feedback.RolloutFeedback` has the details):

- ``"rollout"`` (default, as pathcl's own trainers and the paper): each rollout starts with a reset of every
  sub-env onto a new batch, so each slot's numbers belong to its level only; an episode the previous rollout cut
  off is not continued. Use it when episodes are shorter than a rollout (the maze: 250 steps per episode at most,
  256-step rollouts), and with Robust PLR and ACCEL (only this mode can skip their exploratory batches).
- ``"episode"``: no reset between rollouts (``start_rollout()`` returns the last step's observations); a sub-env
  takes its slot's next level when its episode ends, episodes run across rollouts, and the curriculum is updated
  at the first ``end_rollout`` at which every slot of its batch has completed an episode (``end_rollout``
  returns None until then). Use it when an episode can outlast a rollout: BipedalWalker's 2000-step episodes,
  MiniGrid DoorKey-8x8's 640 steps against SB3's ``n_steps=128``; per-rollout switching would cut every such
  episode, so its levels would be scored without a single completed episode.

Per-slot returns, episode counts and the score are :class:`~pathcl.integrations.feedback.RolloutFeedback`'s; the
score comes from the values the trainer passes to :meth:`CurriculumVectorEnv.end_rollout` (positive value loss or
MaxMC), or from returns alone when it passes none (the documented fallback there). Truncations are recorded as
such and bootstrapped where the value of the final observation is known (``NEXT_STEP``: the value of the reset
step, whose observation is the final one; ``SAME_STEP``: ``end_rollout(final_values=)``; else scored as a
termination). Wrap the base vector env directly, inside any reward-normalizing wrapper, so that the recorded
returns are the raw ones; pass the normalized rewards as ``end_rollout(rewards=...)`` when the critic learns those.

Both of Gymnasium's autoreset modes that step every sub-env are supported: ``SAME_STEP`` (the reset observation
comes with the last step) and ``NEXT_STEP`` (the default; the step after an episode's end only resets, and is
left out of returns and scores). ``DISABLED`` is rejected: the wrapper cannot know when the trainer resets.

Checkpoints: ``envs.state_dict()`` (JSON-safe: ``json.dump``, ``pickle`` or ``torch.save`` it beside the model)
and ``envs.load_state_dict(state)`` on a wrapper over a curriculum built with the same arguments; the next
batches are then the ones the saved run would have sampled.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper

from pathcl.curricula.base import Batch, Curriculum
from pathcl.integrations.feedback import RolloutFeedback
from pathcl.integrations.levels import LEVEL_ATTR, check_level_attribute, set_levels
from pathcl.scores import SlotScores

__all__ = ["CurriculumVectorEnv", "same_level"]

_SUPPORTED = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def same_level(a: Any, b: Any) -> bool:
    """Whether two levels (as the sub-envs hold them) are equal; arrays and dataclasses of arrays included."""
    if a is b:
        return True
    try:
        eq = a == b
        return bool(eq) if isinstance(eq, bool | np.bool_) else bool(np.all(eq))
    except Exception:  # noqa: BLE001 - incomparable or ambiguous: not provably equal
        return False


class CurriculumVectorEnv(VectorWrapper):
    """Assign a curriculum's levels to a vector env's sub-envs and feed the rollouts back (module docstring).

    Args:
        env: a Gymnasium vector env of ``curriculum.batch_size`` sub-envs that follow the level convention.
        curriculum: the :class:`pathcl.curricula.Curriculum` to drive.
        to_env: ``to_env(level) -> what the sub-env's level attribute takes``; default: the level itself
            (the walker takes :class:`~pathcl.envs.bipedal.WalkerLevel`; ``family.encode`` gives JSON data).
        switch: ``"rollout"`` (default) or ``"episode"`` (module docstring).
        score, gamma, gae_lambda, aggregate, max_history: as :class:`RolloutFeedback` (``"pvl"``, 0.99, 0.95,
            ``"steps"``, 10000); pass the trainer's ``gamma`` and ``gae_lambda``.
        check_levels: read the sub-envs' ``level`` back after every rollout (default True; one ``get_attr``
            per rollout) and raise ``RuntimeError`` if one differs from the level given.

    Attributes:
        feedback: the :class:`RolloutFeedback` (``feedback.last``: what the curriculum got last;
            ``feedback.dropped_episodes``: ``switch="episode"`` episodes credited to no batch).

    Raises:
        ValueError: the sizes differ, the autoreset mode is ``DISABLED``, or the sub-envs have no ``level``.
    """

    def __init__(self, env: VectorEnv, curriculum: Curriculum, *, to_env: Callable[[Any], Any] | None = None,
                 switch: str = "rollout", score: str = "pvl", gamma: float = 0.99, gae_lambda: float = 0.95,
                 aggregate: str = "steps", max_history: int = 10_000, check_levels: bool = True):
        super().__init__(env)
        if env.num_envs != curriculum.batch_size:
            raise ValueError(f"the vector env has {env.num_envs} sub-environments but the curriculum's batch_size is "
                             f"{curriculum.batch_size}; make them equal (one level per sub-environment)")
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        mode = mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
        if mode not in _SUPPORTED:
            raise ValueError(f"autoreset_mode must be one of {', '.join(m.name for m in _SUPPORTED)}, got {mode.name}")
        self.autoreset_mode = mode
        self._next_step = mode == AutoresetMode.NEXT_STEP
        self.feedback = RolloutFeedback(curriculum, score=score, gamma=gamma, gae_lambda=gae_lambda,
                                        aggregate=aggregate, max_history=max_history, switch=switch,
                                        autoreset="next-step" if self._next_step else "same-step")
        check_level_attribute(env)
        self._per_episode = switch == "episode"
        self.to_env = to_env if to_env is not None else (lambda level: level)
        self.check_levels = bool(check_levels)
        self._resetting = np.zeros(env.num_envs, dtype=bool)  # NEXT_STEP: the next step of these only resets
        self._assigned: list[Any] = []  # the curriculum level each sub-env's next reset uses
        self._assigned_env: list[Any] = []  # the same, as given to the sub-env (to_env)
        self._playing: list[Any] = []  # the level of each sub-env's current episode
        self._level_info: np.ndarray | None = None
        self._level_mask = np.ones(env.num_envs, dtype=bool)
        self._last: tuple[Any, dict] | None = None

    @property
    def curriculum(self) -> Curriculum:
        return self.feedback.curriculum

    @property
    def switch(self) -> str:
        """``"rollout"`` or ``"episode"`` (module docstring)."""
        return self.feedback.switch

    @property
    def batch(self) -> Batch | None:
        """The batch of the rollout under way or just ended (``batch.train``, ``batch.levels``): readable after
        :meth:`end_rollout` until the next :meth:`start_rollout`; with ``switch="episode"``, the pending batch."""
        return self.feedback.batch

    @property
    def levels(self) -> list[Any]:
        """The curriculum level of each sub-env's current episode (what ``info["level"]`` holds)."""
        return list(self._playing)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env. ``options={"level": [one level per sub-env]}`` assigns those levels first
        (:func:`~pathcl.integrations.levels.set_levels`); other options go to every sub-env.

        Raises:
            RuntimeError: during a rollout (its episodes would be cut): call :meth:`end_rollout` first; with
                ``switch="episode"`` also between rollouts once stepping has begun (:meth:`start_rollout`
                resets when it has to).
        """
        if self.feedback.active:
            raise RuntimeError("reset() during a rollout would cut its episodes; call end_rollout() first (each "
                               "start_rollout() resets the sub-environments itself)")
        if self.switch == "episode" and not self.feedback.reset_required:
            raise RuntimeError('reset() with switch="episode" would cut the episodes that run across rollouts; call '
                               "start_rollout() only (it resets the sub-environments when needed)")
        if options is not None and LEVEL_ATTR in options:
            options = dict(options)
            levels = list(options.pop(LEVEL_ATTR))
            set_levels(self.env, [self.to_env(lv) for lv in levels])
            self._set_assigned(levels)
            self._playing = list(levels)
            self._level_info = None
        return self._reset(seed, options or None)

    def start_rollout(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Begin a rollout; returns ``(obs, info)`` to act on.

        ``switch="rollout"``: ``curriculum.sample()``, ``batch.levels[b]`` on sub-env ``b``, reset all.
        ``switch="episode"``: the same on the first call (and the first after :meth:`load_state_dict`); later
        calls reset nothing and return the last step's ``(obs, info)``. ``seed`` / ``options`` go to the vector
        env's ``reset`` when there is one (options must not hold ``"level"``).
        """
        if options is not None and LEVEL_ATTR in options:
            raise ValueError('start_rollout() takes its levels from the curriculum; options must not hold "level"')
        batch = self.feedback.begin()
        if not self.feedback.reset_required and self._last is not None:
            return self._last
        levels = list(batch.levels)
        set_levels(self.env, [self.to_env(lv) for lv in levels])
        self._set_assigned(levels)
        self._playing = list(levels)
        self._level_info = None
        return self._reset(seed, options)

    def step(self, actions: Any):
        """The vector env's ``step``, recorded for the curriculum (during a rollout).

        ``info["level"]`` (with Gymnasium's mask ``info["_level"]``, all True): an object array of each sub-env's
        curriculum level, the level of the episode this step's reward belongs to (so at a done, the level that
        ended; a ``NEXT_STEP`` reset step already shows the next one). The array is shared between steps until a
        level changes: copy it to keep it.
        """
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        dones = terminated | truncated
        feedback = self.feedback
        if feedback._active:
            feedback.record(rewards, dones, self._resetting if self._next_step else None, truncated)
        if self._playing:
            if self._level_info is None:
                self._level_info = np.empty(self.num_envs, dtype=object)
                for i, lv in enumerate(self._playing):
                    self._level_info[i] = lv
            info[LEVEL_ATTR], info["_" + LEVEL_ATTR] = self._level_info, self._level_mask  # a fresh dict per step
            if self._per_episode and dones.any():
                for i in np.flatnonzero(dones):  # its next episode plays the level assigned to it now
                    self._playing[i] = self._assigned[i]
                self._level_info = None
        if self._next_step:
            self._resetting = dones
        self._last = (obs, info)
        return obs, rewards, terminated, truncated, info

    def end_rollout(self, values: Any = None, last_value: Any = None, rewards: Any = None,
                    final_values: Any = None) -> SlotScores | None:
        """Score the rollout and call ``curriculum.update`` (:meth:`RolloutFeedback.finish`, same arguments).

        ``values``: (T, B) critic values of the T steps since :meth:`start_rollout`; ``last_value``: (B,) values of
        the observations the last step returned; None for both: the fallback score from returns alone.
        ``final_values``: optional (T, B) values of the final observations of truncated steps (``SAME_STEP``).

        Returns:
            What ``curriculum.update`` got (:class:`~pathcl.scores.SlotScores`: ``.returns``, ``.scores``,
            ``.episodes``), or None with ``switch="episode"`` when the batch is still waiting for an episode.

        Raises:
            RuntimeError: a sub-env's ``level`` is no longer the one it was given (``check_levels``).
        """
        out = self.feedback.finish(values=values, last_value=last_value, rewards=rewards, final_values=final_values)
        if self.check_levels:
            self._verify_levels()
        if self.feedback.new_levels is not None:  # switch="episode": from each sub-env's next episode on
            levels = self.feedback.new_levels
            set_levels(self.env, [self.to_env(lv) for lv in levels])
            self._set_assigned(levels)
            self.feedback.new_levels = None
            if self._next_step:  # a sub-env whose last step was a done resets onto the new level next step
                for i in np.flatnonzero(self._resetting):
                    self._playing[i] = levels[i]
                self._level_info = None
        return out

    def state_dict(self) -> dict:
        """:meth:`RolloutFeedback.state_dict` (between rollouts; JSON-safe)."""
        return self.feedback.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`; the next :meth:`start_rollout` resets every sub-env onto its level."""
        self.feedback.load_state_dict(state)
        self._last = None

    # --- helpers -------------------------------------------------------------------------------------------
    def _set_assigned(self, levels: list[Any]) -> None:
        self._assigned = list(levels)
        self._assigned_env = [self.to_env(lv) for lv in levels]

    def _verify_levels(self) -> None:
        if not self._assigned_env:
            return
        held = self.env.unwrapped.get_attr(LEVEL_ATTR)
        for i, (got, want) in enumerate(zip(held, self._assigned_env, strict=True)):
            if not same_level(got, want):
                raise RuntimeError(
                    f"sub-environment {i} holds level {got!r} but was given {want!r}: something reassigned its "
                    f"{LEVEL_ATTR!r} attribute (a set_attr, a wrapper, or a reset with a different level option); "
                    "levels must come from the curriculum wrapper only")

    def _reset(self, seed, options):
        out = self.env.reset(seed=seed, options=options)
        self._resetting = np.zeros(self.num_envs, dtype=bool)
        self._last = out
        return out
