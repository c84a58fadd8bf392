"""The one interface every curriculum implements, and the checks all of them share."""

from __future__ import annotations

import json
import os
import sys
from abc import ABC, abstractmethod
from collections.abc import Hashable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pathcl.dag import LevelFamily

__all__ = ["Batch", "Curriculum", "CurriculumWarning", "NOT_IN_BUFFER", "advance_levels", "sample_sources",
           "sample_uniforms"]

#: ``batch.slots`` value of a level that does not live in the curriculum's buffer (DR draws, new PLR levels).
NOT_IN_BUFFER = -1


class CurriculumWarning(UserWarning):
    """A curriculum's settings cannot work as meant on its level family - e.g. a PLR-family buffer that can never
    fill, so it never replays (and Robust PLR / ACCEL never train). The message says which hyperparameter to
    change, and to what."""


@dataclass
class Batch:
    """One batch of levels for B workers.

    Attributes:
        levels: B levels of the family, one per worker.
        slots: int64 array (B,): the stable buffer position of each level, or ``NOT_IN_BUFFER`` (-1).
        train: False for exploratory batches (Robust PLR new levels, ACCEL edits): the trainer scores them
            but takes no gradient step.
        kind: what produced the batch (``"random"``, ``"replay"``, ``"fresh"``, ``"new"``, ``"edit"``, ...).
        token: sequence number; ``update`` must be given the batch of the latest ``sample``.
    """

    levels: list[Any]
    slots: np.ndarray
    train: bool = True
    kind: str = "new"
    token: int = 0
    parents: np.ndarray | None = field(default=None, repr=False)


def _batch_form(family: LevelFamily, name: str) -> Any:
    """The batch form ``name`` of ``family``'s level-family methods (:mod:`pathcl.dag`, "Batch forms"), or None.

    Looked up on the family's class, not the instance: wrappers such as ``PerturbedFamily`` forward unknown
    attributes to their base, and the base's batch form would bypass the wrapper's own ``sample_successor``."""
    return getattr(type(family), name, None)


def sample_sources(family: LevelFamily, rng: np.random.Generator, k: int) -> list[Any]:
    """``[family.sample_source(rng) for _ in range(k)]``, in one call where the family has a batch form."""
    fast = _batch_form(family, "sample_source_batch")
    return fast(family, rng, k) if fast is not None else [family.sample_source(rng) for _ in range(k)]


def sample_uniforms(family: LevelFamily, rng: np.random.Generator, k: int) -> list[Any]:
    """``[family.sample_uniform(rng) for _ in range(k)]``, in one call where the family has a batch form."""
    fast = _batch_form(family, "sample_uniform_batch")
    return fast(family, rng, k) if fast is not None else [family.sample_uniform(rng) for _ in range(k)]


def advance_levels(family: LevelFamily, levels: Sequence[Any],
                   rng: np.random.Generator) -> tuple[list[Any], np.ndarray]:
    """For each level, in order: a fresh source if it is a sink, else ``family.sample_successor(level, rng)``.

    Returns the new levels and a bool array (True where the level was a sink). PATH moves pointers this way; the
    family's ``advance_batch`` form, if it has one, does it in one call with the same draws."""
    fast = _batch_form(family, "advance_batch")
    if fast is not None:
        return fast(family, levels, rng)
    out: list[Any] = []
    sinks = np.zeros(len(levels), dtype=bool)
    for j, level in enumerate(levels):
        if family.is_sink(level):
            sinks[j] = True
            out.append(family.sample_source(rng))
        else:
            out.append(family.sample_successor(level, rng))
    return out, sinks


def caller_stacklevel() -> int:
    """The ``warnings.warn`` stacklevel of the first frame outside ``pathcl.curricula`` (the user's
    ``make_curriculum`` / ``update`` / ``paper_hparams`` call), however deep the package's own calls are."""
    here = os.path.dirname(os.path.abspath(__file__))
    frame, level = sys._getframe(1), 1  # frame 1: the caller of this function, i.e. warnings.warn's caller
    while frame is not None and os.path.dirname(os.path.abspath(frame.f_code.co_filename)) == here:
        frame, level = frame.f_back, level + 1
    return level


def check_number(name: str, value: Any, *, low: float | None = None, high: float | None = None,
                 integer: bool = False, low_open: bool = False, allow_none: bool = False) -> Any:
    """Validate one hyperparameter; raise ``ValueError`` naming it and the allowed range."""
    if value is None and allow_none:
        return None
    bounds = []
    if low is not None:
        bounds.append(f"{'>' if low_open else '>='} {low}")
    if high is not None:
        bounds.append(f"<= {high}")
    kind = "an integer" if integer else "a number"
    allowed = f"{kind}{' ' + ' and '.join(bounds) if bounds else ''}{' or None' if allow_none else ''}"
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    if integer and int(value) != value:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    if not np.isfinite(value):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    if low is not None and (value <= low if low_open else value < low):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    if high is not None and value > high:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    return int(value) if integer else float(value)


def check_choice(name: str, value: Any, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return value


def level_key(family: LevelFamily, level: Any) -> Hashable:
    """A hashable identity for a level: the level itself if hashable, else its JSON encoding."""
    try:
        hash(level)
        return level
    except TypeError:
        return json.dumps(family.encode(level), sort_keys=True)


def rng_state(rng: np.random.Generator) -> dict:
    return rng.bit_generator.state


def set_rng_state(rng: np.random.Generator, state: dict) -> None:
    try:
        rng.bit_generator.state = state
    except (TypeError, ValueError, KeyError) as err:
        raise ValueError(f"invalid random-generator state in curriculum state_dict: {err}") from None


class _OpenBatch:
    """A sampled batch whose slots have not all been updated, and the results its updated slots got (the arrays
    are made at the first partial update: a batch updated in full, every pathcl trainer's, never needs them)."""

    __slots__ = ("batch", "_delivered", "returns", "scores", "episodes", "clean")

    def __init__(self, batch: Batch):
        self.batch = batch
        self.clean = True  # no update of any batch since this one was sampled: its slots cannot be stale
        self._delivered: np.ndarray | None = None

    @property
    def partial(self) -> bool:
        """Some slot has been updated."""
        return self._delivered is not None and bool(self._delivered.any())

    @property
    def delivered(self) -> np.ndarray:
        if self._delivered is None:
            b = len(self.batch.levels)
            self._delivered = np.zeros(b, dtype=bool)
            self.returns, self.scores = np.zeros(b, dtype=np.float64), np.zeros(b, dtype=np.float64)
            self.episodes = np.zeros(b, dtype=np.int64)
        return self._delivered


class Curriculum(ABC):
    """Base class: ``sample()`` -> :class:`Batch`; ``update(batch, returns=, scores=, episodes=)``.

    Subclasses implement ``_sample``, ``_update``, ``_update_slots`` (and ``_complete``), ``_state`` /
    ``_load_state`` and ``stats``. ``update`` takes per-slot numpy arrays of length B:

    - ``returns``: mean episodic return over the episodes completed on that level in the rollout;
    - ``scores``: the regret score of that level (e.g. positive value loss, :mod:`pathcl.scores`);
    - ``episodes``: how many episodes were completed (0: the return is meaningless and no early-stop
      decision is made for that slot).

    **Partial updates** (for trainers whose workers finish their levels at different times: the per-episode
    switching of :mod:`pathcl.integrations`). ``sample(overlap=True)`` returns the next batch although earlier
    batches still have slots waiting for results, and ``update(batch, ..., mask=)`` delivers the results of the
    slots where ``mask`` is True (the other entries of the arrays are ignored; those slots stay open for a later
    ``update``). Each slot is updated exactly once; a batch is *complete* when all its slots are, and it counts
    as one update (``num_updates``, :meth:`stats`; PATH's ``s``, Robust PLR's stall check, ACCEL's edits) then.
    What a partial update does, per curriculum:

    - DR: nothing (as a full update);
    - PLR, Robust PLR, ACCEL: each delivered replay slot gets its score, each delivered new level is offered to
      the buffer, at once (dcd's rules, per level); ACCEL chooses the levels to edit when a replay batch is
      complete (its ``edit_base`` rules need all B results), and edits them in a following ``sample()``;
    - PATH:Random: each delivered pointer counts the sample and moves or restarts (Algorithm 2, per pointer);
    - PATH:Active: the delivered entries are updated as a batch of their own: ``w <- S(theta)``, top-k of the
      mastered ones, successors cycled to the *number of delivered entries* (so a batch delivered in pieces
      spawns at most B successors in all, as one delivered whole does), evictions down to N.
    - a curriculum that implements only ``_update`` (e.g. a plug-in's): the delivered results are held, and its
      full update runs once, with all B results, when the batch's last slot is in.

    **Late results.** While batches overlap, a buffer entry may change between the ``sample`` that drew it and the
    ``update`` that reports it (evicted by another batch's insertions; a PATH pointer moved on by another result).
    Such a result is *late*: its entry no longer holds the level it was drawn at. The level played is still known
    (``batch.levels``), so the result is evidence about that level, and it goes wherever the algorithm keeps state
    about that level - never to what the entry holds now (a PATH pointer that advanced to a successor must not
    count its predecessor's return towards its own early stop):

    - PLR, Robust PLR, ACCEL (a late replay result): the level's score goes to the entry that holds the level now,
      if it is again in the buffer (PLR's buffer holds each level once); else the level is offered to the buffer
      with that score, by the insertion rule every new level meets (a measured score is what PLR ranks by; the
      level was evicted on the score it had before this episode);
    - PATH:Random: the result counts for a pointer that sits on the played level now (the drawn one if it is back
      there, else the lowest such slot): ``c += 1``, early stop and patience as for its own draws. Algorithm 2's
      counters and early stop are about the node ``theta = b_i`` a pointer is on, and a rollout on ``theta``
      is a sample of ``theta`` whichever pointer drew it; where no pointer sits on it, a result that agrees with the
      move that took its pointer away while it was in flight (a mastery after a mastered move, a non-mastery after
      a patience restart) confirms that move (``stats()["late_results_confirming"]``, nothing changes);
    - PATH:Active (and PATH:Random results that arrive after PATH's switch): the entry that holds the level now
      gets the active-phase update of a replayed entry (``w <- S(theta)``, mastery, successors of ``theta``); a
      level evicted while in flight is re-offered with its result, as a rolled-out new entry; for a level mastered
      away while in flight, a late mastery confirms that (it changes nothing: ``stats()["late_results_confirming"]``)
      and a late non-mastery re-offers the level once (``path.py``, late results);
    - a result whose level no pointer or entry holds any more and that the algorithm keeps nothing about (PATH: a
      random-phase result that contradicts the move that took its pointer away) is *stale*, and it is ignored.

    ``stats()["late_results_used"]`` counts the late results used so (confirmations included),
    ``stats()["stale_results"]`` the ignored ones. ``late_results = "ignore"`` (an attribute: set it on the
    instance) ignores every late result instead
    (``benchmarks/episode_feedback.py`` compares the rules). A full update of a batch that was sampled without
    overlap, with no ``mask`` (every trainer of pathcl), uses none of this: there a pointer drawn twice in one
    batch moves at most once (Algorithm 2's rule, ``path.py``).
    """

    #: ``"use"`` (default): late results go to the entry that holds their level now; ``"ignore"``: every late
    #: result is stale (class docstring). Not part of ``state_dict``.
    late_results = "use"

    name = "base"
    #: the name the paper's tables and figures give it (reports and plots print it)
    display_name = "base"

    def __init__(self, family: LevelFamily, batch_size: int, seed: int):
        self.family = family
        self.batch_size = check_number("batch_size", batch_size, low=1, integer=True)
        self.seed = check_number("seed", seed, low=0, integer=True)
        self.rng = np.random.default_rng(self.seed)
        self._token = 0
        self._open: dict[int, _OpenBatch] = {}  # token -> a batch with slots awaiting update (sampling order)
        self._overlap = False  # sample(overlap=True) or update(mask=) was used: state_dict holds the open batches
        self.stale_results = 0  # partial updates: delivered slots ignored as stale (class docstring)
        self.late_results_used = 0  # partial updates: late results given to the entry now holding their level
        self.late_results_confirming = 0  # of those, results that confirm a decision made while they were in flight
        #: completed training batches (:meth:`stats`): the curriculum's clock, not the trainer's
        self.num_updates = 0
        self._last_levels: list[Any] = []

    # --- public API -------------------------------------------------------------------------------
    def sample(self, *, overlap: bool = False) -> Batch:
        """The next batch of B levels. Call ``update`` with this batch before sampling again.

        Args:
            overlap: False (default): the previous batch must have been updated (every slot) first. True: sample
                although earlier batches still have slots awaiting ``update`` (partial updates, class docstring).

        Raises:
            RuntimeError: ``overlap=False`` and a batch still awaits its update.
        """
        if self._open and not overlap:
            if len(self._open) == 1 and not next(iter(self._open.values())).partial:
                raise RuntimeError(f"{self.name}: sample() called twice without update(); give the last batch's "
                                   "feedback to update() first")
            raise RuntimeError(f"{self.name}: sample() called while {len(self._open)} batch(es) still have slots "
                               "awaiting update(); update them first, or sample(overlap=True)")
        if overlap:
            self._overlap = True
        batch = self._sample()
        self._token += 1
        batch.token = self._token
        batch.slots = np.asarray(batch.slots, dtype=np.int64)
        self._open[batch.token] = _OpenBatch(batch)
        self._last_levels = batch.levels
        return batch

    def update(self, batch: Batch, *, returns: Any, scores: Any, episodes: Any, mask: Any = None) -> None:
        """Feed back the rollout results of ``batch`` (per-slot arrays of length B).

        Args:
            batch: a batch from :meth:`sample` with slots still awaiting results (without overlap: the latest).
            returns, scores, episodes: arrays of shape (B,) (class docstring); only the entries where ``mask``
                is True are read (the others may be anything, NaN included).
            mask: None (default): every slot, all at once. A bool array (B,): a partial update of those slots
                only (class docstring); each slot of a batch is updated exactly once, in one call or several.

        Raises:
            RuntimeError: ``batch`` is not open (never sampled here, or already updated in full).
            ValueError: an array of the wrong shape, a non-finite score or negative episode count at an updated
                slot, or a slot that was already updated.
        """
        entry = self._open.get(batch.token)
        if entry is None:
            if self._overlap:
                raise RuntimeError(f"{self.name}: update() got a batch that has no slots awaiting results (already "
                                   "updated in full, or not sampled by this curriculum)")
            raise RuntimeError(f"{self.name}: update() must be given the batch returned by the latest sample()")
        b = len(batch.levels)
        returns = np.asarray(returns, dtype=np.float64).reshape(-1)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        episodes = np.asarray(episodes).reshape(-1)
        for arr_name, arr in (("returns", returns), ("scores", scores), ("episodes", episodes)):
            if arr.shape != (b,):
                raise ValueError(f"{arr_name} must have shape ({b},) (one value per slot), got {arr.shape}")
        if mask is None and entry.clean and not entry.partial:  # the full update (no mask, no overlap)
            if not np.isfinite(scores).all():  # (the methods: np.all / np.any add ~2 us of dispatch each)
                raise ValueError("scores must be finite")
            if (episodes < 0).any():
                raise ValueError("episodes must be >= 0")
            del self._open[batch.token]
            self._dirty()
            self._update(batch, returns, scores, episodes.astype(np.int64))
            if batch.train:
                self.num_updates += 1
            return
        self._update_masked(entry, returns, scores, episodes, mask)

    def _update_masked(self, entry: _OpenBatch, returns: np.ndarray, scores: np.ndarray, episodes: np.ndarray,
                       mask: Any) -> None:
        """``update(..., mask=)``: deliver the masked slots, and complete the batch once all are delivered."""
        batch, b = entry.batch, len(entry.batch.levels)
        if mask is None:
            mask = np.ones(b, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (b,) or mask.dtype != np.bool_:
                raise ValueError(f"mask must be a bool array of shape ({b},) (True: update that slot now), got "
                                 f"{mask.dtype} {mask.shape}")
        idx = np.flatnonzero(mask)
        again = idx[entry.delivered[idx]]
        if len(again):
            raise ValueError(f"slot(s) {again.tolist()} of batch {batch.token} were already updated; each slot is "
                             "updated once (leave it out of mask)")
        if not np.isfinite(scores[idx]).all():
            raise ValueError("scores must be finite (at the slots that mask selects)")
        if (episodes[idx] < 0).any():
            raise ValueError("episodes must be >= 0")
        self._overlap = True
        if len(idx):
            self._dirty()
        eps = episodes[idx].astype(np.int64)
        entry.delivered[idx] = True
        entry.returns[idx], entry.scores[idx], entry.episodes[idx] = returns[idx], scores[idx], eps
        if len(idx):
            self._update_slots(batch, idx, returns[idx], scores[idx], eps)
        if entry.delivered.all():
            del self._open[batch.token]
            self._complete(batch, entry.returns, entry.scores, entry.episodes)
            if batch.train:
                self.num_updates += 1

    def _dirty(self) -> None:
        """An update is applied: the buffer entries every open batch drew may change (stale results)."""
        for other in self._open.values():
            other.clean = False

    @property
    def open_batches(self) -> dict[int, Batch]:
        """The sampled batches with slots still awaiting ``update``, by token, oldest first (a new dict)."""
        return {token: entry.batch for token, entry in self._open.items()}

    def awaiting(self, batch: Batch) -> np.ndarray:
        """Bool (B,): the slots of ``batch`` still awaiting ``update`` (all False once it is updated in full)."""
        entry = self._open.get(batch.token)
        return np.zeros(len(batch.levels), dtype=bool) if entry is None else ~entry.delivered

    def state_dict(self) -> dict:
        """JSON-safe state; ``load_state_dict`` of it makes the next samples identical.

        With partial updates in use (class docstring) it also holds every open batch and the results its updated
        slots got (key ``"open"``), ``stale_results``, ``late_results_used`` and ``late_results_confirming``."""
        latest = self._open.get(self._token)
        state = {
            "curriculum": self.name,
            "rng": rng_state(self.rng),
            "token": self._token,
            "num_updates": self.num_updates,
            "pending": None if latest is None or self._overlap else self._encode_batch(latest.batch),
            "state": self._state(),
        }
        if self._overlap:
            state["open"] = [{"batch": self._encode_batch(e.batch), "delivered": e.delivered.tolist(),
                              "returns": e.returns.tolist(), "scores": e.scores.tolist(),
                              "episodes": e.episodes.tolist(), "clean": e.clean} for e in self._open.values()]
            state["stale_results"] = self.stale_results
            state["late_results_used"] = self.late_results_used
            state["late_results_confirming"] = self.late_results_confirming
        return state

    def load_state_dict(self, state: dict) -> None:
        try:
            if state["curriculum"] != self.name:
                raise ValueError(f"state_dict is for curriculum {state['curriculum']!r}, not {self.name!r}; load it "
                                 f"into make_curriculum({state['curriculum']!r}, ...)")
            set_rng_state(self.rng, state["rng"])
            self._token = int(state["token"])
            self.num_updates = int(state["num_updates"])
            self._open = {}
            self._overlap = "open" in state
            self.stale_results = int(state.get("stale_results", 0))
            self.late_results_used = int(state.get("late_results_used", 0))
            self.late_results_confirming = int(state.get("late_results_confirming", 0))
            if self._overlap:
                for data in state["open"]:
                    entry = _OpenBatch(self._decode_batch(data["batch"]))
                    entry._delivered = np.asarray(data["delivered"], dtype=bool)
                    entry.returns = np.asarray(data["returns"], dtype=np.float64)
                    entry.scores = np.asarray(data["scores"], dtype=np.float64)
                    entry.episodes = np.asarray(data["episodes"], dtype=np.int64)
                    entry.clean = bool(data["clean"])
                    self._open[entry.batch.token] = entry
            elif state["pending"] is not None:
                batch = self._decode_batch(state["pending"])
                self._open[batch.token] = _OpenBatch(batch)
            self._load_state(state["state"])
        except (KeyError, TypeError, IndexError) as err:
            raise ValueError(f"malformed {self.name} curriculum state_dict: missing or bad field {err}") from None

    def stats(self) -> dict[str, Any]:
        """Numbers for logging: only keys that mean something for this curriculum (a curriculum without phases
        has no ``phase``; one without paths no ``terminated_paths``), so read optional keys with ``.get``.

        Every curriculum reports ``curriculum`` (its name), ``num_updates`` and ``level_<key>_mean`` (the latest
        batch's mean ``family.complexity``), and ``stale_results`` and ``late_results_used`` (class docstring: late
        results) once partial updates are in use.

        ``num_updates`` has one meaning everywhere: **completed training batches** - batches with ``train`` True
        whose every slot has had its result (one full ``update``, or the partial update that delivered the last
        slot); exploratory batches (``train`` False) are not counted. It is the curriculum's clock (PATH's ``s``),
        not the trainer's update count: where a trainer updates once per batch (``switch="rollout"``, pathcl's
        trainers) the two agree, up to the exploratory batches it does not train on; with per-episode switching
        (``switch="episode"``) a batch completes once all B of its levels have ended an episode, so it counts
        completed batches of B episodes: more than the PPO updates where episodes are shorter than a rollout, fewer
        where they are longer (:func:`pathcl.curricula.curriculum_updates` estimates it for a budget).
        Count trainer updates in the trainer (SB3: its rollouts, ``num_timesteps // (n_envs * n_steps)``)."""
        out: dict[str, Any] = {"curriculum": self.name, "num_updates": self.num_updates}
        if self._overlap:
            out["stale_results"] = self.stale_results
            out["late_results_used"] = self.late_results_used
        out.update(self._complexity_summary(self._last_levels))
        return out

    # --- helpers for subclasses -------------------------------------------------------------------
    def _complexity_summary(self, levels: Sequence[Any]) -> dict[str, float]:
        if not levels:
            return {}
        rows = [self.family.complexity(lv) for lv in levels]
        keys = rows[0].keys()
        return {f"level_{k}_mean": float(np.mean([r[k] for r in rows])) for k in keys}

    def _encode_levels(self, levels: Sequence[Any]) -> list[Any]:
        return [self.family.encode(lv) for lv in levels]

    def _decode_levels(self, data: Sequence[Any]) -> list[Any]:
        return [self.family.decode(d) for d in data]

    def _encode_batch(self, batch: Batch) -> dict:
        return {
            "levels": self._encode_levels(batch.levels),
            "slots": batch.slots.tolist(),
            "train": batch.train,
            "kind": batch.kind,
            "token": batch.token,
            "parents": None if batch.parents is None else batch.parents.tolist(),
        }

    def _decode_batch(self, data: dict) -> Batch:
        return Batch(
            levels=self._decode_levels(data["levels"]),
            slots=np.asarray(data["slots"], dtype=np.int64),
            train=bool(data["train"]),
            kind=str(data["kind"]),
            token=int(data["token"]),
            parents=None if data["parents"] is None else np.asarray(data["parents"], dtype=np.int64),
        )

    # --- to implement -----------------------------------------------------------------------------
    @abstractmethod
    def _sample(self) -> Batch: ...

    @abstractmethod
    def _update(self, batch: Batch, returns: np.ndarray, scores: np.ndarray, episodes: np.ndarray) -> None:
        """The full update of ``batch`` (every slot at once)."""

    def _update_slots(self, batch: Batch, idx: np.ndarray, returns: np.ndarray, scores: np.ndarray,
                      episodes: np.ndarray) -> None:
        """A partial update: the results of slots ``idx`` (ascending) of ``batch``; the arrays are theirs, in that
        order. The default holds them (the base class keeps every delivered slot's results) for :meth:`_complete`,
        so a curriculum that implements only ``_update`` (a plug-in's) takes partial updates as one full update
        when the batch's last slot is in; the curricula of pathcl override it to act per level at once."""
        return None

    def _complete(self, batch: Batch, returns: np.ndarray, scores: np.ndarray, episodes: np.ndarray) -> None:
        """``batch``'s last slot was delivered by a partial update; the arrays hold all B slots' results. The
        default, for a curriculum that does not override :meth:`_update_slots`, is its full ``_update``."""
        if type(self)._update_slots is Curriculum._update_slots:
            self._update(batch, returns, scores, episodes)

    def _holds(self, batch: Batch, idx: np.ndarray, held: list[Any]) -> np.ndarray:
        """Bool over ``idx``: whether the buffer entries ``held`` (what ``batch.slots[idx]`` hold now) are still the
        levels ``batch`` drew there (False: a late result, class docstring)."""
        fam = self.family
        return np.fromiter(((h is lv) or level_key(fam, h) == level_key(fam, lv)
                            for h, lv in zip(held, (batch.levels[j] for j in idx.tolist()), strict=True)),
                           dtype=bool, count=len(idx))

    def _held(self, batch: Batch, idx: np.ndarray, held: list[Any]) -> np.ndarray:
        """:meth:`_holds`, counting every late result as stale (for a curriculum that does not use them)."""
        now = self._holds(batch, idx, held)
        self.stale_results += int(len(idx) - now.sum())
        return now

    def _state(self) -> dict:
        return {}

    def _load_state(self, state: dict) -> None:
        return None
