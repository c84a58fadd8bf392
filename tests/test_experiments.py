"""Sweeps (grid, schema, local and Ray backends, locking, resume), reports (against hand computations),
the paper sweeps, and one real end-to-end tiny sweep with the maze trainer."""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from pathcl.experiments import paper_sweeps, report, reproduce, sweep
from pathcl.registry import get_env

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = ("NineRooms", "Maze", "Labyrinth")


# --- a stub with train_run's signature and run-directory contract ---------------------------------------
def stub_train_run(env, curriculum, updates, seed, out, preset="cpu", overrides=None, resume=False,
                   eval_interval=None, progress=True):
    """Writes config.json / metrics.jsonl / eval/update_<N>.json / ckpt/ like the real trainer, fast.

    Refuses a non-empty directory unless resuming, like pathcl.train.rundir.RunDir.open. Values depend on
    (seed, curriculum, update) only, so a resumed run equals an uninterrupted one. ``STUB_CRASH_AT=<u>``
    kills the process (os._exit) at update u of a fresh run; ``overrides={"fail": True}`` raises.
    """
    out = Path(out)
    overrides = dict(overrides or {})
    if overrides.get("fail"):
        raise ValueError("stub: asked to fail")
    ckpt = out / "ckpt" / "state.json"
    if resume:
        start = json.loads(ckpt.read_text())["update"]
    else:
        if out.exists() and any(out.iterdir()):
            raise FileExistsError(f"run directory {out} already exists and is not empty")
        out.mkdir(parents=True, exist_ok=True)
        (out / "ckpt").mkdir()
        (out / "eval").mkdir()
        start = 0
    config = {"env": env, "curriculum": curriculum, "seed": seed, "updates": updates, "preset": preset,
              "curriculum_hparams": overrides}
    (out / "config.json").write_text(json.dumps({"config": config, "pathcl_version": "0.1.0"}))
    every = eval_interval or updates
    for u in range(start + 1, updates + 1):
        if os.environ.get("STUB_CRASH_AT") == str(u) and not resume:
            os._exit(3)
        r = np.random.default_rng([seed, zlib.crc32(curriculum.encode()), u])
        with open(out / "metrics.jsonl", "a") as fh:
            fh.write(json.dumps({"update": u, "env_steps": 100 * u, "mean_return": float(r.random()),
                                 "level_blocks": float(u), "level_shortest_path": float(5 * r.random())}) + "\n")
        if u % every == 0 or u == updates:
            rates = {name: float(r.random()) for name in LAYOUTS}
            (out / "eval" / f"update_{u}.json").write_text(json.dumps({
                "update": u, "env": env,
                "robustness": {"solved_rate": rates, "mean_solved_rate": float(np.mean(list(rates.values())))},
                "generalization": {"solved_rate": float(r.random()), "mean_return": float(r.random())}}))
        ckpt.write_text(json.dumps({"update": u}))
        print(f"stub update {u}/{updates}", flush=True)
    return out


def stub_train_run_from(env, curriculum, updates, seed, out, preset="cpu", overrides=None, resume=False,
                        eval_interval=None, progress=True, init_from=None):
    """The stub, plus ``init_from`` (a dependent run): records where it started from in ``started_from.json``."""
    out = stub_train_run(env, curriculum, updates, seed, out, preset, overrides, resume, eval_interval, progress)
    if init_from is not None:
        parent = Path(init_from["run_dir"])
        assert (parent / "done.json").is_file()  # the parent finished before the dependent run started
        (out / "started_from.json").write_text(json.dumps({"run": parent.name, "update": init_from["update"]}))
    return out


def _cfg(tmp_path: Path, **extra) -> sweep.SweepConfig:
    data = {"sweep": {"name": "t", "env": "maze", "curricula": ["dr", "path"], "seeds": 2, "updates": 6,
                      "eval_interval": 3, "run_fn": "test_experiments:stub_train_run", **extra.pop("sweep", {})},
            **extra}
    return sweep.parse_config(data, "test")


def _tree(root: Path) -> dict[str, str]:
    """Relative path -> content of every trainer/report file (no logs, locks or wall-clock files)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name not in ("log.txt", "done.json") and not p.name.startswith("sweep-"):
            out[str(p.relative_to(root))] = p.read_text() if p.suffix in (".json", ".jsonl", ".md", ".tex") else ""
    return out


# --- config schema ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("patch, message", [
    ({"sweeps": {}}, "unknown key(s) sweeps in the top level; allowed: overrides, sweep, trainer, variant"),
    ({"sweep": {"curriculum": "dr"}}, "unknown key(s) curriculum in [sweep]; allowed: cpus_per_run, curricula"),
    ({"sweep": {"curricula": ["dr", "nope"]}}, "unknown curricula 'nope'; allowed: path, path-random"),
    ({"sweep": {"env": "atari"}}, "unknown env 'atari'; allowed: maze, bipedal"),
    ({"sweep": {"seeds": [0, 0]}}, "seeds lists a seed twice"),
    ({"sweep": {"updates": 0}}, "updates must be an integer >= 1"),
    ({"sweep": {"preset": "gpu"}}, "unknown trainer preset 'gpu'; allowed: paper, cpu"),
    ({"sweep": {"run_fn": "no colon"}}, "run_fn must be 'module:function'"),
    ({"variant": [{"label": "a b"}]}, "label must be '' or a word"),
    ({"variant": [{"label": "x", "color": 1}]}, "unknown key(s) color in [[variant]] #1"),
    ({"variant": [{"label": "x"}, {"label": "x"}]}, "give run(s) maze-dr-x-s0"),
    ({"overrides": {"nested": {"a": {"b": 1}}}}, "[overrides].nested.a must be a number"),
])
def test_bad_config_is_one_clear_error(tmp_path, patch, message):
    data = {"sweep": {"env": "maze", "curricula": ["dr", "path"], "seeds": 2, "updates": 4}}
    for k, v in patch.items():
        data[k] = {**data[k], **v} if k == "sweep" else v
    with pytest.raises(ValueError) as err:
        sweep.expand(sweep.parse_config(data, "bad.toml"))
    assert message in str(err.value)
    assert str(err.value).startswith("sweep config bad.toml") or "give run(s)" in message


def test_load_config_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        sweep.load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        sweep.load_config(bad)


def test_grid_expansion_names_overrides_and_variants():
    cfg = sweep.parse_config({
        "sweep": {"env": "maze", "curricula": ["dr", "path"], "seeds": [3, 5], "updates": 10},
        "overrides": {"eps_p": 25},
        "variant": [{"label": ""}, {"label": "es-none", "curricula": ["path"], "updates": 4,
                                    "overrides": {"eps_es": "none"}}]}, "t")
    specs = {s.name: s for s in sweep.expand(cfg)}
    assert sorted(specs) == ["maze-dr-s3", "maze-dr-s5", "maze-path-es-none-s3", "maze-path-es-none-s5",
                             "maze-path-s3", "maze-path-s5"]
    s = specs["maze-path-es-none-s5"]
    assert (s.overrides, s.updates, s.seed, s.label) == ({"eps_p": 25, "eps_es": None}, 4, 5, "es-none")
    assert specs["maze-dr-s3"].overrides == {"eps_p": 25} and specs["maze-dr-s3"].updates == 10


def test_example_tiny_toml_parses():
    cfg = sweep.load_config(ROOT / "examples" / "sweeps" / "tiny.toml")
    assert len(sweep.expand(cfg)) == 4 and cfg.run_fn == sweep.DEFAULT_RUN_FN


# --- the sweep machinery, with the stub -----------------------------------------------------------------------
def test_local_sweep_runs_skips_and_reports_failures(tmp_path):
    cfg = _cfg(tmp_path, variant=[{"label": ""}, {"label": "bad", "curricula": ["path"], "overrides": {"fail": True},
                                                  "display": "PATH (broken)"}])
    out = sweep.run_sweep(cfg, tmp_path / "root", stream=None)
    status = {o.name: o.status for o in out}
    assert status == {"maze-dr-s0": "done", "maze-dr-s1": "done", "maze-path-s0": "done", "maze-path-s1": "done",
                      "maze-path-bad-s0": "failed", "maze-path-bad-s1": "failed"}
    bad = next(o for o in out if o.name == "maze-path-bad-s0")
    assert bad.error == "ValueError: stub: asked to fail"
    assert "stub: asked to fail" in Path(bad.log).read_text()  # failed before its directory existed
    assert not (tmp_path / "root" / "maze-path-bad-s0").exists()
    run = tmp_path / "root" / "maze-dr-s1"
    assert {p.name for p in run.iterdir()} >= {"config.json", "metrics.jsonl", "eval", "ckpt", "log.txt",
                                              "run.json", "done.json"}
    log = (run / "log.txt").read_text()
    assert "stub update 6/6" in log and "maze-dr-s1 done" in log
    assert not list((tmp_path / "root").glob("*.lock"))
    before = _tree(tmp_path / "root")
    again = sweep.run_sweep(_cfg(tmp_path), tmp_path / "root", stream=None)
    assert [o.status for o in again] == ["skipped"] * 4
    assert _tree(tmp_path / "root") == before


def test_killed_run_resumes_from_its_checkpoint(tmp_path, monkeypatch):
    monkeypatch.setenv("STUB_CRASH_AT", "4")
    cfg = _cfg(tmp_path, sweep={"curricula": ["dr"], "seeds": [0]})
    out = sweep.run_sweep(cfg, tmp_path / "root", stream=None)
    assert out[0].status == "failed" and "exit code 3" in out[0].error
    run = tmp_path / "root" / "maze-dr-s0"
    assert [json.loads(x)["update"] for x in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3]
    assert [p.state for p in sweep.plan(cfg, tmp_path / "root")] == ["resume"]
    monkeypatch.delenv("STUB_CRASH_AT")
    assert sweep.run_sweep(cfg, tmp_path / "root", stream=None)[0].status == "done"
    assert [json.loads(x)["update"] for x in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3, 4, 5, 6]
    assert "resumed" in (run / "log.txt").read_text()
    # the resumed run equals an uninterrupted one
    stub_train_run("maze", "dr", 6, 0, tmp_path / "ref", eval_interval=3)
    assert (run / "eval" / "update_6.json").read_text() == (tmp_path / "ref" / "eval" / "update_6.json").read_text()


# A run function whose main thread sits in a C call with the signals blocked at update STUB_STICK_AT of a fresh run,
# as in an XLA compilation (Python's handler cannot run); its checkpoint (ckpt/latest.npz) holds only the counters.
_STICKY_RUN = """
import ctypes, json, os, signal
from pathlib import Path
import numpy as np
from pathcl.train import interrupts
from pathcl.train.rundir import CHECKPOINT_NAME, checkpoint_update, write_atomic

def run(env, curriculum, updates, seed, out, preset="cpu", overrides=None, resume=False, eval_interval=None):
    out = Path(out)
    start = checkpoint_update(out / "ckpt") if resume else 0
    (out / "ckpt").mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({"config": {"env": env, "curriculum": curriculum, "seed": seed,
                                                           "updates": updates, "preset": preset},
                                                "pathcl_version": "0.1.0"}))
    for u in range(start + 1, updates + 1):
        if str(u) == os.environ.get("STUB_STICK_AT") and not resume:
            print("stub: compiling", flush=True)
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
            ctypes.CDLL(None).sleep(120)
        with open(out / "metrics.jsonl", "a") as fh:
            fh.write(json.dumps({"update": u}) + "\\n")
        meta = np.frombuffer(json.dumps({"counters": {"update": u}}).encode(), np.uint8)
        write_atomic(out / "ckpt" / CHECKPOINT_NAME, lambda fh: np.savez(fh, meta=meta), binary=True)
        interrupts.keep(f"the checkpoint of update {u} in {out / 'ckpt'}")
    return out
"""


def _sticky_sweep(tmp_path: Path, stick: int | None) -> tuple[subprocess.Popen, Path, Path]:
    """``pathcl sweep`` of the sticky run function (dr, then path; one worker) as a process of its own, which a test
    can signal; (process, its output, the sweep root)."""
    (tmp_path / "sticky_run.py").write_text(_STICKY_RUN)
    config = tmp_path / "sticky.toml"
    config.write_text('[sweep]\nname = "sticky"\nenv = "maze"\ncurricula = ["dr", "path"]\nseeds = 1\n'
                      'updates = 4\nrun_fn = "sticky_run:run"\njax_cache = false\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), *sys.path])}
    env.pop("STUB_STICK_AT", None)
    if stick is not None:
        env["STUB_STICK_AT"] = str(stick)
    out = tmp_path / f"sweep-{len(list(tmp_path.glob('sweep-*.log')))}.log"
    with open(out, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "pathcl", "sweep", str(config), "--out", str(tmp_path / "root"),
                                 "--workers", "1"], stdout=fh, stderr=subprocess.STDOUT, env=env)
    return proc, out, tmp_path / "root"


def _compiling_worker(proc: subprocess.Popen, log: Path) -> int:
    """The pid of the sweep's worker once it is in its C call (its log says so, then a second more)."""
    import time

    deadline = time.monotonic() + 300
    while not (log.is_file() and "stub: compiling" in log.read_text()):
        assert proc.poll() is None and time.monotonic() < deadline, "the worker never reached its C call"
        time.sleep(0.05)
    time.sleep(1.0)
    return int(re.search(r" pid (\d+)", log.read_text()).group(1))


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_sigterm_to_the_sweep_during_a_workers_compilation_ends_it_within_10_s_and_the_run_resumes(tmp_path):
    """Issue 25 item 6: the sweep passes the signal on; the worker's own watchdog ends it 5 s later, its checkpoint
    kept; the sweep waits for it (its watchdog used to cut the wait at 5 s saying "Kept: nothing"), starts no new
    run and its last line says what each stopped run keeps."""
    import signal
    import time

    proc, out, root = _sticky_sweep(tmp_path, stick=3)
    worker = _compiling_worker(proc, root / "maze-dr-s0" / "log.txt")
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=60)
    took = time.monotonic() - sent
    text = out.read_text()
    assert code == 128 + signal.SIGTERM, text
    assert took < 10, (took, text)
    assert text.rstrip().splitlines()[-1] == (
        f"pathcl: interrupted (SIGTERM). Kept: maze-dr-s0 at its checkpoint of update 2; the same sweep command "
        f"(--out {root}) resumes it"), text
    assert "exiting now. Kept: the checkpoint of update 2" in (root / "maze-dr-s0" / "log.txt").read_text()
    with pytest.raises(ProcessLookupError):
        os.kill(worker, 0)
    assert not (root / "maze-path-s0").exists() and not list(root.glob("*.lock"))
    proc, out, root = _sticky_sweep(tmp_path, stick=None)
    assert proc.wait(timeout=300) == 0, out.read_text()
    run = root / "maze-dr-s0"
    assert [json.loads(x)["update"] for x in (run / "metrics.jsonl").read_text().splitlines()] == [1, 2, 3, 4]
    assert "maze-dr-s0 resumed" in (run / "log.txt").read_text()


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_a_worker_stopped_by_its_own_sigterm_starts_no_new_run(tmp_path):
    """The signal reached the worker alone: it ends (its watchdog, 5 s later), the sweep starts nothing more and
    says what is kept and what did not start."""
    import signal

    proc, out, root = _sticky_sweep(tmp_path, stick=3)
    os.kill(_compiling_worker(proc, root / "maze-dr-s0" / "log.txt"), signal.SIGTERM)
    assert proc.wait(timeout=120) == 1, out.read_text()
    text = out.read_text()
    assert "sweep: maze-dr-s0 interrupted by SIGTERM: no new run starts; kept: maze-dr-s0 at its checkpoint of " \
           "update 2" in text, text
    assert "1 interrupted, 1 not started" in text and "maze-path-s0: not started: maze-dr-s0 was interrupted" in text
    assert not (root / "maze-path-s0").exists()


def test_a_longer_budget_extends_finished_runs(tmp_path):
    cfg = _cfg(tmp_path, sweep={"curricula": ["path"], "seeds": [1], "updates": 3})
    sweep.run_sweep(cfg, tmp_path / "root", stream=None)
    longer = _cfg(tmp_path, sweep={"curricula": ["path"], "seeds": [1], "updates": 6})
    assert [(p.state, p.at) for p in sweep.plan(longer, tmp_path / "root")] == [("resume", 3)]
    assert sweep.run_sweep(longer, tmp_path / "root", stream=None)[0].status == "done"
    assert sorted(report.read_evals(tmp_path / "root" / "maze-path-s1")) == [3, 6]


def test_locks_keep_two_sweeps_apart_and_stale_locks_are_broken(tmp_path):
    root = tmp_path / "root"
    root.mkdir()
    cfg = _cfg(tmp_path, sweep={"curricula": ["dr"], "seeds": [0, 1]})
    held = sweep.RunLock(root / "maze-dr-s0.lock")
    assert held.acquire()  # a live holder: this very process
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (root / "maze-dr-s1.lock").write_text(json.dumps({"host": os.uname().nodename, "pid": dead.pid}))
    out = {o.name: o for o in sweep.run_sweep(cfg, root, stream=None)}
    assert out["maze-dr-s0"].status == "locked" and f"pid {os.getpid()}" in out["maze-dr-s0"].error
    assert not (root / "maze-dr-s0").exists()
    assert out["maze-dr-s1"].status == "done"  # the stale lock was broken
    assert not (root / "maze-dr-s1.lock").exists() and (root / "maze-dr-s0.lock").exists()
    assert sweep.summarize(list(out.values()), root, stream=open(os.devnull, "w")) == 1
    held.release()
    assert not (root / "maze-dr-s0.lock").exists()


def test_dependent_runs_start_from_their_parent_or_are_blocked(tmp_path):
    variants = [{"label": "", "curricula": ["path"]},
                {"label": "from-path", "curricula": ["path-random"], "init_from": {"curriculum": "path", "update": 3}},
                {"label": "bad", "curricula": ["path"], "overrides": {"fail": True}},
                {"label": "from-bad", "curricula": ["path-random"],
                 "init_from": {"curriculum": "path", "label": "bad", "update": 3}}]
    cfg = _cfg(tmp_path, sweep={"curricula": ["path", "path-random"], "seeds": [0],
                                "run_fn": "test_experiments:stub_train_run_from"}, variant=variants)
    out = {o.name: o for o in sweep.run_sweep(cfg, tmp_path / "root", stream=None)}
    assert {k: o.status for k, o in out.items()} == {"maze-path-s0": "done", "maze-path-random-from-path-s0": "done",
                                                     "maze-path-bad-s0": "failed",
                                                     "maze-path-random-from-bad-s0": "blocked"}
    started = json.loads((tmp_path / "root" / "maze-path-random-from-path-s0" / "started_from.json").read_text())
    assert started == {"run": "maze-path-s0", "update": 3}
    assert "parent run maze-path-bad-s0" in out["maze-path-random-from-bad-s0"].error
    no_init = _cfg(tmp_path, variant=variants[:2], sweep={"curricula": ["path", "path-random"]})
    with pytest.raises(ValueError, match="lacks parameter.*init_from"):
        sweep.run_sweep(no_init, tmp_path / "other", stream=None)


def test_the_grid_keeps_its_order_with_each_dependent_run_after_its_parent(tmp_path):
    # the variants list the dependent runs first; each moves to right after its parent, the rest keep their order
    variants = [{"label": "b", "curricula": ["path"], "init_from": {"curriculum": "path-random", "update": 3}},
                {"label": "", "curricula": ["path-random"]}, {"label": "", "curricula": ["dr"]}]
    cfg = sweep.parse_config({"sweep": {"name": "x", "env": "maze", "curricula": ["path", "path-random", "dr"],
                                        "seeds": [0, 1], "updates": 4}, "variant": variants}, "x")
    assert [s.name for s in sweep.expand(cfg)] == [
        "maze-path-random-s0", "maze-path-b-s0", "maze-path-random-s1", "maze-path-b-s1", "maze-dr-s0", "maze-dr-s1"]


def test_conflicting_or_incompatible_run_dirs_are_refused_untouched(tmp_path):
    root = tmp_path / "root"
    cfg = _cfg(tmp_path, sweep={"curricula": ["dr"], "seeds": [0]})
    sweep.run_sweep(cfg, root, stream=None)
    before = _tree(root)
    other = _cfg(tmp_path, sweep={"curricula": ["dr"], "seeds": [0]}, overrides={"eps_p": 3})
    with pytest.raises(ValueError, match=r"holds another configuration \(overrides: \{\} there"):
        sweep.run_sweep(other, root, stream=None)
    config = root / "maze-dr-s0" / "config.json"
    config.write_text(config.read_text().replace('"0.1.0"', '"7.2.0"'))
    with pytest.raises(ValueError, match="written by pathcl 7.2.0, incompatible"):
        sweep.run_sweep(cfg, root, stream=None)
    with pytest.raises(ValueError, match="written by pathcl 7.2.0, incompatible"):
        report.write_report([root], tmp_path / "rep")
    assert {k: v for k, v in _tree(root).items() if "config.json" not in k} == \
        {k: v for k, v in before.items() if "config.json" not in k}
    assert not (tmp_path / "rep").exists() or not any((tmp_path / "rep").iterdir())


def test_dry_run_writes_nothing_and_cli_functions(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    sweep.add_sweep_arguments(parser)
    toml = tmp_path / "s.toml"
    toml.write_text('[sweep]\nenv = "maze"\ncurricula = ["dr"]\nseeds = 2\nupdates = 2\n'
                    'run_fn = "test_experiments:stub_train_run"\n')
    args = parser.parse_args([str(toml), "--out", str(tmp_path / "root"), "--dry-run"])
    assert sweep.sweep_main(args) == 0
    assert not (tmp_path / "root").exists()
    assert "maze-dr-s1" in capsys.readouterr().out
    with pytest.raises(ValueError, match="unknown paper sweep 'mian'; allowed: main, components"):
        sweep.sweep_main(parser.parse_args(["--preset", "mian", "--out", str(tmp_path / "r")]))
    with pytest.raises(ValueError, match="either a sweep config file or --preset"):
        sweep.sweep_main(parser.parse_args(["--out", str(tmp_path / "r")]))
    with pytest.raises(ValueError, match="--address is only for --backend ray"):
        sweep.sweep_main(parser.parse_args([str(toml), "--out", str(tmp_path / "r"), "--address", "x:1"]))
    assert not (tmp_path / "r").exists()


def test_dry_run_needs_no_out_and_estimates_the_wall_time(tmp_path, capsys, monkeypatch):
    parser = argparse.ArgumentParser()
    sweep.add_sweep_arguments(parser)
    toml = tmp_path / "s.toml"
    toml.write_text('[sweep]\nenv = "maze"\ncurricula = ["dr", "path"]\nseeds = 2\nupdates = 100\n'
                    'preset = "cpu"\neval_interval = 50\nrun_fn = "test_experiments:stub_train_run"\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    assert sweep.sweep_main(parser.parse_args([str(toml), "--dry-run"])) == 0
    out = capsys.readouterr().out
    assert "maze-path-s1" in out and "4 runs, 4 to run (dry run: nothing written)" in out
    # 4 runs x (45 s start + 100 x 0.3 s + 3 evaluations x 5 s) / 2 at once = 180 s
    assert "estimated wall time: 0:03:00 with 2 runs at once (an estimate" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # nothing written
    with pytest.raises(ValueError, match="--out .* is required, except with --dry-run"):
        sweep.sweep_main(parser.parse_args([str(toml)]))


def test_unreachable_ray_address_is_one_error(tmp_path):
    pytest.importorskip("ray")
    with pytest.raises(ValueError, match="cannot reach the Ray cluster at 127.0.0.1:1"):
        sweep.run_sweep(_cfg(tmp_path), tmp_path / "root", backend="ray", address="127.0.0.1:1", stream=None)
    assert not (tmp_path / "root").exists()


@pytest.mark.slow  # ~30 s on a loaded 2-core CPU (pytest --durations), most of it Ray's start
def test_ray_backend_gives_the_same_runs_and_report(tmp_path):
    pytest.importorskip("ray")
    cfg = _cfg(tmp_path)
    local = sweep.run_sweep(cfg, tmp_path / "local", stream=None)
    remote = sweep.run_sweep(cfg, tmp_path / "ray", backend="ray", workers=2, stream=None)
    assert [o.status for o in local] == [o.status for o in remote] == ["done"] * 4
    assert _tree(tmp_path / "local") == _tree(tmp_path / "ray")
    report.write_report([tmp_path / "local"], tmp_path / "rep-local", reps=200, plots=False)
    report.write_report([tmp_path / "ray"], tmp_path / "rep-ray", reps=200, plots=False)
    for name in ("report.md", "tables.tex", "summary.json"):
        assert (tmp_path / "rep-local" / name).read_text() == (tmp_path / "rep-ray" / name).read_text()


# --- reports against hand computations ------------------------------------------------------------------------
def _fixture_run(root: Path, name: str, env: str, curriculum: str, seed: int, tasks: dict[str, float],
                 label: str = "", gen: dict | None = None, update: int = 10, metrics: list | None = None) -> None:
    d = root / name
    (d / "eval").mkdir(parents=True)
    (d / "config.json").write_text(json.dumps({"config": {"env": env, "curriculum": curriculum, "seed": seed,
                                                          "updates": update}, "pathcl_version": "0.1.0"}))
    if label:
        (d / "run.json").write_text(json.dumps({"label": label, "display": ""}))
    key = "solved_rate" if env == "maze" else "mean_return"
    (d / "eval" / f"update_{update}.json").write_text(json.dumps(
        {"update": update, "env": env, "robustness": {key: tasks}, "generalization": gen or {}}))
    (d / "metrics.jsonl").write_text("".join(json.dumps(m) + "\n" for m in (metrics or [])))


MAZE = {  # (curriculum, label) -> per seed, per task solved rates
    ("dr", ""): [[0.2, 0.5, 1.0], [0.4, 0.1, 0.9], [0.3, 0.3, 0.8]],
    ("path", ""): [[0.9, 1.0, 1.0], [0.7, 0.8, 1.0], [1.0, 0.6, 0.9]],
    ("path", "es0.5"): [[0.5, 0.5, 0.5], [0.6, 0.6, 0.6], [0.7, 0.7, 0.7]],
}


def _maze_fixture(root: Path) -> None:
    for (cur, label), rows in MAZE.items():
        for seed, row in enumerate(rows):
            name = f"maze-{cur}{'-' + label if label else ''}-s{seed}"
            _fixture_run(root, name, "maze", cur, seed, dict(zip(LAYOUTS, row, strict=True)), label,
                         gen={"solved_rate": 0.9 + 0.01 * seed, "mean_return": 0.5},
                         metrics=[{"update": u, "mean_return": 0.1 * u, "level_blocks": u + seed,
                                   "level_shortest_path": 2.0} for u in (5, 10)])


def test_report_numbers_equal_a_hand_computation(tmp_path):
    _maze_fixture(tmp_path / "runs")
    md = report.write_report([tmp_path / "runs"], tmp_path / "rep", reps=500)
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    table = summary["tables"]["tab:mg_envwise_solved"]
    assert table["cols"] == ["DR", "PATH", "PATH [es0.5]"]
    assert table["rows"] == [*LAYOUTS, "Mean (tasks)", "Mean (seeds)"]
    for j, key in enumerate(MAZE):
        x = np.array(MAZE[key])
        for t in range(3):
            cell = table["cells"][t][j]
            assert cell["mean"] == pytest.approx(x[:, t].mean())
            assert cell["se"] == pytest.approx(x[:, t].std(ddof=1) / np.sqrt(3))
        per_task = x.mean(axis=0)  # the paper's mean row: s.e. over tasks
        assert table["cells"][3][j]["mean"] == pytest.approx(per_task.mean())
        assert table["cells"][3][j]["se"] == pytest.approx(per_task.std(ddof=1) / np.sqrt(3))
        per_seed = x.mean(axis=1)
        assert table["cells"][4][j]["se"] == pytest.approx(per_seed.std(ddof=1) / np.sqrt(3))
    # bold: within one s.e. of the best mean (NineRooms: PATH 0.867 +- 0.088 is best; 0.6 and 0.3 are not)
    assert table["bold"][0] == [False, True, False]
    # Maze layout: PATH 0.8 +- 0.115 best; DR 0.3 no; es0.5 0.6 no (0.6 < 0.8 - 0.115)
    assert table["bold"][1] == [False, True, False]
    agg = {s["group"]: s for s in summary["aggregate"]["maze"]}
    for key, name in zip(MAZE, ["DR", "PATH", "PATH [es0.5]"], strict=True):
        x = np.array(MAZE[key])
        assert agg[name]["iqm"] == pytest.approx(stats.trim_mean(x.ravel(), 0.25))
        assert agg[name]["mean"] == pytest.approx(x.mean())
        lo, hi = agg[name]["iqm_ci"]
        assert lo <= agg[name]["iqm"] <= hi
    dr, path = np.array(MAZE[("dr", "")]), np.array(MAZE[("path", "")])
    hand = np.mean([np.mean([[float(a > b) + 0.5 * float(a == b) for b in dr[:, t]] for a in path[:, t]])
                    for t in range(3)])
    assert agg["DR"]["poi"] == pytest.approx(hand) and agg["DR"]["poi_ref"] == "PATH"
    gen = summary["tables"]["tab:mg_solved_rates"]
    assert gen["cells"][0][0]["mean"] == pytest.approx(0.91) and gen["cells"][0][0]["se"] == pytest.approx(
        np.std([0.9, 0.91, 0.92], ddof=1) / np.sqrt(3))
    text = md.read_text()
    assert "| NineRooms | 0.30 ± 0.06 | **0.87 ± 0.09** | 0.60 ± 0.06 |" in text
    assert "reference values from the paper" not in text.lower() and "(paper)" not in text
    tex = (tmp_path / "rep" / "tables.tex").read_text()
    assert r"$\mathbf{0.87 \pm 0.09}$" in tex and r"\label{tab:mg_envwise_solved}" in tex
    for png in ("maze_robustness.png", "maze_training.png", "maze_aggregate.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 1000
    assert not (tmp_path / "rep" / "maze_radar.png").exists()  # walker only
    with_paper = report.write_report([tmp_path / "runs"], tmp_path / "rep2", reps=100, paper=True, plots=False)
    assert "| NineRooms | 0.30 ± 0.06 | 1.00 ± 0.00 | 0.87 ± 0.09 | 1.00 ± 0.00 |" in with_paper.read_text()
    assert "Reference values from the paper (not results of these runs)" in with_paper.read_text()


def test_walker_report_uses_class_returns_normalized_scores_and_radar(tmp_path):
    classes = ("Basic", "PitGap")
    for cur, base in (("accel", 100.0), ("path", 200.0)):
        for seed in range(2):
            params = [[1.0, 2.0, 1.0, 0.5, 3.0], [9.0, 9.0, 4.0, 4.0, 8.0]]
            _fixture_run(tmp_path / "runs", f"bipedal-{cur}-s{seed}", "bipedal", cur, seed,
                         {c: base + 10 * i + seed for i, c in enumerate(classes)},
                         gen={"mean_return": base / 10, "solved_rate": 0.1, "solved": [True, False], "params": params},
                         metrics=[{"update": 10, "level_pit_gap_mean": 1.0 + seed, "mean_return": 5.0}])
    report.write_report([tmp_path / "runs"], tmp_path / "rep", reps=200)
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    t = summary["tables"]["tab:bw_envwise_returns"]
    assert t["rows"][:2] == list(classes) and t["cells"][0][1]["mean"] == pytest.approx(200.5)
    agg = {s["group"]: s for s in summary["aggregate"]["bipedal"]}
    assert agg["PATH"]["mean"] == pytest.approx(np.mean([(v + 100) / 400 for v in (200, 210, 201, 211)]))
    assert agg["ACCEL"]["poi"] == pytest.approx(1.0)
    for png in ("bipedal_radar.png", "bipedal_training.png", "bipedal_robustness.png"):
        assert (tmp_path / "rep" / png).exists()


def test_report_run_files_copies_each_runs_small_files_and_refuses_a_name_clash(tmp_path):
    _maze_fixture(tmp_path / "runs")
    (tmp_path / "runs" / "maze-dr-s0" / "ckpt").mkdir()
    (tmp_path / "runs" / "maze-dr-s0" / "ckpt" / "latest.npz").write_bytes(b"x")
    parser = argparse.ArgumentParser()
    report.add_report_arguments(parser)
    out = tmp_path / "published"
    assert report.report_main(parser.parse_args([str(tmp_path / "runs"), "--out", str(out), "--no-plots",
                                                 "--run-files"])) == 0
    names = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert sorted(p.name for p in (out / "runs").iterdir()) == names
    for name in names:  # byte for byte, and no checkpoint
        src, dst = tmp_path / "runs" / name, out / "runs" / name
        assert (dst / "config.json").read_bytes() == (src / "config.json").read_bytes()
        assert (dst / "metrics.jsonl").read_bytes() == (src / "metrics.jsonl").read_bytes()
        assert sorted(p.name for p in (dst / "eval").iterdir()) == sorted(p.name for p in (src / "eval").iterdir())
        assert not (dst / "ckpt").exists()
    # without the flag nothing is copied
    assert report.report_main(parser.parse_args([str(tmp_path / "runs"), "--out", str(tmp_path / "plain"),
                                                 "--no-plots"])) == 0
    assert not (tmp_path / "plain" / "runs").exists()
    # the same run name from two roots would overwrite one with the other
    other = tmp_path / "other"
    other.mkdir()
    (other / "maze-dr-s0").symlink_to(tmp_path / "runs" / "maze-dr-s0")
    with pytest.raises(ValueError, match="maze-dr-s0"):
        report.copy_run_files([tmp_path / "runs" / "maze-dr-s0", other / "maze-dr-s0"], tmp_path / "clash")


def test_report_says_where_paths_count_rule_would_have_switched_a_path_random_run(tmp_path):
    """PATH draws as PATH:Random until its switch, so a PATH:Random run's terminated paths at each switch check say
    exactly where PATH with its settings would have switched under the count rule."""
    hp = {"switch_after": 3, "switch_check_interval": 4}
    for seed, paths in enumerate(([0, 1, 3, 3, 5, 6], [0, 0, 1, 1, 2, 2])):  # at updates 2, 4, ..., 12
        name = f"maze-path-random-s{seed}"
        _fixture_run(tmp_path / "runs", name, "maze", "path-random", seed, dict.fromkeys(LAYOUTS, 0.5), update=12,
                     metrics=[{"update": 2 * (i + 1), "terminated_paths": n} for i, n in enumerate(paths)])
        cfg = json.loads((tmp_path / "runs" / name / "config.json").read_text())
        cfg["config"]["curriculum_hparams"] = hp
        (tmp_path / "runs" / name / "config.json").write_text(json.dumps(cfg))
    runs = report.read_runs([tmp_path / "runs"])
    # seed 0 has 3 paths at update 6, but the checks are at 4, 8, 12: it would switch at 8; seed 1 never does
    assert [report.count_rule_switch(r) for r in runs] == ["8", "none by 12"]
    lines = report.curriculum_settings_lines(report.group_runs(runs))
    assert "PATH's count rule met at" in lines[0]
    assert "| 8/none by 12 |" in lines[2]
    no_hp = report.read_runs([tmp_path / "runs" / "maze-path-random-s0"])[0]
    no_hp.config["curriculum_hparams"] = {}
    assert report.count_rule_switch(no_hp) == "-"
    # a report of other curricula has no such column
    _fixture_run(tmp_path / "others", "maze-dr-s0", "maze", "dr", 0, dict.fromkeys(LAYOUTS, 0.5))
    assert "count rule" not in report.curriculum_settings_lines(report.group_runs(report.read_runs(
        [tmp_path / "others"])))[0]


def _path_run(root: Path, name: str, hp: dict, paths: dict[int, int], switched_at: int | None = None) -> None:
    """A maze PATH run at the cpu budget (16 x 1600) with ``hp`` and these terminated paths per logged update."""
    metrics = [{"update": u, "terminated_paths": n,
                "curriculum": {"switched_at": switched_at if switched_at is not None and u >= switched_at else None}}
               for u, n in paths.items()]
    _fixture_run(root, name, "maze", "path", int(name[-1]), dict.fromkeys(LAYOUTS, 0.5), update=1600, metrics=metrics)
    cfg = json.loads((root / name / "config.json").read_text())
    cfg["config"].update(curriculum_hparams=hp, ppo={"num_workers": 16})
    (root / name / "config.json").write_text(json.dumps(cfg))


def test_count_rule_switch_of_path_runs_under_the_fraction_rule_and_after_a_switch(tmp_path):
    """A maze PATH run under ``switch_rule="fraction"`` never switches and has no T_switch of its own: the report
    reads the count rule's at the run's budget (16 x 1600: T_switch 8, a check every 80 updates, the values
    ``switch_rule="count"`` resolves). A PATH run that switched is read only up to its switch."""
    from pathcl.curricula import paper_hparams

    count = paper_hparams("minigrid", "path", batch_size=16, updates=1600, warn=False, switch_rule="count")
    assert (count["switch_after"], count["switch_check_interval"]) == (8, 80)
    never = {"switch_rule": "fraction", "switch_after": None, "switch_check_interval": 80}
    _path_run(tmp_path, "maze-path-s0", never, {80: 0, 120: 8, 160: 7, 240: 9, 320: 30})
    # under the count rule itself, switched at its check: the column repeats the switch
    _path_run(tmp_path, "maze-path-s1", {"switch_rule": "count", "switch_after": 8, "switch_check_interval": 80},
              {80: 3, 160: 8, 240: 12}, switched_at=160)
    # switched at 160 for another reason (a forced switch): paths counted after it are not PATH:Random's
    _path_run(tmp_path, "maze-path-s2", {"switch_after": 8, "switch_check_interval": 80}, {80: 3, 160: 5, 240: 20},
              switched_at=160)
    runs = report.read_runs([tmp_path])
    assert report.count_rule_settings(runs[0]) == (8, 80)
    assert report.count_rule_settings(runs[1]) == (8, 80)
    # seed 0 has 8 paths at update 120, but the checks are at 80, 160, 240: 7 at 160, 9 at 240
    assert [report.count_rule_switch(r) for r in runs] == ["240", "160", "none by 160"]
    lines = report.curriculum_settings_lines(report.group_runs(runs))
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    row = [c.strip() for c in lines[2].strip("|").split("|")]
    assert row[head.index("PATH's count rule met at")] == "240/160/none by 160"
    assert row[head.index("switch_rule")] == "fraction/count/-"
    # an environment this installation does not know: nothing to say, no error
    runs[0].env = "no-such-env"
    assert report.count_rule_settings(runs[0]) == (None, None)


def test_report_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        report.write_report([tmp_path / "nope"], tmp_path / "rep")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        report.write_report([tmp_path / "empty"], tmp_path / "rep")
    parser = argparse.ArgumentParser()
    report.add_report_arguments(parser)
    _maze_fixture(tmp_path / "runs")
    assert report.report_main(parser.parse_args([str(tmp_path / "runs"), "--out", str(tmp_path / "r"),
                                                 "--no-plots"])) == 0


def _saved_figures(monkeypatch):
    """Figures saved while the fixture is active (savefig writes nothing)."""
    from matplotlib.figure import Figure

    saved = []
    monkeypatch.setattr(Figure, "savefig", lambda self, path, **kw: saved.append(self) or Path(path).touch())
    return saved


def test_one_seed_reports_say_n_a_and_draw_single_points(tmp_path, capsys, monkeypatch):
    root = tmp_path / "runs"
    for cur, row in (("dr", [0.2, 0.5, 1.0]), ("path", [0.9, 1.0, 0.8])):  # one seed, one evaluation each
        _fixture_run(root, f"maze-{cur}-s0", "maze", cur, 0, dict(zip(LAYOUTS, row, strict=True)),
                     gen={"solved_rate": 0.5, "mean_return": 0.1}, metrics=[{"update": 10, "mean_return": 0.3}])
    figures = _saved_figures(monkeypatch)
    md = report.write_report([root], tmp_path / "rep", reps=50).read_text()
    assert "| NineRooms | 0.20 ± n/a | **0.90 ± n/a** |" in md and "± 0.00" not in md
    assert report.NA_NOTE in md
    assert "[n/a]" in md and "one run, no confidence interval" in md
    tex = (tmp_path / "rep" / "tables.tex").read_text()
    assert r"$0.20$ (n/a)" in tex and r"\pm 0.00" not in tex
    assert capsys.readouterr().err == ""  # same budgets: no warning
    curves = figures[0]  # robustness over training: one evaluation per run is one marker, not empty axes
    drawn = [line for line in curves.axes[0].get_lines() if len(line.get_xdata()) == 1]
    assert len(drawn) == 2 and all(line.get_marker() == "o" for line in drawn)


def test_report_warns_on_different_budgets_and_skips_what_is_not_a_run(tmp_path, capsys):
    root = tmp_path / "runs"
    _fixture_run(root, "maze-dr-s0", "maze", "dr", 0, dict(zip(LAYOUTS, [0.2, 0.5, 1.0], strict=True)), update=10)
    _fixture_run(root, "maze-path-s0", "maze", "path", 0, dict(zip(LAYOUTS, [0.9, 1.0, 0.8], strict=True)),
                 update=20)
    (root / "sweep.json").write_text("{}")  # what a shell glob over a sweep root also matches
    (root / "report").mkdir()
    md = report.write_report(sorted(root.iterdir()), tmp_path / "rep", plots=False).read_text()
    err = capsys.readouterr().err
    assert "skipping what is not a run directory" in err and "sweep.json" in err and "report" in err
    assert "different budgets (workers x updates): ? x 10 (DR s0); ? x 20 (PATH s0)" in err
    assert "**Warning:** the maze runs compared have different budgets" in md and "2 runs in 2 groups" in md
    with pytest.raises(FileNotFoundError, match="none of the 2 paths"):
        report.write_report([root / "sweep.json", root / "report"], tmp_path / "rep2")


def test_layout_pictures_say_what_the_frame_colour_means(tmp_path, monkeypatch):
    from pathcl.envs.maze.render import save_layout_grid
    from pathcl.envs.maze.suites import robustness_layouts

    figures = _saved_figures(monkeypatch)
    levels = list(robustness_layouts().values())[:2]
    save_layout_grid(levels, ["a", "b"], [True, False], tmp_path / "a.png")
    save_layout_grid(levels, ["a", "b"], [True, False], tmp_path / "b.png", caption="frame: green = rate >= 0.5")
    assert [f.texts[0].get_text() for f in figures] == ["frame: green = solved, red = failed",
                                                        "frame: green = rate >= 0.5"]


# --- paper sweeps --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scale", paper_sweeps.SCALES)
def test_paper_sweeps_parse_and_have_the_paper_structure(scale):
    n = {}
    for name in paper_sweeps.PAPER_SWEEPS:
        specs = sweep.expand(sweep.parse_config(paper_sweeps.paper_sweep(name, scale, "maze"), name))
        n[name] = specs
    full = 20_000 if scale == "paper" else get_env("maze").sweep.cpu_updates
    assert len(n["main"]) == 20 and {s.updates for s in n["main"]} == {full}
    # the paper's "PLR" is Robust PLR (pathcl.experiments.paper_numbers); no budget overrides: the rule resolves them;
    # PATH switches where the paper's did (switch_rule "fraction": on the maze, never), in every paper sweep
    assert {s.curriculum for s in n["main"]} == {"dr", "robust-plr", "accel", "path"}
    assert [s.curriculum for s in n["main"] if s.seed == 0] == ["dr", "robust-plr", "accel", "path"]  # the order
    assert all(s.overrides == ({"switch_rule": "fraction"} if s.curriculum == "path" else {}) for s in n["main"])
    family = ("path", "path-random", "path-active")
    assert all(s.overrides.get("switch_rule") == "fraction" for specs in n.values() for s in specs
               if s.curriculum in family)
    assert {s.curriculum for s in n["perturbation"]} == {"dr", "robust-plr", "accel", "path"}
    assert "plr" not in {s.curriculum for s in n["short-horizon"]}
    assert len(n["components"]) == 15
    assert len(n["early-stop"]) == 25
    es = {s.label: s.overrides for s in n["early-stop"] if s.seed == 0}
    assert es["esnone-p25"]["eps_es"] is None and es["es0.7-p38"]["eps_p"] == 38
    assert es["es0.5-p25"]["switch_check_interval"] == int(full * 0.4)
    pert = {s.label: s for s in n["perturbation"] if s.seed == 0 and s.curriculum == "path"}
    assert {s.trainer.get("p_perturb") for s in pert.values()} == {None, 0.1, 0.3, 0.5}
    assert {s.updates for s in n["perturbation"]} == {full // 2}
    assert all(s.overrides["switch_check_interval"] == full // 4 for s in pert.values())
    short = n["short-horizon"]
    assert len(short) == 30 and {s.updates for s in short} == {full // 2}
    assert all(s.eval_interval <= full // 4 and (full // 2) % s.eval_interval == 0 for s in short)
    # the paper's 5k column at the paper's data budget at both scales; PATH = PATH:Random there (not run)
    five = n["short-horizon-5k"]
    assert len(five) == 15 and {s.updates for s in five} == {5000} and {s.eval_interval for s in five} == {1000}
    assert {s.curriculum for s in five} == {"dr", "robust-plr", "accel", "path-active", "path-random"}
    assert all(s.eval_episodes is None and s.eval_layouts is None for s in five)
    assert all(s.overrides == ({"switch_rule": "fraction"} if s.curriculum in family else {}) for s in five)
    # the student's PPO settings for every curriculum; Robust PLR and ACCEL replay per episode, as dcd's runner
    ppo = {"ppo": {"num_workers": 32, "lr": 1e-4}} if scale == "cpu" else {}
    assert all(s.trainer == ({**ppo, "replay_mode": "episode"} if s.curriculum in ("robust-plr", "accel") else ppo)
               for s in five)
    # the whole shortened-horizon table at 10k: PATH branches from PATH:Random at its forced switch (5k)
    ten = n["short-horizon-10k"]
    assert len(ten) == 18 and {s.updates for s in ten} == {10_000} and {s.eval_interval for s in ten} == {1000}
    path = [s for s in ten if s.curriculum == "path"]
    assert [s.init_from for s in path] == [f"maze-path-random-s{i}" for i in range(3)]
    assert all(s.init_update == 5000 and s.overrides == {"switch_rule": "fraction", "switch_after": 0,
                                                         "switch_check_interval": 5000} for s in path)
    # the two-phase claim's runs first, each PATH branch right after the PATH:Random runs it starts from
    assert [s.curriculum for s in ten][::3] == ["path-random", "path", "path-active", "dr", "robust-plr", "accel"]
    assert {s.name: s.trainer for s in ten if s.seed == 0} == {f"maze-{s.curriculum}-s0": s.trainer for s in five
                                                               if s.seed == 0} | {"maze-path-s0": ppo}


def test_short_horizon_5k_takes_the_papers_values_unscaled_and_is_maze_only():
    from pathcl.train.maze import TrainConfig

    # 32 x 5000 is a budget the paper reports (tab:mg_shortened's 5k column): Table tab:hyperparams as it is
    for name in ("path-random", "robust-plr", "accel"):
        config = TrainConfig.from_preset("cpu", curriculum=name, updates=5000, ppo={"num_workers": 32}).resolved()
        assert config.curriculum_hparams["buffer_size"] == 4000, name
    # a budget the paper does not report is scaled by the rule: 4000 x (32 x 4000) / (32 x 20000)
    config = TrainConfig.from_preset("cpu", curriculum="robust-plr", updates=4000, ppo={"num_workers": 32}).resolved()
    assert config.curriculum_hparams["buffer_size"] == 800
    with pytest.raises(ValueError, match="MiniGrid table tab:mg_shortened"):
        paper_sweeps.paper_sweep("short-horizon-5k", "cpu", "leaper")


def test_local_backend_pins_workers_to_disjoint_cores(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2, 3}, raising=False)
    be = sweep.LocalBackend(2)
    assert be._cpus_for("a") == [0, 1] and be._cpus_for("b") == [2, 3]
    be.cpus.pop("a")
    assert be._cpus_for("c") == [0, 1]
    assert sweep.LocalBackend(1)._cpus_for("x") is None  # one worker: the whole machine


def test_walker_components_leaves_out_the_dependent_run_without_init_from():
    cfg = paper_sweeps.paper_sweep("components", "paper", "bipedal", run_fn="test_experiments:stub_train_run")
    specs = sweep.expand(sweep.parse_config(cfg, "components"))
    assert {s.curriculum for s in specs} == {"path", "path-active"}
    assert paper_sweeps.NOTES and "left out" in paper_sweeps.NOTES[0]


# --- end to end with the real maze trainer --------------------------------------------------------------------
def _real_run_fn():
    try:
        from pathcl.commands import train_run
    except ImportError:
        return None
    return train_run


@pytest.mark.skipif(_real_run_fn() is None, reason="pathcl.commands.train_run is not in the tree yet")
@pytest.mark.parametrize("table, key, message", [
    ("overrides", "eps_ess", "unknown hyperparameter(s) eps_ess for curriculum 'dr'"),
    ("trainer", "log_intervall", "unknown TrainConfig field(s) ['log_intervall']"),
])
def test_real_run_settings_are_checked_before_anything_runs(tmp_path, table, key, message):
    data = _toml(ROOT / "examples" / "sweeps" / "tiny.toml")
    data[table] = {key: 1}
    with pytest.raises(ValueError, match=r"sweep tiny, run maze-dr-s0: .*" + re.escape(message)):
        sweep.run_sweep(sweep.parse_config(data, "tiny.toml"), tmp_path / "root", stream=None)
    assert not (tmp_path / "root").exists()


@pytest.mark.slow  # ~120 s on a loaded 2-core CPU (pytest --durations): real training runs
@pytest.mark.skipif(_real_run_fn() is None, reason="pathcl.commands.train_run is not in the tree yet")
def test_real_tiny_sweep_end_to_end_and_resume(tmp_path):
    real_tiny_sweep(tmp_path, sweep.DEFAULT_RUN_FN)


def real_tiny_sweep(tmp_path: Path, run_fn: str) -> None:
    """examples/sweeps/tiny.toml with the real trainer: one run stopped half way ("killed"), then the whole
    sweep (which resumes it from its checkpoint), a re-run that skips everything, and the report."""
    data = _toml(ROOT / "examples" / "sweeps" / "tiny.toml")
    data["sweep"]["run_fn"] = run_fn
    cfg = sweep.parse_config(data, "tiny.toml")
    root = tmp_path / "root"
    half = sweep.parse_config({**data, "sweep": {**data["sweep"], "curricula": ["path"], "seeds": [1],
                                                  "updates": cfg.updates // 2}}, "half")
    assert [o.status for o in sweep.run_sweep(half, root, stream=None)] == ["done"]
    states = {p.spec.name: (p.state, p.at) for p in sweep.plan(cfg, root)}
    assert states == {"maze-dr-s0": ("new", 0), "maze-dr-s1": ("new", 0), "maze-path-s0": ("new", 0),
                      "maze-path-s1": ("resume", cfg.updates // 2)}
    outcomes = sweep.run_sweep(cfg, root, stream=None)
    assert [o.status for o in outcomes] == ["done"] * 4, [(o.name, o.error) for o in outcomes]
    for s in sweep.expand(cfg):
        d = root / s.name
        ups = [row["update"] for row in report.read_metrics_tolerant(d)]
        assert ups == sorted(set(ups)) and ups[-1] == cfg.updates, ups
        assert cfg.updates in report.read_evals(d)
        assert f"{s.name} done" in (d / "log.txt").read_text()
    assert "resumed" in (root / "maze-path-s1" / "log.txt").read_text()
    assert [o.status for o in sweep.run_sweep(cfg, root, stream=None)] == ["skipped"] * 4
    md = report.write_report([root], tmp_path / "rep", reps=200)
    summary = json.loads((tmp_path / "rep" / "summary.json").read_text())
    table = summary["tables"]["tab:mg_envwise_solved"]
    assert table["cols"] == ["DR", "PATH"] and len(table["rows"]) == 12  # 10 layouts + 2 mean rows
    assert all(c["n"] == 2 for row in table["cells"][:10] for c in row)  # 2 seeds per layout
    assert "### Generalization" in md.read_text()


def _toml(path: Path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text())


def test_reproduce_report_only_prints_ours_next_to_the_paper(tmp_path, capsys):
    _maze_fixture(tmp_path / "root")
    for d in (tmp_path / "root").iterdir():  # the runs finished (a sweep's done.json)
        (d / "done.json").write_text(json.dumps({"updates": 10}))
    _fixture_run(tmp_path / "root", "maze-accel-s0", "maze", "accel", 0, dict.fromkeys(LAYOUTS, 1.0), "",
                 gen={"solved_rate": 1.0})  # still training (no done.json): not published, listed as missing
    parser = argparse.ArgumentParser()
    reproduce.add_reproduce_arguments(parser)
    args = parser.parse_args(["--env", "maze", "--scale", "cpu", "--out", str(tmp_path / "root"), "--report-only",
                              "--results", str(tmp_path / "results")])
    assert reproduce.reproduce_main(args) == 0
    out = capsys.readouterr().out
    assert "| NineRooms | 0.30 ± 0.06 | 1.00 ± 0.00 | 0.87 ± 0.09 | 1.00 ± 0.00 |" in out
    assert "| DR | 0.910 ± 0.006 | 0.950 ± 0.000 |" in out  # generalization, tab:mg_solved_rates
    published = tmp_path / "results" / "maze-cpu" / "main"
    assert (published / "report.md").exists() and (published / "summary.json").exists()
    prov = json.loads((published / "provenance.json").read_text())
    # the preset's runs that exist are reported; the ones never trained are listed, not invented
    assert "maze-dr-s0" in prov["runs"] and "maze-robust-plr-s0" in prov["missing_runs"]
    assert "maze-accel-s0" not in prov["runs"] and "maze-accel-s0" in prov["missing_runs"]
    # every published run's small files beside the report, no checkpoints
    assert sorted(p.name for p in (published / "runs" / "maze-dr-s0").iterdir()) == ["config.json", "done.json",
                                                                                       "eval", "metrics.jsonl"]
    assert prov["command"].startswith("pathcl reproduce --env maze --scale cpu --preset main")


def test_walker_presets_use_the_walker_budget_and_validate():
    specs = sweep.expand(sweep.parse_config(paper_sweeps.paper_sweep("main", "cpu", "bipedal"), "main"))
    assert {s.updates for s in specs} == {get_env("bipedal").sweep.cpu_updates} and len(specs) == 20
    # every walker run's settings are checked (commands.validate_run) before anything is written
    bad = paper_sweeps.paper_sweep("main", "cpu", "bipedal")
    bad["overrides"] = {"eps_p": -1}
    with pytest.raises(ValueError, match="eps_p"):
        sweep.run_sweep(sweep.parse_config(bad, "bad"), Path("/nonexistent/never-written"), dry_run=True,
                        stream=None)


def test_walker_generalization_table_has_the_solvable_subspace_rows(tmp_path):
    for seed, (full, crop) in enumerate(((0.10, 0.30), (0.20, 0.50))):
        name = f"bipedal-path-s{seed}"
        _fixture_run(tmp_path / "runs", name, "bipedal", "path", seed, {"Basic": 100.0},
                     gen={"mean_return": 50.0, "solved_rate": full})
        path = tmp_path / "runs" / name / "eval" / "update_10.json"
        ev = json.loads(path.read_text())
        ev["generalization-solvable"] = {"mean_return": 150.0 + seed, "solved_rate": crop}
        path.write_text(json.dumps(ev))
    groups = report.group_runs(report.read_runs([tmp_path / "runs"]))
    t = report.generalization_table(groups)
    assert t.rows == ["Solved rate", "Test return", "Solved rate (solvable subspace)",
                      "Test return (solvable subspace)"]
    assert t.cells[2][0][0] == pytest.approx(0.40) and t.cells[3][0][0] == pytest.approx(150.5)
    assert t.cells[0][0][:2] == pytest.approx((0.15, 0.05))  # mean, s.e. over the two seeds


def test_eval_sizes_reach_the_run_function_and_are_checked(tmp_path):
    data = {"sweep": {"env": "bipedal", "curricula": ["dr"], "seeds": 1, "updates": 2,
                      "eval_episodes": 3, "eval_layouts": 4}}
    specs = sweep.expand(sweep.parse_config(data))
    assert [(s.eval_episodes, s.eval_layouts) for s in specs] == [(3, 4)]
    with pytest.raises(ValueError, match="eval_layouts"):
        sweep.parse_config({"sweep": {**data["sweep"], "eval_layouts": 0}})
    # a run function without the parameters is refused before anything runs
    stub = {"sweep": {**data["sweep"], "run_fn": "test_experiments:stub_train_run"}}
    with pytest.raises(ValueError, match="lacks parameter"):
        sweep.run_sweep(sweep.parse_config(stub), tmp_path / "root", stream=None)
    assert not (tmp_path / "root").exists()
    walker = paper_sweeps.paper_sweep("main", "cpu", "bipedal")["sweep"]
    assert (walker["eval_episodes"], walker["eval_layouts"]) == (32, 200)
    assert "eval_episodes" not in paper_sweeps.paper_sweep("main", "cpu", "maze")["sweep"]


def test_frontier_lines_average_the_training_log_up_to_each_evaluation(tmp_path):
    """What the curricula trained on: per evaluation point U, each run's log averaged over (U - 100, U], then the
    mean over seeds with their range; terminated paths are the count by U; PATH's active share counts its seeds."""
    for seed in (0, 1):
        logs = [{"update": u, "train_level_blocks": 10.0 * seed + u / 100, "solved_rate": 0.5, "terminated_paths": u,
                 "phase": "active" if (seed == 1 and u >= 200) else "random",
                 "curriculum": {"depth_mean": float(seed)}} for u in range(10, 201, 10)]
        _fixture_run(tmp_path, f"maze-path-s{seed}", "maze", "path", seed, dict.fromkeys(LAYOUTS, 0.5), update=100,
                     metrics=logs)
        (tmp_path / f"maze-path-s{seed}" / "eval" / "update_200.json").write_text(json.dumps(
            {"update": 200, "env": "maze", "robustness": {"solved_rate": dict.fromkeys(LAYOUTS, 0.5)}}))
    lines = report.frontier_lines(report.group_runs(report.read_runs([tmp_path])))
    text = "\n".join(lines)
    # blocks at 100: seed 0 mean of 0.1..1.0 = 0.55, seed 1 10.55: mean 5.55 [0.55, 10.55]
    assert "| PATH | 5.55 [0.55, 10.6] | 6.55 [1.55, 11.6] |" in text
    assert "**Terminated paths (so far)**" in text and "| PATH | 100 | 200 |" in text
    assert "**Share of seeds in the active phase**" in text and "| PATH | 0 | 0.5 [0, 1] |" in text
    assert "**Buffer entries' mean DAG depth**" in text and "| PATH | 0.5 [0, 1] | 0.5 [0, 1] |" in text
    assert report.frontier_lines([]) == []
