"""SIGTERM is Ctrl-C, and a run stopped before its first checkpoint restarts with ``--resume`` (issue 10, item 3).

Real signals to real ``pathcl train maze`` processes (the cpu preset, one-episode evaluations), so the whole
path is exercised: the CLI's handler during start-up, the trainer's deferred handler in the loop, the
checkpoint on the way out, exit status ``128 + signal``, and the next ``--resume``. About 40 s in all.
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pathcl.train.rundir import CHECKPOINT_NAME, RunDir

TIMEOUT_S = 600  # generous: each run takes about 15 s on 2 idle cores, but minutes on a machine shared with other jobs


def _argv(out: Path, updates: int, *extra: str) -> list[str]:
    return [sys.executable, "-m", "pathcl.cli", "train", "maze", "--curriculum", "dr", "--updates", str(updates),
            "--seed", "3", "--preset", "cpu", "--eval-interval", "0", "--eval-episodes", "1", "--eval-layouts", "1",
            "--out", str(out), *extra]


def _start(out: Path, updates: int, *extra: str) -> tuple[subprocess.Popen, Path]:
    # output to a file, not a pipe: a progress bar filling an unread pipe would block the child
    log = out.parent / f"{out.name}-{len(list(out.parent.glob(out.name + '-*.log')))}.log"
    with open(log, "w") as f:
        proc = subprocess.Popen(_argv(out, updates, *extra), stdout=f, stderr=subprocess.STDOUT)
    return proc, log


def _wait_for(predicate, proc: subprocess.Popen, what: str) -> None:
    deadline = time.monotonic() + TIMEOUT_S
    while not predicate():
        if proc.poll() is not None:
            pytest.fail(f"the run exited ({proc.returncode}) before {what}")
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def _finish(proc: subprocess.Popen, log: Path) -> tuple[int, str]:
    try:
        code = proc.wait(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return code, log.read_text().replace("\r", "\n")


def _checkpoint_meta(run: Path) -> dict:
    with zipfile.ZipFile(io.BytesIO((run / "ckpt" / CHECKPOINT_NAME).read_bytes())) as z:
        return json.loads(np.load(z.open("meta.npy")).tobytes().decode())


def _metric_lines(run: Path) -> list[dict]:
    path = run / "metrics.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_sigterm_in_the_loop_checkpoints_exits_143_and_resumes(tmp_path):
    run = tmp_path / "run"
    proc, log = _start(run, 400)
    # the first metrics line (update 10 with the cpu preset): the process is inside the training loop
    _wait_for(lambda: bool(_metric_lines(run)), proc, "the first metrics line")
    proc.send_signal(signal.SIGTERM)
    code, text = _finish(proc, log)
    assert code == 128 + signal.SIGTERM, text
    assert "writing a checkpoint" in text and "pathcl: interrupted (SIGTERM)" in text
    stopped = _checkpoint_meta(run)["counters"]["update"]
    assert 10 <= stopped < 400  # the batch under way was finished and saved, not the whole run
    assert not (run / "done.json").exists()

    proc, log = _start(run, stopped + 2, "--resume")
    code, text = _finish(proc, log)
    assert code == 0, text
    assert json.loads((run / "done.json").read_text())["counters"]["update"] == stopped + 2
    assert _checkpoint_meta(run)["counters"]["update"] == stopped + 2
    assert len(json.loads((run / "config.json").read_text())["resumed"]) == 1


def test_sigterm_during_start_up_leaves_a_run_that_resume_starts_again(tmp_path):
    run = tmp_path / "run"
    proc, log = _start(run, 12)
    # config.json exists, compilation is under way: no checkpoint yet
    _wait_for((run / "config.json").exists, proc, "config.json")
    proc.send_signal(signal.SIGTERM)
    code, text = _finish(proc, log)
    assert code == 128 + signal.SIGTERM, text
    assert "pathcl: interrupted (SIGTERM)" in text and "Traceback" not in text
    assert (run / "config.json").exists() and not (run / "ckpt" / CHECKPOINT_NAME).exists()
    saved = json.loads((run / "config.json").read_text())["config"]

    # a fresh start refuses the directory; --resume starts it again from update 0 with the same config
    proc, log = _start(run, 12)
    code, text = _finish(proc, log)
    assert code == 2 and "already exists" in text
    proc, log = _start(run, 12, "--resume")
    code, text = _finish(proc, log)
    assert code == 0, text
    assert "starting it again from update 0" in text
    info = json.loads((run / "config.json").read_text())
    assert info["config"] == saved and info["resumed"] == []
    assert [row["update"] for row in _metric_lines(run)] == [10, 12]
    assert json.loads((run / "done.json").read_text())["counters"]["update"] == 12
    aside = [p for p in tmp_path.iterdir() if p.name.startswith(".run.aborted-")]
    assert len(aside) == 1 and (aside[0] / "config.json").exists()  # moved aside, not deleted


def test_restart_unstarted_checks_the_configuration_and_never_touches_a_checkpointed_run(tmp_path, monkeypatch):
    config = {"seed": 0, "updates": 5, "ppo": {"lr": 1e-3}}
    assert RunDir.restart_unstarted(tmp_path / "missing", config) is None
    RunDir.open(tmp_path / "run", config, resume=False)
    with pytest.raises(ValueError, match=r"differs from the saved one in ppo\.lr"):
        RunDir.restart_unstarted(tmp_path / "run", {**config, "ppo": {"lr": 1e-4}})
    assert (tmp_path / "run" / "config.json").exists()
    (tmp_path / "run" / "ckpt" / CHECKPOINT_NAME).write_bytes(b"a checkpoint")
    assert RunDir.restart_unstarted(tmp_path / "run", {**config, "updates": 9}) is None
    assert (tmp_path / "run" / "ckpt" / CHECKPOINT_NAME).exists()
    (tmp_path / "run" / "ckpt" / CHECKPOINT_NAME).unlink()
    aside = RunDir.restart_unstarted(tmp_path / "run", {**config, "updates": 9})  # only updates may change
    assert aside is not None and aside.parent == tmp_path and (aside / "config.json").exists()
    assert not (tmp_path / "run").exists()
    RunDir.open(tmp_path / "run", config, resume=False)  # the fresh start now has the place to itself
    with monkeypatch.context() as m:  # "--out ." from inside the run: refused, nothing moved
        m.chdir(tmp_path / "run")
        with pytest.raises(ValueError, match="working directory"):
            RunDir.restart_unstarted(".", config)
    assert (tmp_path / "run" / "config.json").exists()


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_deferred_interrupt_takes_sigint_and_sigterm_and_restores_the_handlers():
    from pathcl.train.interrupts import DeferredInterrupt

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for signum in (signal.SIGINT, signal.SIGTERM):
        with pytest.raises(KeyboardInterrupt) as err:
            with DeferredInterrupt() as interrupt:
                os.kill(os.getpid(), signum)
                time.sleep(0.05)  # the handler runs here and only sets the flag
                assert interrupt.requested and interrupt.signum == signum
                raise KeyboardInterrupt  # what the trainer does at the batch boundary
        assert err.value.signum == signum
        assert {s: signal.getsignal(s) for s in before} == before


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_once_a_sweep_worker_acts_on_its_first_signal_only():
    """A sweep passes its signal on to workers that may have had it already (Ctrl-C reaches the process group):
    the copy must not count as a second signal, which interrupts at once, mid-batch."""
    from pathcl.train.interrupts import DeferredInterrupt, SigtermAsInterrupt

    with SigtermAsInterrupt(grace_s=None, once=True) as guard:
        with DeferredInterrupt() as interrupt:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            os.kill(os.getpid(), signal.SIGTERM)  # the sweep's copy
            time.sleep(0.05)
        assert interrupt.requested and interrupt.signum == signal.SIGINT
        os.kill(os.getpid(), signal.SIGTERM)  # outside the trainer's block: still only the first acts
        time.sleep(0.05)
    assert guard.kept is None
    with pytest.raises(KeyboardInterrupt):  # a later command acts on every signal again
        with SigtermAsInterrupt(grace_s=None):
            with DeferredInterrupt():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_a_signal_swallowed_by_a_gc_callback_still_ends_the_command(capsys):
    """CI saw SIGTERM land in JAX's GC callback during start-up: Python printed "Exception ignored" and the
    run went on to the end with exit 0. The record of the signal must survive and end the command."""
    import gc

    from pathcl.train.interrupts import DeferredInterrupt, SigtermAsInterrupt, pending, raise_pending

    def callback(phase, info):
        if phase == "start":
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler runs inside the callback, whose exception Python cannot raise

    with pytest.raises(KeyboardInterrupt) as err:
        with SigtermAsInterrupt():
            gc.callbacks.append(callback)
            try:
                gc.collect()
            finally:
                gc.callbacks.remove(callback)
            assert pending() == signal.SIGTERM  # swallowed, but recorded
            with DeferredInterrupt() as interrupt:  # a trainer entered after it sees it as requested
                assert interrupt.requested and interrupt.signum == signal.SIGTERM
            raise_pending()
    assert err.value.signum == signal.SIGTERM
    assert pending() is None  # the record ends with the command
    assert "Exception ignored" not in capsys.readouterr().err


def test_sigterm_ends_a_long_leaper_evaluation_within_seconds(tmp_path, monkeypatch):
    """Issue 16 item 7: the scripted planner's evaluation runs for minutes in compiled chunks; SIGTERM used to wait
    for the whole compiled loop. It now ends the command within a chunk, with exit 143 and nothing written."""
    log = tmp_path / "eval.log"
    env = {**os.environ, "PATHCL_LEAPER_PROGRESS_EVERY_S": "0"}  # a progress line after every chunk
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "pathcl.cli", "eval", "--env", "leaper", "--policy", "scripted",
                                 "--json"], stdout=f, stderr=subprocess.STDOUT, env=env)
    # a progress line ("N/M episodes"): compiled, and inside the chunked loop
    _wait_for(lambda: re.search(r"leaper evaluation \(scripted\): \d+/\d+ episodes", log.read_text()), proc,
              "the first progress line")
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    code, text = _finish(proc, log)
    assert code == 128 + signal.SIGTERM, text
    assert time.monotonic() - sent < 20, "the evaluation did not stop within a chunk"
    assert "pathcl: interrupted (SIGTERM)" in text and '"generalization"' not in text


def test_sigterm_during_compilation_ends_the_leaper_evaluation_within_10_s(tmp_path):
    """Issue 25 item 6: SIGTERM during the first XLA compilation waited for it (33 s). The command prints a line
    before compiling; a signal a few seconds later (tracing or compiling: either way) ends it within 10 s."""
    log = tmp_path / "eval.log"
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "pathcl.cli", "eval", "--env", "leaper", "--policy", "scripted",
                                 "--json"], stdout=f, stderr=subprocess.STDOUT)
    _wait_for(lambda: "leaper evaluation (scripted) started" in log.read_text(), proc, "the start line")
    time.sleep(3)  # into tracing or compiling the planner's loop
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    code, text = _finish(proc, log)
    assert code == 128 + signal.SIGTERM, text
    assert time.monotonic() - sent < 10, text
    assert "pathcl: interrupted (SIGTERM)" in text and '"generalization"' not in text


# The main thread blocks both signals and sleeps in C, as if inside an XLA compilation: Python's handler cannot
# run until the call returns. The kernel hands the signal to the other thread, where Python's C-level handler
# writes the wakeup pipe, as it would on the main thread in the middle of a compilation.
_STUCK_IN_C = """
import contextlib, ctypes, signal, sys
from pathcl.train import interrupts
sleep = ctypes.CDLL(None).sleep
try:
    with interrupts.SigtermAsInterrupt():
        interrupts.keep("the checkpoint of PPO update 7 in somewhere/ckpt")
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
        with interrupts.writing() if sys.argv[1] == "write" else contextlib.nullcontext():
            print("ready", flush=True)
            sleep(int(sys.argv[2]))
            print("write done", flush=True)
        sleep(60)
        print("not interrupted", flush=True)
except KeyboardInterrupt as err:  # the graceful path, as the CLI takes it
    print("handled in Python", file=sys.stderr, flush=True)
    sys.exit(128 + err.signum)
"""


def _signal_stuck(script: Path, signum: int, *args: str) -> tuple[subprocess.CompletedProcess, float]:
    """Run ``script`` and send ``signum`` once it is in its C call; ``(result, seconds from signal to exit)``. On
    a loaded machine the signal can still beat the script into the call (then Python handles it at once): try
    again, at most 3 times."""
    for _ in range(3):
        proc = subprocess.Popen([sys.executable, str(script), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        assert proc.stdout.readline() == "ready\n"
        time.sleep(1.0)  # into the C call
        sent = time.monotonic()
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=TIMEOUT_S)
        took = time.monotonic() - sent
        if not (err.startswith("handled in Python") and took < 1.0):
            break
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err), took


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_command_stuck_in_a_c_call_ends_after_the_grace_period_saying_what_is_kept(tmp_path, signum):
    from pathcl.train.interrupts import GRACE_S

    script = tmp_path / "stuck.py"
    script.write_text(_STUCK_IN_C)
    proc, took = _signal_stuck(script, signum, "none", "60")
    out, err = proc.stdout, proc.stderr
    assert proc.returncode == 128 + signum, err
    assert GRACE_S - 0.5 < took < 10, took
    name = signal.Signals(signum).name
    assert err.startswith(f"pathcl: interrupted ({name}): not stopped {GRACE_S:g} s later"), err
    assert err.rstrip().endswith("Kept: the checkpoint of PPO update 7 in somewhere/ckpt"), err
    assert out == ""  # still in the C call when it ended


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_the_hard_exit_waits_for_a_write_under_way(tmp_path):
    from pathcl.train.interrupts import GRACE_S, WRITE_WAIT_S

    script = tmp_path / "stuck.py"
    script.write_text(_STUCK_IN_C)
    write_s = int(GRACE_S) + 2  # ends after the grace period, within the wait for writes
    assert write_s < GRACE_S + WRITE_WAIT_S
    proc, took = _signal_stuck(script, signal.SIGTERM, "write", str(write_s))
    out, err = proc.stdout, proc.stderr
    # once the write is over, the main thread runs Python again: the graceful path or the hard exit, whichever
    # comes first, but never before the write ends (write_s after "ready", 1 s before the signal)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "not interrupted" not in out
    assert write_s - 1.5 < took < 10, took


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_the_watchdog_is_disarmed_when_the_command_ends():
    import threading

    from pathcl.train.interrupts import SigtermAsInterrupt

    with pytest.raises(KeyboardInterrupt):
        with SigtermAsInterrupt(grace_s=0.2):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
    time.sleep(0.5)  # past the grace period: this process (pytest) is still alive
    assert not any(t.name == "pathcl-signal-watchdog" for t in threading.enumerate())
    assert signal.set_wakeup_fd(-1) == -1  # the wakeup fd is restored too


_FORKED_CHILD_GETS_SIGTERM = """
import os, signal, time
from pathcl.train import interrupts
with interrupts.SigtermAsInterrupt(grace_s=0.5):
    pid = os.fork()
    if pid == 0:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1)
        except KeyboardInterrupt:
            pass
        os._exit(0)
    os.waitpid(pid, 0)
    time.sleep(2)  # well past the grace period
print("parent alive", flush=True)
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="fork")
def test_a_forked_childs_signal_does_not_end_the_parent(tmp_path):
    script = tmp_path / "fork.py"
    script.write_text(_FORKED_CHILD_GETS_SIGTERM)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert out.returncode == 0 and out.stdout == "parent alive\n", out.stderr
