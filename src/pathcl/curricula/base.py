"""The one interface every curriculum implements, and the checks all of them share."""

from __future__ import annotations

import json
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


class Curriculum(ABC):
    """Base class: ``sample()`` -> :class:`Batch`; ``update(batch, returns=, scores=, episodes=)``.

    Subclasses implement ``_sample``, ``_update``, ``_state`` / ``_load_state`` and ``stats``.
    ``update`` takes per-slot numpy arrays of length B:

    - ``returns``: mean episodic return over the episodes completed on that level in the rollout;
    - ``scores``: the regret score of that level (e.g. positive value loss, :mod:`pathcl.scores`);
    - ``episodes``: how many episodes were completed (0: the return is meaningless and no early-stop
      decision is made for that slot).
    """

    name = "base"

    def __init__(self, family: LevelFamily, batch_size: int, seed: int):
        self.family = family
        self.batch_size = check_number("batch_size", batch_size, low=1, integer=True)
        self.seed = check_number("seed", seed, low=0, integer=True)
        self.rng = np.random.default_rng(self.seed)
        self._token = 0
        self._pending: Batch | None = None
        self.num_updates = 0
        self._last_levels: list[Any] = []

    # --- public API -------------------------------------------------------------------------------
    def sample(self) -> Batch:
        """The next batch of B levels. Call ``update`` with this batch before sampling again."""
        if self._pending is not None:
            raise RuntimeError(f"{self.name}: sample() called twice without update(); give the last batch's "
                               "feedback to update() first")
        batch = self._sample()
        self._token += 1
        batch.token = self._token
        batch.slots = np.asarray(batch.slots, dtype=np.int64)
        self._pending = batch
        self._last_levels = batch.levels
        return batch

    def update(self, batch: Batch, *, returns: Any, scores: Any, episodes: Any) -> None:
        """Feed back the rollout results of ``batch`` (per-slot arrays of length B)."""
        if self._pending is None or batch.token != self._pending.token:
            raise RuntimeError(f"{self.name}: update() must be given the batch returned by the latest sample()")
        b = len(batch.levels)
        returns = np.asarray(returns, dtype=np.float64).reshape(-1)
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        episodes = np.asarray(episodes).reshape(-1)
        for arr_name, arr in (("returns", returns), ("scores", scores), ("episodes", episodes)):
            if arr.shape != (b,):
                raise ValueError(f"{arr_name} must have shape ({b},) (one value per slot), got {arr.shape}")
        if not np.isfinite(scores).all():  # (the methods: np.all / np.any add ~2 us of dispatch each)
            raise ValueError("scores must be finite")
        if (episodes < 0).any():
            raise ValueError("episodes must be >= 0")
        self._pending = None
        self._update(batch, returns, scores, episodes.astype(np.int64))
        if batch.train:
            self.num_updates += 1

    def state_dict(self) -> dict:
        """JSON-safe state; ``load_state_dict`` of it makes the next samples identical."""
        return {
            "curriculum": self.name,
            "rng": rng_state(self.rng),
            "token": self._token,
            "num_updates": self.num_updates,
            "pending": None if self._pending is None else self._encode_batch(self._pending),
            "state": self._state(),
        }

    def load_state_dict(self, state: dict) -> None:
        try:
            if state["curriculum"] != self.name:
                raise ValueError(f"state_dict is for curriculum {state['curriculum']!r}, not {self.name!r}")
            set_rng_state(self.rng, state["rng"])
            self._token = int(state["token"])
            self.num_updates = int(state["num_updates"])
            self._pending = None if state["pending"] is None else self._decode_batch(state["pending"])
            self._load_state(state["state"])
        except (KeyError, TypeError, IndexError) as err:
            raise ValueError(f"malformed {self.name} curriculum state_dict: missing or bad field {err}") from None

    def stats(self) -> dict[str, Any]:
        """Numbers for logging. Subclasses add their own; the complexity of the latest batch is common."""
        out: dict[str, Any] = {"curriculum": self.name, "num_updates": self.num_updates}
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
    def _update(self, batch: Batch, returns: np.ndarray, scores: np.ndarray, episodes: np.ndarray) -> None: ...

    def _state(self) -> dict:
        return {}

    def _load_state(self, state: dict) -> None:
        return None
