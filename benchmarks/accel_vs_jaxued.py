"""pathcl's ACCEL next to JaxUED's own ACCEL (DramaCow/jaxued:examples/maze_plr.py ``--use_accel``) on the maze.

Usage::

    python benchmarks/accel_vs_jaxued.py --calibrate [--actions 3] [--json]
    python benchmarks/accel_vs_jaxued.py --run-reference OUT --seed S [--updates 2000] [--report-every 500]
        [--actions 3] [--core 1]
    python benchmarks/accel_vs_jaxued.py --run-pathcl OUT --seed S [--updates 2000] [--report-every 500]
        [--actions 3] [--core 1]
    python benchmarks/accel_vs_jaxued.py --report REF_DIR... --pathcl PATHCL_DIR... [--json]

The reference is fetched, never vendored: its source tree and a venv of its own (CPU JAX, the same jax / flax /
optax versions as pathcl; no wandb: the run uses a stub module instead)::

    M=$(fetch github:DramaCow/jaxued)            # a bare git dir, e.g. /work/.mirror/DramaCow+jaxued/repo
    mkdir -p /work/jaxued-src && git --git-dir=$M archive HEAD | tar -x -C /work/jaxued-src
    git --git-dir=$M rev-parse HEAD > /work/jaxued-src/COMMIT
    python -m venv /work/jaxued-venv
    /work/jaxued-venv/bin/pip install "jax==0.10.2" "jaxlib==0.10.2" "flax==0.12.8" "optax==0.2.9" \\
        "numpy==2.4.6" /work/jaxued-src distrax orbax-checkpoint

(commit 0f8f1284677375b889e4f13a32c9617cd009f8c4; it brought chex 0.1.92, gymnax 1.1.0, distrax 0.1.9,
tfp-nightly, orbax-checkpoint 0.12.13). ``--venv-python`` and ``--jaxued-src`` point elsewhere.

The reference run (``--run-reference``) copies DramaCow/jaxued:examples/maze_plr.py into a temporary folder and
applies the patches of :data:`PATCHES`, each a string replacement that must match exactly as often as written, so a
changed upstream fails loudly. The patched copy is kept as ``OUT/maze_plr_patched.py``. Everything else is JaxUED's
own flags (:data:`SETTINGS`). Patches: LSTM width 256 -> 64 (two places); Adam's linear lr annealing -> the constant
``--lr``; with ``--actions 3`` the policy head has 3 logits (JaxUED's maze has 7 actions, 3..6 no-ops); the
per-batch bookkeeping (rollout rewards and dones) added to the three branches' metrics; the training loop after
the train state's set-up replaced by :func:`reference_driver` (one jitted ``train_step`` per call, the original's
key split and train state; it stops at ``--updates`` *gradient* updates, i.e. replay iterations, and evaluates,
dumps and checkpoints at the report points). pathcl's side (``--run-pathcl``) is ``python -m pathcl train maze
--curriculum accel --preset cpu`` with :data:`PATHCL_SETS`, run in segments ending at the report points (each
segment a ``--resume`` with a larger ``--updates``, which pathcl makes exact) so that the checkpoint of each
report point - its ACCEL buffer - is kept under ``OUT/bench/update_<N>/``.

Matched settings (JaxUED flag = pathcl value; pathcl's cpu preset except where ``--set``):

=====================  ===========================================  ==========================================
setting                JaxUED                                       pathcl
=====================  ===========================================  ==========================================
workers x steps        --num_train_envs 32 --num_steps 256         --set ppo.num_workers=32 (rollout 256)
PPO                    --gamma 0.995 --gae_lambda 0.95 (not 0.98)   preset (0.995, 0.95, 5 epochs, 1 minibatch,
                       --epoch_ppo 5 --num_minibatches 1            clip 0.2, value coef 0.5, grad norm 0.5,
                       --clip_eps 0.2 --critic_coeff 0.5            Adam eps 1e-5, value clipping, advantage
                       --max_grad_norm 0.5                          normalization: the same in both)
entropy                --entropy_coeff 0 (not 1e-3)                 preset (0)
learning rate          --lr 1e-4, patched constant (was annealed)   --set ppo.lr=1e-4 (constant)
LSTM                   patched 64 (was 256)                         preset (network.lstm_features 64)
actions                3: patched head; 7: JaxUED's own             --set network.num_actions=3 or 7
score                  --score_function pvl (not MaxMC)             --set ppo.score_aggregate=episodes (the
                                                                    same per-episode mean as JaxUED's pvl)
buffer                 --level_buffer_capacity 4000                 --set buffer_size=4000
                       --replay_prob 0.8 --staleness_coeff 0.3      replay_rate 0.8, staleness 0.3,
                       --temperature 0.3 --prioritization rank      temperature 0.3, rank, min_fill 0.5
                       --minimum_fill_ratio 0.5
                       --buffer_duplicate_check                     (a level is never held twice)
ACCEL                  --use_accel --num_edits 5                    num_edits 5, --set edit_base=batch
                       --no-exploratory_grad_updates                (exploratory batches take no step)
new levels             --n_walls 0 (empty rooms; default 25)        generator "easy" (empty rooms)
reward                 1 - 0.9 t / 250 (fixed)                      --set maze.reward_penalty=0.9
observation            5x5 view (--agent_view_size 5)               5x5 view
evaluation             patched: pathcl's 10 robustness layouts      its own suites (pathcl.evaluate.maze)
                       (100 stochastic episodes, 450 steps) and
                       its 1000 generalization layouts (greedy)
=====================  ===========================================  ==========================================

Differences left (no flag, and patching them would rewrite the reference rather than set it):

- the editor: JaxUED's ``make_level_mutator_minimax`` draws each of the 5 edits uniformly from {no-op, flip a
  uniform cell other than start and goal, move the goal to a uniform free cell}; pathcl's (dcd's) draws a uniform
  cell and one of {wall, clear, goal}, with no-ops where nothing changes and a 60-block cap (JaxUED has none). At b
  blocks an edit adds (167 - 2b) / 501 blocks on average in JaxUED and (167 - 3b) / 507 in pathcl;
- replay draws: JaxUED draws the 32 levels of a replay batch one after the other, each draw refreshing that
  level's staleness before the next; pathcl draws 32 from one distribution (with thousands of levels the
  staleness share of one level is ~0.3 / N, so this changes little).
  Staleness counts single draws and insertions in JaxUED and batches in pathcl. A duplicate insertion refreshes
  the staleness in JaxUED, not in pathcl; JaxUED replaces the lowest-support entry only with a strictly higher
  score and recomputes the support before every insertion (pathcl: ``>=``, once per batch);
- observations: JaxUED's run divides the image codes by 10 (``normalize_obs=True``) and transposes the view;
  pathcl feeds the raw codes (``--jaxued-raw-obs`` patches JaxUED's to raw codes too);
- evaluation counts "solved" as pathcl's suites do (goal reached before the last step: pathcl's suites play
  with reward penalty 1, whatever the run's ``maze.reward_penalty``); JaxUED's returns use its 0.9.

Reported side by side at every report point (``--report``): robustness solved rate per layout and their mean,
generalization solved rate, the replay batches' solved rate and the exploratory (edit + new) batches' (over the
report interval), policy entropy (replay batches' PPO updates), the buffer's score mean / max and its levels' mean
blocks, shortest path (solvable ones) and solvable fraction, the replay batches' levels' blocks and shortest path,
distinct levels per replay batch, and the batch counts. Rank weights ``(1 / rank) ** (1 / 0.3)`` give the top
entry ~62% of all draws (so ~12 distinct levels in a batch of 32, on both sides): the replay-batch numbers follow a
few levels and vary a lot from seed to seed. Blocks and BFS shortest paths come from pathcl's
``MazeFamily.complexity`` on both sides' levels. Each JaxUED run writes ``OUT/report_<N>.json`` and
``OUT/report_<N>.npz`` (buffer and replay batches), ``OUT/ckpt.npz`` (a plain-npz checkpoint of the whole runner
state: ``--run-reference`` on the same OUT resumes it exactly, also with a larger ``--updates``), ``OUT/log.txt``
and ``OUT/progress.jsonl``.

Calibration (``--calibrate``): a uniformly random policy with the same number of actions on both sides' copies of
the layouts (JaxUED's ``Maze`` on the exported levels; pathcl's own suite functions), 1000 episodes per robustness
layout at 450 steps and the 1000 generalization layouts 10 times, solved rates with standard errors, ``DIFFERS``
beyond 3 s.e.; then both sides play the *same* random action sequences on the same levels and must agree episode
for episode (length and solved), and JaxUED's prefabs that share a layout with pathcl's suite must be the same
layout. Measured 2026-12-21, 2-core machine, seed 0, 3 actions:

======================  ===============  ===============  =====
solved rate (random)    JaxUED           pathcl           z
======================  ===============  ===============  =====
NineRooms               0.026 +- 0.005   0.033 +- 0.006    -0.9
NineRoomsFewerDoors     0.000            0.000              -
SixteenRooms            0.022 +- 0.005   0.018 +- 0.004     0.6
SixteenRoomsFewerDoors  0.006 +- 0.002   0.001 +- 0.001     1.9
SmallCorridor           0.067 +- 0.008   0.055 +- 0.007     1.1
Labyrinth, Labyrinth2,  0.000            0.000              -
Maze, Maze2, Maze3
robustness mean         0.012 +- 0.001   0.011 +- 0.001     0.9
generalization          0.207 +- 0.004   0.212 +- 0.004    -0.9
======================  ===============  ===============  =====

The same action sequences: 0 of 10,000 robustness and 0 of 10,000 generalization episodes differ in length or in
solved (solved rates 0.011 and 0.211 on both sides); JaxUED's SixteenRooms, SixteenRooms2, Labyrinth, Labyrinth2,
StandardMaze, StandardMaze2 and StandardMaze3 are pathcl's SixteenRooms, SixteenRoomsFewerDoors, Labyrinth,
Labyrinth2, Maze, Maze2 and Maze3 cell for cell. With 7 actions: every layout within 1.4 s.e. (robustness mean
0.002 on both sides, generalization 0.109 +- 0.003 vs 0.113 +- 0.003), again 0 mismatches with the same actions.
A random policy solves none of the five mazes in 450 steps, so on those the paired check is what tests them.

Seconds per gradient update, one core (``taskset -c 1 nice -n 19``; both cores busy with other training runs, so
the figures are CPU seconds of the process, not wall time), 32 workers x 256 steps, LSTM 64, exploratory batches
included, evaluation excluded:

==========================================  =================================  ==============================
CPU seconds                                 JaxUED (patched maze_plr.py)       pathcl
==========================================  =================================  ==============================
per gradient update, steady state           0.95 - 1.02 (wall 1.35 - 1.48)     0.53 - 0.54 (wall 0.78 - 0.79)
exploratory batches per update (included)   ~1 edit + ~0.3 new                 ~1.1 (edit + new)
compilation                                 41 - 63 (two compilations)         part of the first 29 s below
fill phase (~67 new-level batches)          15 - 19                            first log line: 29 (compile,
                                                                               74 batches, 10 updates)
one evaluation (both suites)                1.6 - 2.1 (6 when it compiles)     ~7 (incl. checkpoint, exit)
==========================================  =================================  ==============================

So a 2000-update run is about 2000 x 0.98 + 100 = 2100 CPU s (35 min) for JaxUED and 2000 x 0.54 + 150 = 1230
CPU s (21 min) for pathcl (four segments: each restart recompiles, ~20 s) on a free core; this machine's wall
clock ran 1.45x the CPU time under the load above. A fit over seed 1's three report intervals gives ~0.15 CPU s
per JaxUED exploratory iteration (a rollout: its unused gradients are dead code) and ~0.76 per replay iteration,
so the gap is the gradient step (flax's ``nn.OptimizedLSTMCell`` against pathcl's hand-written LSTM). Measured
with 30 updates per run (report points every 10), seeds 0 and 1; ``report_<N>.npz``'s ``rows`` hold every
batch's kind and CPU seconds.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_VENV_PYTHON = "/work/jaxued-venv/bin/python"
DEFAULT_JAXUED_SRC = "/work/jaxued-src"
SCRIPT = Path("examples", "maze_plr.py")  # inside the JaxUED tree
OPTS_ENV = "ACCEL_VS_JAXUED_OPTS"
GRID = 13  # JaxUED's 13x13 wall map = pathcl's interior
ROBUSTNESS_EPISODES = 100
ROBUSTNESS_STEPS = 450
GENERALIZATION_STEPS = 250
LOG_INTERVAL = 10  # pathcl's metrics line interval; report points must be multiples of it

#: (setting, JaxUED flag, value, pathcl config key, value): the settings both sides run with, checked by --report.
SETTINGS: tuple[tuple[str, str, object, str, object], ...] = (
    ("workers", "num_train_envs", 32, "ppo.num_workers", 32),
    ("rollout length", "num_steps", 256, "ppo.rollout_len", 256),
    ("discount", "gamma", 0.995, "ppo.gamma", 0.995),
    ("GAE lambda", "gae_lambda", 0.95, "ppo.gae_lambda", 0.95),
    ("PPO epochs", "epoch_ppo", 5, "ppo.epochs", 5),
    ("minibatches", "num_minibatches", 1, "ppo.minibatches", 1),
    ("clip", "clip_eps", 0.2, "ppo.clip_eps", 0.2),
    ("entropy coefficient", "entropy_coeff", 0.0, "ppo.entropy_coef", 0.0),
    ("value coefficient", "critic_coeff", 0.5, "ppo.value_coef", 0.5),
    ("max grad norm", "max_grad_norm", 0.5, "ppo.max_grad_norm", 0.5),
    ("learning rate", "lr", 1e-4, "ppo.lr", 1e-4),
    ("score", "score_function", "pvl", "ppo.score_aggregate", "episodes"),
    ("buffer size", "level_buffer_capacity", 4000, "curriculum_hparams.buffer_size", 4000),
    ("replay rate", "replay_prob", 0.8, "curriculum_hparams.replay_rate", 0.8),
    ("staleness", "staleness_coeff", 0.3, "curriculum_hparams.staleness", 0.3),
    ("temperature", "temperature", 0.3, "curriculum_hparams.temperature", 0.3),
    ("prioritization", "prioritization", "rank", "curriculum_hparams.score_transform", "rank"),
    ("min fill", "minimum_fill_ratio", 0.5, "curriculum_hparams.min_fill", 0.5),
    ("edits", "num_edits", 5, "curriculum_hparams.num_edits", 5),
    ("edit base", "use_accel", True, "curriculum_hparams.edit_base", "batch"),
    ("new levels", "n_walls", 0, "curriculum_hparams.generator", "easy"),
    ("exploratory gradients", "exploratory_grad_updates", False, "curriculum", "accel"),
    ("duplicates refused", "buffer_duplicate_check", True, "-", None),
    ("eviction (JaxUED: fixed)", "-", "lowest support", "curriculum_hparams.eviction", "replay_support"),
    ("view size", "agent_view_size", 5, "-", None),
    ("LSTM (JaxUED: patch)", "-", 64, "network.lstm_features", 64),
    ("reward penalty (JaxUED: fixed)", "-", 0.9, "maze.reward_penalty", 0.9),
    ("max steps (JaxUED: EnvParams)", "-", 250, "maze.max_steps", 250),
)
#: JaxUED flags with no pathcl counterpart worth a row: the ones that only switch the example's own machinery off
EXTRA_FLAGS: dict[str, object] = {"checkpoint_save_interval": 0, "num_updates": 10**9, "mode": "train",
                                  "run_name": "accel_vs_jaxued", "project": "accel_vs_jaxued"}
#: pathcl's --set on top of ``--curriculum accel --preset cpu`` (network.num_actions and replay_mode are added when
#: this pathcl has them)
PATHCL_SETS = ("ppo.num_workers=32", "ppo.lr=0.0001", "buffer_size=4000", "edit_base=batch", "maze.reward_penalty=0.9",
               "ppo.score_aggregate=episodes", f"log_interval={LOG_INTERVAL}")

#: pathcl's robustness layouts that JaxUED also ships as prefabs (JaxUED's name), checked by --calibrate
JAXUED_PREFABS = {"SixteenRooms": "SixteenRooms", "SixteenRoomsFewerDoors": "SixteenRooms2", "Labyrinth": "Labyrinth",
                  "Labyrinth2": "Labyrinth2", "Maze": "StandardMaze", "Maze2": "StandardMaze2",
                  "Maze3": "StandardMaze3"}


# --- level conversion (numpy only) -----------------------------------------------------------------------------
def levels_to_jaxued(levels) -> dict[str, np.ndarray]:
    """pathcl ``MazeLevel``s -> the stacked fields of JaxUED's maze ``Level``.

    pathcl keeps ``(row, col)`` interior coordinates (the outer wall implicit) and ``walls[row, col]``; JaxUED's
    13x13 level is that interior with positions ``(x, y) = (col, row)`` and ``wall_map[y, x]``. Directions are
    MiniGrid's on both sides (0 right = +x = +col, 1 down, 2 left, 3 up). ``max_steps`` rides along (JaxUED keeps
    the time limit in ``EnvParams``, not in the level)."""
    return {
        "wall_map": np.stack([np.asarray(lv.walls, bool) for lv in levels]),
        "agent_pos": np.array([(lv.agent_pos[1], lv.agent_pos[0]) for lv in levels], np.uint32).reshape(-1, 2),
        "goal_pos": np.array([(lv.goal_pos[1], lv.goal_pos[0]) for lv in levels], np.uint32).reshape(-1, 2),
        "agent_dir": np.array([lv.agent_dir for lv in levels], np.uint8),
        "max_steps": np.array([lv.max_steps for lv in levels], np.int32),
    }


def jaxued_to_levels(wall_map, agent_pos, goal_pos, agent_dir, max_steps: int = GENERALIZATION_STEPS) -> list:
    """The inverse of :func:`levels_to_jaxued`: pathcl ``MazeLevel``s (needs pathcl)."""
    from pathcl.envs.maze import MazeLevel

    wall_map, agent_pos, goal_pos = np.asarray(wall_map, bool), np.asarray(agent_pos), np.asarray(goal_pos)
    return [MazeLevel(walls=wall_map[i], agent_pos=(int(agent_pos[i, 1]), int(agent_pos[i, 0])),
                      agent_dir=int(agent_dir[i]), goal_pos=(int(goal_pos[i, 1]), int(goal_pos[i, 0])),
                      max_steps=int(max_steps)) for i in range(len(wall_map))]


def robustness_episode_levels(episodes: int) -> tuple[list[str], list, np.ndarray]:
    """The levels of pathcl's robustness suite, episode by episode, as ``pathcl.evaluate.maze.robustness`` plays
    them: per layout (``robustness_layouts`` order) ``episodes`` copies, SmallCorridor's episode i with its goal
    choice i mod 10. Returns (layout names, levels, layout index of each level)."""
    from pathcl.envs.maze import robustness_layouts, small_corridor_variants

    layouts, corridor = robustness_layouts(), small_corridor_variants()
    names = list(layouts)
    levels = [corridor[i % len(corridor)] if name == "SmallCorridor" else layouts[name]
              for name in names for i in range(episodes)]
    return names, levels, np.repeat(np.arange(len(names)), episodes)


def generalization_levels(layouts: int = 1000) -> list:
    """pathcl's generalization test set (``pathcl.evaluate.maze.generalization_suite``: valid DR draws, its seed)."""
    from pathcl.evaluate.maze import generalization_suite

    return generalization_suite(layouts)


def export_suites(path: Path, episodes: int = ROBUSTNESS_EPISODES, layouts: int = 1000, gen_repeats: int = 1,
                  paired_seed: int | None = None, num_actions: int = 3) -> dict[str, object]:
    """Write pathcl's two suites in JaxUED's level form to ``path`` (.npz, no pickles): ``rob_*`` (one row per
    robustness episode) and ``gen_*`` (the generalization layouts, ``gen_repeats`` times); with ``paired_seed``
    also uniform random action sequences for both (``rob_actions``, ``gen_actions``). Returns the pathcl levels."""
    names, rob, layout = robustness_episode_levels(episodes)
    gen = generalization_levels(layouts) * gen_repeats
    arrays: dict[str, np.ndarray] = {"rob_names": np.array(names), "rob_layout": layout.astype(np.int32)}
    arrays.update({f"rob_{k}": v for k, v in levels_to_jaxued(rob).items()})
    arrays.update({f"gen_{k}": v for k, v in levels_to_jaxued(gen).items()})
    if paired_seed is not None:
        rng = np.random.default_rng(paired_seed)
        arrays["rob_actions"] = rng.integers(num_actions, size=(len(rob), ROBUSTNESS_STEPS), dtype=np.uint8)
        arrays["gen_actions"] = rng.integers(num_actions, size=(len(gen), GENERALIZATION_STEPS), dtype=np.uint8)
    np.savez_compressed(path, **arrays)
    return {"names": names, "rob": rob, "rob_layout": layout, "gen": gen, "arrays": arrays}


# --- the patches of DramaCow/jaxued:examples/maze_plr.py -----------------------------------------------------
_DRIVER_START = "    # Set up the train states\n"
_DRIVER_END = "    return runner_state[1]\n"
_LOSSES = '"losses": jax.tree_util.tree_map(lambda x: x.mean(), losses),'

#: (name, old, new, count, when): ``when`` is a key of the options that must be true (None: always).
PATCHES: tuple[tuple[str, str, str, int, str | None], ...] = (
    ("lstm width", "nn.OptimizedLSTMCell(features=256)",
     'nn.OptimizedLSTMCell(features=_accel_bench.opts()["lstm_features"])', 2, None),
    ("constant lr", "optax.adam(learning_rate=linear_schedule, eps=1e-5),",
     'optax.adam(learning_rate=config["lr"], eps=1e-5),', 1, None),
    ("3 actions", "network = ActorCritic(env.action_space(env_params).n)",
     'network = ActorCritic(_accel_bench.opts()["actions"])', 1, "patch_actions"),
    ("raw observations", "normalize_obs=True)", "normalize_obs=False)", 1, "raw_obs"),
    ("batch bookkeeping", _LOSSES, _LOSSES + ' "bench": _accel_bench.batch_stats(rewards, dones),', 3, None),
)
_PRELUDE = ("import sys as _sys  # accel_vs_jaxued.py patch: its driver and bookkeeping\n"
            "_sys.path.insert(0, {here!r})\n"
            "import accel_vs_jaxued as _accel_bench  # noqa: E402\n")
_WANDB_STUB = '''"""accel_vs_jaxued.py: a stand-in for wandb (the run logs to its own files)."""
config = None


def init(config=None, **kwargs):
    globals()["config"] = config
    return None


def define_metric(*args, **kwargs):
    return None


def log(*args, **kwargs):
    return None


def Image(*args, **kwargs):
    return None


Video = Image
'''


def patch_reference(text: str, options: dict) -> tuple[str, list[str]]:
    """The patched ``maze_plr.py`` source and the names of the patches applied. Raises ``ValueError`` when a
    pattern does not occur exactly as often as expected (upstream changed: look at the patch again)."""
    applied = []
    for name, old, new, count, when in PATCHES:
        if when is not None and not options.get(when):
            continue
        found = text.count(old)
        if found != count:
            raise ValueError(f"patch {name!r}: expected {count} occurrence(s) of {old!r} in maze_plr.py, found {found}")
        text = text.replace(old, new)
        applied.append(name)
    if text.count(_DRIVER_START) != 1 or text.count(_DRIVER_END) != 1:
        raise ValueError("patch 'driver': the training loop of maze_plr.py's main() is not where it was")
    start = text.index(_DRIVER_START)
    end = text.index(_DRIVER_END, start) + len(_DRIVER_END)
    text = text[:start] + "    return _accel_bench.reference_driver(locals(), globals())\n" + text[end:]
    applied.append("driver")
    return _PRELUDE.format(here=str(HERE)) + text, applied


# --- the reference side (runs in the JaxUED venv: numpy, jax, jaxued only) ---------------------------------------
_OPTS: dict | None = None


def opts() -> dict:
    """The options of this reference run (a JSON file named by the environment)."""
    global _OPTS
    if _OPTS is None:
        with open(os.environ[OPTS_ENV]) as f:
            _OPTS = json.load(f)
    return _OPTS


def batch_stats(rewards, dones) -> dict:
    """Per worker of one rollout (inside JaxUED's jitted branches): completed episodes, the sum of their returns
    (rewards come only with the goal, so this is over completed episodes) and whether one of them was solved."""
    return {"episodes": dones.sum(axis=0), "return_sum": rewards.sum(axis=0), "solved": (rewards > 0).any(axis=0)}


def _load_levels(path, prefix: str):
    import jax.numpy as jnp
    from jaxued.environments.maze import Level

    with np.load(path, allow_pickle=False) as f:
        a = {k[len(prefix):]: np.asarray(f[k]) for k in f.files if k.startswith(prefix)}
    n = len(a["agent_dir"])
    level = Level(wall_map=jnp.asarray(a["wall_map"]), goal_pos=jnp.asarray(a["goal_pos"]),
                  agent_pos=jnp.asarray(a["agent_pos"]), agent_dir=jnp.asarray(a["agent_dir"]),
                  width=jnp.full(n, GRID, jnp.int32), height=jnp.full(n, GRID, jnp.int32))
    return level, a


def make_reference_player(env, num_actions: int, apply_fn=None, init_carry=None):
    """``play(params, levels, key, actions, max_steps, mode) -> (solved, return, length)``: the first episode on
    each level with JaxUED's (non-resetting) ``Maze`` and ``EnvParams(max_steps)``. ``mode``: ``"sample"`` (the
    policy's distribution), ``"greedy"`` (its mode), ``"random"`` (uniform over ``num_actions``) or ``"actions"``
    (``actions[level, t]``). Solved as pathcl's suites count it: the goal reached before the last step."""
    import functools

    import jax
    import jax.numpy as jnp
    from jaxued.environments.maze.env import EnvParams

    @functools.partial(jax.jit, static_argnames=("max_steps", "mode"))
    def play(params, levels, key, actions, max_steps: int, mode: str):
        env_params = EnvParams(max_steps_in_episode=max_steps)
        n = levels.agent_dir.shape[0]
        k_reset, k_run = jax.random.split(key)
        obs, state = jax.vmap(env.reset_to_level, (0, 0, None))(jax.random.split(k_reset, n), levels, env_params)
        hidden = init_carry((n,)) if init_carry is not None else jnp.zeros(n)

        def body(c, inp):
            hidden, obs, state, last_done, alive, ret, length = c
            k, a_t = inp
            k_act, k_step = jax.random.split(k)
            if mode == "random":
                action = jax.random.randint(k_act, (n,), 0, num_actions)
            elif mode == "actions":
                action = a_t.astype(jnp.int32)
            else:
                x = jax.tree_util.tree_map(lambda v: v[None, ...], (obs, last_done))
                hidden, pi, _ = apply_fn(params, x, hidden)
                action = (pi.mode() if mode == "greedy" else pi.sample(seed=k_act))[0]
            obs, state, reward, done, _ = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(k_step, n), state, action, env_params)
            ret = ret + reward * alive
            length = length + alive.astype(jnp.int32)
            return (hidden, obs, state, done, alive & ~done, ret, length), None

        init = (hidden, obs, state, jnp.zeros(n, bool), jnp.ones(n, bool), jnp.zeros(n), jnp.zeros(n, jnp.int32))
        xs = (jax.random.split(k_run, max_steps), actions.T if mode == "actions" else jnp.zeros((max_steps, n)))
        (_, _, _, _, _, ret, length), _ = jax.lax.scan(body, init, xs)
        return (ret > 0) & (length < max_steps), ret, length

    return play


def _suite_results(play, params, levels_path: str, key, rob_mode: str, gen_mode: str) -> dict:
    """Robustness (per layout) and generalization results in pathcl's result shape."""
    import jax
    import jax.numpy as jnp

    out = {}
    rob, a = _load_levels(levels_path, "rob_")
    names = [str(n) for n in a["names"]]
    k_rob, k_gen = jax.random.split(key)
    solved, ret, _ = play(params, rob, k_rob, jnp.zeros((1, 1)), max_steps=ROBUSTNESS_STEPS, mode=rob_mode)
    solved, ret = np.asarray(solved, float), np.asarray(ret, float)
    per = {n: float(solved[a["layout"] == j].mean()) for j, n in enumerate(names)}
    out["robustness"] = {"suite": "robustness", "episodes_per_layout": int((a["layout"] == 0).sum()),
                         "deterministic": rob_mode == "greedy", "solved_rate": per,
                         "mean_return": {n: float(ret[a["layout"] == j].mean()) for j, n in enumerate(names)},
                         "mean_solved_rate": float(np.mean(list(per.values())))}
    gen, _ = _load_levels(levels_path, "gen_")
    solved, ret, _ = play(params, gen, k_gen, jnp.zeros((1, 1)), max_steps=GENERALIZATION_STEPS, mode=gen_mode)
    solved, ret = np.asarray(solved, float), np.asarray(ret, float)
    out["generalization"] = {"suite": "generalization", "layouts": int(len(solved)),
                             "deterministic": gen_mode == "greedy", "solved_rate": float(solved.mean()),
                             "mean_return": float(ret.mean())}
    return out


class _Interval:
    """The reference run's batches since the last report point (host numbers), checkpointable as arrays.

    ``rows``: one per batch, (kind 0 new / 1 replay / 2 edit, slots with an episode, solved slots, sum of slot mean
    returns, entropy, wall s, cpu s); ``levels``: the replay batches' levels (wall map, agent, goal, direction)."""

    KINDS = ("new", "replay", "edit")

    def __init__(self, arrays: dict | None = None):
        self.rows: list[np.ndarray] = []
        self.levels: dict[str, list[np.ndarray]] = {"wall_map": [], "agent_pos": [], "goal_pos": [], "agent_dir": []}
        if arrays:
            self.rows = list(arrays["iv_rows"])
            for k in self.levels:
                self.levels[k] = list(arrays[f"iv_{k}"])

    def add(self, kind: int, stats: dict, entropy: float, wall: float, cpu: float, levels=None) -> None:
        done = np.asarray(stats["episodes"]) > 0
        mean_ret = np.asarray(stats["return_sum"], float)[done] / np.asarray(stats["episodes"])[done]
        self.rows.append(np.array([kind, done.sum(), np.asarray(stats["solved"])[done].sum(), mean_ret.sum(),
                                   entropy, wall, cpu], np.float64))
        if levels is not None:
            for k in self.levels:
                self.levels[k].append(np.asarray(getattr(levels, k)))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"iv_rows": np.array(self.rows, np.float64).reshape(-1, 7)}
        shapes = {"wall_map": (GRID, GRID), "agent_pos": (2,), "goal_pos": (2,), "agent_dir": ()}
        for k, v in self.levels.items():
            out[f"iv_{k}"] = np.stack(v) if v else np.zeros((0, 0, *shapes[k]))
        return out

    def summary(self) -> dict:
        rows = np.array(self.rows, np.float64).reshape(-1, 7)
        out: dict[str, object] = {}

        def rate(mask):
            slots = rows[mask, 1].sum()
            return (float(rows[mask, 2].sum() / slots), float(rows[mask, 3].sum() / slots)) if slots else (None, None)

        for i, kind in enumerate(self.KINDS):
            mask = rows[:, 0] == i
            out[f"{kind}_batches"] = int(mask.sum())
            out[f"{kind}_solved_rate"], out[f"{kind}_mean_return"] = rate(mask)
        out["explore_solved_rate"], out["explore_mean_return"] = rate(rows[:, 0] != 1)
        replay = rows[:, 0] == 1
        out["entropy"] = float(rows[replay, 4].mean()) if replay.any() else None
        out["train_wall_s"], out["train_cpu_s"] = float(rows[:, 5].sum()), float(rows[:, 6].sum())
        return out


def _save_npz_atomic(path: Path, compressed: bool = False, **arrays) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        (np.savez_compressed if compressed else np.savez)(f, **arrays)
    os.replace(tmp, path)


def _write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1) + "\n")
    os.replace(tmp, path)


def reference_driver(ns: dict, g: dict):
    """The patched ``main()``'s training loop (``ns``: its locals; ``g``: the script's globals). The train state
    comes from the original's own ``create_train_state`` with the original's key split; ``train_step`` (one
    DR / replay / mutate iteration) is jitted and called once per iteration until ``opts()["updates"]`` replay
    iterations (gradient updates) are done, evaluating, dumping and checkpointing at each report point."""
    import jax

    o = opts()
    out = Path(o["out"])
    config, level_sampler = ns["config"], ns["level_sampler"]
    rng = jax.random.PRNGKey(config["seed"])
    rng_init, rng_train = jax.random.split(rng)
    runner = (rng_train, ns["create_train_state"](rng_init))
    treedef = jax.tree_util.tree_structure(runner)
    interval, compile_s = _Interval(), 0.0
    ckpt = out / "ckpt.npz"
    if ckpt.exists():
        with np.load(ckpt, allow_pickle=False) as f:
            leaves = [np.asarray(f[f"leaf_{i}"]) for i in range(int(f["num_leaves"]))]
            interval = _Interval({k: np.asarray(f[k]) for k in f.files if k.startswith("iv_")})
        runner = jax.tree_util.tree_unflatten(treedef, [jax.numpy.asarray(x) for x in leaves])
        print(f"accel_vs_jaxued: resumed from {ckpt}", flush=True)

    def counts(ts) -> tuple[int, int, int]:
        return int(ts.num_dr_updates), int(ts.num_replay_updates), int(ts.num_mutation_updates)

    def checkpoint() -> None:
        leaves = jax.device_get(jax.tree_util.tree_leaves(runner))
        _save_npz_atomic(ckpt, num_leaves=np.int64(len(leaves)), **{f"leaf_{i}": np.asarray(x)
                                                                    for i, x in enumerate(leaves)},
                         **interval.arrays())

    play = make_reference_player(ns["eval_env"], o["actions"], runner[1].apply_fn, g["ActorCritic"].initialize_carry)
    step = jax.jit(lambda rs: ns["train_step"](rs, None))
    points = sorted(int(p) for p in o["points"])
    prev = counts(runner[1])
    progress = open(out / "progress.jsonl", "a")
    while prev[1] < o["updates"]:
        t0, c0, cached = time.perf_counter(), time.process_time(), step._cache_size()
        runner, metrics = step(runner)
        now = counts(runner[1])
        stats, losses = jax.device_get((metrics["bench"], metrics["losses"]))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if step._cache_size() != cached:  # this call compiled (the first two: the initial state's types differ)
            compile_s, wall, cpu = compile_s + wall, 0.0, 0.0
        kind = [i for i in range(3) if now[i] != prev[i]]
        assert len(kind) == 1, (prev, now)
        kind = kind[0]  # 0 new (DR), 1 replay, 2 edit (mutate)
        levels = jax.device_get(runner[1].replay_last_level_batch) if kind == 1 else None
        interval.add(kind, stats, float(losses[1][2]), wall, cpu, levels)
        prev = now
        if kind != 1:
            continue
        update = now[1]
        if update % LOG_INTERVAL == 0:
            s = interval.summary()
            progress.write(json.dumps({"update": update, "iterations": now, "compile_s": compile_s, **s}) + "\n")
            progress.flush()
        if update in points:
            _reference_report(out, update, runner, interval, now, play, level_sampler, o, compile_s)
            interval = _Interval()
            checkpoint()
        elif update % o["checkpoint_every"] == 0:
            checkpoint()
    progress.close()
    checkpoint()
    return runner[1]


def _reference_report(out: Path, update: int, runner, interval: _Interval, iterations, play, level_sampler, o,
                      compile_s) -> None:
    import jax

    ts = runner[1]
    t0, c0 = time.perf_counter(), time.process_time()
    key = jax.random.fold_in(jax.random.PRNGKey(o["eval_seed"]), update)
    results = _suite_results(play, ts.params, o["levels"], key, "sample", "greedy")
    eval_wall, eval_cpu = time.perf_counter() - t0, time.process_time() - c0
    sampler = jax.device_get(ts.sampler)
    size = int(sampler["size"])
    scores = np.asarray(sampler["scores"], float)[:size]
    finite = scores[np.isfinite(scores)]
    levels = sampler["levels"]
    record = {
        "update": update, "iterations": dict(zip(("new", "replay", "edit"), iterations, strict=True)),
        "env_steps": int(sum(iterations)) * o["num_train_envs"] * o["num_steps"],
        **results,
        "interval": {**interval.summary(), "eval_wall_s": eval_wall, "eval_cpu_s": eval_cpu, "compile_s": compile_s},
        "buffer": {"size": size, "episode_count": int(sampler["episode_count"]),
                   "score_mean": float(finite.mean()) if finite.size else None,
                   "score_max": float(finite.max()) if finite.size else None},
    }
    buffer = {f"buffer_{k}": np.asarray(getattr(levels, k))[:size]
              for k in ("wall_map", "agent_pos", "goal_pos", "agent_dir")}
    _save_npz_atomic(out / f"report_{update}.npz", compressed=True, **buffer, buffer_scores=scores,
                     buffer_timestamps=np.asarray(sampler["timestamps"])[:size],
                     **{k[3:]: v for k, v in interval.arrays().items()})  # rows: per batch (_Interval)
    _write_json_atomic(out / f"report_{update}.json", record)
    print(f"accel_vs_jaxued: update {update}: robustness {results['robustness']['mean_solved_rate']:.3f}, "
          f"generalization {results['generalization']['solved_rate']:.3f}", flush=True)


def jaxued_calibration_worker(levels_path: str, num_actions: int, seed: int) -> dict:
    """The JaxUED half of --calibrate: random and given-action episodes on the exported levels, and JaxUED's
    prefabs that pathcl's suite also has (as rows of text in pathcl's legend)."""
    import jax
    from jaxued.environments import Maze
    from jaxued.environments.maze.level import Level, prefabs

    env = Maze(max_height=GRID, max_width=GRID, agent_view_size=5, normalize_obs=True)  # maze_plr.py's env
    play = make_reference_player(env, num_actions)
    out = _suite_results(play, None, levels_path, jax.random.PRNGKey(seed), "random", "random")
    for prefix, steps in (("rob_", ROBUSTNESS_STEPS), ("gen_", GENERALIZATION_STEPS)):
        levels, a = _load_levels(levels_path, prefix)
        solved, _, length = play(None, levels, jax.random.PRNGKey(seed), a["actions"], max_steps=steps,
                                 mode="actions")
        out[f"{prefix}paired"] = {"solved": np.asarray(solved).astype(int).tolist(),
                                  "length": np.asarray(length).tolist()}
    out["prefabs"] = {}
    for ours, theirs in JAXUED_PREFABS.items():
        lv = Level.from_str(prefabs[theirs])
        rows = [["#" if w else "." for w in row] for row in np.asarray(lv.wall_map)]
        (ax, ay), (gx, gy) = np.asarray(lv.agent_pos).tolist(), np.asarray(lv.goal_pos).tolist()
        rows[ay][ax], rows[gy][gx] = "A", "G"
        out["prefabs"][ours] = {"jaxued_name": theirs, "rows": ["".join(r) for r in rows],
                                "agent_dir": int(lv.agent_dir)}
    return out


# --- host side: running the two sides ----------------------------------------------------------------------------
def report_points(updates: int, every: int) -> list[int]:
    if every <= 0 or updates <= 0:
        raise SystemExit("--updates and --report-every must be positive")
    if every % LOG_INTERVAL:
        raise SystemExit(f"--report-every must be a multiple of {LOG_INTERVAL} (pathcl's log interval)")
    return sorted({*range(every, updates + 1, every), updates})


def reference_flags(seed: int, actions: int, buffer_size: int) -> dict[str, object]:
    flags = {flag: value for _, flag, value, _, _ in SETTINGS if flag != "-"}
    flags.update(EXTRA_FLAGS, seed=seed, level_buffer_capacity=buffer_size)
    return flags


def _argv(flags: dict[str, object]) -> list[str]:
    out = []
    for k, v in flags.items():
        if isinstance(v, bool):
            out.append(f"--{k}" if v else f"--no-{k}")
        else:
            out += [f"--{k}", str(v)]
    return out


def _jaxued_commit(src: Path) -> str | None:
    path = src / "COMMIT"
    return path.read_text().strip() if path.exists() else None


def run_reference(args) -> int:
    out = Path(args.run_reference).resolve()
    src = Path(args.jaxued_src)
    script = src / SCRIPT
    if not script.exists():
        raise SystemExit(f"no JaxUED script at {script} (see the setup in this file's docstring)")
    points = report_points(args.updates, args.report_every)
    flags = reference_flags(args.seed, args.actions, args.buffer_size)
    original = script.read_text()
    options = {"out": str(out), "levels": str(out / "levels.npz"), "updates": args.updates, "points": points,
               "actions": args.actions, "lstm_features": 64, "checkpoint_every": args.checkpoint_every,
               "eval_seed": 10_000 + args.seed, "num_train_envs": flags["num_train_envs"],
               "num_steps": flags["num_steps"], "patch_actions": args.actions == 3, "raw_obs": args.jaxued_raw_obs}
    patched, applied = patch_reference(original, options)
    settings = {"flags": flags, "patches": applied, "jaxued_commit": _jaxued_commit(src),
                "maze_plr_sha256": hashlib.sha256(original.encode()).hexdigest(),
                "options": {k: v for k, v in options.items() if k not in ("updates", "points")}}
    saved = out / "settings.json"
    if saved.exists():
        old = json.loads(saved.read_text())
        if {k: old.get(k) for k in settings} != settings:
            raise SystemExit(f"{out} holds a reference run with other settings; choose another directory")
    else:
        out.mkdir(parents=True, exist_ok=True)
        if any(p.name != "log.txt" for p in out.iterdir()):
            raise SystemExit(f"{out} is not empty and is no reference run")
        export_suites(out / "levels.npz")
        _write_json_atomic(saved, settings)
    (out / "maze_plr_patched.py").write_text(patched)
    _write_json_atomic(out / "options.json", options)
    with tempfile.TemporaryDirectory(prefix="accel_vs_jaxued_") as tmp:
        (Path(tmp) / "maze_plr_patched.py").write_text(patched)
        (Path(tmp) / "wandb.py").write_text(_WANDB_STUB)
        cmd = [args.venv_python, "-u", str(Path(tmp) / "maze_plr_patched.py"), *_argv(flags)]
        if args.core is not None:
            cmd = ["taskset", "-c", str(args.core), *cmd]
        env = {**os.environ, OPTS_ENV: str(out / "options.json"), "JAX_PLATFORMS": "cpu", "PYTHONPATH": "",
               "WANDB_MODE": "disabled"}
        print(" ".join(cmd), flush=True)
        with open(out / "log.txt", "a") as log:
            log.write(f"\n# {time.strftime('%Y-%m-%dT%H:%M:%S')} {' '.join(cmd)}\n")
            log.flush()
            proc = subprocess.run(cmd, cwd=tmp, env=env, stdout=log, stderr=subprocess.STDOUT, check=False)
    if proc.returncode != 0:
        print(f"the reference run failed (exit {proc.returncode}); see {out / 'log.txt'}", file=sys.stderr)
    return proc.returncode


def _pathcl_has(field: str) -> bool:
    import dataclasses

    from pathcl.train import maze

    klass, _, name = field.rpartition(".")
    target = {"": maze.TrainConfig, "network": maze.NetworkConfig}[klass]
    return name in {f.name for f in dataclasses.fields(target)}


def pathcl_sets(actions: int, buffer_size: int, extra: list[str]) -> list[str]:
    sets = [s if not s.startswith("buffer_size=") else f"buffer_size={buffer_size}" for s in PATHCL_SETS]
    if _pathcl_has("network.num_actions"):
        sets.append(f"network.num_actions={actions}")
    elif actions != 3:
        raise SystemExit("this pathcl has no network.num_actions: it trains 3 actions only")
    if _pathcl_has("replay_mode"):
        sets.append("replay_mode=rollout")  # JaxUED's: each worker keeps its level for the whole rollout
    return sets + list(extra)


def _proc_cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime, all threads


def _watch_cpu(proc: subprocess.Popen, metrics: Path, sink: Path, stop: threading.Event) -> None:
    """While ``proc`` runs: at every new metrics.jsonl line, the process's CPU seconds so far (pathcl's lines
    carry only wall-clock rates, and both cores are shared)."""
    try:  # lines of earlier segments (a resume keeps them) are not this process's
        seen = len(metrics.read_text().splitlines())
    except OSError:
        seen = 0
    t0 = time.perf_counter()
    with open(sink, "a") as f:
        while not stop.wait(0.2):
            try:
                lines = metrics.read_text().splitlines()
            except OSError:
                continue
            if len(lines) > seen:
                cpu = _proc_cpu_s(proc.pid)
                for line in lines[seen:]:
                    with contextlib.suppress(json.JSONDecodeError):
                        f.write(json.dumps({"update": json.loads(line)["update"], "pid": proc.pid, "cpu_s": cpu,
                                            "wall_s": time.perf_counter() - t0}) + "\n")
                f.flush()
                seen = len(lines)


def run_pathcl(args) -> int:
    out = Path(args.run_pathcl).resolve()
    points = report_points(args.updates, args.report_every)
    sets = pathcl_sets(args.actions, args.buffer_size, args.pathcl_set)
    bench = out / "bench"
    for point in points:
        if (bench / f"update_{point}" / "latest.npz").exists():
            continue
        cmd = [sys.executable, "-m", "pathcl", "train", "maze", "--out", str(out), "--updates", str(point)]
        if not (out / "config.json").exists():
            cmd += ["--curriculum", "accel", "--preset", "cpu", "--seed", str(args.seed), "--eval-interval",
                    str(args.report_every), *[x for s in sets for x in ("--set", s)]]
        else:
            cmd.append("--resume")  # pathcl's resume repeats the uninterrupted run exactly
        if args.core is not None:
            cmd = ["taskset", "-c", str(args.core), *cmd]
        print(" ".join(cmd), flush=True)
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.Popen(cmd)
        stop = threading.Event()
        while not (out / "config.json").exists() and proc.poll() is None:
            time.sleep(0.2)
        if not (out / "config.json").exists():  # pathcl refused the run: leave no directory behind
            return proc.wait() or 1
        bench.mkdir(exist_ok=True)  # only now: pathcl refuses to start a run in a non-empty directory
        watcher = threading.Thread(target=_watch_cpu, args=(proc, out / "metrics.jsonl", bench / "cpu.jsonl", stop),
                                   daemon=True)
        watcher.start()
        code = proc.wait()
        stop.set()
        watcher.join()
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        with open(bench / "cpu.jsonl", "a") as f:  # the whole segment: start-up, compilation, the last evaluation
            f.write(json.dumps({"update": "end", "pid": proc.pid, "segment_cpu_s": after.ru_utime + after.ru_stime
                                - before.ru_utime - before.ru_stime, "exit": code}) + "\n")
        if code != 0:
            return code
        (bench / f"update_{point}").mkdir(parents=True, exist_ok=True)
        shutil.copy2(out / "ckpt" / "latest.npz", bench / f"update_{point}" / "latest.npz")
    return 0


# --- calibration ----------------------------------------------------------------------------------------------
def _pathcl_random_policy(num_actions: int):
    import jax
    import jax.numpy as jnp

    from pathcl.evaluate.maze import MazePolicy

    def act(params, carry, obs, state, resets, key, deterministic):
        return carry, jax.random.randint(key, resets.shape, 0, num_actions)

    return MazePolicy(f"random{num_actions}", lambda n: jnp.zeros((n,)), act)


def _pathcl_play_actions(levels, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pathcl's environment (``MazeParams()``, as its suites) on ``levels`` with ``actions[level, t]``: solved and
    length of each first episode."""
    import jax
    import jax.numpy as jnp

    from pathcl.envs.maze import MazeParams, reset, stack_levels, step

    params, arrays = MazeParams(), stack_levels(levels)
    _, state = jax.vmap(reset, in_axes=(None, 0))(params, arrays)
    n = len(levels)

    def body(c, a):
        state, alive, ret, length = c
        _, state, reward, done = jax.vmap(step, in_axes=(None, 0, 0))(params, state, a.astype(jnp.int32))
        return (state, alive & ~done, ret + reward * alive, length + alive.astype(jnp.int32)), None

    init = (state, jnp.ones(n, bool), jnp.zeros(n), jnp.zeros(n, jnp.int32))
    (_, _, ret, length), _ = jax.jit(lambda s, xs: jax.lax.scan(body, s, xs))(init, jnp.asarray(actions.T))
    return np.asarray(ret > 0), np.asarray(length)


def _z(p1: float, n1: int, p2: float, n2: int) -> tuple[float, float, float]:
    se1, se2 = math.sqrt(max(p1 * (1 - p1), 1e-12) / n1), math.sqrt(max(p2 * (1 - p2), 1e-12) / n2)
    return se1, se2, (p1 - p2) / math.hypot(se1, se2)


def calibrate(args) -> int:
    from pathcl.evaluate.maze import play, robustness

    policy = _pathcl_random_policy(args.actions)
    with tempfile.TemporaryDirectory(prefix="accel_vs_jaxued_cal_") as tmp:
        path = Path(tmp) / "levels.npz"
        suites = export_suites(path, episodes=args.calib_episodes, gen_repeats=args.calib_gen_repeats,
                               paired_seed=args.seed, num_actions=args.actions)
        cmd = [args.venv_python, str(Path(__file__).resolve()), "--jaxued-worker", "calibrate", "--levels", str(path),
               "--actions", str(args.actions), "--seed", str(args.seed)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False,
                              env={**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": ""})
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        ref = json.loads(proc.stdout.strip().splitlines()[-1])
        ref_s = time.perf_counter() - t0
        arrays = suites["arrays"]
        t0 = time.perf_counter()
        ours_rob = robustness(policy, episodes=args.calib_episodes, seed=args.seed)
        gen = play(policy, suites["gen"], seed=args.seed, deterministic=True)
        ours_gen = float(gen["solved"].mean())
        paired = {}
        for prefix, levels in (("rob_", suites["rob"]), ("gen_", suites["gen"])):
            solved, length = _pathcl_play_actions(levels, arrays[f"{prefix}actions"])
            theirs = ref[f"{prefix}paired"]
            paired[prefix[:-1]] = {"episodes": len(levels),
                                   "solved_mismatches": int((solved.astype(int) != np.array(theirs["solved"])).sum()),
                                   "length_mismatches": int((length != np.array(theirs["length"])).sum()),
                                   "solved_rate": float(solved.mean())}
        ours_s = time.perf_counter() - t0
    from pathcl.envs.maze import robustness_layouts

    layouts = robustness_layouts()
    prefab_check = {}
    for name, fab in ref["prefabs"].items():
        lv = layouts[name]
        same = lv.to_rows() == fab["rows"] and lv.agent_dir == fab["agent_dir"]
        prefab_check[name] = {"jaxued_name": fab["jaxued_name"], "same": bool(same)}
    rows = []
    n_rob = args.calib_episodes
    for name in suites["names"]:
        p1, p2 = ref["robustness"]["solved_rate"][name], ours_rob["solved_rate"][name]
        rows.append((name, p1, p2, *_z(p1, n_rob, p2, n_rob)))
    p1, p2 = ref["robustness"]["mean_solved_rate"], ours_rob["mean_solved_rate"]
    rows.append(("robustness mean", p1, p2, *_z(p1, n_rob * len(suites["names"]), p2, n_rob * len(suites["names"]))))
    n_gen = len(suites["gen"])
    rows.append(("generalization", ref["generalization"]["solved_rate"], ours_gen,
                 *_z(ref["generalization"]["solved_rate"], n_gen, ours_gen, n_gen)))
    result = {"settings": {"actions": args.actions, "seed": args.seed, "robustness_episodes": n_rob,
                           "generalization_episodes": n_gen, "robustness_steps": ROBUSTNESS_STEPS},
              "rows": [{"statistic": r[0], "jaxued": r[1], "pathcl": r[2], "jaxued_se": r[3], "pathcl_se": r[4],
                        "z": r[5], "agree": abs(r[5]) <= 3} for r in rows],
              "paired": paired, "prefabs": prefab_check, "seconds": {"jaxued": ref_s, "pathcl": ours_s}}
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"uniform random policy, {args.actions} actions: {n_rob} episodes per robustness layout "
          f"({ROBUSTNESS_STEPS} steps), {n_gen} generalization episodes")
    print(f"{'layout':24s} {'JaxUED':>16s} {'pathcl':>16s} {'z':>6s}")
    for r in result["rows"]:
        flag = "" if r["agree"] else "  DIFFERS"
        print(f"{r['statistic']:24s} {r['jaxued']:7.3f} +- {r['jaxued_se']:.3f} {r['pathcl']:7.3f} +- "
              f"{r['pathcl_se']:.3f} {r['z']:6.1f}{flag}")
    for suite, p in paired.items():
        print(f"same actions, {suite}: {p['episodes']} episodes, {p['solved_mismatches']} solved and "
              f"{p['length_mismatches']} length mismatches (solved rate {p['solved_rate']:.3f})")
    same = [f"{k}={v['jaxued_name']}" for k, v in prefab_check.items() if v["same"]]
    other = [f"{k}!={v['jaxued_name']}" for k, v in prefab_check.items() if not v["same"]]
    print(f"JaxUED prefabs identical to pathcl's layouts: {', '.join(same) or 'none'}"
          + (f"; DIFFERENT: {', '.join(other)}" if other else ""))
    return 0


# --- the report ---------------------------------------------------------------------------------------------------
_COMPLEXITY: dict = {}


def _complexity(levels) -> dict[str, float | None]:
    """Mean blocks, mean shortest path over the solvable levels and the solvable fraction (pathcl's
    ``MazeFamily.complexity``, memoized)."""
    from pathcl.envs.maze import MazeFamily

    family = MazeFamily()
    rows = []
    for lv in levels:
        key = hash(lv)
        if key not in _COMPLEXITY:
            _COMPLEXITY[key] = family.complexity(lv)
        rows.append(_COMPLEXITY[key])
    if not rows:
        return {"blocks": None, "shortest_path": None, "solvable": None}
    solvable = np.array([r["solvable"] for r in rows], bool)
    sp = np.array([r["shortest_path"] for r in rows])
    return {"blocks": float(np.mean([r["blocks"] for r in rows])),
            "shortest_path": float(sp[solvable].mean()) if solvable.any() else None,
            "solvable": float(solvable.mean())}


def _distinct(wall_map, agent_pos, goal_pos, agent_dir) -> float | None:
    """Mean number of distinct levels per batch (arrays with a leading batch axis)."""
    if len(wall_map) == 0:
        return None
    counts = []
    for b in range(len(wall_map)):
        rows = np.concatenate([wall_map[b].reshape(len(wall_map[b]), -1).astype(np.uint8), agent_pos[b],
                               goal_pos[b], agent_dir[b][:, None]], axis=1)
        counts.append(len(np.unique(rows, axis=0)))
    return float(np.mean(counts))


def reference_point(run: Path, update: int) -> dict | None:
    path = run / f"report_{update}.json"
    if not path.exists():
        return None
    rec = json.loads(path.read_text())
    iv = rec["interval"]
    with np.load(run / f"report_{update}.npz", allow_pickle=False) as f:
        a = {k: np.asarray(f[k]) for k in f.files}
    buf = _complexity(jaxued_to_levels(a["buffer_wall_map"], a["buffer_agent_pos"], a["buffer_goal_pos"],
                                       a["buffer_agent_dir"]))
    if len(a["wall_map"]):
        flat = {k: a[k].reshape(-1, *a[k].shape[2:]) for k in ("wall_map", "agent_pos", "goal_pos", "agent_dir")}
        train = _complexity(jaxued_to_levels(flat["wall_map"], flat["agent_pos"], flat["goal_pos"], flat["agent_dir"]))
    else:
        train = _complexity([])
    replays = iv["replay_batches"]
    return {
        "robustness": rec["robustness"]["solved_rate"], "robustness_mean": rec["robustness"]["mean_solved_rate"],
        "generalization": rec["generalization"]["solved_rate"],
        "replay_solved_rate": iv["replay_solved_rate"], "replay_mean_return": iv["replay_mean_return"],
        "explore_solved_rate": iv["explore_solved_rate"], "entropy": iv["entropy"],
        "score_mean": rec["buffer"]["score_mean"], "score_max": rec["buffer"]["score_max"],
        "buffer_size": rec["buffer"]["size"],
        "buffer_blocks": buf["blocks"], "buffer_shortest_path": buf["shortest_path"],
        "buffer_solvable": buf["solvable"],
        "replay_blocks": train["blocks"], "replay_shortest_path": train["shortest_path"],
        "replay_solvable": train["solvable"],
        "distinct_levels": _distinct(a["wall_map"], a["agent_pos"], a["goal_pos"], a["agent_dir"]),
        "exploratory_batches": rec["iterations"]["new"] + rec["iterations"]["edit"],
        "env_steps": rec["env_steps"],
        "cpu_s_per_update": (iv["train_cpu_s"] / replays) if replays else None,
        "wall_s_per_update": (iv["train_wall_s"] / replays) if replays else None,
        "eval_cpu_s": iv["eval_cpu_s"],
    }


def _weighted(lines: list[dict], key: str, weight=None) -> float | None:
    vals, weights = [], []
    for line, w in lines:
        v = line.get(key)
        if v is None:
            continue
        ww = w * (weight(line) if weight else 1.0)
        if ww > 0:
            vals.append(v)
            weights.append(ww)
    return float(np.average(vals, weights=weights)) if weights else None


def _pathcl_buffer(run: Path, update: int) -> dict[str, float | None]:
    """Blocks / shortest path / solvable of the ACCEL buffer in pathcl's checkpoint of ``update`` (its meta only:
    the documented ``.npz`` layout of ``pathcl.train.checkpoint``, no train-state template needed)."""
    from pathcl.envs.maze import MazeFamily

    for path in (run / "bench" / f"update_{update}" / "latest.npz", run / "ckpt" / "latest.npz"):
        if not path.exists():
            continue
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(bytes(f["meta"]).decode())
        if meta["counters"]["update"] != update:
            continue
        family = MazeFamily()
        state = meta["curriculum"]["state"]
        return _complexity([family.decode(d) for d in state["levels"]])
    return {"blocks": None, "shortest_path": None, "solvable": None}


def pathcl_point(run: Path, update: int, prev: int, every: int) -> dict | None:
    from pathcl.train.rundir import read_config, read_metrics

    path = run / "eval" / f"update_{update}.json"
    if not path.exists():
        return None
    ev = json.loads(path.read_text())
    lines, last = [], 0
    metrics = read_metrics(run)
    for line in metrics:
        if prev < line["update"] <= update:
            lines.append((line, line["update"] - last))
        last = line["update"]
    at = next((line for line in metrics if line["update"] == update), {})
    cur = at.get("curriculum", {})
    size = read_config(run)["curriculum_hparams"]["buffer_size"]
    buf = _pathcl_buffer(run, update)

    def solvable_sp(line):  # train_level_shortest_path averages -1 for unsolvable levels in; undo that
        s, sp = line.get("train_level_solvable"), line.get("train_level_shortest_path")
        return None if s is None or sp is None or s == 0 else (sp + (1 - s)) / s

    for line, _ in lines:
        line["_train_sp_solvable"] = solvable_sp(line)
    cpu = _pathcl_cpu(run, every)
    return {
        "robustness": ev["robustness"]["solved_rate"], "robustness_mean": ev["robustness"]["mean_solved_rate"],
        "generalization": ev["generalization"]["solved_rate"],
        "replay_solved_rate": _weighted(lines, "solved_rate"), "replay_mean_return": _weighted(lines, "mean_return"),
        "explore_solved_rate": _weighted(lines, "explore_solved_rate"), "entropy": _weighted(lines, "entropy"),
        "score_mean": cur.get("score_mean"), "score_max": cur.get("score_max"),
        "buffer_size": None if cur.get("buffer_fill") is None else round(cur["buffer_fill"] * size),
        "buffer_blocks": buf["blocks"], "buffer_shortest_path": buf["shortest_path"],
        "buffer_solvable": buf["solvable"],
        "replay_blocks": _weighted(lines, "train_level_blocks"),
        "replay_shortest_path": _weighted(lines, "_train_sp_solvable",
                                          weight=lambda li: li.get("train_level_solvable") or 0.0),
        "replay_solvable": _weighted(lines, "train_level_solvable"),
        "distinct_levels": _weighted(lines, "distinct_levels"),
        "exploratory_batches": at.get("exploratory_batches"), "env_steps": at.get("env_steps"),
        "cpu_s_per_update": cpu.get("steady"), "wall_s_per_update": None, "eval_cpu_s": cpu.get("eval"),
    }


def _pathcl_cpu(run: Path, every: int) -> dict[str, float | None]:
    """Steady-state CPU s per PPO update (log intervals with no evaluation in them, the first one - compilation and
    the buffer's fill - left out) and the extra CPU s of an evaluation, from ``bench/cpu.jsonl``."""
    path = run / "bench" / "cpu.jsonl"
    if not path.exists():
        return {}
    rows = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    ends = {r["pid"]: r["segment_cpu_s"] for r in rows if r["update"] == "end"}
    last = {r["pid"]: r for r in rows if r["update"] != "end"}  # each process's last metrics line
    rows = [r for r in rows if r["update"] != "end"]
    steady, with_eval = [], []
    for a, b in zip(rows, rows[1:], strict=False):
        if a["pid"] != b["pid"] or a["cpu_s"] is None or b["cpu_s"] is None or b["update"] <= a["update"]:
            continue
        rate = (b["cpu_s"] - a["cpu_s"]) / (b["update"] - a["update"])
        (with_eval if a["update"] % every == 0 else steady).append((rate, b["update"] - a["update"]))
    out: dict[str, float | None] = {"steady": float(np.median([r for r, _ in steady])) if steady else None}
    if with_eval and out["steady"] is not None:
        out["eval"] = float(np.median([(r - out["steady"]) * n for r, n in with_eval]))
    # after a segment's last metrics line: its final evaluation, the checkpoint and the exit
    tails = [ends[pid] - r["cpu_s"] for pid, r in last.items() if pid in ends and r["cpu_s"] is not None]
    out["segment_tail"] = float(np.median(tails)) if tails else None
    return out


_ROWS = (("robustness_mean", "robustness mean", 3), ("generalization", "generalization", 3),
         ("replay_solved_rate", "replay solved rate", 3), ("replay_mean_return", "replay mean return", 3),
         ("explore_solved_rate", "explore solved rate", 3), ("entropy", "policy entropy", 3),
         ("score_mean", "buffer score mean", 4), ("score_max", "buffer score max", 4),
         ("buffer_blocks", "buffer blocks", 1), ("buffer_shortest_path", "buffer shortest path", 1),
         ("buffer_solvable", "buffer solvable", 3), ("replay_blocks", "replay-batch blocks", 1),
         ("replay_shortest_path", "replay-batch shortest path", 1), ("distinct_levels", "distinct per replay batch", 1),
         ("exploratory_batches", "exploratory batches", 0), ("cpu_s_per_update", "CPU s / update (train)", 3),
         ("eval_cpu_s", "CPU s / evaluation", 1))


def _fmt(values: list, digits: int) -> str:
    vals = [v for v in values if v is not None]
    if not vals:
        return "-"
    mean = float(np.mean(vals))
    each = " ".join(f"{v:.{digits}f}" for v in values if v is not None)
    return f"{mean:.{digits}f}" + (f" ({each})" if len(vals) > 1 else "")


def _settings_check(ref_dirs: list[Path], ours: list[Path]) -> list[str]:
    from pathcl.train.rundir import read_config

    problems, actions = [], {}
    for run in ref_dirs:
        saved = json.loads((run / "settings.json").read_text())
        flags = saved["flags"]
        actions[str(run)] = saved["options"]["actions"]
        for name, flag, value, _, _ in SETTINGS:
            if flag != "-" and flags.get(flag) != value:
                problems.append(f"{run}: --{flag} {flags.get(flag)!r} (expected {value!r}, {name})")
    for run in ours:
        config = read_config(run)
        actions[str(run)] = config["network"].get("num_actions", 3)
        for name, _, _, key, value in SETTINGS:
            if key == "-":
                continue
            cur = config
            for part in key.split("."):
                cur = cur.get(part) if isinstance(cur, dict) else None
            if cur != value:
                problems.append(f"{run}: {key} = {cur!r} (expected {value!r}, {name})")
    if len(set(actions.values())) > 1:
        problems.append(f"the runs have different numbers of actions: {actions}")
    return problems


def report(args) -> int:
    ref_dirs, ours = [Path(p) for p in args.report], [Path(p) for p in (args.pathcl or [])]
    updates = sorted({int(p.stem.split("_")[1]) for d in ref_dirs for p in d.glob("report_*.json")}
                     | {int(p.stem.split("_")[1]) for d in ours for p in (d / "eval").glob("update_*.json")})
    every = updates[0] if updates else 0
    table, prev = {}, 0
    for u in updates:
        table[u] = {"jaxued": [reference_point(d, u) for d in ref_dirs],
                    "pathcl": [pathcl_point(d, u, prev, every) for d in ours]}
        prev = u
    result = {"jaxued_runs": [str(d) for d in ref_dirs], "pathcl_runs": [str(d) for d in ours],
              "settings_problems": _settings_check(ref_dirs, ours), "points": table}
    if args.json:
        print(json.dumps(result, indent=1, default=float))
        return 0
    print("settings: " + ("all matched" if not result["settings_problems"] else
                          "MISMATCHED\n  " + "\n  ".join(result["settings_problems"])))
    patches = {", ".join(json.loads((d / "settings.json").read_text())["patches"]) for d in ref_dirs}
    print("JaxUED patches: " + " | ".join(sorted(patches)))
    for u, sides in table.items():
        ref = [r for r in sides["jaxued"] if r is not None]
        our = [r for r in sides["pathcl"] if r is not None]
        print(f"\nupdate {u} (JaxUED runs: {len(ref)}, pathcl runs: {len(our)}; mean (per run))")
        print(f"{'statistic':34s} {'JaxUED ACCEL':>30s} {'pathcl ACCEL':>30s}")
        layouts = list((ref or our)[0]["robustness"]) if (ref or our) else []
        for name in layouts:
            print(f"{'robustness ' + name:34s} {_fmt([r['robustness'][name] for r in ref], 2):>30s} "
                  f"{_fmt([r['robustness'][name] for r in our], 2):>30s}")
        for key, label, digits in _ROWS:
            print(f"{label:34s} {_fmt([r[key] for r in ref], digits):>30s} {_fmt([r[key] for r in our], digits):>30s}")
    return 0


# --- command line ----------------------------------------------------------------------------------------------------
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--calibrate", action="store_true", help="random policy on both sides' copies of the layouts")
    what.add_argument("--run-reference", metavar="OUT", help="train JaxUED's ACCEL (patched) into OUT")
    what.add_argument("--run-pathcl", metavar="OUT", help="train pathcl's ACCEL at the same settings into OUT")
    what.add_argument("--report", nargs="+", metavar="REF_DIR", help="side-by-side table of reference runs ...")
    what.add_argument("--jaxued-worker", choices=("calibrate",), help=argparse.SUPPRESS)
    parser.add_argument("--pathcl", nargs="+", metavar="PATHCL_DIR", help="... and pathcl runs (with --report)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--updates", type=int, default=2000, help="gradient (PPO) updates, default 2000")
    parser.add_argument("--report-every", type=int, default=500, help="report points every k updates (default 500)")
    parser.add_argument("--actions", type=int, choices=(3, 7), default=3, help="policy actions on both sides (3)")
    parser.add_argument("--buffer-size", type=int, default=4000, help="ACCEL buffer on both sides (4000)")
    parser.add_argument("--core", type=int, help="pin the training process to this core (taskset -c)")
    parser.add_argument("--checkpoint-every", type=int, default=100,
                        help="reference: checkpoint every k gradient updates besides the report points (100)")
    parser.add_argument("--jaxued-raw-obs", action="store_true",
                        help="reference: patch normalize_obs=True to False (raw codes, as pathcl)")
    parser.add_argument("--pathcl-set", action="append", default=[], metavar="KEY=VALUE",
                        help="pathcl: an extra --set after the matched ones (repeatable)")
    parser.add_argument("--venv-python", default=DEFAULT_VENV_PYTHON, help=f"JaxUED's venv ({DEFAULT_VENV_PYTHON})")
    parser.add_argument("--jaxued-src", default=DEFAULT_JAXUED_SRC, help=f"JaxUED's tree ({DEFAULT_JAXUED_SRC})")
    parser.add_argument("--calib-episodes", type=int, default=1000, help="calibration: episodes per layout (1000)")
    parser.add_argument("--calib-gen-repeats", type=int, default=10,
                        help="calibration: plays of each generalization layout (10)")
    parser.add_argument("--levels", help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help="print one JSON object (--calibrate, --report)")
    args = parser.parse_args(argv)
    if args.jaxued_worker:
        print(json.dumps(jaxued_calibration_worker(args.levels, args.actions, args.seed)))
        return 0
    if args.buffer_size != 4000:
        print(f"note: buffer size {args.buffer_size}, not 4000 (the report's settings check will say so)",
              file=sys.stderr)
    if args.calibrate:
        return calibrate(args)
    if args.run_reference:
        return run_reference(args)
    if args.run_pathcl:
        return run_pathcl(args)
    return report(args)


if __name__ == "__main__":
    sys.exit(main())
