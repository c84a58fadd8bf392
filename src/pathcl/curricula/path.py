"""PATH, PATH:Random and PATH:Active: Algorithm 2 of the paper (Appendix A).

State: a buffer of N entries ``(b_i, w_i)`` (level, weight) with counters ``c_i`` (random phase), the
number ``n`` of terminated paths, the update counter ``s`` and the stage.

Random phase (PATH:Random, Section 3.1). ``I ~ Unif([N])^B``: B pointers drawn uniformly with
replacement; ``batch.slots = I``. For each drawn pointer, in batch order: ``c_i += 1``; if the slot's
mean return reaches ``eps_es`` the pointer advances to a successor (to a fresh source, if it was at a
sink); else if ``c_i >= eps_p`` the path is terminated and restarted from a fresh source. Every move
resets ``c_i <- 0, w_i <- 1``; ``n`` counts sink endings and patience restarts (as Algorithm 2 does).

Choices where Algorithm 2 is ambiguous (each is tested in ``tests/test_curricula.py``):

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

Active phase (PATH:Active, Section 3.2). Each iteration is, with probability ``replay_rate`` (p), a
*replay* batch: B entries drawn with replacement from the replay distribution over the weights
(``batch.kind = "replay"``); otherwise the *fresh branch*, set by ``fresh_branch``:

- ``"append"`` (Algorithm 2): B new uniform sources are appended to the buffer (weight: below) with no
  rollout and no training, and the iteration goes on to the next Bernoulli draw, so every batch the
  trainer sees is a replay batch and every PPO update is spent on replayed pointers;
- ``"rollout"``: the B sources are a training batch of their own
  (``batch.kind = "fresh"``), handled as if appended and replayed once in the same iteration (the paper:
  "if a node already meets eps_es, we advance immediately"): inserted with ``w <- S(theta)``, and mastered
  ones spawn successors.

On update every rolled-out entry gets ``w <- S(theta)`` (the score; a pointer drawn twice gets the mean
of its rollouts' scores and the episode-weighted mean return). E = entries whose mean return meets
``eps_es``; the ``m = min(|E|, top_k)`` entries of E with the largest weights are cycled to a list L of
length B (*padding*: each top entry dispatches about B/m new paths, "multiple random paths from that
node"; L is empty when E is), and each element of L appends one successor (a source if at a sink). Then
minimum-weight entries are evicted until N remain; *ties* are broken by evicting the oldest entry first.
Evicted positions are reused by the new entries, so ``batch.slots`` are stable positions.

*The weight of a new entry* (``new_weight_rule``). Algorithm 2 appends every new entry with weight 1
(``"constant"``: ``new_weight``, default 1). On the maze the positive value loss is far below 1 (0.005-0.08),
so weight-1 newcomers outrank every scored entry: each update appends up to B of them (L is padded to B
whenever one entry is mastered) and the minimum-weight eviction then removes the entries just scored. The
buffer rarely holds a scored entry, replay rarely returns to one (``replay_to_unscored`` ~ 1), and the active
phase is a frontier: the regret scores decide which mastered entries spawn successors (top-k), not which levels
are replayed. ``"parent"`` puts newcomers on the score's scale instead - a successor inherits its parent's
fresh score S(theta) (the paper's premise that "a high regret node implies that its successor region contains
further under-mastered nodes"), an appended source gets the buffer's median weight - so scored entries compete
with newcomers on one scale. It is *not* the default: the positive value loss is highest on shallow levels that
the student solves quickly, so on one scale the shallow lineages win every eviction and the frontier collapses to
the sources - PATH:Active's coverage and buffer depth fall, on the simulated student
(``benchmarks/budget_rule_sim.py``) and on the maze (``results/maze-cpu/budget/README.md``, section 2, has the
figures of both).

*A mastered pointer* (``mastered_pointer``). Section 3.2's text: "if the policy's recent reward on theta
reaches eps_es, we advance by sampling an outgoing edge from theta" - ``"advance"`` (default): the pointer
moves to a successor in place (a source at a sink), weighted as a new entry; Algorithm 2's pseudo-code leaves
it at theta with w = S(theta) (``"stay"``), so mastered levels keep being replayed. On the simulated student
``"advance"`` gives PATH:Active the higher coverage (``results/maze-cpu/budget/README.md``, section 2).

*Weights to probabilities*: the hyperparameter table gives PATH a temperature and a staleness
coefficient, so by default the replay distribution is PLR's: rank transform with temperature
``temperature`` (beta) mixed with staleness ``staleness`` (rho). ``score_transform="proportional",
staleness=0`` gives Algorithm 2's literal ``p(i) = w_i / sum_j w_j``.

*Partial updates* (``sample(overlap=True)``, ``update(..., mask=)``; :class:`~pathcl.curricula.base.Curriculum`,
for trainers whose workers finish their levels at different times). Random phase: each delivered result, in
order, follows the rule above. Active phase: the delivered entries are updated as a batch of their own (weights,
E, top-k, L cycled to the number of delivered entries, so a batch delivered in pieces spawns at most B successors
in all). ``s`` (and the switch check) counts complete batches.

*Late results* (:class:`~pathcl.curricula.base.Curriculum`): a result whose pointer has left the level ``theta`` it
was drawn at (moved by another result: early stop, patience, a mastered pointer's advance; or evicted) is evidence
about ``theta`` only. It counts for the pointer that sits on ``theta`` now - the drawn one if it is back there
(a restart onto the same source), else the lowest slot holding ``theta`` - and never for the drawn pointer's
successor, whose early stop is about another node. Random phase: that pointer takes the sample (``c += 1``, early
stop, patience); so do later results of a pointer delivered twice in one partial update, once the first has moved
it. Active phase: that entry is updated as a replayed one (``w <- S(theta)``, mastery, successors); so are
random-phase results that arrive after the switch (the switch keeps every level, so the drawn entry usually still
holds it). An active-phase entry *evicted* while its draw was in flight was evicted on the weight it had before
this result: its level is re-offered with the result, as a rolled-out new entry (the ``"rollout"`` fresh branch's
rule: inserted with ``w <- S(theta)`` at its old depth, successors if mastered, then the minimum-weight
evictions), which is the update it would have had had the result come before the eviction.

An active-phase level *mastered away* (a mastered pointer advanced off it and no entry holds it) while other draws
of it were in flight - the usual case with a sharp replay distribution, where the top entry takes most of a
batch's draws and its first mastered episode moves it - is kept with its depth until no open batch sampled before
the mastery drew it (``state_dict``: ``mastered_in_flight``). Algorithm 2's batch form would have decided mastery
once, on the mean of those draws; per episode the first mastered one decided, and the others are read against that
decision. A late *mastery* (``eps_es`` met, as ``_mastered`` reads it) confirms it: counted used and
``stats()["late_results_confirming"]``, and nothing changes (its successors were spawned; a second set would
dispatch the level's paths twice). A late *non-mastery* says the batch form's mean would have been lower: the
level is re-offered once per in-flight group, as a rolled-out new entry by the evicted level's rule (``w <-
S(theta)``, its old depth, no successors since it is not mastered, then the minimum-weight evictions; the
non-mastery results of one delivery are one entry, with their mean score). Later non-mastery results of the group
update the entry that then holds the level (``w <- S(theta)``), or, if the re-offered entry was evicted again,
re-offer it by the evicted rule; later masteries of the group stay confirmations, wherever the level is. A
``mastered_pointer="stay"`` entry keeps its level, so its results are never late.

A random-phase level *left* (its pointer moved on - early stop, patience, a sink - and no pointer is on it now)
while other draws of it were in flight is read the same way: per episode the first decisive result moved the
pointer, where the batch form would have decided once on the draws of one batch. A late result that agrees with
that move (a mastery after a mastered move, a non-mastery after a patience restart) confirms it: counted used and
``stats()["late_results_confirming"]``, and nothing changes. The level is kept with the move's reason until no
open batch sampled before the move drew it (``state_dict``: ``left_in_flight``); so are a moved pointer's later
results in the same delivery (Algorithm 2's batch rule moves a pointer at most once per batch).

What stays stale and ignored (``stats()["stale_results"]``) is what Algorithm 2 keeps no state about: a
random-phase result whose level no pointer is on any more and that contradicts the move that left it (a mastery
after a patience restart, a non-mastery after a mastered move: the pointer is on another node, whose early stop it
does not inform, and Algorithm 2 keeps nothing of the node it left). Every active-phase departure of a level
(eviction, mastery) is kept while draws of it are in flight, so no result of an active-phase draw is stale.
``stats()["late_results_used"]`` counts the others, confirmations included. The level -> slots index this needs is
built at the first late result or mastery under overlap (O(N)) and kept on every pointer move after that; the
evicted, mastered-away and left in-flight levels (``state_dict``: ``evicted_in_flight``, ``mastered_in_flight``,
``left_in_flight``) are cut to the levels of open batches at every completed batch. A full update never builds
any of them. ``late_results = "ignore"`` ignores every late result, ``mastered_in_flight = False`` and
``left_in_flight = False`` (class attributes, set on the instance) count those of levels mastered away (active
phase) or left (random phase) as stale (``benchmarks/episode_feedback.py`` compares the rules).

*Instruments* (``stats()``, so the trainers log them): ``depth_*`` - DAG steps from the entry's source over
the buffer (mean, median, max); ``scored_share`` - fraction of entries whose weight is a measured score
(replayed since insertion); ``replay_to_unscored`` - share of the active phase's replay draws that went to
unscored entries; ``anchors_per_batch`` - mastered entries that spawned successors, per active update;
``evicted_scored_share`` - share of evictions that removed a scored entry; ``evicted_depth_mean``;
``sink_endings`` and ``patience_restarts`` - the two causes that Algorithm 2 counts in ``n`` (T_switch).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pathcl.curricula.base import (
    NOT_IN_BUFFER,
    Batch,
    Curriculum,
    advance_levels,
    check_choice,
    check_number,
    level_key,
    sample_sources,
)
from pathcl.curricula.budget import SWITCH_RULES
from pathcl.curricula.priority import SCORE_TRANSFORMS, draw, replay_distribution
from pathcl.dag import LevelFamily

__all__ = ["PathCurriculum", "PathRandom", "PathActive", "NEW_WEIGHT_RULES", "FRESH_BRANCHES"]

RANDOM, ACTIVE = "random", "active"
CONFIRMS = -2  # _late_target: a late result that confirms a move made while it was in flight (used, changes nothing)
_NEVER = np.iinfo(np.int64).max  # an insertion time later than any
NEW_WEIGHT_RULES = ("parent", "constant")
FRESH_BRANCHES = ("append", "rollout")
MASTERED_POINTER = ("advance", "stay")


def _unique_inverse(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, return_inverse=True)`` for a short int array, without its Python overhead (~10 us)."""
    order = keys.argsort(kind="stable")
    ordered = keys[order]
    first = np.empty(len(keys), dtype=bool)
    first[:1] = True
    np.not_equal(ordered[1:], ordered[:-1], out=first[1:])
    inverse = np.empty(len(keys), dtype=np.int64)
    inverse[order] = np.cumsum(first) - 1
    return ordered[first], inverse


class PathCurriculum(Curriculum):
    """PATH: PATH:Random until ``n >= switch_after`` at a check, then PATH:Active on the same buffer.

    Args (defaults: Table "Hyperparameters", MiniGrid column):
        family: the curriculum DAG (level-family protocol).
        batch_size: B, levels per batch.
        seed: seeds the curriculum's generator.
        buffer_size: N pointers (4000; BipedalWalker 1000).
        eps_es: early-stop return (0.7; BipedalWalker 150), or None for no early stop.
        eps_p: sampling patience, samples per node (25; BipedalWalker 20).
        switch_after: T_switch, terminated paths before the switch (200); None: never switch.
        switch_check_interval: updates between switch checks (Algorithm 2: 1000).
        switch_rule: how :func:`pathcl.curricula.paper_hparams` derived the two values above from a smaller budget,
            ``"count"`` (Algorithm 2's T_switch, scaled with the buffer) or ``"fraction"`` (the paper's reported
            switch point as a fraction of the run; :data:`pathcl.curricula.budget.PAPER_SWITCH_POINTS`). Recorded,
            not read: the curriculum acts on ``switch_after`` and ``switch_check_interval`` alone. Default
            ``"count"`` (Algorithm 2, the paper's values as given).
        replay_rate: p, probability of a replay batch in the active phase (0.8; BipedalWalker 0.9).
        top_k: k, mastered entries that spawn successors per batch (the paper gives no value; 8).
        temperature: beta of the score transform (0.3; BipedalWalker 0.1).
        staleness: rho (0.3; BipedalWalker 0.5).
        score_transform: ``"rank"``, ``"power"`` or ``"proportional"``.
        new_weight: weight of a new entry under ``new_weight_rule="constant"`` (Algorithm 2: 1).
        new_weight_rule: ``"constant"`` (Algorithm 2, ``new_weight``; default) or ``"parent"`` (successors
            inherit the parent's score, fresh sources the buffer's median weight); module docstring.
        fresh_branch: ``"append"`` (Algorithm 2, default) or ``"rollout"`` (module docstring).
        mastered_pointer: ``"advance"`` (Section 3.2's text, default) or ``"stay"`` (Algorithm 2's
            pseudo-code); module docstring.
    """

    name = "path"
    display_name = "PATH"
    start_phase = RANDOM
    can_switch = True
    #: True (default): a late result for a level mastered away while its draws were in flight confirms the mastery or
    #: re-offers the level (module docstring, late results); False: it is stale, the rule before
    #: (``benchmarks/episode_feedback.py`` compares them). Read only with ``late_results = "use"``; not part of
    #: ``state_dict``.
    mastered_in_flight = True
    #: True (default): a late random-phase result for a level a pointer left while its draws were in flight (no
    #: pointer on it now) confirms the move when it agrees with it (a mastery after a mastered move, a non-mastery
    #: after a patience restart) and is stale otherwise (module docstring, late results); False: every such result is
    #: stale, the rule before (``benchmarks/episode_feedback.py`` compares them). Read only with ``late_results =
    #: "use"``; not part of ``state_dict``.
    left_in_flight = True

    def __init__(self, family: LevelFamily, batch_size: int, seed: int, *, buffer_size: int = 4000,
                 eps_es: float | None = 0.7, eps_p: int = 25, switch_after: int | None = 200,
                 switch_check_interval: int = 1000, switch_rule: str = "count", replay_rate: float = 0.8,
                 top_k: int = 8,
                 temperature: float = 0.3, staleness: float = 0.3, score_transform: str = "rank",
                 new_weight: float = 1.0, new_weight_rule: str = "constant", fresh_branch: str = "append",
                 mastered_pointer: str = "advance"):
        super().__init__(family, batch_size, seed)
        self.buffer_size = check_number("buffer_size", buffer_size, low=1, integer=True)
        self.eps_es = check_number("eps_es", eps_es, allow_none=True)
        self.eps_p = check_number("eps_p", eps_p, low=1, integer=True)
        # None: never switch (the budget rule's "fraction" where the paper's runs never switched: the maze)
        self.switch_after = check_number("switch_after", switch_after, low=0, integer=True, allow_none=True)
        # how the budget rule derived switch_after / switch_check_interval (pathcl.curricula.budget); recorded only
        self.switch_rule = check_choice("switch_rule", switch_rule, SWITCH_RULES)
        self.switch_check_interval = check_number("switch_check_interval", switch_check_interval, low=1,
                                                  integer=True)
        self.replay_rate = check_number("replay_rate", replay_rate, low=0.0, high=1.0)
        self.top_k = check_number("top_k", top_k, low=1, integer=True)
        self.temperature = check_number("temperature", temperature, low=0.0, low_open=True)
        self.staleness = check_number("staleness", staleness, low=0.0, high=1.0)
        self.score_transform = check_choice("score_transform", score_transform, SCORE_TRANSFORMS)
        self.new_weight = check_number("new_weight", new_weight, low=0.0)
        self.new_weight_rule = check_choice("new_weight_rule", new_weight_rule, NEW_WEIGHT_RULES)
        self.fresh_branch = check_choice("fresh_branch", fresh_branch, FRESH_BRANCHES)
        self.mastered_pointer = check_choice("mastered_pointer", mastered_pointer, MASTERED_POINTER)

        n = self.buffer_size
        self.levels: list[Any] = sample_sources(self.family, self.rng, n)
        self.weights = np.ones(n, dtype=np.float64)
        self.counters = np.zeros(n, dtype=np.int64)
        self.last_sampled = np.zeros(n, dtype=np.int64)
        self.born = np.zeros(n, dtype=np.int64)  # insertion time: eviction tie-break, oldest first
        self.depth = np.zeros(n, dtype=np.int64)  # DAG steps from the entry's source (instrument)
        self.scored = np.zeros(n, dtype=bool)  # weight is a measured score, not a newcomer's (instrument)
        self._rank_hint: dict = {}  # the last sort order of the weights: a speed hint, never changes a result
        # level key -> the slots holding it, for late results (built at the first one: full updates never need it)
        self._where: dict[Any, set[int]] | None = None
        # level key -> (level, depth) of entries evicted while batches overlap, whose draws may still be in flight
        # (late results: module docstring); cut to the levels of open batches at each completed batch
        self._evicted: dict[Any, tuple[Any, int]] = {}
        # level key -> (level, depth, token, re-offered) of levels that a mastery moved out of the buffer while
        # batches overlap: ``token`` is the latest batch sampled then (its draws and earlier ones are the in-flight
        # group), ``re-offered`` whether a late non-mastery result of that group brought it back (late results)
        self._mastered_away: dict[Any, tuple[Any, int, int, bool]] = {}
        # level key -> (level, token, mastered) of levels a random-phase pointer moved off while batches overlap:
        # ``token`` the latest batch sampled then (its draws and earlier ones are the in-flight group), ``mastered``
        # whether a mastery moved it (else patience); cut to the levels of open batches at each completed batch
        self._left: dict[Any, tuple[Any, int, bool]] = {}
        self.instruments = {"replay_draws": 0, "replay_to_unscored": 0, "anchors": 0, "active_updates": 0,
                            "evicted": 0, "evicted_scored": 0, "evicted_depth_sum": 0, "appended_sources": 0,
                            "sink_endings": 0, "patience_restarts": 0}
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
        while self.fresh_branch == "append" and self.rng.random() >= self.replay_rate:
            self._append_sources()  # Algorithm 2's fresh branch: no rollout, on to the next draw
        if self.fresh_branch == "append" or self.rng.random() < self.replay_rate:
            p = replay_distribution(self.weights, self.last_sampled, self.clock,
                                    np.ones(self.buffer_size, dtype=bool), self.score_transform,
                                    self.temperature, self.staleness, self._rank_hint)
            slots = draw(self.rng, p, b)  # = self.rng.choice(N, size=b, p=p), draw for draw
            self.last_sampled[slots] = self.clock
            self.replay_batches += 1
            self.instruments["replay_draws"] += b
            self.instruments["replay_to_unscored"] += int((~self.scored[slots]).sum())
            return Batch([self.levels[i] for i in slots.tolist()], slots, train=True, kind="replay")
        self.fresh_batches += 1
        levels = sample_sources(self.family, self.rng, b)
        return Batch(levels, np.full(b, NOT_IN_BUFFER), train=True, kind="fresh")

    def _append_sources(self) -> None:
        b = self.batch_size
        self.fresh_batches += 1
        self.instruments["appended_sources"] += b
        levels = sample_sources(self.family, self.rng, b)
        w = self.new_weight if self.new_weight_rule == "constant" else float(np.median(self.weights))
        self._insert_and_evict(levels, np.full(b, w), np.zeros(b, dtype=np.int64))

    def _set_level(self, i: int, level: Any) -> None:
        """Point entry ``i`` at ``level`` (every write of ``self.levels[i]`` goes here, to keep ``_where``)."""
        where = self._where
        if where is not None:
            fam = self.family
            old_key = level_key(fam, self.levels[i])
            held = where.get(old_key)
            if held is not None:
                held.discard(i)
                if not held:
                    del where[old_key]
            where.setdefault(level_key(fam, level), set()).add(i)
        self.levels[i] = level

    def _holder(self, level: Any) -> int | None:
        """The lowest buffer slot that holds ``level`` now, or None (late results: module docstring)."""
        fam = self.family
        if self._where is None:
            self._where = {}
            for i, lv in enumerate(self.levels):
                self._where.setdefault(level_key(fam, lv), set()).add(i)
        key = level_key(fam, level)
        held = self._where.get(key)
        if not held:
            return None
        # checked against the buffer, so that a write of self.levels from outside cannot route a result wrongly
        for i in sorted(held):
            if level_key(fam, self.levels[i]) == key:
                return i
        return None

    def _mastered(self, mean_return: float, episodes: int) -> bool:
        return self.eps_es is not None and episodes > 0 and mean_return >= self.eps_es

    # --- random phase -----------------------------------------------------------------------------
    def _restart(self, i: int, terminated: bool) -> None:
        self._set_level(i, self.family.sample_source(self.rng))
        self.depth[i] = 0
        self.terminated_paths += int(terminated)

    def _update_random(self, batch: Batch, returns, episodes) -> None:
        self._random_moves(batch.slots, returns, episodes)
        self._end_random()

    def _random_moves(self, slots: np.ndarray, returns: np.ndarray, episodes: np.ndarray) -> None:
        """Algorithm 2's random-phase rule for each drawn pointer, in order (module docstring)."""
        moved: set[int] = set()
        for i, ret, eps in zip(slots.tolist(), returns.tolist(), episodes.tolist(), strict=True):
            if i in moved:
                continue
            self.counters[i] += 1
            mastered = self._mastered(ret, eps)
            out_of_patience = self.counters[i] >= self.eps_p
            if not (mastered or out_of_patience):
                continue
            level = self.levels[i]
            if self._overlap and self.late_results == "use" and self.left_in_flight:
                self._left[level_key(self.family, level)] = (level, self._token, mastered)
            if self.family.is_sink(level):
                self.instruments["sink_endings"] += 1
                self._restart(i, terminated=True)
            elif mastered or self.eps_es is None:
                self._set_level(i, self.family.sample_successor(level, self.rng))
                self.depth[i] += 1
                self.advances += 1
            else:
                self.instruments["patience_restarts"] += 1
                self._restart(i, terminated=True)
            self.counters[i] = 0
            self.weights[i] = 1.0
            moved.add(i)

    def _end_random(self) -> None:
        """One random-phase update done: ``s += 1`` and, at a check, the switch."""
        self.steps += 1
        self.switch_check()

    def switch_check(self) -> bool:
        """Algorithm 2's switch check of the update just done (a check update: ``s`` a multiple of
        ``switch_check_interval``): switch when ``n >= switch_after``. Returns whether it switched.

        Every random-phase update runs it. Call it also after loading a state that PATH:Random wrote (which never
        checks): a run branched from PATH:Random at update ``s`` then makes the check that PATH, trained from
        scratch, made at ``s`` (:func:`pathcl.train.loop.adopt_curriculum`). A second call at the same ``s``
        changes nothing."""
        if (self.can_switch and self.switch_after is not None and self.steps > 0
                and self.steps % self.switch_check_interval == 0 and self.terminated_paths >= self.switch_after
                and self.phase == RANDOM):
            self.switch_to_active()
            return True
        return False

    def switch_to_active(self) -> None:
        """Enter the active phase on the same buffer: every weight 1, counters discarded."""
        self.phase = ACTIVE
        self.switched_at = self.steps
        self.weights[:] = 1.0
        self.counters[:] = 0
        self.last_sampled[:] = self.clock
        self.scored[:] = False

    # --- active phase -----------------------------------------------------------------------------
    def _update_active(self, batch: Batch, returns, scores, episodes) -> None:
        self._active_entries(batch.kind, batch.slots, batch.levels, returns, scores, episodes)
        self._end_active()

    def _active_entries(self, kind: str, slots: np.ndarray, levels: list[Any], returns: np.ndarray,
                        scores: np.ndarray, episodes: np.ndarray, depths: np.ndarray | None = None) -> None:
        """Algorithm 2's active-phase update of the rolled-out entries ``slots`` / ``levels`` (a whole batch, or the
        entries of a partial update): weights, mastered entries, successors (L has one entry per rolled-out
        entry: B for a whole batch), evictions."""
        b = len(slots)
        # entries rolled out in this batch: buffer slots (replay) or new sources (fresh)
        if kind == "replay":
            uniq, inverse = _unique_inverse(slots)
        else:  # position in the fresh batch
            uniq = inverse = np.arange(b)
        score = np.bincount(inverse, weights=scores) / np.bincount(inverse)
        n_eps = np.bincount(inverse, weights=episodes)
        ret_sum = np.bincount(inverse, weights=returns * episodes)
        mean_ret = np.divide(ret_sum, n_eps, out=np.zeros(len(ret_sum)), where=n_eps > 0)

        new_levels: list[Any] = []
        new_weights: list[float] = []
        new_depths: list[int] = []
        if kind == "replay":
            self.weights[uniq] = score
            self.scored[uniq] = True
            entry_levels = [self.levels[i] for i in uniq.tolist()]
            entry_depths = self.depth[uniq]
        else:
            entry_levels = list(levels)  # uniq is 0..B-1
            entry_depths = np.zeros(len(uniq), dtype=np.int64) if depths is None else depths
            new_levels.extend(entry_levels)
            new_weights.extend(score.tolist())
            new_depths.extend(entry_depths.tolist())
        mastered = self._mastered_mask(mean_ret, n_eps).nonzero()[0]
        if len(mastered):
            m = min(len(mastered), self.top_k)
            top = mastered[(-score[mastered]).argsort(kind="stable")[:m]]
            self.instruments["anchors"] += m
            parents = top[np.arange(b) % m]  # L: the top entries cycled to length B
            movers = mastered if self.mastered_pointer == "advance" else mastered[:0]
            # one pass over the family for L's children, then the advancing pointers: the order of the old loops
            walkers = np.concatenate([parents, movers]).tolist()
            nxt, at_sink = advance_levels(self.family, [entry_levels[j] for j in walkers], self.rng)
            child_sink, mover_sink = at_sink[:b], at_sink[b:]
            new_levels.extend(nxt[:b])
            new_depths.extend(np.where(child_sink, 0, entry_depths[parents] + 1).tolist())
            new_weights.extend(self._child_weights(score[parents]).tolist())
            self.advances += int(b - child_sink.sum())
            if len(movers):
                self._advance_mastered(kind, uniq, movers, nxt[b:], mover_sink, entry_depths, score,
                                       new_levels, new_weights, new_depths)
        self._insert_and_evict(new_levels, np.asarray(new_weights, dtype=np.float64),
                               np.asarray(new_depths, dtype=np.int64),
                               n_scored=len(uniq) if kind == "fresh" else 0)
        if len(mastered) and self.mastered_pointer == "advance" and self._overlap and self.late_results == "use" \
                and self.mastered_in_flight:
            self._note_mastered_away([entry_levels[j] for j in mastered.tolist()], entry_depths[mastered])

    def _note_mastered_away(self, levels: list[Any], depths: np.ndarray) -> None:
        """Keep the levels that a mastery just moved out of the buffer (no entry holds them now), for the late results
        of their in-flight draws (module docstring, late results)."""
        fam = self.family
        for level, depth in zip(levels, depths.tolist(), strict=True):
            if self._holder(level) is None:
                self._mastered_away[level_key(fam, level)] = (level, int(depth), self._token, False)

    def _departed(self, batch: Batch, key: Any) -> tuple[Any, int, int, bool] | None:
        """The mastered-away record of level ``key`` that ``batch``'s draw of it belongs to (``batch`` was sampled
        before the mastery moved the level out), or None."""
        rec = self._mastered_away.get(key)
        return rec if rec is not None and batch.token <= rec[2] else None

    def _end_active(self) -> None:
        """One active-phase update done."""
        self.instruments["active_updates"] += 1
        self.steps += 1

    def _mastered_mask(self, mean_return: np.ndarray, episodes: np.ndarray) -> np.ndarray:
        """``_mastered`` over arrays."""
        if self.eps_es is None:
            return np.zeros(len(mean_return), dtype=bool)
        return (episodes > 0) & (mean_return >= self.eps_es)

    def _child_weight(self, parent_score: float) -> float:
        return self.new_weight if self.new_weight_rule == "constant" else float(parent_score)

    def _child_weights(self, parent_scores: np.ndarray) -> np.ndarray:
        """``_child_weight`` over an array."""
        if self.new_weight_rule == "constant":
            return np.full(len(parent_scores), self.new_weight)
        return np.asarray(parent_scores, dtype=np.float64)

    def _advance_mastered(self, kind, uniq, mastered, nxt, at_sink, entry_depths, score,
                          new_levels, new_weights, new_depths) -> None:
        """Section 3.2's "we advance by sampling an outgoing edge": every mastered pointer of the batch moves
        to a successor (a source at a sink), in place, weighted as a child of the node it leaves.

        ``nxt`` / ``at_sink``: the level each mastered pointer moves to and whether it left a sink (drawn by
        :func:`~pathcl.curricula.base.advance_levels`)."""
        depths = np.where(at_sink, 0, entry_depths[mastered] + 1)
        weights = self._child_weights(score[mastered])
        self.advances += int(len(mastered) - at_sink.sum())
        if kind == "replay":
            slots = uniq[mastered]
            for slot, level in zip(slots.tolist(), nxt, strict=True):
                self._set_level(slot, level)
            self.depth[slots] = depths
            self.weights[slots] = weights
            self.scored[slots] = False
        else:  # the fresh batch's entries are the first new entries
            for j, level, depth, weight in zip(mastered.tolist(), nxt, depths.tolist(), weights.tolist(), strict=True):
                new_levels[j], new_depths[j], new_weights[j] = level, depth, weight

    def _insert_and_evict(self, levels: list[Any], weights: np.ndarray, depths: np.ndarray | None = None,
                          n_scored: int = 0) -> None:
        """Append the new entries, then delete minimum-weight entries (oldest first) down to N.

        ``n_scored``: the first ``n_scored`` new weights are measured scores (the ``"rollout"`` fresh branch)."""
        m = len(levels)
        if m == 0:
            return
        depths = np.zeros(m, dtype=np.int64) if depths is None else depths
        evict = self._eviction_set(weights)
        n = self.buffer_size
        freed = evict[evict < n]
        freed.sort()
        keep = np.ones(m, dtype=bool)
        keep[evict[evict >= n] - n] = False
        kept_new = keep.nonzero()[0]  # the new entries that stay, in batch order
        if self._overlap and self.late_results == "use":  # in-flight draws of these levels may still report
            fam = self.family
            for slot in freed.tolist():
                self._evicted[level_key(fam, self.levels[slot])] = (self.levels[slot], int(self.depth[slot]))
            for j in (evict[evict >= n] - n).tolist():  # new entries that go at once (a re-offered level among them)
                self._evicted[level_key(fam, levels[j])] = (levels[j], int(depths[j]))
        ins = self.instruments
        ins["evicted"] += len(freed)
        ins["evicted_scored"] += int(self.scored[freed].sum())
        ins["evicted_depth_sum"] += int(self.depth[freed].sum())
        new_scored = np.arange(m) < n_scored
        for slot, j in zip(freed.tolist(), kept_new.tolist(), strict=True):
            self._set_level(slot, levels[j])
        self.weights[freed] = weights[kept_new]
        self.depth[freed] = depths[kept_new]
        self.scored[freed] = new_scored[kept_new]
        self.born[freed] = self.clock
        self.last_sampled[freed] = self.clock
        self.counters[freed] = 0

    def _eviction_set(self, weights: np.ndarray) -> np.ndarray:
        """Positions (0..N-1: buffer slots, N..N+m-1: the m new entries) of the m entries to evict: the m smallest
        by (weight, insertion time, position), which is "minimum weight first, oldest first" (new entries are the
        youngest, and later new entries younger than earlier ones, so position breaks ties of insertion time the
        way the batch order does).

        O(N): the entries strictly below the m-th smallest weight are all evicted; among the entries *at* that
        weight only the oldest few are, found with one ``partition`` of their insertion times. (A ``lexsort`` of the
        tied entries would be O(N log N), and would dominate PATH:Active's update whenever most weights
        are tied - the constant new-entry weight 1 makes that the usual case.) The set is the same, so the
        buffer is the same entry for entry.
        """
        m = len(weights)
        all_w = np.concatenate([self.weights, weights])
        cut = np.partition(all_w, m - 1)[m - 1]
        evict = all_w < cut  # at most m - 1 entries: all go
        need = m - np.count_nonzero(evict)  # >= 1 of the entries at weight `cut`, the oldest
        born = np.concatenate([self.born, np.full(m, self.clock, dtype=np.int64)])
        born[all_w != cut] = _NEVER  # only the entries at the cut compete on age
        last = np.partition(born, need - 1)[need - 1]  # the need-th oldest insertion time among them
        evict |= born < last
        out = evict.nonzero()[0]
        # then, of those inserted at time `last`, the lowest positions
        return np.concatenate([out, (born == last).nonzero()[0][: m - len(out)]])

    def _update(self, batch, returns, scores, episodes) -> None:
        if batch.kind == "random":
            self._update_random(batch, returns, episodes)
        else:
            self._update_active(batch, returns, np.maximum(scores, 0.0), episodes)  # = np.clip(scores, 0, None)

    def _update_slots(self, batch, idx, returns, scores, episodes) -> None:
        """A partial update (:class:`~pathcl.curricula.base.Curriculum`): the random phase's rule per pointer, the
        active phase's on the delivered entries as a batch of their own. A late result (its entry no longer holds
        the level drawn there; a random-phase result after the switch) goes to the entry that holds its level now,
        and is stale only where none does (module docstring)."""
        if self.late_results == "ignore":
            self._update_slots_ignoring_late(batch, idx, returns, scores, episodes)
            return
        if batch.kind == "fresh":  # new sources, not in the buffer before this update: never late
            self._active_entries("fresh", batch.slots[idx], [batch.levels[j] for j in idx.tolist()], returns,
                                 np.maximum(scores, 0.0), episodes)
            return
        if batch.kind == "random" and self.phase == RANDOM:
            # one result at a time: each may move a pointer, which decides where the next result of its level goes;
            # a pointer drawn twice in this delivery moves at most once (Algorithm 2's rule for one batch, so that an
            # all-True mask is the full update): its later results here are stale once it has moved
            moved: set[int] = set()
            wins = self._mastered_mask(returns, episodes).tolist()
            for k, j in enumerate(idx.tolist()):
                drawn = int(batch.slots[j])
                if drawn in moved:  # its pointer moved in this delivery: a confirmation of that move, or stale
                    self._count_left(batch, level_key(self.family, batch.levels[j]), wins[k])
                    continue
                target = self._late_target(batch, j, wins[k])
                if target is None or target == CONFIRMS:
                    continue
                self._random_moves(np.array([target]), returns[k:k + 1], episodes[k:k + 1])
                if target == drawn and self.counters[target] == 0:  # it moved (a sample that does not, counts)
                    moved.add(drawn)
            return
        # the active phase (a replay batch, or a random batch drawn before the switch): the delivered entries as one
        # batch, each result on the entry that holds its level when the delivery comes; the results of evicted
        # entries, and the non-mastery results of levels mastered away, are then re-offered as rolled-out new
        # entries (the "rollout" fresh branch's rule); a mastery of a level mastered away changes nothing
        wins = self._mastered_mask(returns, episodes).tolist()
        targets = [self._late_target(batch, j, won) for j, won in zip(idx.tolist(), wins, strict=True)]
        held = np.fromiter((t is not None and t >= 0 for t in targets), dtype=bool, count=len(targets))
        offered = np.fromiter((t == NOT_IN_BUFFER for t in targets), dtype=bool, count=len(targets))
        scores = np.maximum(scores, 0.0)
        if held.any():
            slots = np.asarray([t for t, h in zip(targets, held.tolist(), strict=True) if h], dtype=np.int64)
            self._active_entries("replay", slots, [self.levels[t] for t in slots.tolist()], returns[held],
                                 scores[held], episodes[held])
        if offered.any():  # one entry per level, as a level drawn twice in a replay batch is one entry
            groups: dict[Any, list[int]] = {}
            for k in np.flatnonzero(offered).tolist():
                groups.setdefault(level_key(self.family, batch.levels[int(idx[k])]), []).append(k)
            back = [self._reoffer(batch, key) for key in groups]
            eps = np.asarray([episodes[ks].sum() for ks in groups.values()], dtype=np.int64)
            ret = np.asarray([(returns[ks] * episodes[ks]).sum() / max(int(episodes[ks].sum()), 1)
                              for ks in groups.values()])
            self._active_entries("fresh", np.full(len(back), NOT_IN_BUFFER), [lv for lv, _ in back], ret,
                                 np.asarray([scores[ks].mean() for ks in groups.values()]), eps,
                                 depths=np.asarray([d for _, d in back], dtype=np.int64))

    def _late_target(self, batch: Batch, j: int, mastered: bool = False) -> int | None:
        """The buffer slot that slot ``j`` of ``batch``'s result is about now: the drawn slot while it holds the
        level drawn there, else (a late result, counted used) in the active phase ``CONFIRMS`` for a mastery
        (``mastered``: the result meets ``eps_es``) of a level mastered away while this draw was in flight, else a
        slot holding that level, else in the active phase ``NOT_IN_BUFFER`` for a level evicted while in flight or
        mastered away and not yet re-offered (re-offered), else None (stale). A mastery of a level mastered away
        confirms even where the drawn slot holds the level again (a re-offer may reuse the slot)."""
        slot, level = int(batch.slots[j]), batch.levels[j]
        held = self.levels[slot]
        fam = self.family
        key = level_key(fam, level)
        holds = held is level or level_key(fam, held) == key
        # (checked first: the entry a re-offer put in the drawn slot must not spawn the group's successors again)
        gone = self._departed(batch, key) if self._mastered_away and self.phase == ACTIVE else None
        if gone is not None and mastered:  # its successors were spawned: it confirms what the curriculum did
            self.late_results_used += 1
            self.late_results_confirming += 1
            return CONFIRMS
        if holds and not (batch.kind == "random" and self.phase == ACTIVE):
            return slot
        target = slot if holds else self._holder(level)
        if target is None and self.phase == ACTIVE and ((gone is not None and not gone[3]) or key in self._evicted):
            target = NOT_IN_BUFFER  # evicted on its weight, or mastered, before this result: re-offered with it
        if target is None:
            return CONFIRMS if self._count_left(batch, key, mastered) else None
        self.late_results_used += 1
        return target

    def _count_left(self, batch: Batch, key: Any, mastered: bool) -> bool:
        """Count a late result of level ``key`` that no entry holds: a confirmation (True) where a random-phase
        pointer left the level while ``batch``'s draw was in flight and the result agrees with why (a mastery after
        a mastered move, a non-mastery after a patience restart), else stale (module docstring, late results)."""
        rec = self._left.get(key)
        if rec is not None and batch.token <= rec[1] and rec[2] == mastered:
            self.late_results_used += 1
            self.late_results_confirming += 1
            return True
        self.stale_results += 1
        return False

    def _reoffer(self, batch: Batch, key: Any) -> tuple[Any, int]:
        """The (level, depth) that a late non-mastery result of level ``key`` re-offers (``_late_target`` gave it
        ``NOT_IN_BUFFER``): a level mastered away, once per in-flight group (marked re-offered), else an evicted one."""
        gone = self._departed(batch, key)
        if gone is not None and not gone[3]:
            self._mastered_away[key] = (*gone[:3], True)
            return gone[0], gone[1]
        return self._evicted.pop(key)

    def _update_slots_ignoring_late(self, batch, idx, returns, scores, episodes) -> None:
        """``late_results = "ignore"``: every late result is stale (:class:`~pathcl.curricula.base.Curriculum`)."""
        if batch.kind == "random" and self.phase == ACTIVE:
            self.stale_results += len(idx)
            return
        slots = batch.slots[idx]
        levels = [batch.levels[j] for j in idx.tolist()]
        if batch.kind in ("random", "replay"):  # buffer entries (fresh sources are not in the buffer yet)
            now = self._held(batch, idx, [self.levels[i] for i in slots.tolist()])
            if not now.all():
                slots, returns, scores, episodes = slots[now], returns[now], scores[now], episodes[now]
                levels = [lv for lv, keep in zip(levels, now.tolist(), strict=True) if keep]
        if not len(slots):
            return
        if batch.kind == "random":
            self._random_moves(slots, returns, episodes)
        else:
            self._active_entries(batch.kind, slots, levels, returns, np.maximum(scores, 0.0), episodes)

    def _complete(self, batch, returns, scores, episodes) -> None:
        """The batch's last result is in: it counts as one update (``s``, the switch check)."""
        if self._evicted or self._mastered_away or self._left:  # only levels an open batch drew can still be late
            fam = self.family
            first: dict[Any, int] = {}  # level key -> the oldest open batch that drew it
            for token, e in self._open.items():
                for lv in e.batch.levels:
                    first.setdefault(level_key(fam, lv), token)
            self._evicted = {k: v for k, v in self._evicted.items() if k in first}
            self._mastered_away = {k: v for k, v in self._mastered_away.items() if first.get(k, _NEVER) <= v[2]}
            self._left = {k: v for k, v in self._left.items() if first.get(k, _NEVER) <= v[1]}
        if batch.kind == "random":
            self._end_random()
        else:
            self._end_active()

    # --- state ------------------------------------------------------------------------------------
    def _state(self) -> dict:
        return {
            "levels": self._encode_levels(self.levels),
            "weights": self.weights.tolist(),
            "counters": self.counters.tolist(),
            "last_sampled": self.last_sampled.tolist(),
            "born": self.born.tolist(),
            "depth": self.depth.tolist(),
            "scored": self.scored.tolist(),
            "instruments": dict(self.instruments),
            "phase": self.phase,
            "terminated_paths": self.terminated_paths,
            "steps": self.steps,
            "clock": self.clock,
            "switched_at": self.switched_at,
            "advances": self.advances,
            "fresh_batches": self.fresh_batches,
            "replay_batches": self.replay_batches,
            **({"evicted_in_flight": [[self.family.encode(lv), d] for lv, d in self._evicted.values()]}
               if self._evicted else {}),
            **({"mastered_in_flight": [[self.family.encode(lv), d, t, again]
                                       for lv, d, t, again in self._mastered_away.values()]}
               if self._mastered_away else {}),
            **({"left_in_flight": [[self.family.encode(lv), t, won] for lv, t, won in self._left.values()]}
               if self._left else {}),
        }

    def _load_state(self, state: dict) -> None:
        n = self.buffer_size
        if len(state["levels"]) != n:
            raise ValueError(f"state_dict buffer has {len(state['levels'])} entries, this curriculum {n}; build the "
                             f"curriculum with buffer_size={len(state['levels'])} to load it")
        if state["phase"] not in (RANDOM, ACTIVE):
            raise ValueError(f"state_dict phase must be 'random' or 'active', got {state['phase']!r}")
        self.levels = self._decode_levels(state["levels"])
        self._where = None
        fam = self.family
        self._evicted = {level_key(fam, lv): (lv, int(d)) for lv, d in
                         ((fam.decode(e), d) for e, d in state.get("evicted_in_flight", []))}
        self._mastered_away = {level_key(fam, lv): (lv, int(d), int(t), bool(again)) for lv, d, t, again in
                               ((fam.decode(e), d, t, again) for e, d, t, again in state.get("mastered_in_flight", []))}
        self._left = {level_key(fam, lv): (lv, int(t), bool(won)) for lv, t, won in
                      ((fam.decode(e), t, won) for e, t, won in state.get("left_in_flight", []))}
        self.weights = np.asarray(state["weights"], dtype=np.float64)
        self.counters = np.asarray(state["counters"], dtype=np.int64)
        self.last_sampled = np.asarray(state["last_sampled"], dtype=np.int64)
        self.born = np.asarray(state["born"], dtype=np.int64)
        self.depth = np.asarray(state.get("depth", np.zeros(n)), dtype=np.int64)
        self.scored = np.asarray(state.get("scored", np.zeros(n)), dtype=bool)
        self.instruments.update({k: int(v) for k, v in state.get("instruments", {}).items()})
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
            **({"late_results_confirming": self.late_results_confirming} if self._overlap else {}),
            **self._instrument_stats(),
        }

    def _instrument_stats(self) -> dict:
        """The active-phase instruments (module docstring); the depth figures in both phases."""
        ins = self.instruments
        d = self.depth
        out = {
            "depth_mean": float(d.mean()),
            "depth_median": float(np.median(d)),
            "depth_max": int(d.max()),
            "scored_share": float(self.scored.mean()),
            "replay_to_unscored": ins["replay_to_unscored"] / ins["replay_draws"] if ins["replay_draws"] else None,
            "anchors_per_batch": ins["anchors"] / ins["active_updates"] if ins["active_updates"] else None,
            "evicted_scored_share": ins["evicted_scored"] / ins["evicted"] if ins["evicted"] else None,
            "evicted_depth_mean": ins["evicted_depth_sum"] / ins["evicted"] if ins["evicted"] else None,
            "draws_per_slot": self.clock * self.batch_size / self.buffer_size,
            # n of Algorithm 2 split by cause: paths that reached a sink ("maximal" paths, Section 3.3) and
            # patience restarts; the paper's MiniGrid PATH "never switches" (Appendix "Two-Phase Validation")
            "sink_endings": ins["sink_endings"],
            "patience_restarts": ins["patience_restarts"],
        }
        return out


class PathRandom(PathCurriculum):
    """PATH:Random: the random phase forever (``switch_after`` etc. are accepted and unused)."""

    name = "path-random"
    display_name = "PATH:Random"
    can_switch = False


class PathActive(PathCurriculum):
    """PATH:Active: the active phase from the start, on a buffer of N sources with weight 1."""

    name = "path-active"
    display_name = "PATH:Active"
    start_phase = ACTIVE
