"""Leaper level distributions and the paper's 300 training / 100 test levels (shipped as JSON).

Distributions (:data:`DISTRIBUTIONS`):

- ``"paper"``: fresh draws from the paper's context distribution (``docs/leaper.md`` section 2, proposed
  and taken): ``n_road, n_water ~ U{1, 2, 3}`` (P1558: "the number of car lanes ranges from 1 to 3"),
  ``max_car_speed ~ U[0.05, 0.20)``, ``max_log_speed ~ U[0.04, 0.10)``, ``min_car_speed = 0.03``,
  ``min_log_speed = 0.025``: from C-Procgen's easy defaults (DC:167-182) up to Procgen's hard maxima
  (L:129-144). Each level gets a uniform 32-bit seed.
- ``"paper-train"`` / ``"paper-test"``: the fixed 300 / 100 levels of ``data/leaper_paper_levels.json``,
  drawn from ``"paper"`` with the keys :data:`TRAIN_KEY` / :data:`TEST_KEY` (disjoint seeds).
- ``"procgen-easy"``: C++ Procgen's easy mode, which C-Procgen's default context reproduces: W = 9, lane
  speeds ``U[0.03, 0.12)`` (cars) and ``U[0.025, 0.075)`` (logs), ``difficulty ~ U{0..3}`` and
  ``n_road = n_water = difficulty`` (L:149-166 with ``extra_lane_option = 0`` in easy mode: the two counts
  are tied, and 0 lanes of each is possible).

Buckets (P1558; spec section 2): axes in the paper's order (max car speed, max log speed, road lanes,
water lanes), 3 tiers each. Lane tiers are ``n - 1``. Speed tiers cut at the 1/3 and 2/3 quantiles of
the 300 training values: the thresholds are midpoints between the 100th/101st and the 200th/201st sorted
values, so each speed tier holds exactly 100 training levels; a value above a threshold is in the next
tier. Test levels use the same thresholds.

Regenerate the shipped file with ``python -m pathcl.envs.leaper.dataset --write`` (bit-identical:
threefry keys give the same draws on every platform); ``--check`` compares without writing.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .level import LeaperContext, LeaperLevel, LevelArrays, build_level_arrays

__all__ = [
    "DISTRIBUTIONS",
    "AXES",
    "TRAIN_KEY",
    "TEST_KEY",
    "NUM_TRAIN",
    "NUM_TEST",
    "PAPER_RANGES",
    "EASY_RANGES",
    "PaperDataset",
    "paper_dataset",
    "make_paper_dataset",
    "sample_contexts",
    "sample_level_list",
    "sample_levels",
    "bucket_of",
]

DISTRIBUTIONS = ("paper", "paper-train", "paper-test", "procgen-easy")
AXES = ("max_car_speed", "max_log_speed", "n_road", "n_water")  # the paper's order (P1551)
TRAIN_KEY = 0  # jax.random.PRNGKey of the 300 training levels
TEST_KEY = 1  # ... and of the 100 test levels
NUM_TRAIN, NUM_TEST = 300, 100  # P1558, P1572
DATA_FILE = "leaper_paper_levels.json"

# (low, high) of each sampled quantity; min speeds are fixed.
PAPER_RANGES = {
    "min_car_speed": 0.03,
    "max_car_speed": (0.05, 0.20),
    "min_log_speed": 0.025,
    "max_log_speed": (0.04, 0.10),
    "lanes": (1, 3),
}
EASY_RANGES = {"car_speed": (0.03, 0.12), "log_speed": (0.025, 0.075), "lanes": (0, 3)}  # L:133-136, L:149


def sample_contexts(key: jax.Array, n: int, distribution: str) -> list[LeaperLevel]:
    """``n`` fresh levels of ``"paper"`` or ``"procgen-easy"`` from one JAX key (deterministic)."""
    k_road, k_water, k_car, k_log, k_seed = jax.random.split(key, 5)
    seeds = np.asarray(jax.random.bits(k_seed, (n,), jnp.uint32))
    if distribution == "paper":
        lo, hi = PAPER_RANGES["lanes"]
        n_road = np.asarray(jax.random.randint(k_road, (n,), lo, hi + 1))
        n_water = np.asarray(jax.random.randint(k_water, (n,), lo, hi + 1))
        max_car = np.asarray(jax.random.uniform(k_car, (n,), jnp.float32, *PAPER_RANGES["max_car_speed"]))
        max_log = np.asarray(jax.random.uniform(k_log, (n,), jnp.float32, *PAPER_RANGES["max_log_speed"]))
        return [
            LeaperLevel(
                LeaperContext(
                    int(n_road[i]),
                    int(n_water[i]),
                    PAPER_RANGES["min_car_speed"],
                    float(max_car[i]),
                    PAPER_RANGES["min_log_speed"],
                    float(max_log[i]),
                ),
                int(seeds[i]),
            )
            for i in range(n)
        ]
    if distribution == "procgen-easy":
        lo, hi = EASY_RANGES["lanes"]
        difficulty = np.asarray(jax.random.randint(k_road, (n,), lo, hi + 1))  # n_road = n_water (L:149-166)
        return [
            LeaperLevel(LeaperContext(int(d), int(d), *EASY_RANGES["car_speed"], *EASY_RANGES["log_speed"]), int(s))
            for d, s in zip(difficulty, seeds, strict=True)
        ]
    raise ValueError(f"sample_contexts draws 'paper' or 'procgen-easy', got {distribution!r}")


def _thresholds(values: np.ndarray) -> list[float]:
    """Midpoints between the 1/3 and 2/3 order statistics: three tiers of equal size."""
    v = np.sort(np.asarray(values, np.float64))
    n = len(v)
    return [float((v[n // 3 - 1] + v[n // 3]) / 2), float((v[2 * n // 3 - 1] + v[2 * n // 3]) / 2)]


def bucket_of(context: LeaperContext, thresholds: dict[str, Sequence[float]]) -> tuple[int, int, int, int]:
    """The (car speed, log speed, road, water) tiers of a context, each 0..2 (lane counts clipped to 1..3)."""
    car = int(sum(context.max_car_speed > t for t in thresholds["max_car_speed"]))
    log = int(sum(context.max_log_speed > t for t in thresholds["max_log_speed"]))
    return (car, log, int(np.clip(context.n_road - 1, 0, 2)), int(np.clip(context.n_water - 1, 0, 2)))


@dataclass(frozen=True)
class PaperDataset:
    """The paper's level sets: ``train`` (300) and ``test`` (100) levels, their buckets and the thresholds.

    Attributes:
        train, test: tuples of :class:`LeaperLevel`.
        train_buckets, test_buckets: their ``(car, log, road, water)`` tiers.
        thresholds: ``{"max_car_speed": [t1, t2], "max_log_speed": [t1, t2]}``.
        train_key, test_key: the integer ``PRNGKey`` seeds the sets were drawn with.
    """

    train: tuple[LeaperLevel, ...]
    test: tuple[LeaperLevel, ...]
    train_buckets: tuple[tuple[int, int, int, int], ...]
    test_buckets: tuple[tuple[int, int, int, int], ...]
    thresholds: dict[str, list[float]]
    train_key: int
    test_key: int

    def to_json(self) -> dict[str, Any]:
        def rows(levels, buckets):
            return [{**lv.to_dict(), "bucket": list(b)} for lv, b in zip(levels, buckets, strict=True)]

        return {
            "description": "Leaper paper sets: 300 training and 100 test levels (pathcl.envs.leaper.dataset)",
            "regenerate": "python -m pathcl.envs.leaper.dataset --write",
            "axes": list(AXES),
            "train_key": self.train_key,
            "test_key": self.test_key,
            "thresholds": self.thresholds,
            "train": rows(self.train, self.train_buckets),
            "test": rows(self.test, self.test_buckets),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> PaperDataset:
        def levels(rows):
            return tuple(LeaperLevel.from_dict({"context": r["context"], "seed": r["seed"]}) for r in rows)

        return cls(
            train=levels(data["train"]),
            test=levels(data["test"]),
            train_buckets=tuple(tuple(r["bucket"]) for r in data["train"]),
            test_buckets=tuple(tuple(r["bucket"]) for r in data["test"]),
            thresholds={k: [float(t) for t in v] for k, v in data["thresholds"].items()},
            train_key=int(data["train_key"]),
            test_key=int(data["test_key"]),
        )


def make_paper_dataset(train_key: int = TRAIN_KEY, test_key: int = TEST_KEY) -> PaperDataset:
    """Draw the 300 / 100 sets from ``"paper"``. If bucket [0, 0, 0, 0] ends up empty, or a test seed repeats
    a training seed, the training key moves on to the next integer (spec section 2), so the sets stay
    disjoint and the DAG has its source."""
    while True:
        train = sample_contexts(jax.random.PRNGKey(train_key), NUM_TRAIN, "paper")
        test = sample_contexts(jax.random.PRNGKey(test_key), NUM_TEST, "paper")
        thresholds = {
            "max_car_speed": _thresholds([lv.context.max_car_speed for lv in train]),
            "max_log_speed": _thresholds([lv.context.max_log_speed for lv in train]),
        }
        train_b = tuple(bucket_of(lv.context, thresholds) for lv in train)
        disjoint = not ({lv.seed for lv in train} & {lv.seed for lv in test})
        if (0, 0, 0, 0) in train_b and disjoint and train_key != test_key:
            return PaperDataset(
                train=tuple(train),
                test=tuple(test),
                train_buckets=train_b,
                test_buckets=tuple(bucket_of(lv.context, thresholds) for lv in test),
                thresholds=thresholds,
                train_key=train_key,
                test_key=test_key,
            )
        train_key += 1


@lru_cache(maxsize=1)
def paper_dataset() -> PaperDataset:
    """The shipped sets (``data/leaper_paper_levels.json``, read once)."""
    text = resources.files("pathcl.envs.leaper").joinpath("data", DATA_FILE).read_text()
    return PaperDataset.from_json(json.loads(text))


def sample_level_list(key: jax.Array, n: int, distribution: str) -> list[LeaperLevel]:
    """``n`` levels of ``distribution`` (one of :data:`DISTRIBUTIONS`) as :class:`LeaperLevel` objects.

    For the fixed sets (``"paper-train"``, ``"paper-test"``) the levels are drawn without replacement, so
    ``n`` equal to the set size gives every level once (in a key-dependent order); ``n`` must not exceed it.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    if distribution in ("paper-train", "paper-test"):
        pool = paper_dataset().train if distribution == "paper-train" else paper_dataset().test
        if n > len(pool):
            raise ValueError(f"{distribution!r} has {len(pool)} levels, cannot draw n={n} without replacement")
        order = np.asarray(jax.random.permutation(key, len(pool)))[:n]
        return [pool[int(i)] for i in order]
    if distribution in ("paper", "procgen-easy"):
        return sample_contexts(key, int(n), distribution)
    raise ValueError(f"distribution must be one of {DISTRIBUTIONS}, got {distribution!r}")


def sample_levels(key: jax.Array, n: int, distribution: str) -> LevelArrays:
    """A batch of ``n`` levels with a leading axis, ready for ``jax.vmap(reset, in_axes=(None, 0))``.

    Args:
        key: a JAX PRNG key.
        n: number of levels.
        distribution: one of :data:`DISTRIBUTIONS` (module docstring).
    """
    return build_level_arrays(sample_level_list(key, n, distribution))


def _data_path() -> Path:
    return Path(__file__).parent / "data" / DATA_FILE


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Regenerate or check the shipped Leaper paper level sets.")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", action="store_true", help=f"write {DATA_FILE}")
    group.add_argument("--check", action="store_true", help="compare a fresh draw with the shipped file")
    args = parser.parse_args(argv)
    text = json.dumps(make_paper_dataset().to_json(), indent=1) + "\n"
    if args.write:
        _data_path().write_text(text)
        print(f"wrote {_data_path()}")
        return 0
    same = _data_path().read_text() == text
    print("shipped file is up to date" if same else "shipped file differs from a fresh draw")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
