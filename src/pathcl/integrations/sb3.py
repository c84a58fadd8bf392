"""A Stable-Baselines3 callback that runs a pathcl curriculum in an on-policy algorithm (PPO, A2C).

Install the extra: ``pip install "pathcl[sb3]"``. Then (``tests/test_integrations_sb3.py`` runs this very code
with a small level env and family)::

    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from pathcl.curricula import make_curriculum, paper_hparams
    from pathcl.integrations import StickyLevel
    from pathcl.integrations.sb3 import CurriculumCallback

    n_envs, n_steps = 8, 128
    updates = total_timesteps // (n_envs * n_steps)                        # PPO updates of the run
    vec_env = make_vec_env(lambda: StickyLevel(MyLevelEnv()), n_envs=n_envs)  # or the walker, sticky by itself
    hparams = paper_hparams("minigrid", "path", batch_size=n_envs, updates=updates)  # the paper's, scaled to it
    curriculum = make_curriculum("path", family, batch_size=n_envs, seed=0, **hparams)
    callback = CurriculumCallback(curriculum)                                 # switch="episode": see below
    PPO("MlpPolicy", vec_env, n_steps=n_steps).learn(total_timesteps, callback=callback)

``paper_hparams("minigrid", "path")`` without ``batch_size`` / ``updates`` is the paper's budget (32 workers x 20k
updates: a 4000-level buffer); below it, pass the run's budget so the buffer and the switch scale with it.

At each rollout start the callback takes ``curriculum.sample()``, gives sub-env ``b`` the level ``batch.levels[b]``
through SB3's per-env reset options (``VecEnv.set_options``; the sub-envs keep it across SB3's autoresets, see
:mod:`pathcl.integrations.levels`: the callback checks at start that they have a ``level`` and after every rollout
that it is still the one given), resets the vector env and hands the new observations to the algorithm. Each
step it records the raw rewards and dones; at rollout end it calls ``curriculum.update`` with per-slot mean
returns, episode counts and the positive value loss (or MaxMC) of the rollout buffer's values and rewards, with
the algorithm's own ``gamma`` and ``gae_lambda`` (:class:`~pathcl.integrations.RolloutFeedback`). The buffer's
rewards carry SB3's time-limit bootstrap (``gamma * V(terminal_observation)`` on truncated steps), so a
truncation is scored as SB3 trains on it. Under ``VecNormalize`` the returns are the original rewards' and the
score uses the normalized ones the critic learns.

``switch="episode"`` (per-episode levels, for episodes longer than ``n_steps``: BipedalWalker, MiniGrid
DoorKey-8x8's 640-step limit against ``n_steps=128``): no reset between rollouts; a sub-env whose episode ends
takes its next level from the curriculum at once (``set_wrapper_attr("level", ...)``; SB3 resets a sub-env inside
the step that ends its episode, so each sub-env's ``level`` is dealt one episode ahead), and at each rollout end
the episodes that ended in it are delivered to their levels' slots (``curriculum.update(..., mask=)``; the rules,
and how an episode that spans rollouts is scored: :mod:`pathcl.integrations.feedback`). Each ``learn()`` call
starts with a reset onto the levels being played (those episodes restart).

Exploratory levels (``batch.train`` False: Robust PLR's new levels, ACCEL's edits) are scored but not trained on:
with ``switch="rollout"`` a whole rollout is exploratory and the callback skips the algorithm's next ``train()``
call (SB3 has no hook for it, so it shadows ``model.train`` for the duration of ``learn``); with
``switch="episode"`` a rollout mixes levels, and ``train()`` draws its minibatches from the steps on training
levels only (``feedback.train_mask``; the callback shadows ``rollout_buffer.get`` for that call), or is skipped
when there are none. Their steps still count towards ``total_timesteps``.

Logged to SB3's logger after every curriculum update: for curricula with phases (PATH, the PLR family; not DR)
``curriculum/phase`` (0 random phase, 1 active phase: PATH's switch, PLR's first replay), once PATH has switched
``curriculum/switched_at`` (the curriculum update of the switch), ``curriculum/mean_return`` (episode-weighted
over the batch's completed episodes), ``curriculum/mean_score``, ``curriculum/episodes``, ``curriculum/updates``
(``curriculum.num_updates``: completed training batches, :meth:`pathcl.curricula.Curriculum.stats` - one per
trained rollout with ``switch="rollout"``, fewer than the rollouts with ``switch="episode"``, where a batch
completes when all its levels have ended an episode); with ``switch="episode"`` (after each rollout in which an
episode ended) also ``curriculum/restarted_episodes`` (episodes in flight restarted on their level: at each
``learn()`` call and at a resume from a file) and ``curriculum/untrained_steps``; ``verbose=1`` adds every numeric
entry of ``curriculum.stats()``.

Checkpoints: ``CurriculumCallback(..., save_freq=F, save_path=DIR, name_prefix=P)`` writes
``DIR/P_curriculum_<num_timesteps>_steps.json`` at the calls where SB3's ``CheckpointCallback`` with the same
three arguments writes ``DIR/P_<num_timesteps>_steps.zip``; each file holds the state as of the last rollout end
before it (SB3 starts a new rollout after ``PPO.load``). Resume: ``PPO.load(zip, env)`` and
``CurriculumCallback(curriculum, ...).load(json)`` before ``learn(..., reset_num_timesteps=False)``; the next
batches are the ones the saved run would have sampled. ``load`` checks the file against the callback at once (the
same ``switch``, a curriculum of the same name and buffer size; one ``ValueError`` says what to change).
``callback.save(path)`` writes the current state.
"""

from __future__ import annotations

import copy
import functools
import json
import os
from collections.abc import Callable
from typing import Any

import numpy as np

try:
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError as err:  # pragma: no cover - the test skips without SB3
    raise ImportError('pathcl.integrations.sb3 needs Stable-Baselines3: pip install "pathcl[sb3]"') from err

from pathcl.curricula.base import Curriculum, check_number
from pathcl.integrations.feedback import RolloutFeedback
from pathcl.integrations.levels import LEVEL_ATTR, check_level_attribute
from pathcl.integrations.vector import same_level

__all__ = ["CurriculumCallback", "PHASES"]

#: ``curriculum/phase`` in SB3's logger: the number of each phase name of ``curriculum.stats()["phase"]``.
PHASES = {"random": 0, "active": 1}


class CurriculumCallback(BaseCallback):
    """Drive ``curriculum`` from an SB3 on-policy algorithm's rollouts (module docstring).

    Args:
        curriculum: a :class:`pathcl.curricula.Curriculum` with ``batch_size`` equal to the VecEnv's ``num_envs``.
        to_env: ``to_env(level) -> the value the sub-env's level takes``; default: the level itself.
        switch: ``"rollout"`` (default: a new batch and a reset every rollout) or ``"episode"`` (module
            docstring).
        score: ``"pvl"`` (default) or ``"maxmc"``.
        gamma, gae_lambda: the score's GAE; default None: the algorithm's (``model.gamma``, ``model.gae_lambda``).
        aggregate: ``"steps"`` (default) or ``"episodes"`` (:func:`pathcl.scores.aggregate_per_slot`).
        train_exploratory: also take gradient steps on exploratory batches; default False (the paper's rule).
        check_levels: read the sub-envs' ``level`` back after every rollout (default True) and raise
            ``RuntimeError`` if one is not the level given.
        save_freq: write the state every ``save_freq`` calls (vector steps), as ``CheckpointCallback``; default 0:
            never.
        save_path: the folder of those files (created); required with ``save_freq``.
        name_prefix: file name prefix, default ``"rl_model"`` (``CheckpointCallback``'s).
        verbose: SB3's verbosity; 1 also logs the curriculum's numeric stats under ``curriculum/``.

    Attributes:
        feedback: the :class:`RolloutFeedback`, created when training starts (``feedback.last``: what the
            curriculum got last).
        skipped_updates: rollouts not trained on (exploratory batches; ``switch="episode"``: rollouts with no step
            on a training level).
        untrained_steps: vector-env steps (one per sub-env and step) left out of training as exploratory.
    """

    def __init__(self, curriculum: Curriculum, *, to_env: Callable[[Any], Any] | None = None, switch: str = "rollout",
                 score: str = "pvl", gamma: float | None = None, gae_lambda: float | None = None,
                 aggregate: str = "steps", train_exploratory: bool = False, check_levels: bool = True,
                 save_freq: int = 0, save_path: str | os.PathLike | None = None, name_prefix: str = "rl_model",
                 verbose: int = 0):
        super().__init__(verbose)
        if not isinstance(curriculum, Curriculum):
            raise ValueError(f"curriculum must be a pathcl.curricula.Curriculum, got {type(curriculum).__name__}")
        self.curriculum = curriculum
        self.to_env = to_env if to_env is not None else (lambda level: level)
        self._kwargs = {"score": score, "aggregate": aggregate, "switch": switch}
        self._gamma, self._gae_lambda = gamma, gae_lambda
        # fail at construction, not when learn() starts: the same checks as the feedback's
        RolloutFeedback(curriculum, **self._kwargs)
        self.train_exploratory = bool(train_exploratory)
        self.check_levels = bool(check_levels)
        self.save_freq = check_number("save_freq", save_freq, low=0, integer=True)
        if self.save_freq and save_path is None:
            raise ValueError("save_freq needs save_path (the folder of the curriculum state files)")
        self.save_path, self.name_prefix = save_path, name_prefix
        self.feedback: RolloutFeedback | None = None
        self.skipped_updates = 0
        self.untrained_steps = 0
        self._skip_train = False
        self._train_index: np.ndarray | None = None  # switch="episode": the buffer rows train() may draw
        self._assigned: list[Any] = []
        self._to_load: dict | None = None
        self._snapshot: dict | None = None

    # --- checkpoints -------------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The feedback's :meth:`~RolloutFeedback.state_dict` (JSON-safe): after ``learn()``, or during it with
        ``save_freq`` (then the state as of the last rollout end)."""
        if self.feedback is None:
            if self._to_load is not None:
                return self._to_load
            raise RuntimeError("state_dict() before training started: nothing to save yet")
        if self.feedback.active:  # inside learn(): the state of the last rollout end, kept with save_freq
            if self._snapshot is None:
                raise RuntimeError("state_dict() during a rollout needs save_freq > 0 (the callback then keeps the "
                                   "state of every rollout end); or call it after learn() returns")
            return self._snapshot
        return self.feedback.state_dict()

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (into the feedback when training starts, if it has not yet).

        The state is checked against this callback at once, not when ``learn()`` starts: its ``switch``, its
        curriculum's name and buffer size and every other field must fit, else one ``ValueError`` says what to
        build differently.

        Raises:
            ValueError: the state does not fit this callback (the message names the argument to change).
        """
        self._check_state(state)
        if self.feedback is None:
            self._to_load = state
        else:
            self.feedback.load_state_dict(state)

    def _check_state(self, state: Any) -> None:
        """Raise the ``ValueError`` of a state this callback cannot resume, before anything is loaded."""
        if not isinstance(state, dict) or not isinstance(state.get("curriculum"), dict) or "switch" not in state:
            raise ValueError("not a CurriculumCallback state (a file of save() or of save_freq): it lacks the "
                             "'switch' and 'curriculum' fields")
        switch = self._kwargs["switch"]
        if state["switch"] != switch:
            raise ValueError(f"the state was saved with switch={state['switch']!r} and this callback has "
                             f"switch={switch!r}; build it as CurriculumCallback(curriculum, "
                             f"switch={state['switch']!r}, ...) to resume")
        name = state["curriculum"].get("curriculum")
        if name != self.curriculum.name:
            raise ValueError(f"the state holds a {name!r} curriculum and this callback's is {self.curriculum.name!r}; "
                             f"build the callback over make_curriculum({name!r}, ...) to resume")
        saved = _buffer_size(state["curriculum"])
        have = getattr(self.curriculum, "buffer_size", None)
        if saved is not None and have is not None and saved != have:
            raise ValueError(f"the state's curriculum has buffer_size={saved} and this callback's has "
                             f"buffer_size={have}; build the curriculum with buffer_size={saved} to resume (with "
                             "paper_hparams: the same batch_size and updates as the saved run)")
        # everything else (batch size, levels of another family, a malformed field): a trial load into copies
        trial = copy.deepcopy(self.curriculum, {id(self.curriculum.family): self.curriculum.family})
        try:
            RolloutFeedback(trial, **self._kwargs).load_state_dict(state)
        except ValueError as err:
            raise ValueError(f"the state does not fit this callback: {err}") from None

    def save(self, path: str | os.PathLike) -> None:
        """Write :meth:`state_dict` to ``path`` as JSON."""
        with open(path, "w") as f:
            json.dump(self.state_dict(), f)

    def load(self, path: str | os.PathLike) -> CurriculumCallback:
        """Read a file of :meth:`save` (or of ``save_freq``) into :meth:`load_state_dict`; returns self.

        Raises:
            ValueError: the file's state does not fit this callback (:meth:`load_state_dict`); the message starts
                with the path.
        """
        with open(path) as f:
            state = json.load(f)
        try:
            self.load_state_dict(state)
        except ValueError as err:
            raise ValueError(f"{os.fspath(path)}: {err}") from None
        return self

    # --- SB3 hooks ---------------------------------------------------------------------------------------
    def _init_callback(self) -> None:
        env = self.training_env
        if env.num_envs != self.curriculum.batch_size:
            raise ValueError(f"the VecEnv has {env.num_envs} environments but the curriculum's batch_size is "
                             f"{self.curriculum.batch_size}; make them equal (one level per environment)")
        if not hasattr(self.model, "rollout_buffer"):
            raise ValueError("CurriculumCallback needs an on-policy algorithm (PPO, A2C), got "
                             f"{type(self.model).__name__}")
        check_level_attribute(env)
        gamma = self.model.gamma if self._gamma is None else self._gamma
        gae_lambda = getattr(self.model, "gae_lambda", 1.0) if self._gae_lambda is None else self._gae_lambda
        self.feedback = RolloutFeedback(self.curriculum, gamma=float(gamma), gae_lambda=float(gae_lambda),
                                        autoreset="same-step", **self._kwargs)
        if self._to_load is not None:
            self.feedback.load_state_dict(self._to_load)
            self._to_load = None
        if self.save_freq:
            os.makedirs(self.save_path, exist_ok=True)

    def _on_training_start(self) -> None:
        # SB3 calls train() after each rollout; an exploratory batch must not move the policy
        original = type(self.model).train.__get__(self.model)

        def train() -> None:
            if self._skip_train:
                self._skip_train = False
                self.skipped_updates += 1
                return
            keep, self._train_index = self._train_index, None
            if keep is None:
                original()
                return
            buf = self.model.rollout_buffer
            buf.get = functools.partial(_rows_of, buf, keep)  # an instance attribute: shadows the class's get
            try:
                original()
            finally:
                del buf.__dict__["get"]

        self.model.train = train
        if self.feedback.switch == "episode" and not self.feedback.active:
            self.feedback.discard()  # learn() may have reset the envs: restart the episodes on their levels
        if self.save_freq and not self.feedback.active:
            self._snapshot = self.feedback.state_dict()

    def _on_training_end(self) -> None:
        self.model.__dict__.pop("train", None)  # back to the class's method (and picklable again)

    def _on_rollout_start(self) -> None:
        if self.feedback.active:
            if self.feedback.switch == "rollout" and self.feedback.num_steps:
                # the last rollout was cut short (a callback stopped learn()): its steps are still this batch's
                # feedback; without the last value, score it from returns (RolloutFeedback's fallback)
                self.feedback.finish()
            else:
                self.feedback.discard()
        # what the last rollout end decided for train() is void if train() never ran (learn() stopped after it)
        self._skip_train, self._train_index = False, None
        feedback = self.feedback
        feedback.begin()
        if feedback.reset_required:
            env = self.training_env
            self._assigned = [self.to_env(level) for level in feedback.levels]
            env.set_options([{LEVEL_ATTR: value} for value in self._assigned])
            self.model._last_obs = env.reset()  # every env starts on its level
            self.model._last_episode_starts = np.ones(env.num_envs, dtype=bool)
            if feedback.switch == "episode":  # SB3 autoresets inside step(): the attribute is the next episode's
                for i, level in enumerate(feedback.assigned):
                    self._set_level(i, level)

    def _on_step(self) -> bool:
        rewards = self._original_reward()
        if rewards is None:
            rewards = self.locals["rewards"]  # copied by record(): SB3 adds time-limit bootstraps afterwards
        ended = self.feedback.record(rewards, self.locals["dones"])
        if ended is not None:  # switch="episode": those envs were dealt their next levels
            for i in ended.tolist():
                self._set_level(i, self.feedback.assigned_of(i))
        if self.save_freq and self.n_calls % self.save_freq == 0 and self._snapshot is not None:
            path = os.path.join(self.save_path, f"{self.name_prefix}_curriculum_{self.num_timesteps}_steps.json")
            with open(path, "w") as f:
                json.dump(self._snapshot, f)
        return True

    def _on_rollout_end(self) -> None:
        batch = self.feedback.batch
        buf = self.model.rollout_buffer
        last_value = _numpy(self.locals["values"]).reshape(-1)  # SB3's V(s_T), computed before this hook
        # the buffer's rewards: the critic's units (VecNormalize) with SB3's time-limit bootstraps added
        got = self.feedback.finish(values=np.asarray(buf.values, np.float64),
                                   last_value=last_value, rewards=np.asarray(buf.rewards, np.float64))
        env = self.training_env
        if self.check_levels:
            for i, (held, want) in enumerate(zip(env.get_attr(LEVEL_ATTR), self._assigned, strict=True)):
                if not same_level(held, want):
                    raise RuntimeError(
                        f"environment {i} holds level {held!r} but was given {want!r}: something reassigned its "
                        f"{LEVEL_ATTR!r} (a set_attr, a wrapper, a reset with other options); levels must come "
                        "from the CurriculumCallback only")
        if self.feedback.switch == "rollout":
            self._skip_train = not batch.train and not self.train_exploratory
            self._log(got)
        else:
            mask = self.feedback.train_mask
            if not self.train_exploratory and not mask.all():
                self.untrained_steps += int(mask.size - mask.sum())
                if mask.any():  # SB3 flattens its buffer env-major: row env * n_steps + t
                    self._train_index = np.flatnonzero(mask.T)
                else:
                    self._skip_train = True
            if len(got):
                self._log(got)
        if self.save_freq:
            self._snapshot = self.feedback.state_dict()

    # --- helpers -----------------------------------------------------------------------------------------
    def _set_level(self, i: int, level: Any) -> None:
        """Give env ``i`` the level of its next reset (``set_wrapper_attr``: through Monitor and other wrappers)."""
        value = self._assigned[i] = self.to_env(level)
        self.training_env.env_method("set_wrapper_attr", LEVEL_ATTR, value, indices=[i])

    def _log(self, got) -> None:
        stats = self.curriculum.stats()
        eps = got.episodes
        n = int(eps.sum())
        if "phase" in stats:  # curricula with phases only (PATH, PLR family): DR has none
            self.logger.record("curriculum/phase", float(PHASES.get(stats["phase"], -1)))
        if stats.get("switched_at") is not None:  # PATH: the curriculum update at which it switched (Algorithm 2)
            self.logger.record("curriculum/switched_at", float(stats["switched_at"]))
        self.logger.record("curriculum/mean_return", float((got.returns * eps).sum() / n) if n else float("nan"))
        self.logger.record("curriculum/mean_score", float(np.mean(got.scores)))
        self.logger.record("curriculum/episodes", n)
        self.logger.record("curriculum/updates", self.curriculum.num_updates)
        if self.feedback.switch == "episode":
            self.logger.record("curriculum/restarted_episodes", self.feedback.restarted_episodes)
            self.logger.record("curriculum/untrained_steps", self.untrained_steps)
        if self.verbose >= 1:
            for k, v in stats.items():
                if isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool):
                    self.logger.record(f"curriculum/{k}", float(v))

    def _original_reward(self) -> np.ndarray | None:
        """The VecNormalize's unnormalized rewards of the last step, or None without VecNormalize."""
        env = self.training_env
        while env is not None:
            if hasattr(env, "get_original_reward") and getattr(env, "norm_reward", False):
                return env.get_original_reward()
            env = getattr(env, "venv", None)
        return None


def _buffer_size(state: dict) -> int | None:
    """The buffer size of a curriculum ``state_dict`` (PATH: its N entries; PLR family: its score slots), or None
    for a curriculum without a buffer."""
    inner = state.get("state")
    if not isinstance(inner, dict):
        return None
    if "scores" in inner and "slots" in inner:  # PLR, Robust PLR, ACCEL: one score per slot, valid or not
        return len(inner["scores"])
    if "levels" in inner and "weights" in inner:  # PATH: one level and weight per entry
        return len(inner["levels"])
    return None


def _rows_of(buf: Any, rows: np.ndarray, batch_size: int | None = None):
    """``RolloutBuffer.get`` over the flattened buffer's ``rows`` only: minibatches of a random permutation of them.

    SB3's own ``get`` flattens the buffer's arrays (env-major) before its first minibatch; one draw of a size-1
    minibatch from it does that, whatever the buffer class (``RolloutBuffer``, ``DictRolloutBuffer``)."""
    if not buf.generator_ready:
        next(type(buf).get(buf, 1))
    order = np.random.permutation(rows)  # numpy's global generator, as SB3's get
    size = len(order) if batch_size is None else batch_size
    for start in range(0, len(order), size):
        yield buf._get_samples(order[start:start + size])


def _numpy(x: Any) -> np.ndarray:
    """A torch tensor (SB3's values) or array as a float64 numpy array."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)
