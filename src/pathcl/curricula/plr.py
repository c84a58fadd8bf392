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
    setting of the ACCEL configurations dcd ships for the maze and the walker, so it is the preset;
  - ``"lowest-score"``: the B lowest-score buffer entries (pathcl's earlier ``"easy"``).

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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pathcl.curricula.base import NOT_IN_BUFFER, Batch, Curriculum, check_choice, check_number, level_key
from pathcl.curricula.priority import SCORE_TRANSFORMS, draw, replay_distribution
from pathcl.dag import LevelFamily

__all__ = ["PLR", "RobustPLR", "ACCEL", "EVICTIONS", "EDIT_BASES"]

EVICTIONS = ("replay_support", "score")
EDIT_BASES = ("batch", "easy", "lowest-score")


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
    """

    name = "plr"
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
        self.clock = 0  # batches sampled so far: the staleness time unit
        self.replays = 0
        self.evictions = 0

    # --- buffer -----------------------------------------------------------------------------------
    @property
    def fill(self) -> int:
        return int(self.valid.sum())

    def can_replay(self) -> bool:
        # draws are with replacement, so a buffer smaller than the batch (the paper's Leaper: 30 levels for 32
        # workers) replays once it is full
        return self.fill >= max(min(self.batch_size, self.buffer_size), int(np.ceil(self.min_fill * self.buffer_size)))

    def replay_probabilities(self) -> np.ndarray:
        return replay_distribution(self.scores, self.last_sampled, self.clock, self.valid,
                                   self.score_transform, self.temperature, self.staleness)

    def _insert(self, level: Any, score: float, support: np.ndarray | None = None) -> int:
        """dcd's insertion rule (module docstring); returns the slot or NOT_IN_BUFFER.

        ``support``: the replay distribution of this batch (``eviction="replay_support"``); the inserted
        entry's value is set to +inf in place."""
        key = level_key(self.family, level)
        slot = self._index.get(key)
        if slot is not None:
            self.scores[slot] = score
            return slot
        if not self.valid.all():
            slot = int(np.flatnonzero(~self.valid)[0])
        else:
            if support is not None:
                slot = int(np.argmin(support))
            else:
                low = self.scores.min()
                candidates = np.flatnonzero(self.scores == low)
                slot = int(candidates[np.argmin(self.last_sampled[candidates])])
            if score < self.scores[slot]:
                return NOT_IN_BUFFER
            del self._index[level_key(self.family, self.levels[slot])]
            self.evictions += 1
        self.levels[slot] = level
        self.scores[slot] = score
        self.last_sampled[slot] = self.clock
        self.valid[slot] = True
        self._index[key] = slot
        if support is not None:
            support[slot] = np.inf  # a level inserted in this batch is not evicted by the same batch
        return slot

    # --- sampling ---------------------------------------------------------------------------------
    def _new_level(self) -> Any:
        return self.family.sample_uniform(self.rng)

    def _sample(self) -> Batch:
        self.clock += 1
        if self.can_replay() and self.rng.random() < self.replay_rate:
            # = self.rng.choice(N, size=B, p=...), draw for draw
            slots = draw(self.rng, self.replay_probabilities(), self.batch_size)
            self.last_sampled[slots] = self.clock
            self.replays += 1
            return Batch([self.levels[s] for s in slots.tolist()], slots, train=True, kind="replay")
        levels = [self._new_level() for _ in range(self.batch_size)]
        return Batch(levels, np.full(self.batch_size, NOT_IN_BUFFER), train=self.train_on_new, kind="new")

    def _update(self, batch, returns, scores, episodes) -> None:
        if batch.kind == "replay":
            # a slot drawn twice keeps the score of its last rollout in the batch
            self.scores[batch.slots] = scores
        else:
            support = (self.replay_probabilities() if self.eviction == "replay_support" and self.valid.all()
                       else None)
            for level, score in zip(batch.levels, scores, strict=True):
                if support is None and self.eviction == "replay_support" and self.valid.all():
                    support = self.replay_probabilities()  # the buffer filled up inside this batch
                self._insert(level, float(score), support)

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
            "evictions": self.evictions,
        }

    def _load_state(self, state: dict) -> None:
        n = self.buffer_size
        if len(state["scores"]) != n:
            raise ValueError(f"state_dict buffer has {len(state['scores'])} entries, this curriculum {n}")
        self.levels = [None] * n
        self.valid = np.zeros(n, dtype=bool)
        self._index = {}
        for slot, level in zip(state["slots"], self._decode_levels(state["levels"]), strict=True):
            self.levels[slot] = level
            self.valid[slot] = True
            self._index[level_key(self.family, level)] = slot
        self.scores = np.asarray(state["scores"], dtype=np.float64)
        self.last_sampled = np.asarray(state["last_sampled"], dtype=np.int64)
        self.clock = int(state["clock"])
        self.replays = int(state["replays"])
        self.evictions = int(state.get("evictions", 0))

    def stats(self) -> dict:
        s = self.scores[self.valid]
        return {
            **super().stats(),
            "phase": "active" if self.can_replay() else "random",
            "terminated_paths": 0,
            "buffer_fill": self.fill / self.buffer_size,
            "replay_batches": self.replays,
            "evictions": self.evictions,
            "replays_per_slot": self.replays * self.batch_size / self.buffer_size,
            "score_mean": float(s.mean()) if len(s) else 0.0,
            "score_max": float(s.max()) if len(s) else 0.0,
        }


class RobustPLR(PLR):
    """PLR that takes gradients only on replayed levels (Robust PLR, "PLR-perp")."""

    name = "robust-plr"
    train_on_new = False


class ACCEL(RobustPLR):
    """Robust PLR plus random edits of replayed levels (module docstring).

    Extra args:
        num_edits: ``family.mutate`` calls per child (Table 7: 5 MiniGrid, 3 BipedalWalker).
        edit_base: ``"batch"`` (edit the replayed levels: dcd's argparse default, JaxUED), ``"easy"`` (dcd's
            ``--base_levels easy``, the setting of dcd's shipped maze and walker ACCEL configurations and so
            of the paper's presets) or ``"lowest-score"`` (module docstring).
        generator: new levels are ``"easy"`` (default: ``family.sample_easy``, else a DAG source) or
            ``"uniform"`` (``family.sample_uniform``; for DAGs with few distinct sources, where easy
            levels would all be duplicates and the buffer would never fill).
        replay_rate: Table 7, ACCEL: 0.8 MiniGrid, 0.9 BipedalWalker (default 0.8).
    """

    name = "accel"

    def __init__(self, family: LevelFamily, batch_size: int, seed: int, *, num_edits: int = 5,
                 edit_base: str = "batch", generator: str = "easy", replay_rate: float = 0.8, **kwargs: Any):
        super().__init__(family, batch_size, seed, replay_rate=replay_rate, **kwargs)
        self.num_edits = check_number("num_edits", num_edits, low=1, integer=True)
        self.edit_base = check_choice("edit_base", edit_base, EDIT_BASES)
        self.generator = check_choice("generator", generator, ("easy", "uniform"))
        self._to_edit: list[Any] = []

    def _new_level(self) -> Any:
        if self.generator == "uniform":
            return self.family.sample_uniform(self.rng)
        easy = getattr(self.family, "sample_easy", None)
        return easy(self.rng) if easy is not None else self.family.sample_source(self.rng)

    def _edit(self, level: Any) -> Any:
        for _ in range(self.num_edits):
            level = self.family.mutate(level, self.rng)
        return level

    def _sample(self) -> Batch:
        if self._to_edit:
            self.clock += 1
            children = [self._edit(level) for level in self._to_edit]
            self._to_edit = []
            return Batch(children, np.full(len(children), NOT_IN_BUFFER), train=False, kind="edit")
        return super()._sample()

    def _update(self, batch, returns, scores, episodes) -> None:
        super()._update(batch, returns, scores, episodes)
        if batch.kind == "replay":
            self._to_edit = self._edit_bases(batch, np.asarray(returns, np.float64), np.asarray(scores, np.float64))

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
