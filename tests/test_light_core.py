"""The light core (issue 14, item 7): ``pip install pathcl`` is numpy and Gymnasium; the curricula, DAGs, scores and
integrations import and run without JAX (or matplotlib, scipy, tqdm, tensorboardX, Box2D, pygame); the command line
without the ``train`` extra says which extra to install in one line.

Two checks: a cheap one in a subprocess that blocks the heavy modules (``sys.modules[name] = None``), and one that
builds a fresh venv without system site packages, ``pip install``s the project with no extras from PyPI and runs
the same imports there (about 20 s with a warm pip cache; skipped when PyPI cannot be reached).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: modules of the extras, none of which the core may import
HEAVY = ("jax", "jaxlib", "flax", "optax", "matplotlib", "scipy", "tqdm", "tensorboardX", "Box2D", "pygame", "torch",
         "ray", "stable_baselines3")

#: what the core must do with only numpy and Gymnasium: import, run a curriculum over a DAG, score, and drive a
#: vector env through the integrations (KwargsLevels over a toy env)
CORE_SCRIPT = """
import sys
import pathcl
assert sorted(m for m in sys.modules if m.startswith("pathcl")) == ["pathcl"], "import pathcl loads only pathcl"
import gymnasium
assert "pathcl/BipedalWalkerTerrain-v0" in gymnasium.registry
import numpy as np
import pathcl.curricula, pathcl.dag, pathcl.scores, pathcl.integrations
from gymnasium import spaces
from gymnasium.vector import SyncVectorEnv
from pathcl.curricula import make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.integrations import CurriculumVectorEnv, KwargsLevels

class Toy(gymnasium.Env):
    observation_space = spaces.Box(0.0, 10.0, (1,), np.float32)
    action_space = spaces.Discrete(2)
    def __init__(self, n=2):
        self.n, self.t = n, 0
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([self.n], np.float32), {}
    def step(self, action):
        self.t += 1
        return np.array([self.n], np.float32), 1.0, self.t >= self.n, False, {}

dag = ExplicitDAG([(1, 2), (2, 3)])  # levels: corridor lengths, given to KwargsLevels as ({"n": n}, seed 0)
cur = make_curriculum("path", dag, batch_size=2, seed=0, **{**paper_hparams("minigrid", "path"), "buffer_size": 8})
envs = CurriculumVectorEnv(SyncVectorEnv([lambda: KwargsLevels(({"n": 1}, 0), factory=Toy) for _ in range(2)]), cur,
                           to_env=lambda n: ({"n": n}, 0))
for _ in range(3):
    obs, _ = envs.start_rollout()
    for _ in range(4):
        envs.step(np.zeros(2, dtype=int))
    envs.end_rollout()
heavy = sorted(m for m in HEAVY if sys.modules.get(m) is not None)  # blocked ones are None
assert not heavy, heavy
print("core ok")
"""

BLOCK = "import sys\nHEAVY = {heavy!r}\nfor name in HEAVY:\n    sys.modules[name] = None\n"


def _run(code: str, python: str = sys.executable, **kwargs) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=300, env=env, **kwargs)


def test_the_core_imports_and_runs_with_the_heavy_modules_blocked():
    res = _run(BLOCK.format(heavy=HEAVY) + CORE_SCRIPT)
    assert res.returncode == 0, res.stderr
    assert "core ok" in res.stdout


def test_the_cli_without_the_train_extra_is_one_line_naming_it(tmp_path):
    code = BLOCK.format(heavy=HEAVY) + (
        "from pathcl.cli import main\n"
        f"sys.exit(main(['train', 'maze', '--curriculum', 'path', '--updates', '2', '--out', {str(tmp_path / 'r')!r}]))"
    )
    res = _run(code)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith("pathcl: error: `pathcl train` needs the 'train' extra (jax is not installed)")
    assert 'pip install "pathcl[train]"' in lines[0]
    help_res = _run(BLOCK.format(heavy=HEAVY) + "from pathcl.cli import main\nmain(['--help'])\n")
    assert help_res.returncode == 0 and "demo" in help_res.stdout, help_res.stderr  # the parser needs no extra


def test_the_walker_id_is_registered_once_with_the_env_modules_constants():
    import gymnasium

    import pathcl
    from pathcl.envs.bipedal import ENV_ID, MAX_EPISODE_STEPS, register

    assert (pathcl._WALKER_ID, pathcl._WALKER_MAX_EPISODE_STEPS) == (ENV_ID, MAX_EPISODE_STEPS)
    assert gymnasium.spec(ENV_ID).entry_point == pathcl._WALKER_ENTRY_POINT
    module, _, attr = pathcl._WALKER_ENTRY_POINT.partition(":")
    assert attr in {"BipedalWalkerTerrain"} and module == "pathcl.envs.bipedal.env"
    # a second registration would warn ("Overriding environment"); warnings as errors prove there is none
    res = _run("import warnings\nwarnings.simplefilter('error')\nimport pathcl, pathcl.envs.bipedal as b\n"
               "assert b.register()\n")
    assert res.returncode == 0, res.stderr
    assert register() is True


def _pypi_reachable() -> bool:
    import socket

    try:
        socket.create_connection(("pypi.org", 443), timeout=5).close()
        return True
    except OSError:
        return False


def test_a_fresh_venv_without_extras_has_the_core_and_no_jax(tmp_path):
    """``pip install <project>`` (no extras) into a venv without system site packages: the core works, JAX is absent,
    and the installed ``pathcl`` command names the extra. Measured: about 20 s (2-core CPU, warm pip cache)."""
    if not _pypi_reachable():
        pytest.skip("PyPI is not reachable: cannot build a fresh venv")
    src = tmp_path / "project"  # a copy, so that the in-tree build writes nothing into the checkout
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    start = time.monotonic()
    venv.create(tmp_path / "venv", with_pip=True, system_site_packages=False)
    bindir = tmp_path / "venv" / ("Scripts" if os.name == "nt" else "bin")
    python = str(bindir / "python")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    install = subprocess.run([python, "-m", "pip", "install", "-q", str(src)], capture_output=True, text=True,
                             timeout=600, env=env)
    assert install.returncode == 0, install.stderr[-3000:]
    seconds = time.monotonic() - start
    listed = subprocess.run([python, "-m", "pip", "list", "--format=freeze"], capture_output=True, text=True,
                            env=env, check=True).stdout.split()
    names = sorted(line.split("==")[0].lower() for line in listed)
    print(f"fresh venv: pip install pathcl in {seconds:.1f} s; {len(names)} packages: {', '.join(names)}")
    assert not {"jax", "jaxlib", "flax", "optax", "matplotlib", "scipy", "tqdm", "tensorboardx"} & set(names), names
    core = subprocess.run([python, "-c", f"HEAVY = {HEAVY!r}\n" + CORE_SCRIPT], capture_output=True, text=True,
                          timeout=300, env=env, cwd=tmp_path)
    assert core.returncode == 0 and "core ok" in core.stdout, core.stderr
    no_jax = subprocess.run([python, "-c", "import jax"], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert no_jax.returncode != 0 and "No module named 'jax'" in no_jax.stderr
    cli = subprocess.run([str(bindir / "pathcl"), "demo", "--out", str(tmp_path / "demo")], capture_output=True,
                         text=True, timeout=300, env=env, cwd=tmp_path)
    assert cli.returncode == 2, cli.stderr
    assert 'needs the \'train\' extra' in cli.stderr and "Traceback" not in cli.stderr, cli.stderr
    assert cli.stdout == "", cli.stdout  # the extra is checked before the demo says anything
