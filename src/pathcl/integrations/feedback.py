"""What a curriculum needs from someone else's trainer: per-slot returns, episodes and scores.

:class:`RolloutFeedback` knows nothing of Gymnasium or SB3 (numpy and :mod:`pathcl.scores` only); the vector-env
wrapper (:mod:`pathcl.integrations.vector`) and the SB3 callback (:mod:`pathcl.integrations.sb3`) drive it::

    feedback = RolloutFeedback(curriculum, gamma=0.99, gae_lambda=0.95)
    batch = feedback.begin()                     # batch.levels: one per sub-env; batch.train
    for t in range(T):                           # the trainer steps its B sub-envs on batch.levels
        feedback.record(rewards_t, dones_t)      # (B,) each; dones = terminated | truncated
    feedback.finish(values=V, last_value=v_T)    # V: (T, B) critic values; calls curriculum.update

Two ways of switching levels (``switch=``):

- ``"rollout"`` (default; pathcl's own trainers and the paper's): slot ``b`` is sub-env ``b``; every rollout starts
  with ``curriculum.sample()`` and a reset of every sub-env onto its slot's level (:attr:`reset_required` is True
  at every :meth:`begin`); autoresets replay the level, so everything slot ``b`` records in the rollout belongs to
  ``batch.levels[b]``. An episode the rollout cuts off is not continued; :meth:`finish` updates the curriculum
  every rollout.
- ``"episode"`` (Syllabus-style; for environments whose episodes are longer than a rollout): no reset between
  rollouts, episodes run across them, and a sub-env takes its next level from the curriculum **the moment its
  episode ends**: no sub-env waits for another, and each level is played for one episode.

  * Dealing. Levels are dealt one at a time, in slot order, from the latest ``curriculum.sample(overlap=True)``;
    when a batch is all dealt the next is sampled at once, while the earlier ones still have episodes running
    (:class:`~pathcl.curricula.base.Curriculum`, partial updates). So one rollout plays levels of several
    batches, and a batch's slots end at different times. :meth:`record` notes each episode that ends (which
    sub-env, which level) and deals that sub-env a level; it returns the sub-envs whose level attribute must
    be set now (to :attr:`assigned`). With ``autoreset="same-step"`` a sub-env has already reset when the step
    that ended its episode returns, so each sub-env is dealt one episode ahead: its level attribute always holds
    the level of its *next* episode, and the episode that starts at a done is the one dealt at the previous
    done. With ``"next-step"`` the level is dealt at the done and the following (reset) step starts it.
  * Delivery. At :meth:`finish` every episode that ended in the rollout is scored and delivered to its batch:
    ``curriculum.update(batch, returns=, scores=, episodes=, mask=)``, ``mask`` its slots, once per batch with
    an ended episode, oldest batch first. Each slot gets exactly one episode (``episodes = 1``, ``returns``: its
    return); a batch counts as one curriculum update when its last slot is in (the curriculum ignores a result
    whose buffer entry has changed since the draw as stale: :class:`~pathcl.curricula.base.Curriculum`). The
    curriculum learns of an episode at the end of the rollout in which it ended, and the levels dealt meanwhile
    come from its state before that. :meth:`finish` returns the delivered episodes as :class:`EpisodeScores`.
  * What is scored when an episode spans rollouts. Its return is the raw return of the whole episode. Its score
    uses the values of every rollout it spans: each :meth:`finish` computes GAE over its own T steps with the
    values the trainer passes, bootstrapped at the rollout cut with ``last_value`` (the truncated GAE the
    trainer itself trains on); the episode accumulates its per-step ``max(A_t, 0)`` (MaxMC: ``V_t``) and its
    step count over those rollouts, and when it ends, PVL is the mean of its clipped advantages over all its
    steps (MaxMC: ``R_max`` minus the mean ``V_t``, ``R_max`` the level's best return so far, this episode's
    included; without values: ``R_max - R``). This is dcd's running mean over the pieces of one episode
    (``_partial_update_seed_score``). ``aggregate`` has no effect here: each result is one episode.
  * Exploratory batches (Robust PLR's new levels, ACCEL's edits: ``batch.train`` False) are handled per level:
    each dealt level carries its batch's ``train``, and :attr:`train_mask` ((T, B) bool) marks the steps of
    the last rollout that were played on training levels. The trainer takes its gradient step on those steps
    only (it masks its losses, or draws its minibatches from them, as the SB3 callback does), so an exploratory
    level is rolled out and scored but moves nothing - Robust PLR's rule, applied per level instead of per
    batch. Levels change only at episode ends, where GAE stops, so the advantages of the kept steps do not
    depend on the left-out ones. :attr:`train` is False when no step of the rollout is on a training level.
  * Resets. After :meth:`discard` (a rollout cut short; SB3: each new ``learn()``) or :meth:`load_state_dict`
    the next :meth:`begin` needs every sub-env reset onto the level it was playing (:attr:`levels`): those
    episodes restart from their first step (:attr:`restarted_episodes` counts them: the ones :meth:`discard` cut,
    and after a load the ones in flight when the state was saved), and
    the episodes that ended in a discarded rollout are dealt again before any new level, so that every dealt
    level is delivered exactly once.

Scores (``score=``), from the values the trainer passes to :meth:`finish`:

- ``"pvl"`` (default): positive value loss, ``mean_t max(A_t, 0)`` with GAE(``gamma``, ``gae_lambda``)
  (:func:`pathcl.scores.positive_value_loss`; PLR's and the paper's score). Needs ``last_value``.
- ``"maxmc"``: MaxMC, ``mean_t (R_max - V_t)``, with ``R_max`` the best return seen on the level, this rollout
  and earlier ones (:func:`pathcl.scores.max_mc`).

**Truncation** (``record(..., truncated=)``): a truncated step ends the episode (returns and episode counts) but
its TD error is bootstrapped, ``delta_t = r_t + gamma V(s_final) - V_t``, with ``V(s_final)`` from, in order:
``finish(final_values=)`` (a (T, B) array read at truncated steps; what a ``SAME_STEP`` trainer passes), else with
``autoreset="next-step"`` the value of the following step (that step only resets: its observation is the final
one) or ``last_value`` when the truncated step is the rollout's last. Without any of these (``"same-step"``, no
``final_values``) a truncation is scored as a termination (bootstrap 0: :mod:`pathcl.scores`' convention, as
dcd and JaxUED score time limits).

**Fallback without values** (``finish()`` with ``values=None``, e.g. a trainer without a critic): the score is
``R_max - R_mean``, the best return the level has given (this rollout's completed episodes and earlier
rollouts on the same level) minus the mean return of the slot's completed episodes; 0 for a slot without a
completed episode. It is MaxMC with the critic's estimate of the policy's return replaced by a Monte Carlo one,
so it ranks levels the same way when the critic is accurate, but it is noisier (a single episode per rollout
gives 0 until the level has a history) - pass values when you have them.

Returns and episode counts are always the **raw** rewards' (what PATH's early-stop threshold ``eps_es`` is
in); a trainer whose critic learns scaled rewards passes those as ``finish(rewards=...)`` for the score.

Scoring is vectorised over slots and time (:func:`pathcl.scores.masked_slot_scores`: GAE in blocks of time,
:func:`pathcl.scores.gae_vectorised`, cumulative sums for the per-episode numbers); :meth:`RolloutFeedback.record`
only stores each step's arrays (shapes are checked once per rollout, in :meth:`RolloutFeedback.finish`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from pathcl.curricula.base import Batch, Curriculum, check_choice, check_number, level_key
from pathcl.scores import AGGREGATES, SlotScores, episode_segments, gae_vectorised, masked_slot_scores

__all__ = ["AUTORESETS", "EpisodeScores", "RolloutFeedback", "SCORES", "SWITCHES"]

SCORES = ("pvl", "maxmc")
#: ``switch=``: a new batch every rollout (default), or a new level per sub-env when its episode ends.
SWITCHES = ("rollout", "episode")
#: ``autoreset=``: where a sub-env's next episode starts after a done (Gymnasium's ``SAME_STEP``/``NEXT_STEP``).
AUTORESETS = ("same-step", "next-step")
_STATE_VERSION = 2  # 2: switch="episode" deals levels per episode (1: rollout-mode states still load)


@dataclass(frozen=True)
class EpisodeScores:
    """``switch="episode"``: the episodes that ended in one rollout, one entry each, in the order they ended
    (step, then sub-env), with what the curriculum got for each (module docstring).

    Attributes:
        levels: the level of each episode.
        envs: int64, the sub-env that played it.
        tokens: int64, ``batch.token`` of the batch the level was dealt from.
        index: int64, the level's position in that batch (the slot its result went to).
        returns: float64, the episode's raw return, over every rollout it spans.
        scores: float64, its score (PVL, MaxMC, or the fallback without values).
        lengths: int64, its steps (reset steps left out), over every rollout it spans.
        train: bool, its batch's ``train``.
    """

    levels: list[Any]
    envs: np.ndarray
    tokens: np.ndarray
    index: np.ndarray
    returns: np.ndarray
    scores: np.ndarray
    lengths: np.ndarray
    train: np.ndarray

    def __len__(self) -> int:
        return len(self.levels)

    @property
    def episodes(self) -> np.ndarray:
        """Ones: each entry is one episode (``SlotScores``' name, for code that reads either)."""
        return np.ones(len(self.levels), dtype=np.int64)

    @property
    def mean_return(self) -> np.ndarray:
        """``returns`` (``SlotScores``' name)."""
        return self.returns

    @classmethod
    def empty(cls) -> EpisodeScores:
        i, f = np.zeros(0, dtype=np.int64), np.zeros(0)
        return cls([], i, i, i, f, f, i, np.zeros(0, dtype=bool))


class RolloutFeedback:
    """Collect rollouts' per-slot numbers and hand them to ``curriculum.update`` (see the module docstring).

    Args:
        curriculum: any :class:`pathcl.curricula.Curriculum`; its ``batch_size`` is the number of sub-envs B.
        score: ``"pvl"`` (default) or ``"maxmc"``; used when :meth:`finish` gets values.
        gamma: discount of the score's GAE, default 0.99 (CleanRL's and SB3's PPO default); pass your
            trainer's.
        gae_lambda: GAE lambda, default 0.95 (same defaults).
        aggregate: per-slot average of the per-step score, ``"steps"`` (default) or ``"episodes"``
            (:func:`pathcl.scores.aggregate_per_slot`); no effect with ``switch="episode"`` (one episode per
            result).
        max_history: how many levels' best returns are remembered for MaxMC and the fallback, default
            10000 (least recently seen are forgotten first, so an endless stream of DR levels stays bounded).
        switch: ``"rollout"`` (default) or ``"episode"`` (module docstring).
        autoreset: ``"same-step"`` (default; SB3, Gymnasium ``SAME_STEP``) or ``"next-step"`` (Gymnasium's default
            ``NEXT_STEP``, whose reset steps the caller marks with ``record(skip=)``): when a sub-env's next
            episode begins, which decides the truncation bootstrap and, with ``switch="episode"``, whether a
            sub-env is dealt its levels one episode ahead (module docstring).

    Raises:
        ValueError: a bad argument.
    """

    def __init__(self, curriculum: Curriculum, *, score: str = "pvl", gamma: float = 0.99, gae_lambda: float = 0.95,
                 aggregate: str = "steps", max_history: int = 10_000, switch: str = "rollout",
                 autoreset: str = "same-step"):
        if not isinstance(curriculum, Curriculum):
            raise ValueError(f"curriculum must be a pathcl.curricula.Curriculum, got {type(curriculum).__name__}")
        self.curriculum = curriculum
        self.num_envs = curriculum.batch_size
        self.score = check_choice("score", score, SCORES)
        self.gamma = check_number("gamma", gamma, low=0.0, high=1.0)
        self.gae_lambda = check_number("gae_lambda", gae_lambda, low=0.0, high=1.0)
        self.aggregate = check_choice("aggregate", aggregate, AGGREGATES)
        self.max_history = check_number("max_history", max_history, low=0, integer=True)
        self.switch = check_choice("switch", switch, SWITCHES)
        self.autoreset = check_choice("autoreset", autoreset, AUTORESETS)
        self._episode = self.switch == "episode"
        self._best: OrderedDict[Any, tuple[Any, float]] = OrderedDict()  # key -> (level, best return)
        self._batch: Batch | None = None
        self._active = False
        # the rollout's steps, rows [0, _t) of buffers that grow by doubling (a row write copies the caller's array)
        self._t = 0
        self._row = (self.num_envs,)
        self._buf_r = np.zeros((0, self.num_envs))
        self._buf_d = np.zeros((0, self.num_envs), dtype=bool)
        self._buf_s = np.zeros((0, self.num_envs), dtype=bool)
        self._buf_tr = np.zeros((0, self.num_envs), dtype=bool)
        self._buf_train = np.zeros((0, self.num_envs), dtype=bool)  # switch="episode": steps on training levels
        self._buf_term = np.zeros((0, self.num_envs), dtype=bool)  # _record_step: terminations (dones at finish)
        self._step_rows = False  # this rollout was recorded by _record_step
        self._uses_values: bool | None = None
        self._keep_batch = False  # discard(): the next begin() re-uses the (still pending) batch
        self._train_mask: np.ndarray | None = None
        b = self.num_envs
        # switch="episode" (module docstring): the levels are references (batch token, position in the batch)
        self._batches: dict[int, Batch] = {}  # token -> a batch with slots dealt or to deal and not all delivered
        self._delivered: dict[int, int] = {}  # token -> slots of that batch delivered so far
        self._deck = (0, 0)  # (token of the batch being dealt, its next position); token 0: none yet
        self._requeue: list[tuple[int, int]] = []  # ended in a discarded rollout: dealt again first
        self._dealt = False  # the sub-envs have their first levels
        self._play_tok, self._play_pos = np.zeros(b, dtype=np.int64), np.zeros(b, dtype=np.int64)  # this episode's
        self._next_tok, self._next_pos = np.zeros(b, dtype=np.int64), np.zeros(b, dtype=np.int64)  # the attribute's
        self._ended: list[tuple[int, int, int, int]] = []  # (step, sub-env, token, position) of the rollout's ends
        self._train_now = np.ones(b, dtype=bool)  # each sub-env's episode is on a training level
        self._mixed = False  # a level with train=False has been dealt: record the train flags step by step
        # the episode in flight on each sub-env: raw return, score sum, kept steps, over the rollouts before this one
        self._c_ret, self._c_q, self._c_len = np.zeros(b), np.zeros(b), np.zeros(b)
        #: switch="episode": episodes in flight restarted on their level, cut by :meth:`discard` or by a resume
        #: (:meth:`load_state_dict`: the ones in flight at the save)
        self.restarted_episodes = 0
        #: True when the caller must put :attr:`levels` on the sub-envs and reset them all before stepping (set by
        #: :meth:`begin`; cleared by the first :meth:`record`); with switch="episode" then also set the level
        #: attributes to :attr:`assigned`
        self.reset_required = True
        #: the numbers of the last ``curriculum.update`` (:class:`~pathcl.scores.SlotScores`; switch="episode":
        #: the :class:`EpisodeScores` of the last :meth:`finish`), or None
        self.last: SlotScores | EpisodeScores | None = None

    # --- state ---------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether a rollout is under way (between :meth:`begin` and :meth:`finish`)."""
        return self._active

    @property
    def batch(self) -> Batch | None:
        """``switch="rollout"``: the batch whose levels the sub-envs play (``batch.train``: take a gradient step on
        the rollout). It stays readable after :meth:`finish` until the next :meth:`begin`, so ``if
        feedback.batch.train:`` works after the rollout is scored. ``switch="episode"``: the batch sampled last
        (a rollout plays levels of several batches: use :attr:`train_mask`). None before the first
        :meth:`begin`."""
        return self._batch

    @property
    def num_steps(self) -> int:
        """Vector steps recorded in the rollout under way."""
        return self._t

    @property
    def levels(self) -> list[Any]:
        """The level of each sub-env's current episode (the levels to reset onto when :attr:`reset_required`)."""
        if not self._episode:
            return [] if self._batch is None else list(self._batch.levels)
        return [self._level(k, p) for k, p in zip(self._play_tok.tolist(), self._play_pos.tolist(), strict=True)]

    @property
    def assigned(self) -> list[Any]:
        """What each sub-env's level attribute must hold: the level its next reset plays (``switch="rollout"``:
        :attr:`levels`; ``switch="episode"`` with ``"same-step"`` autoresets: the level dealt for its next
        episode, module docstring)."""
        if not self._episode:
            return self.levels
        return [self._level(k, p) for k, p in zip(self._next_tok.tolist(), self._next_pos.tolist(), strict=True)]

    def level_of(self, i: int) -> Any:
        """``levels[i]``, without building the list."""
        if not self._episode:
            return self._batch.levels[i]
        return self._level(int(self._play_tok[i]), int(self._play_pos[i]))

    def assigned_of(self, i: int) -> Any:
        """``assigned[i]``, without building the list."""
        if not self._episode:
            return self._batch.levels[i]
        return self._level(int(self._next_tok[i]), int(self._next_pos[i]))

    @property
    def train_mask(self) -> np.ndarray:
        """(T, B) bool for the rollout :meth:`finish` scored last: True where the step was played on a level of a
        training batch (``batch.train``), i.e. where the trainer takes its gradient step. ``switch="rollout"``:
        ``batch.train`` everywhere; ``switch="episode"``: per level (module docstring). A new array each
        :meth:`finish`.

        Raises:
            RuntimeError: before the first :meth:`finish`.
        """
        if self._train_mask is None:
            raise RuntimeError("train_mask before the first finish(); it describes the rollout finish() scored")
        return self._train_mask

    @property
    def train(self) -> bool:
        """Whether the rollout :meth:`finish` scored last has steps to train on (``train_mask.any()``;
        ``switch="rollout"``: ``batch.train``)."""
        return bool(self.train_mask.any())

    # --- the rollout -----------------------------------------------------------------------------------
    def begin(self) -> Batch:
        """Start a rollout and return the batch the sub-envs play.

        ``switch="rollout"``: ``curriculum.sample()``; the caller puts ``batch.levels[b]`` on sub-env ``b`` and
        resets them all (:attr:`reset_required` is True). ``switch="episode"``: the first call deals every sub-env
        its first level (and, with ``"same-step"``, its next one) and needs that reset; so does the first call after
        :meth:`discard` or :meth:`load_state_dict` (onto the levels being played: their episodes restart); later
        calls return at once and the sub-envs go on where they are (:attr:`reset_required` False). Returns the
        batch sampled last.
        """
        if self._active:
            raise RuntimeError("begin() called during a rollout; call finish() first (the curriculum needs the "
                               "feedback of every batch it samples)")
        if not self._episode:
            if self._batch is None or not self._keep_batch:
                self._batch = self.curriculum.sample()
            self._keep_batch = False
            self.reset_required = True
        else:
            if not self._dealt:
                for i in range(self.num_envs):
                    self._play_tok[i], self._play_pos[i] = self._deal()
                if self.autoreset == "same-step":
                    for i in range(self.num_envs):
                        self._next_tok[i], self._next_pos[i] = self._deal()
                else:
                    self._next_tok[:], self._next_pos[:] = self._play_tok, self._play_pos
                self._train_now[:] = [self._batches[k].train for k in self._play_tok.tolist()]
                self._dealt = True
                self.reset_required = True
            if self.reset_required:  # the episodes in flight restart: nothing of them is carried over
                self._c_ret[:], self._c_q[:], self._c_len[:] = 0.0, 0.0, 0.0
            self._ended = []
        self._active = True
        self._clear_steps()
        return self._batch

    def discard(self) -> None:
        """Drop the rollout under way without scoring it (e.g. the trainer stopped mid-rollout, or reset the
        sub-envs itself); the episodes in flight are dropped and the next :meth:`begin` requires a reset.
        With ``switch="rollout"`` its batch is still pending in the curriculum, so the next :meth:`begin`
        re-uses it; with ``switch="episode"`` the episodes in flight restart on their levels at that reset, and the
        levels whose episodes ended in the dropped rollout are dealt again (module docstring, "Resets")."""
        if self._episode:
            t = self._t
            if t:
                done, kept = self._buf_d[:t], (~self._buf_s[:t]).astype(np.float64)
                tail = episode_segments(kept, done)[2]
                in_flight = np.where(done.any(axis=0), tail, self._c_len + tail) > 0
            else:
                in_flight = self._c_len > 0
            if self._dealt:
                self.restarted_episodes += int(in_flight.sum())
            self._requeue.extend((tok, pos) for _, _, tok, pos in self._ended)
            self._ended = []
            self._c_ret[:], self._c_q[:], self._c_len[:] = 0.0, 0.0, 0.0
        self._active = False
        self._clear_steps()
        self.reset_required = True
        self._keep_batch = True

    def record(self, rewards: Any, dones: Any, skip: Any = None, truncated: Any = None) -> np.ndarray | None:
        """Record one vector step.

        Args:
            rewards: (B,) rewards of the step (raw: returns are reported in these units).
            dones: (B,) the step ended an episode (``terminated | truncated``).
            skip: optional (B,) bool: the step belongs to no episode (the reset step of Gymnasium's
                ``NEXT_STEP`` autoreset, whose action is ignored); such steps are left out of returns and scores.
            truncated: optional (B,) bool: which of the ``dones`` were time limits (bootstrapped in the score,
                module docstring); default: none.

        Returns:
            ``switch="episode"``: the int64 indices of the sub-envs whose episode ended at this step, each dealt a
            level that its level attribute must now be set to (:meth:`assigned_of`), or None when none ended.
            ``switch="rollout"``: None.
        """
        if not self._active:
            raise RuntimeError("record() outside a rollout; call begin() first")
        t = self._t
        if t == len(self._buf_r):
            self._grow()
        row = self._row
        self._buf_r[t] = rewards if getattr(rewards, "shape", None) == row else self._as_row("rewards", rewards)
        self._buf_d[t] = dones if getattr(dones, "shape", None) == row else self._as_row("dones", dones)
        if skip is not None:
            self._buf_s[t] = skip if getattr(skip, "shape", None) == row else self._as_row("skip", skip)
        if truncated is not None:
            self._buf_tr[t] = (truncated if getattr(truncated, "shape", None) == row
                               else self._as_row("truncated", truncated))
        self._t = t + 1
        self.reset_required = False  # the caller has stepped, so it has reset the sub-envs onto the batch
        if self._episode:
            return self._record_episode(t)
        return None

    def _record_step(self, rewards: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
        """:meth:`record` for :class:`~pathcl.integrations.CurriculumVectorEnv` with ``switch="rollout"``: the vector
        env's own (B,) arrays, stored as they are; the dones (``terminated | truncated``) and, with
        ``"next-step"``, the reset steps (a step right after a done: the rollout began with a reset) are made once
        for the whole rollout in :meth:`finish`, instead of once per step."""
        t = self._t
        if t == len(self._buf_r):
            self._grow()
        self._buf_r[t] = rewards
        self._buf_term[t] = terminated
        self._buf_tr[t] = truncated
        self._t = t + 1
        self.reset_required = False
        self._step_rows = True

    def _record_episode(self, t: int) -> np.ndarray | None:
        """``switch="episode"``: the train flags of step ``t`` and the episodes that ended at it."""
        if self._mixed:
            self._buf_train[t] = self._train_now  # the step belongs to the episode it ends, if it ends one
        ended = self._buf_d[t].nonzero()[0]
        if not len(ended):
            return None
        same_step = self.autoreset == "same-step"
        for i in ended.tolist():
            self._ended.append((t, i, int(self._play_tok[i]), int(self._play_pos[i])))
            if same_step:  # it has reset onto the level dealt at its previous done: deal the one after
                self._play_tok[i], self._play_pos[i] = self._next_tok[i], self._next_pos[i]
                self._next_tok[i], self._next_pos[i] = self._deal()
            else:  # it resets at its next step, onto the level dealt now
                self._next_tok[i], self._next_pos[i] = self._play_tok[i], self._play_pos[i] = self._deal()
            self._train_now[i] = self._batches[int(self._play_tok[i])].train
        return ended

    def _deal(self) -> tuple[int, int]:
        """The next level, as (token, position): a re-dealt one, else the next slot of the batch being dealt, else
        slot 0 of a newly sampled batch (sampled with ``overlap=True``: earlier batches are still running)."""
        if self._requeue:
            return self._requeue.pop(0)
        tok, pos = self._deck
        batch = self._batches.get(tok)
        if batch is None or pos >= len(batch.levels):
            batch = self.curriculum.sample(overlap=True)
            tok, pos = batch.token, 0
            self._batches[tok], self._delivered[tok] = batch, 0
            self._batch = batch
            if not batch.train and not self._mixed:  # from now on some steps are not for training
                self._mixed = True
                self._buf_train[:self._t] = True  # every level dealt so far was a training level
        self._deck = (tok, pos + 1)
        return tok, pos

    def _level(self, tok: int, pos: int) -> Any:
        return self._batches[tok].levels[pos]

    def _as_row(self, name: str, value: Any) -> np.ndarray:
        arr = np.asarray(value).reshape(-1)
        if arr.shape != self._row:
            raise ValueError(f"{name} must have shape {self._row} (one value per sub-environment), got "
                             f"{np.shape(value)}")
        return arr

    def _grow(self) -> None:
        cap = max(64, 2 * len(self._buf_r))
        for name in ("_buf_r", "_buf_d", "_buf_s", "_buf_tr", "_buf_train", "_buf_term"):
            old = getattr(self, name)
            new = np.zeros((cap, self.num_envs), dtype=old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)

    def _clear_steps(self) -> None:
        t = self._t
        self._buf_s[:t] = False
        self._buf_tr[:t] = False
        self._t = 0
        self._step_rows = False

    def finish(self, values: Any = None, last_value: Any = None, rewards: Any = None,
               final_values: Any = None) -> SlotScores | EpisodeScores:
        """End the rollout: score it and call ``curriculum.update`` (``switch="episode"``: once per batch with an
        episode that ended in the rollout, each of those slots by ``mask=``).

        Args:
            values: (T, B) critic values ``V(s_t)`` of the recorded steps (T = :attr:`num_steps`), or None for
                the fallback score (module docstring). With ``switch="episode"`` pass values at every
                :meth:`finish` or at none.
            last_value: (B,) ``V(s_T)`` after the last step; required for ``score="pvl"`` with values.
            rewards: optional (T, B) rewards for the score in the critic's units (e.g. normalized); default:
                the recorded raw rewards.
            final_values: optional (T, B) ``V`` of the final observation of each truncated step (read only where
                ``record(truncated=)`` was True); module docstring for the default.

        Returns:
            What the curriculum got (also kept as :attr:`last`): ``switch="rollout"``, the per-slot
            :class:`~pathcl.scores.SlotScores`; ``switch="episode"``, the :class:`EpisodeScores` of the episodes
            that ended in the rollout (empty when none did: then the curriculum got nothing).
        """
        if not self._active:
            raise RuntimeError("finish() outside a rollout; call begin() first")
        num_t, b = self.num_steps, self.num_envs
        if num_t == 0:
            raise RuntimeError("finish() before any step was recorded; step the environments first")
        raw, dones = self._buf_r[:num_t], self._buf_d[:num_t]  # views: finish() hands out no array of them
        skip = self._buf_s[:num_t]
        if self._step_rows:  # _record_step: the dones and reset steps of the whole rollout at once
            np.logical_or(self._buf_term[:num_t], self._buf_tr[:num_t], out=dones)
            if self.autoreset == "next-step":
                skip[1:] = dones[:-1]
        trunc = self._buf_tr[:num_t] & dones

        if values is None:
            if last_value is not None or rewards is not None or final_values is not None:
                raise ValueError("last_value, rewards and final_values are only used with values; pass values=(T, B) "
                                 "as well")
            score_rewards = last = None
        else:
            values = self._check("values", values, (num_t, b))
            score_rewards = raw if rewards is None else self._check("rewards", rewards, (num_t, b))
            if last_value is None and self.score == "pvl":
                raise ValueError('last_value (B,) is required for score="pvl" (the bootstrap V(s_T) of GAE)')
            last = np.zeros(b) if last_value is None else self._check("last_value", last_value, (b,))
            if trunc.any():
                boot = self._truncation_bootstrap(values, last, skip, final_values)
                score_rewards = score_rewards + self.gamma * np.where(trunc, boot, 0.0)
            elif final_values is not None:
                self._check("final_values", final_values, (num_t, b))
        if self.switch == "episode":
            uses = values is not None
            if self._uses_values is not None and uses != self._uses_values:
                raise ValueError('with switch="episode" pass values to every finish() or to none (an episode that '
                                 "spans rollouts is scored from the values of all of them)")
            self._uses_values = uses
        self._active = False
        if self.switch == "rollout":
            self._train_mask = np.full((num_t, b), bool(self._batch.train))
            return self._finish_rollout(raw, dones, skip, score_rewards, values, last)
        self._train_mask = self._buf_train[:num_t].copy() if self._mixed else np.ones((num_t, b), dtype=bool)
        return self._finish_episodes(raw, dones, skip, score_rewards, values, last)

    # --- switch="rollout" ------------------------------------------------------------------------------
    def _finish_rollout(self, raw, dones, skip, score_rewards, values, last) -> SlotScores:
        keys = [level_key(self.curriculum.family, lv) for lv in self._batch.levels]
        best_before = np.array([self._best[k][1] if k in self._best else -np.inf for k in keys])
        if values is None:
            zeros = np.zeros_like(raw)
            got = masked_slot_scores(raw, zeros, dones, None, gamma=self.gamma, gae_lambda=self.gae_lambda,
                                     score="maxmc", aggregate="steps", skip=skip)
            best = np.fmax(best_before, got.max_return)
            scores = np.where(got.episodes > 0, best - got.mean_return, 0.0)
            got = SlotScores(scores, got.mean_return, got.episodes, got.max_return)
        else:
            got = masked_slot_scores(score_rewards, values, dones, last, gamma=self.gamma, gae_lambda=self.gae_lambda,
                                     score=self.score, aggregate=self.aggregate, skip=skip,
                                     max_return=best_before if self.score == "maxmc" else None)
            if score_rewards is not raw:  # the returns are always the raw rewards'
                ret = masked_slot_scores(raw, values, dones, None, gamma=1.0, gae_lambda=1.0, score="maxmc",
                                         skip=skip)
                got = SlotScores(got.scores, ret.mean_return, ret.episodes, ret.max_return)
        return self._update(got, keys, self._batch.levels)

    # --- switch="episode" ------------------------------------------------------------------------------
    def _finish_episodes(self, raw, dones, skip, score_rewards, values, last) -> EpisodeScores:
        keep = (~skip).astype(np.float64)
        if values is None:
            q = np.zeros_like(raw)
        elif self.score == "pvl":
            q = np.maximum(gae_vectorised(score_rewards, values, dones, last, self.gamma, self.gae_lambda), 0.0)
        else:
            q = values  # MaxMC: R_max - mean V, R_max known at the update
        any_done = dones.any(axis=0)
        sums = {}
        for name, x, carry in (("ret", raw * keep, self._c_ret), ("q", q * keep, self._c_q),
                               ("len", keep, self._c_len)):
            at_done, first, tail = episode_segments(x, dones)
            sums[name] = at_done + np.where(first, carry[None, :], 0.0)  # the episode begun before this rollout
            carry[:] = np.where(any_done, tail, carry + tail)
        ended, self._ended = self._ended, []
        if not ended:
            self.last = EpisodeScores.empty()
            return self.last
        t_idx, envs, toks, pos = np.array(ended, dtype=np.int64).T
        ret, q_sum, length = sums["ret"][t_idx, envs], sums["q"][t_idx, envs], sums["len"][t_idx, envs]
        levels = [self._level(k, p) for k, p in zip(toks.tolist(), pos.tolist(), strict=True)]
        train = np.array([self._batches[k].train for k in toks.tolist()], dtype=bool)
        fam = self.curriculum.family
        keys = [level_key(fam, lv) for lv in levels]
        r_max = np.empty(len(keys))  # the level's best return so far: earlier episodes' (in order) and this one's
        so_far: dict[Any, float] = {}
        for j, (k, r) in enumerate(zip(keys, ret.tolist(), strict=True)):
            before = so_far.get(k, self._best[k][1] if k in self._best else -math.inf)
            r_max[j] = so_far[k] = max(before, r)
        if self._uses_values is False:
            scores = r_max - ret
        else:
            per_step = q_sum / np.maximum(length, 1.0)
            scores = per_step if self.score == "pvl" else r_max - per_step
        for tok in np.unique(toks).tolist():  # oldest batch first
            sel = toks == tok
            batch = self._batches[tok]
            n, at = len(batch.levels), pos[sel]
            mask = np.zeros(n, dtype=bool)
            mask[at] = True
            r, sc = np.zeros(n), np.zeros(n)
            r[at], sc[at] = ret[sel], scores[sel]
            self.curriculum.update(batch, returns=r, scores=sc, episodes=mask.astype(np.int64), mask=mask)
            self._delivered[tok] += len(at)
            if self._delivered[tok] == n:  # the batch is complete in the curriculum too
                del self._batches[tok], self._delivered[tok]
        if self.max_history:
            for k, lv, r in zip(keys, levels, ret.tolist(), strict=True):
                self._remember(k, lv, r)
        self.last = EpisodeScores(levels, envs, toks, pos, ret, scores, length.astype(np.int64), train)
        return self.last

    # --- shared ----------------------------------------------------------------------------------------
    def _update(self, got: SlotScores, keys: list[Any], levels: list[Any]) -> SlotScores:
        self.curriculum.update(self._batch, returns=got.mean_return, scores=got.scores, episodes=got.episodes)
        if self.max_history:
            for k, lv, now in zip(keys, levels, got.max_return.tolist(), strict=True):
                if now != -math.inf:  # a level with a completed episode
                    self._remember(k, lv, now)
        self.last = got
        return got

    def _truncation_bootstrap(self, values, last, skip, final_values) -> np.ndarray:
        """(T, B) ``V(s_final)`` for the truncated steps (module docstring), 0 where none is known."""
        num_t, b = values.shape
        if final_values is not None:
            return self._check("final_values", final_values, (num_t, b))
        if self.autoreset == "next-step":
            nxt = np.empty_like(values)
            nxt[:-1] = np.where(skip[1:], values[1:], 0.0)  # the reset step's observation is the final one
            nxt[-1] = last
            return nxt
        return np.zeros_like(values)

    # --- checkpoints -----------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """JSON-safe state: the curriculum's ``state_dict()`` (with ``switch="episode"``, its open batches and the
        results of their delivered slots), the levels' best returns and, with ``switch="episode"``, the dealer:
        each sub-env's level (and next level), the batch being dealt, the levels to deal again. Between rollouts
        only.

        Saved with ``json``, ``pickle`` or ``torch.save``; :meth:`load_state_dict` of it on a feedback over a
        curriculum built with the same arguments makes the next batches identical. Episodes in flight are not
        saved (the environments are not): after a load the next :meth:`begin` resets every sub-env onto the level
        it was playing, whose episode restarts; :meth:`load_state_dict` adds those episodes (the ones in flight at
        the save, with at least one step played) to :attr:`restarted_episodes`.
        """
        if self._active:
            raise RuntimeError("state_dict() during a rollout; call it after finish() (or end_rollout())")
        fam = self.curriculum.family
        state = {
            "version": _STATE_VERSION,
            "switch": self.switch,
            "curriculum": self.curriculum.state_dict(),
            "best": [[fam.encode(lv), best] for lv, best in self._best.values()],
            "uses_values": self._uses_values,
            "restarted_episodes": self.restarted_episodes,
        }
        if self._episode:
            state["dealer"] = {
                "dealt": self._dealt, "deck": list(self._deck), "requeue": [list(r) for r in self._requeue],
                "play": [self._play_tok.tolist(), self._play_pos.tolist()],
                "next": [self._next_tok.tolist(), self._next_pos.tolist()], "mixed": self._mixed,
                # the episodes a resume from this state restarts (played for a step or more, not ended)
                "in_flight": int((self._c_len > 0).sum()) if self._dealt else 0,
            }
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (also the curriculum's state); the next :meth:`begin` needs a reset.

        With ``switch="episode"``, :attr:`restarted_episodes` becomes the saved count plus the episodes that were in
        flight at the save (the reset of the next :meth:`begin` restarts them)."""
        if self._active:
            raise RuntimeError("load_state_dict() during a rollout; call it between rollouts")
        try:
            version = state["version"]
            if version != _STATE_VERSION and not (version == 1 and self.switch == "rollout"):
                raise ValueError(f"feedback state_dict version {version}, this pathcl reads {_STATE_VERSION} (and 1 "
                                 'with switch="rollout")')
            if state["switch"] != self.switch:
                raise ValueError(f"state_dict was saved with switch={state['switch']!r}, this feedback has "
                                 f"switch={self.switch!r}; build it with the same switch")
            fam = self.curriculum.family
            self.curriculum.load_state_dict(state["curriculum"])
            self._best = OrderedDict()
            for data, best in state["best"]:
                lv = fam.decode(data)
                self._best[level_key(fam, lv)] = (lv, float(best))
            self._uses_values = state["uses_values"]
            self.restarted_episodes = int(state.get("restarted_episodes", 0))
            if self._episode:
                self._load_dealer(state["dealer"])
                self.restarted_episodes += int(state["dealer"].get("in_flight", 0))
            else:
                self._batch = None
        except (KeyError, TypeError, IndexError) as err:
            raise ValueError(f"malformed RolloutFeedback state_dict: missing or bad field {err}") from None
        self.reset_required = True
        self._ended = []
        self._c_ret[:], self._c_q[:], self._c_len[:] = 0.0, 0.0, 0.0

    def _load_dealer(self, dealer: dict) -> None:
        cur = self.curriculum
        self._batches = cur.open_batches  # every open batch of the curriculum was sampled by this dealer
        self._delivered = {tok: int((~cur.awaiting(bt)).sum()) for tok, bt in self._batches.items()}
        self._dealt = bool(dealer["dealt"])
        self._deck = (int(dealer["deck"][0]), int(dealer["deck"][1]))
        self._requeue = [(int(k), int(p)) for k, p in dealer["requeue"]]
        self._play_tok, self._play_pos = (np.asarray(x, dtype=np.int64) for x in dealer["play"])
        self._next_tok, self._next_pos = (np.asarray(x, dtype=np.int64) for x in dealer["next"])
        self._mixed = bool(dealer["mixed"])
        refs = list(zip(self._play_tok.tolist(), self._play_pos.tolist(), strict=True))
        refs += list(zip(self._next_tok.tolist(), self._next_pos.tolist(), strict=True)) + self._requeue
        if self._dealt:
            for tok, pos in refs:
                if tok not in self._batches or not 0 <= pos < len(self._batches[tok].levels):
                    raise ValueError(f"RolloutFeedback state_dict deals slot {pos} of batch {tok}, which its "
                                     "curriculum state does not hold open; save and load the feedback's state as one")
        self._train_now = np.array([self._batches[k].train if self._dealt else True
                                    for k in self._play_tok.tolist()], dtype=bool)
        self._batch = self._batches[max(self._batches)] if self._batches else None

    # --- helpers ---------------------------------------------------------------------------------------
    @staticmethod
    def _check(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (*shape, 1):
            arr = arr[..., 0]  # a trailing unit axis, e.g. SB3's (B, 1) values
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape} (steps x sub-environments), got {np.shape(value)}")
        if not np.isfinite(arr).all():  # (the method: np.all adds ~2 us of dispatch)
            raise ValueError(f"{name} must be finite")
        return arr

    def _remember(self, key: Any, level: Any, best: float) -> None:
        if not math.isfinite(best) or self.max_history == 0:
            return
        _, old = self._best.pop(key, (level, -math.inf))
        self._best[key] = (level, max(old, float(best)))
        while len(self._best) > self.max_history:
            self._best.popitem(last=False)
