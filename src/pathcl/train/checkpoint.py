"""Checkpoints: one ``.npz`` file, written atomically, no pickle.

Layout of ``ckpt/latest.npz`` (``numpy.savez``; load with ``allow_pickle=False``):

- ``format``: the string ``pathcl-checkpoint-v1`` (as uint8 bytes);
- ``train_state``: ``flax.serialization.to_bytes`` of the train state (params, optimizer state, step);
- ``rng``: the raw data of the trainer's JAX key (``jax.random.key_data``);
- ``meta``: UTF-8 JSON with the counters (``update``, ``env_steps``, ``exploratory_batches``, ...), the
  ``metrics.jsonl`` size at checkpoint time and the curriculum's ``state_dict()`` in which every numpy
  array is replaced by ``{"__ndarray__": "<name>"}``;
- ``arr_<i>``: those numpy arrays, stored natively (dtype and shape exact).

The file is written to a temporary file in the same directory, fsynced and moved over the previous one with
``os.replace``, so a crash leaves either the old or the new checkpoint, never a torn one. A zip CRC guards
every member; a damaged file raises ``ValueError``.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

import jax
import numpy as np
from flax import serialization

from pathcl.train.rundir import CHECKPOINT_NAME, write_atomic

__all__ = ["CHECKPOINT_NAME", "FORMAT", "Checkpoint", "save_checkpoint", "load_checkpoint", "checkpoint_path"]

FORMAT = "pathcl-checkpoint-v1"


class Checkpoint(NamedTuple):
    """A loaded checkpoint: the restored train state, the JAX key, the metadata dict."""

    train_state: Any
    rng: jax.Array
    meta: dict[str, Any]


def checkpoint_path(ckpt_dir: str | os.PathLike) -> Path:
    return Path(ckpt_dir) / CHECKPOINT_NAME


def _bytes(data: bytes) -> np.ndarray:
    return np.frombuffer(data, dtype=np.uint8)


def _extract_arrays(obj: Any, arrays: dict[str, np.ndarray]) -> Any:
    """Replace numpy arrays (and scalars) in a nested dict/list by JSON-safe placeholders."""
    if isinstance(obj, np.ndarray):
        name = f"arr_{len(arrays)}"
        arrays[name] = obj
        return {"__ndarray__": name}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        for k in obj:
            if not isinstance(k, str):
                raise ValueError(f"checkpoint metadata keys must be strings, got {k!r}")
        return {k: _extract_arrays(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_extract_arrays(v, arrays) for v in obj]
    return obj


def _restore_arrays(obj: Any, files: Any) -> Any:
    if isinstance(obj, dict):
        if set(obj) == {"__ndarray__"}:
            return np.array(files[obj["__ndarray__"]])
        return {k: _restore_arrays(v, files) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore_arrays(v, files) for v in obj]
    return obj


def save_checkpoint(ckpt_dir: str | os.PathLike, *, train_state: Any, rng: jax.Array, meta: dict[str, Any]) -> Path:
    """Write ``ckpt_dir/latest.npz`` atomically and return its path.

    Args:
        train_state: any Flax-serializable pytree (the PPO ``TrainState``).
        rng: a typed JAX key (``jax.random.key``).
        meta: JSON-safe dict; numpy arrays anywhere inside are stored natively.
    """
    ckpt_dir = Path(ckpt_dir)
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, np.ndarray] = {}
    meta_json = json.dumps(_extract_arrays(meta, arrays), allow_nan=True).encode()
    members = {
        "format": _bytes(FORMAT.encode()),
        "train_state": _bytes(serialization.to_bytes(jax.device_get(train_state))),
        "rng": np.asarray(jax.device_get(jax.random.key_data(rng))),
        "meta": _bytes(meta_json),
        **arrays,
    }
    return write_atomic(checkpoint_path(ckpt_dir), lambda f: np.savez(f, **members), binary=True)


def load_checkpoint(ckpt_dir: str | os.PathLike, *, train_state_template: Any) -> Checkpoint:
    """Read ``ckpt_dir/latest.npz`` into the structure of ``train_state_template``.

    Raises:
        FileNotFoundError: no checkpoint in ``ckpt_dir``.
        ValueError: the file is damaged, not a pathcl checkpoint, or does not fit the template (e.g. a
            different network size).
    """
    path = checkpoint_path(ckpt_dir)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}: nothing to resume (train without resume to start)")
    try:
        with open(path, "rb") as f:
            raw = f.read()
        with np.load(io.BytesIO(raw), allow_pickle=False) as files:
            fmt = bytes(files["format"]).decode()
            if fmt != FORMAT:
                raise ValueError(f"unsupported checkpoint format {fmt!r} (expected {FORMAT!r})")
            meta = json.loads(bytes(files["meta"]).decode())
            meta = _restore_arrays(meta, files)
            rng = jax.random.wrap_key_data(np.array(files["rng"]))
            state_bytes = bytes(files["train_state"])
    except ValueError as err:
        raise ValueError(f"corrupt checkpoint {path}: {err}") from None
    except (zipfile.BadZipFile, KeyError, OSError, EOFError, UnicodeDecodeError, TypeError) as err:
        raise ValueError(f"corrupt checkpoint {path}: {type(err).__name__}: {err}") from None
    try:
        train_state = serialization.from_bytes(train_state_template, state_bytes)
    except Exception as err:  # msgpack and flax raise a variety of types
        raise ValueError(
            f"checkpoint {path} does not match this configuration's train state ({type(err).__name__}: {err})"
        ) from None
    _check_shapes(train_state_template, train_state, path)
    return Checkpoint(train_state, rng, meta)


def _check_shapes(template: Any, restored: Any, path: Path) -> None:
    a = jax.tree.leaves(template)
    b = jax.tree.leaves(restored)
    if len(a) != len(b) or any(np.shape(x) != np.shape(y) for x, y in zip(a, b, strict=True)):
        raise ValueError(f"checkpoint {path} does not match this configuration's network/optimizer shapes")
