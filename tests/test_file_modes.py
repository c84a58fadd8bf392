"""Files written through the atomic writer follow the umask (issue 10, item 4), like every other run file."""

import os
import stat

import jax
import jax.numpy as jnp
import pytest

from pathcl.train.checkpoint import save_checkpoint
from pathcl.train.rundir import RunDir, write_atomic, write_json_atomic


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def umask():
    """Set the process umask for one test and put the old one back."""
    old = os.umask(0o022)

    def set_umask(value: int) -> None:
        os.umask(value)

    yield set_umask
    os.umask(old)


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002, 0o077])
def test_atomic_files_follow_the_umask(tmp_path, umask, mask):
    umask(mask)
    expected = 0o666 & ~mask
    json_path = tmp_path / "a.json"
    write_json_atomic(json_path, {"x": 1})
    assert _mode(json_path) == expected
    # the same as a file opened the ordinary way (what metrics.jsonl and TensorBoard events get)
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert _mode(json_path) == _mode(plain)
    binary = write_atomic(tmp_path / "b.bin", lambda f: f.write(b"\x00\x01"), binary=True)
    assert _mode(binary) == expected and binary.read_bytes() == b"\x00\x01"
    # replacing an existing file gives the new file the umask's mode too, and leaves no temporary file
    write_json_atomic(json_path, {"x": 2})
    assert _mode(json_path) == expected
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.bin", "plain.txt"]


def test_run_directory_files_and_checkpoints_are_group_readable(tmp_path, umask):
    umask(0o022)
    run = RunDir.open(tmp_path / "run", {"seed": 0, "updates": 1}, resume=False)
    assert _mode(run.config_path) == 0o644
    assert _mode(run.write_eval(1, {"solved": 1.0})) == 0o644
    ckpt = save_checkpoint(run.ckpt_dir, train_state={"w": jnp.zeros(3)}, rng=jax.random.key(0), meta={"update": 1})
    assert _mode(ckpt) == 0o644
    assert _mode(run.metrics_path) == 0o644


def test_a_failed_write_leaves_no_temporary_file(tmp_path):
    def broken(f):
        f.write("partial")
        raise RuntimeError("disk full")

    (tmp_path / "keep.json").write_text("old")
    with pytest.raises(RuntimeError, match="disk full"):
        write_atomic(tmp_path / "keep.json", broken)
    assert [p.name for p in tmp_path.iterdir()] == ["keep.json"]
    assert (tmp_path / "keep.json").read_text() == "old"
