"""Prioritized Level Replay (Jiang et al., 2021), Robust PLR (Jiang et al., 2021b) and ACCEL
(Parker-Holder et al., 2022), following facebookresearch/dcd's level sampler.

One rule for every batch: with probability ``replay_rate`` (once the buffer holds at least
``min_fill * buffer_size`` levels) replay B buffer entries drawn from the PLR distribution
(:mod:`pathcl.curricula.priority`), otherwise generate B new levels.

- PLR trains on new levels (``train=True``) and scores them;
- Robust PLR only scores new levels (``train=False``): gradients come from replayed levels only;
- ACCEL is Robust PLR whose new levels are easy ones (``family.sample_easy`` if the family has it,
  else a DAG source: ACCEL starts from empty rooms), and which, after every replay batch, edits levels
  with ``num_edits`` calls of ``family.mutate`` and evaluates the children in the next batch
  (``train=False``, ``kind="edit"``). Which levels are edited (``edit_base``):

  - ``"batch"``: the B levels just replayed (dcd's argparse default ``--base_levels batch``; JaxUED);
  - ``"easy"``: dcd's rule for ``--base_levels easy`` (``envs/runners/adversarial_runner.py``): of the
    batch just replayed, the 4 levels with the smallest ``mean return - score`` (``np.argsort(...)[:4]``;
    dcd's comment says "take top 4", its code takes the 4 smallest, and we follow the code), each edited
    B / 4 times (for B < 4: the one level with the largest ``mean return - score``, B times). This is the
    setting of the ACCEL configurations dcd ships for the maze and the walker, so it is the paper's columns' value;
  - ``"lowest-score"``: the B lowest-score buffer entries.

Insertion (dcd's ``level_sampler.py``). A scored new level fills a free slot; once the buffer is full, the
candidate slot is chosen by ``eviction``:

- ``"replay_support"`` (default; dcd's ``--level_replay_seed_buffer_priority replay_support``): the entry
  with the smallest replay probability (the score transform mixed with staleness); the replay distribution
  is computed once per batch and a level inserted in this batch is not a candidate again within it (dcd
  re-evaluates the distribution before every insertion, so there a low-score newcomer, whose staleness is
  0, can be replaced by the next new level of the same batch; once per batch keeps ``update`` O(N));
- ``"score"``: the lowest-score entry (ties: the entry sampled longest ago).

The new level replaces the candidate only if its score is at least the candidate's. A level already in the
buffer is not duplicated: its score is updated instead.

Per-episode replay (dcd's runner, ``envs/runners/adversarial_runner.py``): in a replay rollout dcd resets a worker
whose episode ends onto a new draw from the replay distribution, and scores every episode on the level it played
(overwriting that level's score, ``level_replay_alpha = 1``; the rollout's unfinished last episode is scored on
its steps the same way). A trainer that keeps its rollouts on the device draws those levels ahead with
:meth:`PLR.draw_replays` and reports the ones played with :meth:`PLR.update_replays`; the batch's own B slots get
their worker's first episode through ``update`` as usual (so ACCEL's ``edit_base`` sees per-level results where dcd
uses the worker's mean over its whole rollout). pathcl's maze trainer does this with ``replay_mode="episode"``
(:mod:`pathcl.train.maze`); new and edited levels keep one level per worker for the whole rollout, as in dcd.

Partial updates (``update(..., mask=)``, :class:`~pathcl.curricula.base.Curriculum`): the same rules, per delivered
level and at once (the eviction candidates are computed once per update call). A late replay result (its entry
evicted since its draw) scores its level where the level is now, if it is back in the buffer, and is otherwise
offered to the buffer with that score, as a new level is (:class:`~pathcl.curricula.base.Curriculum`, late
results; it is stale only with ``late_results = "ignore"``). A batch's ``train`` stays its own (Robust PLR:
replay batches only), the stall check runs once per complete batch, and ACCEL chooses the levels to edit when a
replay batch's last result is in; when several replay batches complete before the next sample, their edits come
out B at a time.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from pathcl.curricula.base import (
    NOT_IN_BUFFER,
    Batch,
    Curriculum,
    CurriculumWarning,
    caller_stacklevel,
    check_choice,
    check_number,
    level_key,
    sample_sources,
    sample_uniforms,
)
from pathcl.curricula.priority import SCORE_TRANSFORMS, draw, replay_distribution
from pathcl.dag import LevelFamily

__all__ = ["PLR", "RobustPLR", "ACCEL", "EVICTIONS", "EDIT_BASES"]

EVICTIONS = ("replay_support", "score")
EDIT_BASES = ("batch", "easy", "lowest-score")


class _SupportQueue:
    """The eviction candidates of one batch under ``eviction="replay_support"``, in the order in which repeated
    ``np.argmin(support)`` calls would return them when each inserted slot's value is then set to +inf (dcd's
    rule as pathcl applies it: the distribution is computed once per batch, module docstring).

    That order is ascending (value, slot), so the first ``k`` candidates (``k``: the most insertions the batch
    can make) are found with one O(N) ``partition`` and a sort of ``k`` entries, instead of one O(N) ``argmin``
    per new level; past them it falls back to ``argmin`` on the array itself.

    ``compute()`` gives the distribution; it is called at the first ``peek``, i.e. only if some new level of the
    batch is not already in the buffer (ACCEL's easy levels and small families: often none is). The caller makes
    ``compute`` use the scores as they were when the queue was created (dup levels update scores before that
    first peek; nothing else in the distribution changes until an insertion, which needs the peek first).
    """

    def __init__(self, compute: Any, k: int):
        self._compute = compute
        self._k = int(k)
        self.support: np.ndarray | None = None
        self._order: list[int] = []
        self._next = 0

    def _ready(self) -> np.ndarray:
        if self.support is None:
            support = self.support = self._compute()
            k = min(max(self._k, 1), len(support))
            cut = np.partition(support, k - 1)[k - 1]
            below = (support < cut).nonzero()[0]
            below = below[support[below].argsort(kind="stable")]  # ascending value, ties by slot
            tied = (support == cut).nonzero()[0][: k - len(below)]  # lowest slots first, as argmin picks
            self._order = np.concatenate([below, tied]).tolist()
        return self.support

    def peek(self) -> int:
        """The slot ``np.argmin(support)`` returns now."""
        support = self._ready()
        if self._next < len(self._order):
            return self._order[self._next]
        return int(np.argmin(support))

    def take(self, slot: int) -> None:
        """``slot`` (the current candidate) got a new level: it is no candidate for the rest of the batch."""
        self._ready()[slot] = np.inf
        self._next += 1


class PLR(Curriculum):
    """Prioritized Level Replay.

    Args:
        family: level family; new levels are ``family.sample_uniform`` draws (DR).
        batch_size: B, levels per batch (one per worker).
        seed: seeds the curriculum's generator.
        buffer_size: K, levels kept (Table 7: 4000 MiniGrid, 1000 BipedalWalker).
        replay_rate: p, probability of a replay batch (Table 7, PLR: 0.5).
        temperature: beta of the score transform (dcd MiniGrid: 0.3; BipedalWalker: 0.1).
        staleness: rho, weight of the staleness distribution (dcd MiniGrid: 0.3; BipedalWalker: 0.5).
        score_transform: ``"rank"`` (default, dcd), ``"power"`` or ``"proportional"``.
        min_fill: fraction of the buffer that must be filled before replay starts (dcd's
            ``level_replay_rho`` in the shipped configs, JaxUED's default: 0.5).
        eviction: ``"replay_support"`` (dcd's default) or ``"score"`` (module docstring).

    Misuse warnings (:class:`~pathcl.curricula.CurriculumWarning`, at most one per curriculum). Replay needs
    ``max(min(B, N), ceil(min_fill * N))`` distinct levels in the buffer (:meth:`replay_threshold`); a buffer
    that never gets there never replays (PLR is then DR; Robust PLR and ACCEL never take a gradient step).

    - At construction, when the family says how many distinct new levels it has (optional ``num_levels``,
      :mod:`pathcl.dag`) and that is fewer than the threshold; the message gives the largest ``buffer_size``
      (and ``min_fill``) that would work. ACCEL's new levels are the family's easy levels or sources unless
      ``generator="uniform"``: its edits start only after the first replay, so they cannot fill the buffer.
    - Robust PLR and ACCEL, while running: when ``stall_batches`` consecutive batches had ``train=False``.
      ``stall_batches = max(100, 10 * (F + ceil(1 / replay_rate)))``, with F the expected number of batches
      to fill the buffer to the threshold (threshold / B, or the coupon-collector expectation when the family
      says how many distinct new levels it has): ten times the expected wait for a first replay, so a
      working run practically never warns (paper settings: 650 batches). Not saved in ``state_dict``: a
      resumed run counts from 0.
    """

    name = "plr"
    display_name = "PLR"
    train_on_new = True

    def __init__(self, family: LevelFamily, batch_size: int, seed: int, *, buffer_size: int = 4000,
                 replay_rate: float = 0.5, temperature: float = 0.3, staleness: float = 0.3,
                 score_transform: str = "rank", min_fill: float = 0.5, eviction: str = "replay_support"):
        super().__init__(family, batch_size, seed)
        self.buffer_size = check_number("buffer_size", buffer_size, low=1, integer=True)
        self.replay_rate = check_number("replay_rate", replay_rate, low=0.0, high=1.0)
        self.temperature = check_number("temperature", temperature, low=0.0, low_open=True)
        self.staleness = check_number("staleness", staleness, low=0.0, high=1.0)
        self.score_transform = check_choice("score_transform", score_transform, SCORE_TRANSFORMS)
        self.min_fill = check_number("min_fill", min_fill, low=0.0, high=1.0)
        self.eviction = check_choice("eviction", eviction, EVICTIONS)
        n = self.buffer_size
        self.levels: list[Any] = [None] * n
        self.scores = np.zeros(n, dtype=np.float64)
        self.last_sampled = np.zeros(n, dtype=np.int64)
        self.valid = np.zeros(n, dtype=bool)
        self._index: dict[Any, int] = {}
        self._n_valid = 0  # = valid.sum(), kept by _insert and _load_state (the per-insert "is it full?" test)
        self._rank_hint: dict = {}  # the last sort order of the scores: a speed hint, never changes a result
        self.clock = 0  # batches sampled so far: the staleness time unit
        self.replays = 0
        self.episode_replays = 0  # per-episode replays reported by update_replays (dcd's runner)
        self.evictions = 0
        self._warned = False
        self._untrained = 0  # consecutive batches with train=False (Robust PLR / ACCEL stall check)
        self.stall_batches = self._stall_batches()
        self._warn_if_unfillable()

    # --- misuse warnings (class docstring) --------------------------------------------------------
    def _new_level_kind(self) -> str:
        """Which ``num_levels`` kind this curriculum's new levels come from."""
        return "uniform"

    def _distinct_new_levels(self) -> int | None:
        """How many distinct new levels the family can give (its optional ``num_levels``), or None."""
        count = getattr(self.family, "num_levels", None)
        if count is None:
            return None
        try:
            c = count(self._new_level_kind())
        except (TypeError, ValueError):
            return None
        return None if c is None else int(c)

    def _largest_buffer(self, levels: int) -> int:
        """The largest ``buffer_size`` (<= the current one) whose replay threshold is at most ``levels``."""
        lo, hi = 1, self.buffer_size  # the threshold of a 1-level buffer is 1; thresholds grow with the size
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self.replay_threshold(mid) <= levels:
                lo = mid
            else:
                hi = mid - 1
        return lo

    def _fill_fix(self, levels: int) -> str:
        """What to set so that a buffer of ``levels`` distinct levels replays."""
        levels = max(int(levels), 1)
        n = self.buffer_size
        fixes = [f"buffer_size <= {self._largest_buffer(levels)}"]
        if min(self.batch_size, n) <= levels:
            mf = math.floor(levels / n * 1000) / 1000  # 3 decimals, rounded down until the threshold fits
            while mf > 0 and math.ceil(mf * n) > levels:
                mf = round(mf - 0.001, 3)
            fixes.append(f"min_fill <= {mf:g} (with buffer_size={n})")
        if getattr(self, "generator", None) == "easy":
            uniform = getattr(self.family, "num_levels", lambda kind: None)("uniform")
            also = "" if uniform is None or uniform >= self.replay_threshold() else \
                f" with buffer_size <= {self._largest_buffer(uniform)}"
            fixes.append(f"generator='uniform'{also} (edits start only after the first replay, so until then the "
                         "buffer gets only the easy levels)")
        return " or ".join(fixes)

    def _effect(self) -> str:
        if self.train_on_new:
            return "it never replays (every batch is new levels: PLR reduces to DR)"
        return "it never replays and never takes a gradient step (every batch has train=False)"

    def _warn(self, message: str) -> None:
        self._warned = True
        warnings.warn(message, CurriculumWarning, stacklevel=caller_stacklevel())

    def _warn_if_unfillable(self) -> None:
        """The construction-time check (class docstring)."""
        if not self.train_on_new and self.replay_rate == 0:
            self._warn(f"{self.name}: replay_rate=0, so it never replays and never takes a gradient step (it "
                       "trains only on replayed levels); set replay_rate > 0")
            return
        need, levels = self.replay_threshold(), self._distinct_new_levels()
        if levels is None or levels >= need:
            return
        source = {"uniform": "family.sample_uniform", "source": "the family's sources",
                  "easy": "family.sample_easy"}[self._new_level_kind()]
        self._warn(f"{self.name}: the buffer must hold {need} distinct levels before it replays (buffer_size="
                   f"{self.buffer_size}, min_fill={self.min_fill:g}, batch_size={self.batch_size}: max(min(batch_size, "
                   f"buffer_size), ceil(min_fill * buffer_size))), but its new levels ({source}) are only {levels} "
                   f"distinct level{'s' * (levels != 1)}, so {self._effect()}. Set {self._fill_fix(levels)}.")

    def _stall_batches(self) -> int | None:
        """Batches without training after which Robust PLR / ACCEL warn (class docstring); None for PLR."""
        if self.train_on_new or self.replay_rate == 0:
            return None
        need, levels = self.replay_threshold(), self._distinct_new_levels()
        draws = float(need)
        if levels is not None and levels >= need:  # coupon collector: draws to see `need` of `levels` distinct
            draws = levels * float(np.sum(1.0 / np.arange(levels - need + 1, levels + 1)))
        return max(100, 10 * (math.ceil(draws / self.batch_size) + math.ceil(1.0 / self.replay_rate)))

    def _check_stall(self, batch: Batch) -> None:
        """The running check (class docstring), once per update."""
        if self.stall_batches is None:
            return
        self._untrained = 0 if batch.train else self._untrained + 1
        if self._untrained != self.stall_batches or self._warned:
            return
        head = f"{self.name}: no batch has trained (train=True) in the last {self.stall_batches} batches"
        if self.can_replay():
            self._warn(f"{head}, although the buffer can replay: replay_rate={self.replay_rate:g} is too low; set "
                       "a larger replay_rate")
        else:
            self._warn(f"{head} (10x the expected wait for a first replay): the buffer holds {self.fill} distinct "
                       f"levels and replays from {self.replay_threshold()} (buffer_size={self.buffer_size}, "
                       f"min_fill={self.min_fill:g}), and the family's new levels keep repeating. Set "
                       f"{self._fill_fix(self.fill)}.")

    # --- buffer -----------------------------------------------------------------------------------
    @property
    def fill(self) -> int:
        """Levels in the buffer (0..buffer_size)."""
        return self._n_valid

    def replay_threshold(self, buffer_size: int | None = None) -> int:
        """Distinct levels the buffer must hold before replay: ``max(min(B, N), ceil(min_fill * N))``.

        ``buffer_size``: N (default: this curriculum's)."""
        n = self.buffer_size if buffer_size is None else int(buffer_size)
        # draws are with replacement, so a buffer smaller than the batch (the paper's Leaper: 30 levels for 32
        # workers) replays once it is full
        return max(min(self.batch_size, n), math.ceil(self.min_fill * n))

    def can_replay(self) -> bool:
        return self.fill >= self.replay_threshold()

    @property
    def phase(self) -> str:
        """``"active"`` once the buffer can replay, ``"random"`` before (``stats()["phase"]``)."""
        return "active" if self.can_replay() else "random"

    def replay_probabilities(self) -> np.ndarray:
        return self._support(self.scores)

    def _support(self, scores: np.ndarray) -> np.ndarray:
        """The replay distribution with these scores (and the buffer's current staleness)."""
        return replay_distribution(scores, self.last_sampled, self.clock, self.valid,
                                   self.score_transform, self.temperature, self.staleness, self._rank_hint)

    def _insert(self, level: Any, score: float, support: _SupportQueue | None = None) -> int:
        """dcd's insertion rule (module docstring); returns the slot or NOT_IN_BUFFER.

        ``support``: the replay distribution of this batch (``eviction="replay_support"``) as a
        :class:`_SupportQueue`; the inserted entry leaves it (its value becomes +inf)."""
        key = level_key(self.family, level)
        slot = self._index.get(key)
        if slot is not None:
            self.scores[slot] = score
            return slot
        if self._n_valid < self.buffer_size:
            slot = int(np.argmin(self.valid))  # the first free slot
            self._n_valid += 1
        else:
            if support is not None:
                slot = support.peek()
            else:
                low = self.scores.min()
                candidates = np.flatnonzero(self.scores == low)
                slot = int(candidates[np.argmin(self.last_sampled[candidates])])
            if score < self.scores[slot]:
                return NOT_IN_BUFFER
            del self._index[level_key(self.family, self.levels[slot])]
            self.evictions += 1
            if support is not None:
                support.take(slot)  # a level inserted in this batch is not evicted by the same batch
        self.levels[slot] = level
        self.scores[slot] = score
        self.last_sampled[slot] = self.clock
        self.valid[slot] = True
        self._index[key] = slot
        return slot

    # --- sampling ---------------------------------------------------------------------------------
    def _new_levels(self, k: int) -> list[Any]:
        """``k`` new levels: uniform draws (DR)."""
        return sample_uniforms(self.family, self.rng, k)

    def _sample(self) -> Batch:
        self.clock += 1
        if self.can_replay() and self.rng.random() < self.replay_rate:
            # = self.rng.choice(N, size=B, p=...), draw for draw
            slots = draw(self.rng, self.replay_probabilities(), self.batch_size)
            self.last_sampled[slots] = self.clock
            self.replays += 1
            return Batch([self.levels[s] for s in slots.tolist()], slots, train=True, kind="replay")
        levels = self._new_levels(self.batch_size)
        return Batch(levels, np.full(self.batch_size, NOT_IN_BUFFER), train=self.train_on_new, kind="new")

    # --- per-episode replay (dcd's runner) -----------------------------------------------------------
    def draw_replays(self, n: int) -> tuple[list[Any], np.ndarray]:
        """``n`` more draws from the replay distribution as it stands, for per-episode replay.

        dcd (``envs/runners/adversarial_runner.py``) resets a worker whose episode ends during a replay rollout
        onto a new draw from the replay distribution. A trainer that keeps its rollout on the device draws
        those levels ahead: after a ``sample()`` that returned a replay batch and before its ``update()``, it
        takes ``n`` draws (a queue per worker) and later reports the ones its workers reached with
        :meth:`update_replays`. Only the Generator moves here: a drawn entry counts as replayed (staleness)
        once it is played. The draws are independent draws from the distribution of this batch (dcd updates
        staleness after every single draw; with N in the thousands one draw moves the distribution by ~1/N).

        Returns:
            ``(levels, slots)``: ``n`` levels and their buffer slots (int64).

        Raises:
            RuntimeError: the buffer cannot replay yet (``can_replay()`` is False).
        """
        n = check_number("n", n, low=0, integer=True)
        if not self.can_replay():
            raise RuntimeError(f"{self.name}: draw_replays() needs a buffer that can replay (it holds {self.fill} "
                               f"of the {self.replay_threshold()} levels replay starts from)")
        slots = draw(self.rng, self.replay_probabilities(), n) if n else np.zeros(0, np.int64)
        return [self.levels[s] for s in slots.tolist()], np.asarray(slots, dtype=np.int64)

    def update_replays(self, levels: Sequence[Any], slots: Any, scores: Any) -> None:
        """The results of per-episode replays (:meth:`draw_replays`) that were played, in the order they are to be
        applied: each entry's score becomes the episode's (dcd overwrites a level's score with each episode's,
        ``level_replay_alpha = 1``; an entry given twice keeps the last) and it counts as replayed in this batch
        (staleness). A result for an entry that no longer holds its drawn level is stale and ignored
        (``stats()["stale_results"]``).

        Args:
            levels: the levels as drawn; slots: their buffer slots; scores: one finite score each.

        Raises:
            ValueError: arrays of different lengths, a slot outside the buffer, or a non-finite score.
        """
        slots = np.asarray(slots, dtype=np.int64).reshape(-1)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        if not (len(levels) == len(slots) == len(scores)):
            raise ValueError(f"update_replays needs one level, slot and score each, got {len(levels)}, "
                             f"{len(slots)} and {len(scores)}")
        if len(slots) and (slots.min() < 0 or slots.max() >= self.buffer_size):
            raise ValueError(f"slots must be buffer slots 0..{self.buffer_size - 1}")
        if not np.isfinite(scores).all():
            raise ValueError("scores must be finite")
        fam = self.family
        pairs = zip(slots.tolist(), levels, strict=True)
        held = np.fromiter((bool(self.valid[s]) and (self.levels[s] is lv or level_key(fam, self.levels[s])
                                                     == level_key(fam, lv)) for s, lv in pairs),
                           dtype=bool, count=len(slots))
        self.stale_results += int(len(slots) - held.sum())
        self.scores[slots[held]] = scores[held]  # numpy fancy assignment: the last of repeated slots wins
        self.last_sampled[slots[held]] = self.clock
        self.episode_replays += int(held.sum())

    def _update(self, batch, returns, scores, episodes) -> None:
        self._check_stall(batch)
        self._score(batch.kind, batch.levels, batch.slots, scores)

    def _score(self, kind: str, levels: list[Any], slots: np.ndarray, scores: np.ndarray) -> None:
        """The scores of one update's levels: replayed entries get theirs, new levels are offered to the buffer."""
        if kind == "replay":
            # a slot drawn twice keeps the score of its last rollout in the batch
            self.scores[slots] = scores
        else:
            replay_support = self.eviction == "replay_support"
            support = None
            for level, score in zip(levels, scores.tolist(), strict=True):
                if support is None and replay_support and self._n_valid == self.buffer_size:
                    # once per update (module docstring); also when the buffer filled up inside this update
                    support = _SupportQueue(functools.partial(self._support, self.scores.copy()), len(levels))
                self._insert(level, score, support)

    def _update_slots(self, batch, idx, returns, scores, episodes) -> None:
        """A partial update (:class:`~pathcl.curricula.base.Curriculum`): the same rules, per delivered level. A
        replayed entry evicted since it was drawn: its level's score goes to the slot that holds the level now, or
        the level is offered to the buffer as a new one (module docstring)."""
        slots = batch.slots[idx]
        if batch.kind == "replay":
            if self.late_results == "ignore":
                now = self._held(batch, idx, [self.levels[s] for s in slots.tolist()])
                self._score("replay", [], slots[now], scores[now])
                return
            now = self._holds(batch, idx, [self.levels[s] for s in slots.tolist()])
            self._score("replay", [], slots[now], scores[now])
            late = np.flatnonzero(~now)
            if not len(late):
                return
            self.late_results_used += len(late)
            offered: list[Any] = []
            offered_scores: list[float] = []
            for k in late.tolist():
                level = batch.levels[int(idx[k])]
                slot = self._index.get(level_key(self.family, level))
                if slot is None:
                    offered.append(level)
                    offered_scores.append(float(scores[k]))
                else:  # back in the buffer at another slot: scored and replayed there
                    self.scores[slot] = scores[k]
                    self.last_sampled[slot] = self.clock
            if offered:
                self._score("new", offered, np.full(len(offered), NOT_IN_BUFFER), np.asarray(offered_scores))
        else:
            self._score(batch.kind, [batch.levels[j] for j in idx.tolist()], slots, scores)

    def _complete(self, batch, returns, scores, episodes) -> None:
        self._check_stall(batch)  # once per batch, as in a full update

    # --- state ------------------------------------------------------------------------------------
    def _state(self) -> dict:
        valid = np.flatnonzero(self.valid)
        return {
            "slots": valid.tolist(),
            "levels": self._encode_levels([self.levels[i] for i in valid]),
            "scores": self.scores.tolist(),
            "last_sampled": self.last_sampled.tolist(),
            "clock": self.clock,
            "replays": self.replays,
            **({"episode_replays": self.episode_replays} if self.episode_replays else {}),  # per-episode replay only
            "evictions": self.evictions,
        }

    def _load_state(self, state: dict) -> None:
        n = self.buffer_size
        if len(state["scores"]) != n:
            raise ValueError(f"state_dict buffer has {len(state['scores'])} entries, this curriculum {n}; build the "
                             f"curriculum with buffer_size={len(state['scores'])} to load it")
        self.levels = [None] * n
        self.valid = np.zeros(n, dtype=bool)
        self._index = {}
        for slot, level in zip(state["slots"], self._decode_levels(state["levels"]), strict=True):
            self.levels[slot] = level
            self.valid[slot] = True
            self._index[level_key(self.family, level)] = slot
        self._n_valid = int(self.valid.sum())
        self.scores = np.asarray(state["scores"], dtype=np.float64)
        self.last_sampled = np.asarray(state["last_sampled"], dtype=np.int64)
        self.clock = int(state["clock"])
        self.replays = int(state["replays"])
        self.evictions = int(state.get("evictions", 0))
        self.episode_replays = int(state.get("episode_replays", 0))

    def stats(self) -> dict:
        """The base keys, ``phase`` (:attr:`phase`), ``buffer_fill`` (0..1), ``replay_batches``, ``evictions``,
        ``replays_per_slot``, ``score_mean`` / ``score_max`` over the buffer (and ``episode_replays`` with
        per-episode replay). No ``terminated_paths``: that is PATH's count of ended paths, and PLR has none."""
        s = self.scores[self.valid]
        return {
            **super().stats(),
            "phase": self.phase,
            "buffer_fill": self.fill / self.buffer_size,
            "replay_batches": self.replays,
            "evictions": self.evictions,
            "replays_per_slot": (self.replays * self.batch_size + self.episode_replays) / self.buffer_size,
            # per-episode replay only (dcd's runner): the levels reached after a worker's first in replay batches
            **({"episode_replays": self.episode_replays} if self.episode_replays else {}),
            "score_mean": float(s.mean()) if len(s) else 0.0,
            "score_max": float(s.max()) if len(s) else 0.0,
        }


class RobustPLR(PLR):
    """PLR that takes gradients only on replayed levels (Robust PLR, "PLR-perp")."""

    name = "robust-plr"
    display_name = "Robust PLR"
    train_on_new = False


class ACCEL(RobustPLR):
    """Robust PLR plus random edits of replayed levels (module docstring).

    Extra args:
        num_edits: ``family.mutate`` calls per child (Table 7: 5 MiniGrid, 3 BipedalWalker).
        edit_base: ``"batch"`` (edit the replayed levels: dcd's argparse default, JaxUED), ``"easy"`` (dcd's
            ``--base_levels easy``, the setting of dcd's shipped maze and walker ACCEL configurations and so
            of the paper's hyperparameter columns) or ``"lowest-score"`` (module docstring).
        generator: new levels are ``"easy"`` (default: ``family.sample_easy``, else a DAG source) or
            ``"uniform"`` (``family.sample_uniform``; for DAGs with few distinct sources, where easy
            levels would all be duplicates and the buffer would never fill).
        replay_rate: Table 7, ACCEL: 0.8 MiniGrid, 0.9 BipedalWalker (default 0.8).
    """

    name = "accel"
    display_name = "ACCEL"

    def __init__(self, family: LevelFamily, batch_size: int, seed: int, *, num_edits: int = 5,
                 edit_base: str = "batch", generator: str = "easy", replay_rate: float = 0.8, **kwargs: Any):
        # set before PLR.__init__, whose fill check (class docstring of PLR) depends on the generator
        self.num_edits = check_number("num_edits", num_edits, low=1, integer=True)
        self.edit_base = check_choice("edit_base", edit_base, EDIT_BASES)
        self.generator = check_choice("generator", generator, ("easy", "uniform"))
        self._to_edit: list[Any] = []
        super().__init__(family, batch_size, seed, replay_rate=replay_rate, **kwargs)

    def _new_level_kind(self) -> str:
        if self.generator == "uniform":
            return "uniform"
        return "easy" if getattr(self.family, "sample_easy", None) is not None else "source"

    def _new_levels(self, k: int) -> list[Any]:
        if self.generator == "uniform":
            return sample_uniforms(self.family, self.rng, k)
        easy = getattr(self.family, "sample_easy", None)
        return [easy(self.rng) for _ in range(k)] if easy is not None else sample_sources(self.family, self.rng, k)

    def _edit(self, level: Any) -> Any:
        mutate, rng = self.family.mutate, self.rng  # num_edits x B calls per edit batch: bind once
        for _ in range(self.num_edits):
            level = mutate(level, rng)
        return level

    def _sample(self) -> Batch:
        if self._to_edit:
            self.clock += 1
            # at most B levels wait here, except with partial updates, when several replay batches can complete
            # before the next sample: their edits then come out B at a time, in the order the batches completed
            children = [self._edit(level) for level in self._to_edit[:self.batch_size]]
            self._to_edit = self._to_edit[self.batch_size:]
            return Batch(children, np.full(len(children), NOT_IN_BUFFER), train=False, kind="edit")
        return super()._sample()

    def _update(self, batch, returns, scores, episodes) -> None:
        super()._update(batch, returns, scores, episodes)
        if batch.kind == "replay":
            self._to_edit = self._edit_bases(batch, np.asarray(returns, np.float64), np.asarray(scores, np.float64))

    def _complete(self, batch, returns, scores, episodes) -> None:
        """A replay batch delivered in pieces is edited once its last result is in (``edit_base`` needs all B)."""
        super()._complete(batch, returns, scores, episodes)
        if batch.kind == "replay":
            self._to_edit.extend(self._edit_bases(batch, returns, scores))

    def _edit_bases(self, batch: Batch, returns: np.ndarray, scores: np.ndarray) -> list[Any]:
        """The B levels to edit after replay batch ``batch`` (``edit_base``, module docstring)."""
        b = self.batch_size
        if self.edit_base == "batch":
            return list(batch.levels)
        if self.edit_base == "easy":  # dcd adversarial_runner.py, base_levels == 'easy'
            ease = returns - scores
            if b >= 4:
                chosen = np.argsort(ease, kind="stable")[:4]
                return [batch.levels[i] for i in chosen] * (b // 4) + [batch.levels[i] for i in chosen[: b % 4]]
            return [batch.levels[int(np.argmax(ease))]] * b
        valid = np.flatnonzero(self.valid)
        easiest = valid[np.argsort(self.scores[valid], kind="stable")[:b]]
        return [self.levels[i] for i in easiest]

    def _state(self) -> dict:
        return {**super()._state(), "to_edit": self._encode_levels(self._to_edit)}

    def _load_state(self, state: dict) -> None:
        super()._load_state(state)
        self._to_edit = self._decode_levels(state["to_edit"])
