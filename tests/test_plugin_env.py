"""An environment from outside pathcl: everything it needs lives in this file - its environment object, the parts
of its trainer (config, presets, level family, network, rollout, update) and its suites - it is registered with the
public ``pathcl.register_env`` (its own curriculum column and paper budget included), and ``pathcl train``,
``pathcl eval`` and ``pathcl sweep --dry-run`` run it through the command-line code path; training, loading and
benchmarking are pathcl's own (:mod:`pathcl.train.generic`)."""

from __future__ import annotations

import dataclasses
import json
import sys
import types
from dataclasses import dataclass, field
from typing import ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import pathcl
from pathcl import registry
from pathcl.agents.ppo import SlotStats
from pathcl.cli import main
from pathcl.dag import ExplicitDAG
from pathcl.environments import Environment
from pathcl.train import generic
from pathcl.train.config import RunConfig
from pathcl.train.loop import Hooks

# --- the environment: a chain of rooms, room k solved once the policy's skill exceeds k -----------------------
ROOMS = [f"room{k}" for k in range(6)]


class ToyRooms(Environment):
    """The environment object: what only this environment knows, its parts named by dotted paths."""

    title = "a chain of toy rooms"
    trainer = suites = "test_plugin_env"
    curriculum_column = "toyrooms"
    curriculum_table = "test_plugin_env:TABLE"  # its own column, for a budget of 4 workers x 40 updates
    paper_budget = (4, 40)
    eval_sizes = (1, 6)
    eval_size_names = ("episodes per room", "rooms")
    policies = {"zero": "test_plugin_env:zero_policy"}


def _level_index(levels) -> np.ndarray:
    return np.asarray([ROOMS.index(lv) for lv in levels], np.float32)


# --- the trainer module (the TrainerModule protocol) -------------------------------------------------------------
@dataclass(frozen=True)
class ToyPPO:
    num_workers: int = 4
    rollout_len: int = 8


@dataclass(frozen=True)
class TrainConfig(RunConfig):  # RunConfig's fields (env: the registry's name, given by pathcl.commands.run_config)
    updates: int = 40
    log_interval: int = 2
    eval_interval: int = 0
    checkpoint_interval: int = 2
    ppo: ToyPPO = field(default_factory=ToyPPO)

    CURRICULUM_COLUMN: ClassVar[str] = ToyRooms.curriculum_column
    SUB_CONFIGS: ClassVar[dict[str, type]] = {"ppo": ToyPPO}


PRESETS = {"paper": TrainConfig(), "cpu": TrainConfig(preset="cpu", updates=8)}
TABLE = {"path": {"buffer_size": 16, "eps_es": 0.7, "eps_p": 3, "switch_after": 4, "switch_check_interval": 10},
         "robust-plr": {"buffer_size": 16}, "dr": {}}


class State(NamedTuple):
    params: jax.Array  # the policy's skill
    step: jax.Array


def make_family(config):
    return generic.perturbed(_StackingDAG(), config.p_perturb)


def make_network(config):
    return None


def init_train_state(config, network, key):
    return State(jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))


def _rollout(params, rollout_state, levels, key):
    solved = (params > levels).astype(jnp.float32)
    return None, SlotStats(scores=1.0 - solved, mean_return=solved, episodes=jnp.ones_like(levels, jnp.int32)), None


def _update(state, traj, key):
    return State(state.params + 0.25, state.step + 1), {"loss": jnp.zeros(())}


def make_hooks(config, network, curriculum):
    return Hooks(rollout=_rollout, update=_update)


class _StackingDAG(ExplicitDAG):
    def __init__(self):
        super().__init__([(a, b) for a, b in zip(ROOMS, ROOMS[1:], strict=False)])

    def stack(self, levels):
        return jnp.asarray(_level_index(levels))


# --- the suites module -------------------------------------------------------------------------------------------
def policy_of_run(config, network, params):
    return float(params)


def zero_policy():
    return 0.0


def run_suites(policy, suite="all", *, episodes=1, layouts=6, max_steps=None, png=None, workers=None):
    skill = float(policy)
    solved = {room: float(skill > k) for k, room in enumerate(ROOMS)}
    out = {}
    if suite in ("robustness", "all"):
        out["robustness"] = {"solved_rate": solved, "mean_solved_rate": float(np.mean(list(solved.values())))}
    if suite in ("generalization", "all"):
        out["generalization"] = {"solved_rate": float(np.mean(list(solved.values())[:layouts]))}
    return out


def markdown_table(results):
    return "| suite | value |\n|---|---|\n" + "".join(f"| {k} | {v} |\n" for k, v in sorted(results.items()))


@pytest.fixture
def toyrooms():
    from pathcl.curricula.budget import PAPER_BUDGETS
    from pathcl.curricula.columns import COLUMNS

    env = pathcl.register_env("toyrooms", "test_plugin_env:ToyRooms")
    yield env
    registry.unregister("toyrooms")
    COLUMNS.pop("toyrooms", None)
    PAPER_BUDGETS.pop("toyrooms", None)


def test_the_trainer_satisfies_the_protocol(toyrooms):
    import test_plugin_env

    assert isinstance(test_plugin_env, registry.TrainerModule)
    assert registry.check_trainer(test_plugin_env, toyrooms) == []
    assert "missing make_hooks" in registry.check_trainer(json)  # any module: says what it lacks


@pytest.mark.parametrize("name", registry.env_names())
def test_every_built_in_trainer_satisfies_the_protocol(name):
    try:
        module = registry.get_env(name).trainer_module()
    except ModuleNotFoundError as err:
        pytest.skip(f"{name}: {err.name} is not installed")
    assert registry.check_trainer(module, registry.get_env(name)) == []


def test_train_eval_and_sweep_dry_run_through_the_cli(toyrooms, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "toyrooms", "--curriculum", "path", "--updates", "8", "--seed", "0", "--out", str(out),
                 "--preset", "cpu"]) == 0
    config = json.loads((out / "config.json").read_text())["config"]
    # the column's budget (4 x 40) scales this run (4 x 8): f = 1/5, buffer 16 -> clamped at 4 batches (16)
    assert config["env"] == "toyrooms" and config["curriculum_hparams"]["switch_check_interval"] == 2
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["update"] for r in rows] == [2, 4, 6, 8] and rows[-1]["mean_return"] > rows[0]["mean_return"]
    final = json.loads((out / "eval" / "update_8.json").read_text())
    assert final["robustness"]["solved_rate"]["room1"] == 1.0  # skill 2.0 after 8 updates
    capsys.readouterr()
    assert main(["eval", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["robustness"]["mean_solved_rate"] == pytest.approx(2 / 6)
    assert main(["eval", "--env", "toyrooms", "--policy", "zero", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["generalization"]["solved_rate"] == 0.0
    assert main(["sweep", "--preset", "main", "--env", "toyrooms", "--scale", "cpu", "--seeds", "1", "--dry-run"]) == 0
    listed = capsys.readouterr().out
    assert "toyrooms-path-s0" in listed and "toyrooms-dr-s0" in listed


class _SelfLoopDAG(_StackingDAG):
    """Breaks the level-family protocol: a room's successor is the room itself."""

    def sample_successor(self, level, rng):
        return level


def test_a_broken_plug_in_family_is_refused_in_one_line(toyrooms, tmp_path, capsys, monkeypatch):
    import test_plugin_env

    broken = types.ModuleType("broken_rooms")  # this file's trainer, but for its level family
    for name in ("TrainConfig", "PRESETS", "make_network", "init_train_state", "make_hooks"):
        setattr(broken, name, getattr(test_plugin_env, name))
    broken.make_family = lambda config: _SelfLoopDAG()
    monkeypatch.setitem(sys.modules, "broken_rooms", broken)
    pathcl.register_env(name="brokenrooms", title="broken rooms", trainer="broken_rooms", suites="test_plugin_env",
                        curriculum_column="toyrooms", eval_sizes=(1, 6), eval_size_names=("a", "b"))
    try:
        out = tmp_path / "run"
        capsys.readouterr()
        assert main(["train", "brokenrooms", "--curriculum", "dr", "--updates", "2", "--out", str(out),
                     "--preset", "cpu"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1, err
        assert err[0].startswith("pathcl: error: environment 'brokenrooms': its level family _SelfLoopDAG "
                                 "(broken_rooms.make_family) breaks the level-family protocol"), err
        assert "returned the level itself (a self-loop)" in err[0]
        assert not out.exists()  # refused before the run directory is written
    finally:
        registry.unregister("brokenrooms")
    assert "broken_rooms" not in generic._CHECKED  # a refused family is checked again next time


def test_the_env_name_comes_from_the_registry(toyrooms, tmp_path):
    from pathcl.commands import run_config

    assert TrainConfig().env is None and not hasattr(TrainConfig, "ENV")  # the trainer never names itself
    assert run_config("toyrooms", "dr", 4, 0).env == "toyrooms"  # the registry's Environment.name
    with pytest.raises(ValueError, match=r"names no environment \(env=None\); build it with pathcl.commands"):
        generic.train(toyrooms, TrainConfig.from_preset("cpu", curriculum="dr"), tmp_path / "run", progress=False)
    assert not (tmp_path / "run").exists()
    run = generic.train(toyrooms, TrainConfig.from_preset("cpu", env="toyrooms", curriculum="dr", updates=2),
                        tmp_path / "ok", progress=False)
    assert run.counters["update"] == 2
    assert json.loads((tmp_path / "ok" / "config.json").read_text())["config"]["env"] == "toyrooms"


def test_pathcl_train_resolves_the_configuration_once(toyrooms, tmp_path, monkeypatch):
    calls = []
    resolve = RunConfig._resolve_hparams

    def counted(self):
        calls.append(self.curriculum)
        return resolve(self)

    monkeypatch.setattr(RunConfig, "_resolve_hparams", counted)
    assert main(["train", "toyrooms", "--curriculum", "path", "--updates", "4", "--out", str(tmp_path / "run"),
                 "--preset", "cpu"]) == 0
    assert calls == ["path"]  # commands.run_config resolves; the trainer's config.resolved() gets it back as it is
    config = TrainConfig.from_preset("cpu", curriculum="dr").resolved()
    assert config.is_resolved and config.resolved() is config and calls == ["path", "dr"]
    again = dataclasses.replace(config, seed=1)  # a changed config is resolved anew (to the same values here)
    assert not again.is_resolved and again.resolved().curriculum_hparams == config.curriculum_hparams
    assert calls == ["path", "dr", "dr"] and config == TrainConfig.from_preset("cpu", curriculum="dr").resolved()


def test_register_env_refuses_what_would_run_wrong(toyrooms):
    # the keyword form: an environment class made of the attributes
    base = dict(title="t", trainer="test_plugin_env", suites="test_plugin_env", eval_sizes=(1, 1),
                eval_size_names=("a", "b"), policies={"zero": "test_plugin_env:zero_policy"})
    with pytest.raises(ValueError, match="already registered"):
        pathcl.register_env(name="toyrooms", curriculum_column="minigrid", **base)
    with pytest.raises(ValueError, match="curriculum column 'nocolumn' does not exist"):
        pathcl.register_env(name="other", curriculum_column="nocolumn", **base)
    with pytest.raises(ValueError, match="needs both curriculum_table and paper_budget"):
        pathcl.register_env(name="other", curriculum_column="newcol", curriculum_table="test_plugin_env:TABLE", **base)
    with pytest.raises(ValueError, match="environment name"):
        pathcl.register_env(name="Bad Name", curriculum_column="minigrid", **base)
    with pytest.raises(ValueError, match="is not a pathcl.environments.Environment subclass"):
        pathcl.register_env("other", "test_plugin_env:TABLE")
    assert "other" not in registry.env_names()


def test_a_column_without_a_paper_budget_is_an_error_not_an_unscaled_run():
    from pathcl.curricula.budget import budget_fraction

    assert budget_fraction("minigrid", 16, 1600) == pytest.approx(0.04)
    assert budget_fraction("nocolumn", None, None) == 1.0  # no budget asked: nothing to scale
    with pytest.raises(ValueError, match="no paper budget"):
        budget_fraction("nocolumn", 16, 1600)
