"""PATH, PATH:Random and PATH:Active: Algorithm 2 of the paper (Appendix A).

State: a buffer of N entries ``(b_i, w_i)`` (level, weight) with counters ``c_i`` (random phase), the
number ``n`` of terminated paths, the update counter ``s`` and the stage.

Random phase (PATH:Random, Section 3.1). ``I ~ Unif([N])^B``: B pointers drawn uniformly with
replacement; ``batch.slots = I``. For each drawn pointer, in batch order: ``c_i += 1``; if the slot's
mean return reaches ``eps_es`` the pointer advances to a successor (to a fresh source, if it was at a
sink); else if ``c_i >= eps_p`` the path is terminated and restarted from a fresh source. Every move
resets ``c_i <- 0, w_i <- 1``; ``n`` counts sink endings and patience restarts (as Algorithm 2 does).

Choices where Algorithm 2 is ambiguous (each is tested in ``tests/test_curricula_path.py``):

- *A pointer drawn twice in one batch* moves at most once: its occurrences are processed in batch order
  and, once it has moved, later occurrences (rollouts of the level it has left) are ignored.
- *A slot with 0 completed episodes* still counts as a sample (``c_i += 1``, so patience applies) but makes
  no early-stop decision.
- *Mastery at the patience limit*: Algorithm 2 restarts when ``c_i >= eps_p`` even if ``eps_es`` is met;
  Section 3.1 says the path restarts after ``eps_p`` samples "without meeting eps_es". We follow the text:
  a pointer that meets ``eps_es`` advances. Patience restarts happen exactly at the ``eps_p``-th
  unsuccessful sample.
- *No early stop* (``eps_es=None``, Appendix "Hyperparameter ablation"): each node is sampled exactly
  ``eps_p`` times and then the pointer *advances* (restarting from a source only at a sink); ``n`` then
  counts sink endings.
- *The switch* is checked after every ``switch_check_interval``-th update (paper: 1000) and happens at
  the first check with ``n >= switch_after`` (T_switch). It resets every weight to 1 and drops counters.

Active phase (PATH:Active, Section 3.2). Each batch is, with probability ``replay_rate`` (p):

- a *replay* batch: B entries drawn with replacement from the replay distribution over the weights
  (``batch.kind = "replay"``);
- otherwise a *fresh* batch: B new uniform sources (``batch.kind = "fresh"``). Algorithm 2 only appends
  them with weight 1 and trains on nothing; here the trainer trains on them, so every batch is a
  training batch and PPO-update counts stay comparable across phases. They are then handled exactly as
  if appended with weight 1 and replayed once in the same iteration (the paper: "if a node already
  meets eps_es, we advance immediately"): inserted with ``w <- S(theta)``, and mastered ones spawn
  successors.

On update every rolled-out entry gets ``w <- S(theta)`` (the score; a pointer drawn twice gets the mean
of its rollouts' scores and the episode-weighted mean return). E = entries whose mean return meets
``eps_es``; the ``m = min(|E|, top_k)`` entries of E with the largest weights are cycled to a list L of
length B (*padding*: each top entry dispatches about B/m new paths, "multiple random paths from that
node"; L is empty when E is), and each element of L appends one successor (a source if at a sink) with
weight 1. Then minimum-weight entries are evicted until N remain; *ties* are broken by evicting the
oldest entry first (weight-1 entries are unscored, so the newest survive). Evicted positions are reused
by the new entries, so ``batch.slots`` are stable positions.

*Weights to probabilities*: the hyperparameter table gives PATH a temperature and a staleness
coefficient, so by default the replay distribution is PLR's: rank transform with temperature
``temperature`` (beta) mixed with staleness ``staleness`` (rho). ``score_transform="proportional",
staleness=0`` gives Algorithm 2's literal ``p(i) = w_i / sum_j w_j``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pathcl.curricula.base import NOT_IN_BUFFER, Batch, Curriculum, check_choice, check_number
from pathcl.curricula.priority import SCORE_TRANSFORMS, replay_distribution
from pathcl.dag import LevelFamily

__all__ = ["PathCurriculum", "PathRandom", "PathActive"]

RANDOM, ACTIVE = "random", "active"


class PathCurriculum(Curriculum):
    """PATH: PATH:Random until ``n >= switch_after`` at a check, then PATH:Active on the same buffer.

    Args (defaults: Table "Hyperparameters", MiniGrid column):
        family: the curriculum DAG (level-family protocol).
        batch_size: B, levels per batch.
        seed: seeds the curriculum's generator.
        buffer_size: N pointers (4000; BipedalWalker 1000).
        eps_es: early-stop return (0.7; BipedalWalker 150), or None for no early stop.
        eps_p: sampling patience, samples per node (25; BipedalWalker 20).
        switch_after: T_switch, terminated paths before the switch (200).
        switch_check_interval: updates between switch checks (Algorithm 2: 1000).
        replay_rate: p, probability of a replay batch in the active phase (0.8; BipedalWalker 0.9).
        top_k: k, mastered entries that spawn successors per batch (the paper gives no value; 8).
        temperature: beta of the score transform (0.3; BipedalWalker 0.1).
        staleness: rho (0.3; BipedalWalker 0.5).
        score_transform: ``"rank"``, ``"power"`` or ``"proportional"``.
        new_weight: weight of a newly appended successor (Algorithm 2: 1). Its meaning depends on the
            score's scale: with the maze's positive value loss (well below 1) new entries outrank every
            scored one; with the walker's (returns in the hundreds) they rank low.
    """

    name = "path"
    start_phase = RANDOM
    can_switch = True

    def __init__(self, family: LevelFamily, batch_size: int, seed: int, *, buffer_size: int = 4000,
                 eps_es: float | None = 0.7, eps_p: int = 25, switch_after: int = 200,
                 switch_check_interval: int = 1000, replay_rate: float = 0.8, top_k: int = 8,
                 temperature: float = 0.3, staleness: float = 0.3, score_transform: str = "rank",
                 new_weight: float = 1.0):
        super().__init__(family, batch_size, seed)
        self.buffer_size = check_number("buffer_size", buffer_size, low=1, integer=True)
        if self.buffer_size < self.batch_size:
            raise ValueError(f"buffer_size must be >= batch_size ({self.batch_size}), got {self.buffer_size}")
        self.eps_es = check_number("eps_es", eps_es, allow_none=True)
        self.eps_p = check_number("eps_p", eps_p, low=1, integer=True)
        self.switch_after = check_number("switch_after", switch_after, low=0, integer=True)
        self.switch_check_interval = check_number("switch_check_interval", switch_check_interval, low=1,
                                                  integer=True)
        self.replay_rate = check_number("replay_rate", replay_rate, low=0.0, high=1.0)
        self.top_k = check_number("top_k", top_k, low=1, integer=True)
        self.temperature = check_number("temperature", temperature, low=0.0, low_open=True)
        self.staleness = check_number("staleness", staleness, low=0.0, high=1.0)
        self.score_transform = check_choice("score_transform", score_transform, SCORE_TRANSFORMS)
        self.new_weight = check_number("new_weight", new_weight, low=0.0)

        n = self.buffer_size
        self.levels: list[Any] = [self.family.sample_source(self.rng) for _ in range(n)]
        self.weights = np.ones(n, dtype=np.float64)
        self.counters = np.zeros(n, dtype=np.int64)
        self.last_sampled = np.zeros(n, dtype=np.int64)
        self.born = np.zeros(n, dtype=np.int64)  # insertion time: eviction tie-break, oldest first
        self.phase = self.start_phase
        self.terminated_paths = 0
        self.steps = 0  # s in Algorithm 2: updates so far
        self.clock = 0  # batches sampled so far: the staleness and insertion time unit
        self.switched_at: int | None = None
        self.advances = 0
        self.fresh_batches = 0
        self.replay_batches = 0

    # --- sampling ---------------------------------------------------------------------------------
    def _sample(self) -> Batch:
        self.clock += 1
        b = self.batch_size
        if self.phase == RANDOM:
            slots = self.rng.integers(self.buffer_size, size=b)
            return Batch([self.levels[i] for i in slots], slots, train=True, kind="random")
        if self.rng.random() < self.replay_rate:
            p = replay_distribution(self.weights, self.last_sampled, self.clock,
                                    np.ones(self.buffer_size, dtype=bool), self.score_transform,
                                    self.temperature, self.staleness)
            slots = self.rng.choice(self.buffer_size, size=b, p=p)
            self.last_sampled[slots] = self.clock
            self.replay_batches += 1
            return Batch([self.levels[i] for i in slots], slots, train=True, kind="replay")
        self.fresh_batches += 1
        levels = [self.family.sample_source(self.rng) for _ in range(b)]
        return Batch(levels, np.full(b, NOT_IN_BUFFER), train=True, kind="fresh")

    def _mastered(self, mean_return: float, episodes: int) -> bool:
        return self.eps_es is not None and episodes > 0 and mean_return >= self.eps_es

    # --- random phase -----------------------------------------------------------------------------
    def _restart(self, i: int, terminated: bool) -> None:
        self.levels[i] = self.family.sample_source(self.rng)
        self.terminated_paths += int(terminated)

    def _update_random(self, batch: Batch, returns, episodes) -> None:
        moved: set[int] = set()
        for i, ret, eps in zip(batch.slots.tolist(), returns.tolist(), episodes.tolist(), strict=True):
            if i in moved:
                continue
            self.counters[i] += 1
            mastered = self._mastered(ret, eps)
            out_of_patience = self.counters[i] >= self.eps_p
            if not (mastered or out_of_patience):
                continue
            level = self.levels[i]
            if self.family.is_sink(level):
                self._restart(i, terminated=True)
            elif mastered or self.eps_es is None:
                self.levels[i] = self.family.sample_successor(level, self.rng)
                self.advances += 1
            else:
                self._restart(i, terminated=True)
            self.counters[i] = 0
            self.weights[i] = 1.0
            moved.add(i)
        self.steps += 1
        if (self.can_switch and self.steps % self.switch_check_interval == 0
                and self.terminated_paths >= self.switch_after):
            self.switch_to_active()

    def switch_to_active(self) -> None:
        """Enter the active phase on the same buffer: every weight 1, counters discarded."""
        self.phase = ACTIVE
        self.switched_at = self.steps
        self.weights[:] = 1.0
        self.counters[:] = 0
        self.last_sampled[:] = self.clock

    # --- active phase -----------------------------------------------------------------------------
    def _update_active(self, batch: Batch, returns, scores, episodes) -> None:
        b = self.batch_size
        # entries rolled out in this batch: buffer slots (replay) or new sources (fresh)
        if batch.kind == "replay":
            keys = batch.slots
        else:
            keys = np.arange(b)  # position in the fresh batch
        uniq, inverse = np.unique(keys, return_inverse=True)
        score = np.bincount(inverse, weights=scores) / np.bincount(inverse)
        n_eps = np.bincount(inverse, weights=episodes)
        ret_sum = np.bincount(inverse, weights=returns * episodes)
        mean_ret = np.divide(ret_sum, n_eps, out=np.zeros_like(ret_sum), where=n_eps > 0)

        new_levels: list[Any] = []
        new_weights: list[float] = []
        if batch.kind == "replay":
            self.weights[uniq] = score
            entry_levels = [self.levels[i] for i in uniq]
        else:
            entry_levels = [batch.levels[i] for i in uniq]
            new_levels.extend(entry_levels)
            new_weights.extend(score.tolist())
        mastered = np.flatnonzero([self._mastered(r, e) for r, e in zip(mean_ret, n_eps, strict=True)])
        if len(mastered):
            m = min(len(mastered), self.top_k)
            top = mastered[np.argsort(-score[mastered], kind="stable")[:m]]
            for j in range(b):  # L: the top entries cycled to length B
                level = entry_levels[top[j % m]]
                if self.family.is_sink(level):
                    new_levels.append(self.family.sample_source(self.rng))
                else:
                    new_levels.append(self.family.sample_successor(level, self.rng))
                    self.advances += 1
                new_weights.append(self.new_weight)
        self._insert_and_evict(new_levels, np.asarray(new_weights, dtype=np.float64))
        self.steps += 1

    def _insert_and_evict(self, levels: list[Any], weights: np.ndarray) -> None:
        """Append the new entries, then delete minimum-weight entries (oldest first) down to N."""
        m = len(levels)
        if m == 0:
            return
        n = self.buffer_size
        all_w = np.concatenate([self.weights, weights])
        all_born = np.concatenate([self.born, np.full(m, self.clock, dtype=np.int64)])
        # new entries are younger than old ones, and later new entries younger than earlier ones
        all_order = np.concatenate([np.zeros(n, dtype=np.int64), np.arange(1, m + 1)])
        evict = np.lexsort((all_order, all_born, all_w))[:m]
        freed = np.sort(evict[evict < n])
        kept_new = np.setdiff1d(np.arange(m), evict[evict >= n] - n, assume_unique=True)
        for slot, j in zip(freed.tolist(), kept_new.tolist(), strict=True):
            self.levels[slot] = levels[j]
        self.weights[freed] = weights[kept_new]
        self.born[freed] = self.clock
        self.last_sampled[freed] = self.clock
        self.counters[freed] = 0

    def _update(self, batch, returns, scores, episodes) -> None:
        if batch.kind == "random":
            self._update_random(batch, returns, episodes)
        else:
            self._update_active(batch, returns, np.clip(scores, 0.0, None), episodes)

    # --- state ------------------------------------------------------------------------------------
    def _state(self) -> dict:
        return {
            "levels": self._encode_levels(self.levels),
            "weights": self.weights.tolist(),
            "counters": self.counters.tolist(),
            "last_sampled": self.last_sampled.tolist(),
            "born": self.born.tolist(),
            "phase": self.phase,
            "terminated_paths": self.terminated_paths,
            "steps": self.steps,
            "clock": self.clock,
            "switched_at": self.switched_at,
            "advances": self.advances,
            "fresh_batches": self.fresh_batches,
            "replay_batches": self.replay_batches,
        }

    def _load_state(self, state: dict) -> None:
        n = self.buffer_size
        if len(state["levels"]) != n:
            raise ValueError(f"state_dict buffer has {len(state['levels'])} entries, this curriculum {n}")
        if state["phase"] not in (RANDOM, ACTIVE):
            raise ValueError(f"state_dict phase must be 'random' or 'active', got {state['phase']!r}")
        self.levels = self._decode_levels(state["levels"])
        self.weights = np.asarray(state["weights"], dtype=np.float64)
        self.counters = np.asarray(state["counters"], dtype=np.int64)
        self.last_sampled = np.asarray(state["last_sampled"], dtype=np.int64)
        self.born = np.asarray(state["born"], dtype=np.int64)
        self.phase = state["phase"]
        self.terminated_paths = int(state["terminated_paths"])
        self.steps = int(state["steps"])
        self.clock = int(state["clock"])
        self.switched_at = state["switched_at"]
        self.advances = int(state["advances"])
        self.fresh_batches = int(state["fresh_batches"])
        self.replay_batches = int(state["replay_batches"])

    def stats(self) -> dict:
        w = self.weights
        return {
            **super().stats(),
            "phase": self.phase,
            "terminated_paths": self.terminated_paths,
            "switched_at": self.switched_at,
            "advances": self.advances,
            "buffer_fill": 1.0,
            "weight_mean": float(w.mean()),
            "weight_min": float(w.min()),
            "weight_max": float(w.max()),
            "replay_batches": self.replay_batches,
            "fresh_batches": self.fresh_batches,
        }


class PathRandom(PathCurriculum):
    """PATH:Random: the random phase forever (``switch_after`` etc. are accepted and unused)."""

    name = "path-random"
    can_switch = False


class PathActive(PathCurriculum):
    """PATH:Active: the active phase from the start, on a buffer of N sources with weight 1."""

    name = "path-active"
    start_phase = ACTIVE
