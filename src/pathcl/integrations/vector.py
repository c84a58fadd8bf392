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
        if envs.train:                               # Robust PLR / ACCEL exploratory batches: no gradient step
            ppo_update(mask=envs.train_mask)         # (T, B) bool: the steps to train on (all, or per level)

``envs.batch`` is the rollout's batch until the next ``start_rollout()``, so it can be read after ``end_rollout``;
``envs.train`` is ``envs.batch.train`` and ``envs.train_mask`` that value at every step (``switch="rollout"``), or
per level (``switch="episode"``, below).

The sub-envs follow :mod:`pathcl.integrations.levels`: a ``level`` attribute, kept across autoresets (the walker
does natively; wrap any env whose ``reset`` takes ``options={"level": ...}`` in
:class:`~pathcl.integrations.levels.StickyLevel`). After each rollout the wrapper reads the sub-envs' ``level``
back and raises if one is not the level it was given (something reassigned it).

Switching (``switch=``, :class:`~pathcl.integrations.feedback.RolloutFeedback` has the details):

- ``"rollout"`` (default, as pathcl's own trainers and the paper): each rollout starts with a reset of every
  sub-env onto a new batch, so each slot's numbers belong to its level only; an episode the previous rollout cut
  off is not continued. Use it when episodes are shorter than a rollout (the maze: 250 steps per episode at most,
  256-step rollouts). Robust PLR's and ACCEL's exploratory batches are whole rollouts here (``envs.train`` False).
- ``"episode"``: no reset between rollouts (``start_rollout()`` returns the last step's observations), episodes
  run across rollouts, and a sub-env whose episode ends takes its next level from the curriculum at once: no
  sub-env waits for another, each level is played for one episode, and a rollout plays levels of several batches
  (sampled with ``overlap=True``, one as soon as the last is all dealt). ``end_rollout`` delivers each episode
  that ended in the rollout to its level's slot (``curriculum.update(..., mask=)``) and returns them
  (:class:`~pathcl.integrations.feedback.EpisodeScores`). Robust PLR's and ACCEL's exploratory levels are marked
  per step in ``envs.train_mask``; train on the True steps only. Use it when an episode can outlast a rollout:
  BipedalWalker's 2000-step episodes, MiniGrid DoorKey-8x8's 640 steps against SB3's ``n_steps=128``;
  per-rollout switching would cut every such episode, so its levels would be scored without a single completed
  episode. With ``SAME_STEP`` autoresets each sub-env's ``level`` attribute holds the level of its *next* episode
  (dealt one episode ahead, since the sub-env resets inside the step that ends an episode); ``info["level"]`` and
  :attr:`CurriculumVectorEnv.levels` name the level being played. The rules, and how an episode that spans
  rollouts is scored: :mod:`pathcl.integrations.feedback`.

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
batches are then the ones the saved run would have sampled. With ``switch="episode"`` the next ``start_rollout``
resets every sub-env onto the level it was playing (that episode restarts) and the levels are dealt on from
where they were.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv, VectorWrapper

from pathcl.curricula.base import Batch, Curriculum
from pathcl.integrations.feedback import EpisodeScores, RolloutFeedback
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
            ``feedback.restarted_episodes``: ``switch="episode"`` episodes cut by a reset or a resume from
            :meth:`load_state_dict` and replayed).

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
        self._assigned_env: list[Any] = []  # what each sub-env's level attribute was given (to_env of the level)
        self._playing: list[Any] = []  # the level of each sub-env's current episode
        self._level_info: np.ndarray | None = None
        self._level_mask = np.ones(env.num_envs, dtype=bool)
        self._last: tuple[Any, dict] | None = None
        base = env.unwrapped
        # per-sub-env level setting: a SyncVectorEnv's sub-envs directly, else one set_attr of all B levels
        self._subs = base.envs if isinstance(base, SyncVectorEnv) else None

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
        :meth:`end_rollout` until the next :meth:`start_rollout`; with ``switch="episode"``, the batch sampled
        last (a rollout plays levels of several: use :attr:`train_mask`)."""
        return self.feedback.batch

    @property
    def train(self) -> bool:
        """Whether to take a gradient step on the rollout just ended: ``batch.train`` (``switch="rollout"``), or
        whether any of its steps is on a training level (``switch="episode"``)."""
        return self.feedback.train

    @property
    def train_mask(self) -> np.ndarray:
        """(T, B) bool of the rollout just ended: the steps to train on (module docstring; a new array each
        :meth:`end_rollout`)."""
        return self.feedback.train_mask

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
            self._assigned_env = [self.to_env(lv) for lv in levels]
            set_levels(self.env, self._assigned_env)
            self._playing = list(levels)
            self._level_info = None
        return self._reset(seed, options or None)

    def start_rollout(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Begin a rollout; returns ``(obs, info)`` to act on.

        ``switch="rollout"``: ``curriculum.sample()``, ``batch.levels[b]`` on sub-env ``b``, reset all.
        ``switch="episode"``: the first call (and the first after :meth:`load_state_dict`) deals each sub-env a
        level and resets all onto them; later calls reset nothing and return the last step's ``(obs, info)``.
        ``seed`` / ``options`` go to the vector env's ``reset`` when there is one (options must not hold
        ``"level"``).
        """
        if options is not None and LEVEL_ATTR in options:
            raise ValueError('start_rollout() takes its levels from the curriculum; options must not hold "level"')
        feedback = self.feedback
        feedback.begin()
        if not feedback.reset_required and self._last is not None:
            return self._last
        self._playing = feedback.levels
        self._assigned_env = [self.to_env(lv) for lv in self._playing]
        set_levels(self.env, self._assigned_env)
        self._level_info = None
        out = self._reset(seed, options)
        if self._per_episode and not self._next_step:  # SAME_STEP: each attribute holds the next episode's level
            self._assigned_env = [self.to_env(lv) for lv in feedback.assigned]
            set_levels(self.env, self._assigned_env)
        return out

    def step(self, actions: Any):
        """The vector env's ``step``, recorded for the curriculum (during a rollout).

        ``info["level"]`` (with Gymnasium's mask ``info["_level"]``, all True): an object array of each sub-env's
        curriculum level, the level of the episode this step's reward belongs to (so at a done, the level that
        ended; a ``NEXT_STEP`` reset step already shows the next one). The array is shared between steps until a
        level changes: copy it to keep it.

        Raises:
            RuntimeError: ``switch="episode"`` outside a rollout (the episodes that end must be dealt new levels).
        """
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        feedback = self.feedback
        if not self._per_episode:
            # the per-step path of every rollout: three row copies; the dones and NEXT_STEP's reset steps are made
            # for the whole rollout at end_rollout (a rollout begins with a reset, so nothing carries over)
            if feedback._active:
                feedback._record_step(rewards, terminated, truncated)
            if self._playing:
                if self._level_info is None:
                    self._level_info = self._level_array()
                info[LEVEL_ATTR], info["_" + LEVEL_ATTR] = self._level_info, self._level_mask  # a fresh dict
            return obs, rewards, terminated, truncated, info
        if not feedback._active:
            raise RuntimeError('step() outside a rollout with switch="episode": the episodes that end would get no '
                               "new level; call start_rollout() before stepping")
        dones = terminated | truncated
        ended = feedback.record(rewards, dones, self._resetting if self._next_step else None, truncated)
        if self._level_info is None:
            self._level_info = self._level_array()
        info[LEVEL_ATTR], info["_" + LEVEL_ATTR] = self._level_info, self._level_mask  # a fresh dict per step
        if ended is not None:  # they were dealt new levels
            self._deal_to(ended)
        if self._next_step:
            self._resetting = dones
        self._last = (obs, info)
        return obs, rewards, terminated, truncated, info

    def end_rollout(self, values: Any = None, last_value: Any = None, rewards: Any = None,
                    final_values: Any = None) -> SlotScores | EpisodeScores:
        """Score the rollout and call ``curriculum.update`` (:meth:`RolloutFeedback.finish`, same arguments).

        ``values``: (T, B) critic values of the T steps since :meth:`start_rollout`; ``last_value``: (B,) values of
        the observations the last step returned; None for both: the fallback score from returns alone.
        ``final_values``: optional (T, B) values of the final observations of truncated steps (``SAME_STEP``).

        Returns:
            What the curriculum got: :class:`~pathcl.scores.SlotScores` (``.returns``, ``.scores``, ``.episodes``
            per slot), or with ``switch="episode"`` the episodes that ended in the rollout
            (:class:`~pathcl.integrations.feedback.EpisodeScores`, empty when none did).

        Raises:
            RuntimeError: a sub-env's ``level`` is no longer the one it was given (``check_levels``).
        """
        out = self.feedback.finish(values=values, last_value=last_value, rewards=rewards, final_values=final_values)
        if self.check_levels:
            self._verify_levels()
        return out

    def state_dict(self) -> dict:
        """:meth:`RolloutFeedback.state_dict` (between rollouts; JSON-safe)."""
        return self.feedback.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`; the next :meth:`start_rollout` resets every sub-env onto its level."""
        self.feedback.load_state_dict(state)
        self._last = None

    # --- helpers -------------------------------------------------------------------------------------------
    def _level_array(self) -> np.ndarray:
        """``info["level"]``: the levels being played as a 1-D object array (element by element: levels that are
        tuples or arrays stay single elements)."""
        out = np.empty(self.num_envs, dtype=object)
        for i, lv in enumerate(self._playing):
            out[i] = lv
        return out

    def _deal_to(self, ended: np.ndarray) -> None:
        """Sub-envs ``ended`` finished an episode: their level attributes take the levels just dealt them."""
        feedback, to_env = self.feedback, self.to_env
        for i in ended.tolist():
            self._playing[i] = feedback.level_of(i)
            value = self._assigned_env[i] = to_env(feedback.assigned_of(i))
            if self._subs is not None:
                self._subs[i].set_wrapper_attr(LEVEL_ATTR, value)
        if self._subs is None:  # e.g. AsyncVectorEnv: one round trip for the step's ends
            self.env.unwrapped.set_attr(LEVEL_ATTR, list(self._assigned_env))
        self._level_info = None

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
