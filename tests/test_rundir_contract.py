"""The run directory's files are named by one module (issue 26, item 2): ``pathcl.train.rundir`` names
``config.json``, ``done.json``, ``metrics.jsonl``, ``eval/update_<N>.json``, the ``eval``/``ckpt``/``tb``
folders and what a sweep adds (``run.json``, ``log.txt``); every other module goes through its constants and
readers, so the layout changes in one place."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from pathcl.train import rundir

SRC = Path(__file__).resolve().parents[1] / "src" / "pathcl"
OWNER = SRC / "train" / "rundir.py"
#: the file names, and the evaluation file pattern however it is spelled (a glob, an f-string, a number)
FILE_NAMES = re.compile(r"config\.json|done\.json|metrics\.jsonl|\brun\.json|\blog\.txt"
                        r"|update_(\*|\{[^}]*\}|\d+)?\.json")
#: a path joined with one of the run directory's folders
FOLDERS = re.compile(r"""/\s*["'](eval|ckpt|tb)["']""")


from test_registry import _docstrings  # noqa: E402 - the same docstring finder as the env-name scan


def _modules() -> list[Path]:
    return sorted(p for p in SRC.rglob("*.py") if p != OWNER)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_no_module_but_rundir_names_the_run_directory_files(path):
    text = path.read_text()
    tree = ast.parse(text)
    docs = _docstrings(tree)  # docstrings may describe the layout; only code spells it
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            value = node.value
        elif isinstance(node, ast.JoinedStr):
            value = ast.unparse(node)
        else:
            continue
        if FILE_NAMES.search(value):
            found.append((node.lineno, value))
    code = "\n".join(line.split("#", 1)[0] for line in text.splitlines())
    found += [(code[: m.start()].count("\n") + 1, m.group(0)) for m in FOLDERS.finditer(code)]
    assert not found, f"{path.relative_to(SRC)} names run directory files (use pathcl.train.rundir): {found}"


def test_the_check_sees_what_it_looks_for():
    assert FILE_NAMES.search("config.json") and FILE_NAMES.search("f'update_{n}.json'")
    assert FILE_NAMES.search("update_*.json") and not FILE_NAMES.search("checkpoint_update_3_ep100")
    assert FILE_NAMES.search("run.json") and FILE_NAMES.search("d / 'log.txt'")
    assert not FILE_NAMES.search("dry_run.json") and not FILE_NAMES.search("catalog.txt")
    assert FOLDERS.search('run / "eval"') and not FOLDERS.search('{"eval": commands.evaluate}')
    # rundir itself spells them, so the check would catch the same text anywhere else
    assert FILE_NAMES.search(OWNER.read_text()) and FOLDERS.search('Path(x) / "ckpt"')


def test_importing_rundir_loads_no_heavy_module():
    heavy = ("jax", "jaxlib", "flax", "optax", "tensorboardX", "matplotlib")
    code = (f"import sys\nimport pathcl.train.rundir\nheavy = [m for m in {heavy!r} if m in sys.modules]\n"
            "assert not heavy, heavy\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC.parent), os.environ.get("PYTHONPATH", "")])}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr


def test_readers(tmp_path):
    run = rundir.RunDir(tmp_path / "run")
    run.eval_dir.mkdir(parents=True)
    assert not rundir.is_run_dir(run.path) and rundir.read_done(run.path) is None
    assert rundir.read_metrics(run.path, tolerant=True) == [] and rundir.last_update(run.path) == 0
    with pytest.raises(FileNotFoundError):
        rundir.read_metrics(run.path)
    rundir.write_json_atomic(run.config_path, {"config": {}})
    run.metrics_path.write_text(json.dumps({"update": 1}) + "\n" + json.dumps({"update": 2}) + "\n" + '{"upd')
    # a run killed mid-line: the tolerant reader keeps the whole lines, the strict one refuses the file
    assert rundir.read_metrics(run.path, tolerant=True) == [{"update": 1}, {"update": 2}]
    assert rundir.last_update(run.path) == 2
    with pytest.raises(json.JSONDecodeError):
        rundir.read_metrics(run.path)
    run.metrics_path.write_text('{"upd\n' + json.dumps({"update": 2}) + "\n")
    with pytest.raises(ValueError, match="line 1"):
        rundir.read_metrics(run.path, tolerant=True)
    for n in (10, 2):
        run.write_eval(n, {"update": n})
    (run.eval_dir / "final_update_10_ep100_lay1000.json").write_text("{}")  # pathcl eval's, not a training eval
    assert rundir.read_evals(run.path) == {2: {"update": 2}, 10: {"update": 10}}
    assert rundir.eval_update(rundir.eval_name(7)) == 7 and rundir.eval_update("update_7_x.json") is None
    rundir.write_json_atomic(run.done_path, {"updates": 10})
    assert rundir.is_run_dir(run.path) and rundir.read_done(run.path) == {"updates": 10}
    kept = rundir.kept_checkpoint_dir(run.ckpt_dir, 4)
    kept.mkdir(parents=True)
    (run.ckpt_dir / "update_5").mkdir()  # no checkpoint file in it
    (kept / rundir.CHECKPOINT_NAME).write_bytes(b"x")
    assert rundir.kept_checkpoint_dirs(run.ckpt_dir) == {4: kept}
