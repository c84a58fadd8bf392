"""What a curriculum needs from someone else's trainer: per-slot returns, episodes and scores.

:class:`RolloutFeedback` knows nothing of Gymnasium or SB3 (numpy and :mod:`pathcl.scores` only); the vector-env
wrapper (:mod:`pathcl.integrations.vector`) and the SB3 callback (:mod:`pathcl.integrations.sb3`) drive it::

    feedback = RolloutFeedback(curriculum, gamma=0.99, gae_lambda=0.95)
    batch = feedback.begin()                     # batch.levels: one per sub-env; batch.train
    for t in range(T):                           # the trainer steps its B sub-envs on batch.levels
        feedback.record(rewards_t, dones_t)      # (B,) each; dones = terminated | truncated
    feedback.finish(values=V, last_value=v_T)    # V: (T, B) critic values; calls curriculum.update

Slot ``b`` is sub-env ``b``. Two ways of switching levels (``switch=``):

- ``"rollout"`` (default; pathcl's own trainers and the paper's): every rollout starts with ``curriculum.sample()``
  and a reset of every sub-env onto its slot's level (:attr:`reset_required` is True at every :meth:`begin`);
  autoresets replay the level, so everything slot ``b`` records in the rollout belongs to ``batch.levels[b]``. An
  episode the rollout cuts off is not continued; :meth:`finish` updates the curriculum every rollout.
- ``"episode"`` (Syllabus-style; for environments whose episodes are longer than a rollout): no reset between
  rollouts, episodes run across them, and a sub-env changes level only when an episode ends. The rule, chosen
  so that it works with every curriculum's ``sample()`` / ``update()`` as they are (a curriculum samples B levels
  at once and must be updated before it samples again, and ``episodes=0`` is *not* ignored by them: PATH counts
  it towards patience, PLR overwrites the level's score):

  * a batch is *pending* until every slot has completed at least one episode on its level; meanwhile a sub-env
    whose episode ends plays its slot's level again (sticky levels), and each further completed episode counts
    for that slot too;
  * at the first :meth:`finish` at which every slot has a completed episode, the curriculum gets them
    (``update``: per-slot mean return, episode count and score of the *completed* episodes only), the next
    batch is sampled at once and ``batch.levels[b]`` goes on sub-env ``b`` from its next episode on
    (:attr:`new_levels`; the caller assigns them without a reset);
  * the episode in flight on the old level at that moment is played to its end and credited to nothing
    (:attr:`dropped_episodes` counts them); with ``autoreset="next-step"`` a sub-env whose last step ended an
    episode starts the new level at its next (reset) step and loses nothing.

  The score of an episode that spans rollouts: each :meth:`finish` computes GAE over its own T steps with the
  values the trainer passes, bootstrapped at the rollout cut with ``last_value`` (the truncated GAE the trainer
  itself trains on), and each episode accumulates its per-step ``max(A_t, 0)`` (MaxMC: its ``V_t``) and step
  count across the rollouts it spans; when it ends, those sums are its share of the slot's score:
  ``aggregate="steps"``: sum over the slot's completed episodes / their steps; ``"episodes"``: mean of the
  per-episode means. This is dcd's running mean over the pieces of one episode (``_partial_update_seed_score``).
  Exploratory batches (Robust PLR, ACCEL: ``train=False``) cannot be honoured when one rollout mixes levels of
  two batches, so those curricula are rejected in this mode: use ``switch="rollout"``.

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
from typing import Any

import numpy as np

from pathcl.curricula.base import Batch, Curriculum, check_choice, check_number, level_key
from pathcl.scores import AGGREGATES, SlotScores, episode_segments, gae_vectorised, masked_slot_scores

__all__ = ["AUTORESETS", "RolloutFeedback", "SCORES", "SWITCHES"]

SCORES = ("pvl", "maxmc")
#: ``switch=``: a new batch every rollout (default), or a new level per sub-env when its episode ends.
SWITCHES = ("rollout", "episode")
#: ``autoreset=``: where a sub-env's next episode starts after a done (Gymnasium's ``SAME_STEP``/``NEXT_STEP``).
AUTORESETS = ("same-step", "next-step")
_STATE_VERSION = 1


class RolloutFeedback:
    """Collect rollouts' per-slot numbers and hand them to ``curriculum.update`` (see the module docstring).

    Args:
        curriculum: any :class:`pathcl.curricula.Curriculum`; its ``batch_size`` is the number of sub-envs B.
        score: ``"pvl"`` (default) or ``"maxmc"``; used when :meth:`finish` gets values.
        gamma: discount of the score's GAE, default 0.99 (CleanRL's and SB3's PPO default); pass your
            trainer's.
        gae_lambda: GAE lambda, default 0.95 (same defaults).
        aggregate: per-slot average of the per-step score, ``"steps"`` (default) or ``"episodes"``
            (:func:`pathcl.scores.aggregate_per_slot`).
        max_history: how many levels' best returns are remembered for MaxMC and the fallback, default
            10000 (least recently seen are forgotten first, so an endless stream of DR levels stays bounded).
        switch: ``"rollout"`` (default) or ``"episode"`` (module docstring).
        autoreset: ``"same-step"`` (default; SB3, Gymnasium ``SAME_STEP``) or ``"next-step"`` (Gymnasium's default
            ``NEXT_STEP``, whose reset steps the caller marks with ``record(skip=)``): when a sub-env's next
            episode begins, which decides the truncation bootstrap and, with ``switch="episode"``, whether a
            new level can still start right after a done.

    Raises:
        ValueError: a bad argument, or ``switch="episode"`` with a curriculum that has exploratory batches.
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
        if self.switch == "episode" and getattr(curriculum, "train_on_new", True) is False:
            raise ValueError(f'switch="episode" cannot skip the gradient step of {curriculum.name}\'s exploratory '
                             'batches (one rollout mixes the levels of two batches); use switch="rollout" with '
                             "Robust PLR and ACCEL")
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
        self._uses_values: bool | None = None
        self._keep_batch = False  # discard(): the next begin() re-uses the (still pending) batch
        b = self.num_envs
        # switch="episode": the episode in flight on each sub-env (raw return, score sum, kept steps) ...
        self._c_ret, self._c_q, self._c_len = np.zeros(b), np.zeros(b), np.zeros(b)
        self._c_credit = np.ones(b, dtype=bool)  # ... is credited to the pending batch's slot b
        self._last_done = np.zeros(b, dtype=bool)  # the last recorded step ended an episode
        self._clear_slots()
        #: switch="episode": completed episodes credited to no batch (they began before their batch's update)
        self.dropped_episodes = 0
        #: True when the caller must put ``batch.levels`` on the sub-envs and reset them all before stepping (set by
        #: :meth:`begin`; cleared by the first :meth:`record`)
        self.reset_required = True
        #: switch="episode": the levels of a batch sampled by the last :meth:`finish`, for the caller to assign
        #: to the sub-envs without a reset (they take effect at each sub-env's next episode); else None
        self.new_levels: list[Any] | None = None
        #: the numbers of the last ``curriculum.update`` (what it got), or None
        self.last: SlotScores | None = None

    # --- state ---------------------------------------------------------------------------------------
    @property
    def active(self) -> bool:
        """Whether a rollout is under way (between :meth:`begin` and :meth:`finish`)."""
        return self._active

    @property
    def batch(self) -> Batch | None:
        """The batch whose levels the sub-envs play (``batch.train``: take a gradient step on the rollout).

        It stays readable after :meth:`finish` until the next :meth:`begin`, so ``if feedback.batch.train:``
        works after the rollout is scored; with ``switch="episode"`` it is the pending batch (after a
        :meth:`finish` that updated the curriculum, the new one). None before the first :meth:`begin`.
        """
        return self._batch

    @property
    def num_steps(self) -> int:
        """Vector steps recorded in the rollout under way."""
        return self._t

    # --- the rollout -----------------------------------------------------------------------------------
    def begin(self) -> Batch:
        """Start a rollout and return the batch the sub-envs play.

        ``switch="rollout"``: ``curriculum.sample()``; the caller puts ``batch.levels[b]`` on sub-env ``b`` and
        resets them all (:attr:`reset_required` is True). ``switch="episode"``: the first call (and the first
        after :meth:`load_state_dict`) samples and needs that reset; later calls return the pending batch and
        the sub-envs go on where they are (:attr:`reset_required` False).
        """
        if self._active:
            raise RuntimeError("begin() called during a rollout; call finish() first (the curriculum needs the "
                               "feedback of every batch it samples)")
        if self.switch == "rollout" or self._batch is None or self.reset_required:
            if self._batch is None or (self.switch == "rollout" and not self._keep_batch):
                self._batch = self.curriculum.sample()
            self._keep_batch = False
            self.reset_required = True
            self._c_ret[:], self._c_q[:], self._c_len[:] = 0.0, 0.0, 0.0
            self._c_credit[:] = True
            self._last_done[:] = False
        self.new_levels = None
        self._active = True
        self._clear_steps()
        return self._batch

    def discard(self) -> None:
        """Drop the rollout under way without scoring it (e.g. the trainer stopped mid-rollout, or reset the
        sub-envs itself); the episodes in flight are dropped and the next :meth:`begin` requires a reset.
        With ``switch="rollout"`` its batch is still pending in the curriculum, so the next :meth:`begin`
        re-uses it; with ``switch="episode"`` the pending batch keeps the episodes its slots have completed."""
        self._active = False
        self._clear_steps()
        self.reset_required = True
        self._keep_batch = True

    def record(self, rewards: Any, dones: Any, skip: Any = None, truncated: Any = None) -> None:
        """Record one vector step.

        Args:
            rewards: (B,) rewards of the step (raw: returns are reported in these units).
            dones: (B,) the step ended an episode (``terminated | truncated``).
            skip: optional (B,) bool: the step belongs to no episode (the reset step of Gymnasium's
                ``NEXT_STEP`` autoreset, whose action is ignored); such steps are left out of returns and scores.
            truncated: optional (B,) bool: which of the ``dones`` were time limits (bootstrapped in the score,
                module docstring); default: none.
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

    def _as_row(self, name: str, value: Any) -> np.ndarray:
        arr = np.asarray(value).reshape(-1)
        if arr.shape != self._row:
            raise ValueError(f"{name} must have shape {self._row} (one value per sub-environment), got "
                             f"{np.shape(value)}")
        return arr

    def _grow(self) -> None:
        cap = max(64, 2 * len(self._buf_r))
        for name in ("_buf_r", "_buf_d", "_buf_s", "_buf_tr"):
            old = getattr(self, name)
            new = np.zeros((cap, self.num_envs), dtype=old.dtype)
            new[:len(old)] = old
            setattr(self, name, new)

    def _clear_steps(self) -> None:
        t = self._t
        self._buf_s[:t] = False
        self._buf_tr[:t] = False
        self._t = 0

    def finish(self, values: Any = None, last_value: Any = None, rewards: Any = None,
               final_values: Any = None) -> SlotScores | None:
        """End the rollout: score it and (``switch="rollout"``: always) call ``curriculum.update``.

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
            The :class:`~pathcl.scores.SlotScores` given to the curriculum (also kept as :attr:`last`), or None
            when ``switch="episode"`` and the pending batch still has a slot without a completed episode.
        """
        if not self._active:
            raise RuntimeError("finish() outside a rollout; call begin() first")
        num_t, b = self.num_steps, self.num_envs
        if num_t == 0:
            raise RuntimeError("finish() before any step was recorded; step the environments first")
        raw, dones = self._buf_r[:num_t], self._buf_d[:num_t]  # views: finish() hands out no array of them
        skip = self._buf_s[:num_t]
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
            return self._finish_rollout(raw, dones, skip, score_rewards, values, last)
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
    def _finish_episodes(self, raw, dones, skip, score_rewards, values, last) -> SlotScores | None:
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
        first = episode_segments(keep, dones)[1]
        credited = dones & ~(first & ~self._c_credit[None, :])
        self.dropped_episodes += int((dones & ~credited).sum())
        self._c_credit[any_done] = True  # after a done, sub-env b plays the pending batch's slot b
        self._last_done = dones[-1].copy()
        ep_ret = np.where(credited, sums["ret"], 0.0)
        self._s_eps += credited.sum(axis=0)
        self._s_ret += ep_ret.sum(axis=0)
        self._s_best = np.maximum(self._s_best, np.where(credited, sums["ret"], -np.inf).max(axis=0))
        self._s_q += np.where(credited, sums["q"], 0.0).sum(axis=0)
        self._s_len += np.where(credited, sums["len"], 0.0).sum(axis=0)
        self._s_epmean += np.where(credited, sums["q"] / np.maximum(sums["len"], 1.0), 0.0).sum(axis=0)
        if not np.all(self._s_eps > 0):
            return None

        batch = self._batch
        keys = [level_key(self.curriculum.family, lv) for lv in batch.levels]
        best_before = np.array([self._best[k][1] if k in self._best else -np.inf for k in keys])
        eps = self._s_eps.copy()
        mean_return = self._s_ret / eps
        if self._uses_values is False:
            scores = np.fmax(best_before, self._s_best) - mean_return
        else:
            if self.aggregate == "steps":
                per_slot = self._s_q / np.maximum(self._s_len, 1.0)
            else:
                per_slot = self._s_epmean / eps
            if self.score == "pvl":
                scores = per_slot
            else:
                r_max = np.fmax(best_before, self._s_best)
                scores = np.where(np.isfinite(r_max), r_max, 0.0) - per_slot
        got = self._update(SlotScores(scores, mean_return, eps, self._s_best.copy()), keys, batch.levels)
        self._batch = self.curriculum.sample()
        self.new_levels = list(self._batch.levels)
        self._clear_slots()
        # the episodes in flight began on the old levels: credited to nothing; with "next-step" a sub-env whose last
        # step was a done has not begun its next episode, which will be on the new level
        fresh = self._last_done if self.autoreset == "next-step" else np.zeros(self.num_envs, dtype=bool)
        self._c_credit[:] = fresh
        return got

    def _clear_slots(self) -> None:
        b = self.num_envs
        self._s_eps = np.zeros(b, dtype=np.int64)
        self._s_ret, self._s_q, self._s_len, self._s_epmean = np.zeros(b), np.zeros(b), np.zeros(b), np.zeros(b)
        self._s_best = np.full(b, -np.inf)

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
        """JSON-safe state: the curriculum's ``state_dict()``, the levels' best returns and, with
        ``switch="episode"``, the pending batch and its slots' completed episodes. Between rollouts only.

        Saved with ``json``, ``pickle`` or ``torch.save``; :meth:`load_state_dict` of it on a feedback over a
        curriculum built with the same arguments makes the next batches identical. Episodes in flight are not
        saved (the environments are not): after a load the next :meth:`begin` resets every sub-env onto the
        pending batch (``switch="episode"``), whose slots keep the episodes they had completed.
        """
        if self._active:
            raise RuntimeError("state_dict() during a rollout; call it after finish() (or end_rollout())")
        fam = self.curriculum.family
        state = {
            "version": _STATE_VERSION,
            "switch": self.switch,
            "curriculum": self.curriculum.state_dict(),
            "best": [[fam.encode(lv), best] for lv, best in self._best.values()],
            "dropped_episodes": self.dropped_episodes,
            "uses_values": self._uses_values,
            "batch": None,
        }
        if self.switch == "episode" and self._batch is not None:
            bt = self._batch
            state["batch"] = {"levels": [fam.encode(lv) for lv in bt.levels], "slots": bt.slots.tolist(),
                              "train": bt.train, "kind": bt.kind, "token": bt.token,
                              "parents": None if bt.parents is None else bt.parents.tolist()}
            state["slots"] = {"eps": self._s_eps.tolist(), "ret": self._s_ret.tolist(), "q": self._s_q.tolist(),
                              "len": self._s_len.tolist(), "epmean": self._s_epmean.tolist(),
                              "best": self._s_best.tolist()}
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` (also the curriculum's state); the next :meth:`begin` needs a reset."""
        if self._active:
            raise RuntimeError("load_state_dict() during a rollout; call it between rollouts")
        try:
            if state["version"] != _STATE_VERSION:
                raise ValueError(f"feedback state_dict version {state['version']}, this pathcl reads {_STATE_VERSION}")
            if state["switch"] != self.switch:
                raise ValueError(f"state_dict was saved with switch={state['switch']!r}, this feedback has "
                                 f"switch={self.switch!r}; build it with the same switch")
            fam = self.curriculum.family
            self.curriculum.load_state_dict(state["curriculum"])
            self._best = OrderedDict()
            for data, best in state["best"]:
                lv = fam.decode(data)
                self._best[level_key(fam, lv)] = (lv, float(best))
            self.dropped_episodes = int(state["dropped_episodes"])
            self._uses_values = state["uses_values"]
            self._batch = None
            self._clear_slots()
            if state["batch"] is not None:
                bt = state["batch"]
                self._batch = Batch([fam.decode(x) for x in bt["levels"]], np.asarray(bt["slots"], dtype=np.int64),
                                    train=bool(bt["train"]), kind=str(bt["kind"]), token=int(bt["token"]),
                                    parents=None if bt["parents"] is None else np.asarray(bt["parents"], np.int64))
                sl = state["slots"]
                self._s_eps = np.asarray(sl["eps"], dtype=np.int64)
                self._s_ret, self._s_q = np.asarray(sl["ret"], float), np.asarray(sl["q"], float)
                self._s_len, self._s_epmean = np.asarray(sl["len"], float), np.asarray(sl["epmean"], float)
                self._s_best = np.asarray(sl["best"], float)
        except (KeyError, TypeError) as err:
            raise ValueError(f"malformed RolloutFeedback state_dict: missing or bad field {err}") from None
        self.reset_required = True
        self.new_levels = None

    # --- helpers ---------------------------------------------------------------------------------------
    @staticmethod
    def _check(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape == (*shape, 1):
            arr = arr[..., 0]  # a trailing unit axis, e.g. SB3's (B, 1) values
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape} (steps x sub-environments), got {np.shape(value)}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
        return arr

    def _remember(self, key: Any, level: Any, best: float) -> None:
        if not math.isfinite(best) or self.max_history == 0:
            return
        _, old = self._best.pop(key, (level, -math.inf))
        self._best[key] = (level, max(old, float(best)))
        while len(self._best) > self.max_history:
            self._best.popitem(last=False)
