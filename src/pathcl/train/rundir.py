"""The run directory of one training run (docs/design.md, "Run directory").

::

    <run>/config.json     {"config": resolved configuration, "pathcl_version", "jax_version", "git_commit",
                           "created", "resumed": [times]}
    <run>/metrics.jsonl   one JSON object per log interval
    <run>/eval/update_<N>.json
    <run>/tb/             TensorBoard event files (tensorboardX)
    <run>/ckpt/latest.npz the latest checkpoint (pathcl.train.checkpoint), replaced atomically
    <run>/ckpt/update_<N>/latest.npz   checkpoints kept at evaluations and curriculum phase changes
    <run>/done.json       {"updates", "counters", "wall_s"}: the run finished (pathcl.commands.train_run)
    <run>/run.json        written by a sweep: its request (label, overrides; pathcl.experiments.sweep)
    <run>/log.txt         written by a sweep: the run's stdout, stderr and progress

This module is the one that names these files: every other module reads and writes them through the constants,
paths and readers here. Reports and sweeps read only these files. Every file written here is written whole to a
temporary file and moved into place with ``os.replace`` (atomic on POSIX), except ``metrics.jsonl``, which is
appended line by line; a checkpoint records its size so a resumed run can cut off lines logged after it.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any

from pathcl.train.interrupts import writing

__all__ = [
    "CONFIG_NAME",
    "METRICS_NAME",
    "DONE_NAME",
    "REQUEST_NAME",
    "LOG_NAME",
    "EVAL_DIR",
    "CKPT_DIR",
    "TB_DIR",
    "RunDir",
    "eval_name",
    "eval_update",
    "is_run_dir",
    "kept_checkpoint_dir",
    "kept_checkpoint_dirs",
    "read_done",
    "read_evals",
    "read_json",
    "last_update",
    "checkpoint_update",
    "init_checkpoint_dir",
    "RunDirExistsError",
    "config_diff",
    "read_config",
    "resume_mismatch",
    "git_commit",
    "read_metrics",
    "write_json_atomic",
]


_MISSING = object()
#: File name of the latest checkpoint in ``ckpt/`` (written by :mod:`pathcl.train.checkpoint`).
CHECKPOINT_NAME = "latest.npz"
#: The names inside a run directory (the layout in this module's docstring).
CONFIG_NAME, METRICS_NAME, DONE_NAME = "config.json", "metrics.jsonl", "done.json"
REQUEST_NAME, LOG_NAME = "run.json", "log.txt"  # a sweep's: what it asked for, what the run printed
EVAL_DIR, CKPT_DIR, TB_DIR = "eval", "ckpt", "tb"
_EVAL_NAME = re.compile(r"^update_(\d+)\.json$")
_KEPT_NAME = re.compile(r"^update_(\d+)$")


def eval_name(update: int) -> str:
    """The file name of the training-time evaluation at ``update`` in ``eval/`` (what reports read)."""
    return f"update_{update}.json"


def eval_update(name: str) -> int | None:
    """The update of a training-time evaluation's file name (:func:`eval_name`); None for any other name (e.g. what
    ``pathcl eval`` keeps beside them)."""
    m = _EVAL_NAME.match(name)
    return int(m.group(1)) if m else None


def is_run_dir(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds a run (its ``config.json``, the first file a run writes)."""
    return (Path(path) / CONFIG_NAME).is_file()


def read_json(path: str | os.PathLike) -> Any:
    """Parse a JSON file; a corrupt one is a ValueError naming the file."""
    try:
        return json.loads(Path(path).read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON ({err.msg} at line {err.lineno})") from None


def read_done(path: str | os.PathLike) -> dict[str, Any] | None:
    """``done.json`` of run directory ``path`` (None when the run has not finished); a corrupt one is a ValueError."""
    done = Path(path) / DONE_NAME
    return read_json(done) if done.is_file() else None


def read_evals(path: str | os.PathLike) -> dict[int, Any]:
    """The training-time evaluations ``eval/update_<N>.json`` of run directory ``path`` by N, sorted (other files in
    ``eval/``, e.g. ``pathcl eval``'s, are not among them)."""
    folder = Path(path) / EVAL_DIR
    out: dict[int, Any] = {}
    if folder.is_dir():
        for p in folder.iterdir():
            n = eval_update(p.name)
            if n is not None:
                out[n] = read_json(p)
    return dict(sorted(out.items()))


def last_update(path: str | os.PathLike) -> int:
    """The last ``update`` in ``metrics.jsonl`` of run directory ``path`` (0 when there is none), read from the
    file's tail so that a long run's file is not read whole."""
    try:
        with open(Path(path) / METRICS_NAME, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 8192))
            tail = fh.read().decode("utf-8", "replace").splitlines()
    except OSError:
        return 0
    for line in reversed(tail):
        try:
            return int(json.loads(line)["update"])
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            continue
    return 0


def kept_checkpoint_dir(ckpt_dir: str | os.PathLike, update: int) -> Path:
    """Where the checkpoint kept at ``update`` goes: ``ckpt/update_<N>/``."""
    return Path(ckpt_dir) / f"update_{update}"


def kept_checkpoint_dirs(ckpt_dir: str | os.PathLike) -> dict[int, Path]:
    """The kept checkpoints ``ckpt/update_<N>/`` that hold a checkpoint file, by N, sorted."""
    out = {}
    for d in Path(ckpt_dir).glob("update_*"):
        m = _KEPT_NAME.match(d.name)
        if m and (d / CHECKPOINT_NAME).is_file():
            out[int(m.group(1))] = d
    return dict(sorted(out.items()))


def checkpoint_update(ckpt_dir: str | os.PathLike) -> int | None:
    """The ``update`` counter of the checkpoint ``ckpt_dir/latest.npz`` (None when missing or unreadable)."""
    import numpy as np

    try:
        with np.load(Path(ckpt_dir) / CHECKPOINT_NAME, allow_pickle=False) as files:
            return int(json.loads(bytes(files["meta"]).decode())["counters"]["update"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def init_checkpoint_dir(init_from: Any) -> tuple[Path, Path, int | None]:
    """``(run_dir, checkpoint dir, update)`` of an ``init_from``: a run directory (its latest checkpoint) or
    ``{"run_dir": ..., "update": N}`` (the checkpoint kept at update N, ``ckpt/update_N/``, or the latest one
    when that is at N).

    Raises:
        ValueError: a malformed ``init_from``; FileNotFoundError: no such run directory or checkpoint.
    """
    update = None
    if isinstance(init_from, Mapping):
        unknown = set(init_from) - {"run_dir", "update"}
        if "run_dir" not in init_from or unknown:
            raise ValueError(f'init_from must be a run directory or {{"run_dir": ..., "update": N}}, got {init_from!r}')
        run_dir = Path(init_from["run_dir"])
        update = None if init_from.get("update") is None else int(init_from["update"])
    else:
        run_dir = Path(init_from)
    ckpt = RunDir(run_dir).ckpt_dir
    if not run_dir.is_dir():
        raise FileNotFoundError(f"init_from: run directory {run_dir} does not exist")
    if update is None:
        return run_dir, ckpt, checkpoint_update(ckpt)
    kept = kept_checkpoint_dir(ckpt, update)
    if (kept / CHECKPOINT_NAME).is_file():
        return run_dir, kept, update
    if checkpoint_update(ckpt) == update:  # the latest checkpoint is the one asked for
        return run_dir, ckpt, update
    available = sorted(int(p.name.split("_")[1]) for p in ckpt.glob("update_*") if p.name.split("_")[1].isdigit())
    raise FileNotFoundError(
        f"init_from: {run_dir} has no checkpoint at update {update} (kept: {available or 'none'}; checkpoints are "
        "kept at every evaluation and at a curriculum phase change)"
    )


class RunDirExistsError(FileExistsError, ValueError):
    """The run directory already holds a run and ``resume`` was not requested."""


#: Permission bits asked for when a file is created; the process umask (and a default ACL) takes bits away,
#: exactly as for ``open(path, "w")``.
_FILE_MODE = 0o666


def _create_temp(path: Path) -> tuple[int, str]:
    """Create a new, empty temporary file beside ``path``; return ``(fd, name)``.

    ``tempfile.mkstemp`` would create it with mode 0600 whatever the umask, which makes checkpoints and JSON
    files unreadable to teammates on a shared filesystem; ``os.open`` with 0666 lets the umask decide, as for
    every other file the run writes. ``O_EXCL`` plus a random name keeps mkstemp's no-clobber guarantee.
    """
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0)
    for _ in range(100):
        tmp = str(path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, flags, _FILE_MODE), tmp
        except FileExistsError:  # pragma: no cover - a 48-bit random name collided
            continue
    raise FileExistsError(f"could not create a temporary file beside {path}")  # pragma: no cover


def write_atomic(path: str | os.PathLike, write: Callable[[IO[Any]], None], *, binary: bool = False) -> Path:
    """Write ``path`` through ``write(file)`` into a temporary file beside it, fsync, ``os.replace``, and fsync
    the directory, so a reader (or a crash) sees either the old file or the whole new one.

    The new file's permissions follow the umask (``0666 & ~umask``, like ``open(path, "w")``), not
    ``tempfile``'s private 0600.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(path)
    # marked as a write under way: a hard exit after a signal (pathcl.train.interrupts) waits for it rather
    # than leave the temporary file behind
    with writing():
        try:
            with os.fdopen(fd, "wb" if binary else "w") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
    try:  # make the rename itself durable
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:  # pragma: no cover - e.g. filesystems without directory fsync
        pass
    return path


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (:func:`write_atomic`)."""

    def dump(f: IO[Any]) -> None:
        json.dump(obj, f, indent=2, sort_keys=False)
        f.write("\n")

    write_atomic(path, dump)


def git_commit(start: str | os.PathLike | None = None) -> str | None:
    """The commit hash of the git checkout containing ``start`` (default: this package), or None."""
    where = Path(start) if start is not None else Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and commit else None


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def config_diff(saved: Mapping[str, Any], new: Mapping[str, Any], ignore: Iterable[str] = ("updates",),
                defaults: Mapping[str, Any] | None = None) -> list[str]:
    """Dotted keys whose values differ between two (nested) config dicts, ignoring ``ignore``.

    ``defaults``: the config class's defaults (a nested dict). A key that ``saved`` lacks - a field added to the
    config after the run was written - is no difference where ``new`` holds its default: the code that wrote
    the run behaved as the default does (that is how a field is added)."""
    a, b = _flatten(saved), _flatten(new)
    d = _flatten(defaults or {})
    skip = set(ignore)
    return sorted(k for k in set(a) | set(b) if k not in skip and a.get(k, _MISSING) != b.get(k, _MISSING)
                  and not (k not in a and k in d and b.get(k, _MISSING) == d[k]))


def resume_mismatch(path: str | os.PathLike, diffs: Iterable[tuple[str, Any, Any]]) -> ValueError:
    """The error of a resume whose configuration differs from the saved one: ``diffs`` holds
    ``(dotted key, saved value, new value)``."""
    details = ", ".join(f"{k} (saved {old!r}, now {new!r})" for k, old, new in diffs)
    return ValueError(f"cannot resume {path}: the configuration differs from the saved one in {details}; "
                      "only 'updates' may change on resume")


def read_config_json(path: str | os.PathLike) -> dict[str, Any]:
    """The whole ``config.json`` of run directory ``path`` (the one reader of it: every command, the sweeps and the
    reports call this). Raises ``FileNotFoundError`` naming the directory when it does not exist or has no
    ``config.json``, and ``ValueError`` naming the file when it is not a JSON object."""
    run_dir = Path(path)
    config_path = run_dir / CONFIG_NAME
    if not config_path.is_file():
        what = "does not exist" if not run_dir.exists() else "has no config.json (not a pathcl run directory)"
        raise FileNotFoundError(f"run directory {run_dir} {what}")
    try:
        outer = json.loads(config_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{config_path} is not a valid run config ({err})") from None
    if not isinstance(outer, dict):
        raise ValueError(f"{config_path} is not a valid run config (expected a JSON object)")
    return outer


def read_config(path: str | os.PathLike, *, missing_ok: bool = False) -> dict[str, Any] | None:
    """The saved configuration (``config.json``'s ``"config"``) of run directory ``path``
    (:func:`read_config_json`'s errors; ``missing_ok``: None instead of the ``FileNotFoundError``)."""
    try:
        outer = read_config_json(path)
    except FileNotFoundError:
        if missing_ok:
            return None
        raise
    config = outer.get("config")
    if not isinstance(config, dict):
        raise ValueError(f"{Path(path) / 'config.json'} is not a valid run config (no \"config\" object)")
    return config


def read_metrics(path: str | os.PathLike, *, tolerant: bool = False) -> list[dict[str, Any]]:
    """All lines of a ``metrics.jsonl`` (a run directory or the file itself) as dicts.

    ``tolerant`` (for reports and sweeps, which read runs that may be killed or still writing): a missing file is
    no lines, and a torn last line is dropped (a run killed mid-write; every earlier line is whole); an invalid
    line before it is still a ValueError naming it. Otherwise a missing file is a FileNotFoundError."""
    path = Path(path)
    if path.is_dir():
        path = path / METRICS_NAME
    if not path.exists():
        if tolerant:
            return []
        raise FileNotFoundError(f"no metrics file at {path}")
    if not tolerant:
        with open(path) as f:
            return [json.loads(line) for line in f if line.strip()]
    lines = path.read_text().splitlines()
    rows = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1:
                break
            raise ValueError(f"{path}: line {i + 1} is not valid JSON") from None
    return rows


class RunDir:
    """Paths and writers of one run directory; create it with :meth:`open`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.config_path = self.path / CONFIG_NAME
        self.metrics_path = self.path / METRICS_NAME
        self.done_path = self.path / DONE_NAME
        self.eval_dir = self.path / EVAL_DIR
        self.ckpt_dir = self.path / CKPT_DIR
        self.tb_dir = self.path / TB_DIR

    @classmethod
    def open(cls, path: str | os.PathLike, config: Mapping[str, Any], *, resume: bool,
             defaults: Mapping[str, Any] | None = None) -> RunDir:
        """Create a fresh run directory, or reopen one to resume.

        Args:
            config: the resolved configuration as a JSON-safe dict.
            resume: False: ``path`` must not exist or be empty (never overwrites a run). True: ``path`` must
                hold a run whose saved configuration equals ``config`` except for ``updates``; nothing is
                written until :meth:`mark_resumed`.
            defaults: the config class's defaults as a dict (``type(config)().to_dict()``): a field the saved
                configuration lacks (added to pathcl since the run was written) matches its default
                (:func:`config_diff`).

        Raises:
            RunDirExistsError: not resuming and ``path`` is a non-empty directory (or a file).
            FileNotFoundError: resuming and ``path`` has no ``config.json``.
            ValueError: resuming with a different configuration (the message names the keys); a configuration
                with an ``env`` key that names no environment (None: a trainer's config built without
                :func:`pathcl.commands.run_config`), since reports and ``pathcl eval`` find a run's environment by it.
        """
        run = cls(path)
        if "env" in config and not (isinstance(config["env"], str) and config["env"]):
            raise ValueError(f"{run.path}: the run's configuration names no environment (env={config['env']!r}); "
                             "build it with pathcl.commands.run_config(env, ...) or give env=<its registry name>, "
                             "one of pathcl.registry.env_names()")
        if not resume:
            if run.path.exists() and (not run.path.is_dir() or any(run.path.iterdir())):
                raise RunDirExistsError(
                    f"run directory {run.path} already exists and is not empty; pass resume=True "
                    "(CLI: --resume) to continue it, or choose another output directory"
                )
            run.path.mkdir(parents=True, exist_ok=True)
            # config.json first: a run stopped at any point from here on is "a config without a checkpoint",
            # which :meth:`restart_unstarted` (``--resume``) starts again; empty directories would block both.
            write_json_atomic(
                run.config_path,
                {
                    "config": dict(config),
                    **_provenance(),
                    "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                    "resumed": [],
                },
            )
            for d in (run.eval_dir, run.ckpt_dir, run.tb_dir):
                d.mkdir(exist_ok=True)
            run.metrics_path.touch()
            return run

        if not run.config_path.exists():
            raise FileNotFoundError(
                f"cannot resume: {run.config_path} does not exist (is {run.path} a pathcl run directory?)"
            )
        try:
            with open(run.config_path) as f:
                saved = json.load(f)
            saved_config = saved["config"]
        except (json.JSONDecodeError, KeyError, TypeError) as err:
            raise ValueError(f"cannot resume: {run.config_path} is not a valid run config ({err})") from None
        diff = config_diff(saved_config, config, defaults=defaults)
        if diff:
            raise resume_mismatch(run.path, [(k, _get(saved_config, k), _get(config, k)) for k in diff])
        return run

    @property
    def checkpoint_path(self) -> Path:
        """``ckpt/latest.npz``, the checkpoint a resume starts from (:mod:`pathcl.train.checkpoint`)."""
        return self.ckpt_dir / CHECKPOINT_NAME

    @classmethod
    def restart_unstarted(cls, path: str | os.PathLike, config: Mapping[str, Any]) -> Path | None:
        """Make way for a fresh start of a run that was stopped before its first checkpoint.

        A run killed during start-up, compilation or its first ``checkpoint_interval`` updates leaves a
        ``config.json`` but no ``ckpt/latest.npz``: there is nothing to resume, and a fresh start would refuse
        the non-empty directory. When ``path`` is such a run and its saved configuration equals ``config``
        (except ``updates``, as for any resume), the partial directory is moved aside - nothing is deleted - to
        ``<parent>/.<name>.aborted-<YYYYmmdd-HHMMSS>`` (hidden, so globs over a sweep root don't take it for a
        run), and the caller starts the run again from update 0 with ``resume=False``.

        Returns:
            Where the partial directory went, or None when there is nothing to restart (``path`` has a
            checkpoint, or no ``config.json``: the ordinary resume path then reports what is wrong).

        Raises:
            ValueError: the saved configuration differs from ``config`` (the message names the keys), or
                ``path`` is the working directory.
        """
        run = cls(path)
        if not run.config_path.is_file() or run.checkpoint_path.exists():
            return None
        cls.open(path, config, resume=True)  # the same configuration check as a resume; writes nothing
        where = run.path.resolve()
        if Path.cwd().resolve().is_relative_to(where):  # moving the working directory would move "." with it
            raise ValueError(f"cannot restart {run.path}: it is (or contains) the working directory; run the "
                             "command from outside it")
        stamp = time.strftime("%Y%m%d-%H%M%S")
        aside = where.parent / f".{where.name}.aborted-{stamp}"
        n = 1
        while aside.exists():  # two restarts within a second
            aside = where.parent / f".{where.name}.aborted-{stamp}-{n}"
            n += 1
        os.replace(where, aside)
        return aside

    def mark_resumed(self, config: Mapping[str, Any]) -> None:
        """Record a resume in ``config.json`` (new ``updates`` and the time); call once the checkpoint loaded."""
        with open(self.config_path) as f:
            saved = json.load(f)
        saved["config"] = dict(config)
        saved.setdefault("resumed", []).append(time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        saved.setdefault("resumed_machines", []).append(machine())  # a resume may run on another CPU
        write_json_atomic(self.config_path, saved)
        for d in (self.eval_dir, self.ckpt_dir, self.tb_dir):
            d.mkdir(exist_ok=True)
        self.metrics_path.touch()

    def copy_history(self, parent: str | os.PathLike, update: int, curriculum: str) -> None:
        """Start a branched run with the history of the run it branches from (``init_from`` in the maze trainer):
        ``parent``'s ``metrics.jsonl`` lines up to ``update`` (each line's ``curriculum.curriculum`` set to this
        run's ``curriculum``) and its evaluations up to ``update``, and ``branched_from`` in ``config.json``
        (the parent's directory, commit, curriculum and the update). Call on a fresh run directory."""
        parent = Path(parent)
        rows = [r for r in read_metrics(parent) if r.get("update", 0) <= update]
        for row in rows:
            if isinstance(row.get("curriculum"), dict):
                row["curriculum"] = {**row["curriculum"], "curriculum": curriculum}
            self.append_metrics(row)
        for p in sorted(RunDir(parent).eval_dir.glob("update_*.json")):
            n = eval_update(p.name)
            if n is not None and n <= update:
                shutil.copyfile(p, self.eval_path(n))
        outer = read_config_json(parent)
        with open(self.config_path) as f:
            saved = json.load(f)
        saved["branched_from"] = {"run_dir": str(parent.resolve()), "update": int(update),
                                  "curriculum": outer.get("config", {}).get("curriculum"),
                                  "git_commit": outer.get("git_commit")}
        write_json_atomic(self.config_path, saved)

    # --- metrics ---------------------------------------------------------------------------------
    def append_metrics(self, row: Mapping[str, Any]) -> None:
        """Append one JSON line (flushed and fsynced, so a checkpoint's recorded size is on disk; marked as a write
        under way, so that a hard exit after a signal never leaves half a line)."""
        with writing(), open(self.metrics_path, "a") as f:
            f.write(json.dumps(row, allow_nan=True) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def replace_last_metrics(self, row: Mapping[str, Any]) -> None:
        """Replace the last line of ``metrics.jsonl`` with ``row`` (a branched run restating its branch point)."""
        data = self.metrics_path.read_bytes()
        start = data.rstrip(b"\n").rfind(b"\n") + 1  # 0 when the file holds one line
        self.truncate_metrics(start)
        self.append_metrics(row)

    def metrics_size(self) -> int:
        return self.metrics_path.stat().st_size if self.metrics_path.exists() else 0

    def truncate_metrics(self, size: int) -> None:
        """Cut ``metrics.jsonl`` back to ``size`` bytes (lines logged after the checkpoint being resumed)."""
        current = self.metrics_size()
        if size > current:
            raise ValueError(
                f"{self.metrics_path} is shorter ({current} bytes) than when the checkpoint was written "
                f"({size} bytes): the run directory was modified"
            )
        with writing(), open(self.metrics_path, "r+") as f:
            f.truncate(size)

    def read_metrics(self) -> list[dict[str, Any]]:
        return read_metrics(self.metrics_path)

    # --- evaluation ------------------------------------------------------------------------------
    def eval_path(self, update: int) -> Path:
        return self.eval_dir / eval_name(update)

    def write_eval(self, update: int, results: Mapping[str, Any]) -> Path:
        path = self.eval_path(update)
        write_json_atomic(path, dict(results))
        return path

    def remove_evals_after(self, update: int) -> None:
        """Delete evaluation files of updates after ``update`` (written after the checkpoint resumed)."""
        for p in self.eval_dir.glob("update_*.json"):
            n = eval_update(p.name)
            if n is not None and n > update:
                p.unlink()


def _get(d: Mapping[str, Any], dotted: str) -> Any:
    cur: Any = d
    for part in dotted.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            return None
        cur = cur[part]
    return cur


def _provenance() -> dict[str, Any]:
    import pathcl

    out: dict[str, Any] = {"pathcl_version": pathcl.__version__, "git_commit": git_commit()}
    try:
        import jax

        out["jax_version"] = jax.__version__
    except ImportError:  # pragma: no cover - jax is a dependency
        out["jax_version"] = None
    out["machine"] = machine()
    return out


#: CPU feature flags that change which XLA kernels run (and so the low bits of a run's floats)
_ISA_FLAGS = ("sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni",
              "avx512_bf16", "avx512_fp16", "amx_bf16", "amx_int8", "amx_tile", "asimd", "sve")


def machine() -> dict[str, Any]:
    """Where a run ran: the CPU model and its vector-ISA flags, cores, platform, Python, jaxlib and XLA_FLAGS.

    Runs repeat bit for bit on one machine and software; XLA's CPU kernels differ across instruction sets,
    so these fields say when two runs can be compared line by line. ``usable_cores`` is the number of cores
    the process may run on (its CPU affinity; a sweep's local workers are pinned to one core each). It
    matters as much as the CPU: XLA splits its CPU work over that many threads, and the split changes
    the order of float sums, so the same run pinned to one core and spread over two differs in the last
    bits of its first logged losses (update 10 on the maze) and in its returns by update 20."""
    import platform

    model, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("model name", "Model") and value.strip():
                    model = value.strip()
                elif key in ("flags", "Features"):
                    flags = set(value.split())
                if model and flags:
                    break
    except OSError:
        pass
    try:
        import jaxlib

        jaxlib_version = jaxlib.__version__
    except (ImportError, AttributeError):
        jaxlib_version = None
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": model, "isa": [f for f in _ISA_FLAGS if f in flags], "cores": os.cpu_count(),
            "usable_cores": usable,
            "platform": platform.platform(), "python": platform.python_version(), "jaxlib_version": jaxlib_version,
            "xla_flags": os.environ.get("XLA_FLAGS", "")}
