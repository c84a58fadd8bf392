"""The pure-JAX maze: dynamics, observation, auto-reset, vmap, BFS, the oracle and rendering."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib import image as mpimg

from pathcl.envs.maze import (
    FORWARD,
    NUM_ACTIONS,
    TURN_LEFT,
    TURN_RIGHT,
    UNREACHABLE,
    MazeFamily,
    MazeLevel,
    MazeParams,
    distance_map,
    distance_map_np,
    oracle_action,
    render_episode,
    render_level,
    reset,
    robustness_layouts,
    save_layout_grid,
    save_png,
    shortest_path_length,
    shortest_path_length_np,
    stack_levels,
    step,
)

PARAMS = MazeParams()


def layout(marks: dict[tuple[int, int], str]) -> list[str]:
    """13 free rows with the given interior cells set to '#', 'A' or 'G'."""
    grid = [["."] * 13 for _ in range(13)]
    for (r, c), ch in marks.items():
        grid[r][c] = ch
    return ["".join(row) for row in grid]


# Agent at interior (2, 2); blocks at (0, 1), (4, 5), (0, 6); goal at (1, 3).
VIEW_ROWS = layout({(2, 2): "A", (0, 1): "#", (1, 3): "G", (4, 5): "#", (0, 6): "#"})


def level_of(rows, agent_dir=0, max_steps=250) -> MazeLevel:
    return MazeLevel.from_rows(rows, agent_dir=agent_dir, max_steps=max_steps)


# One compiled version of each function for the default params (few shapes keep the tests fast).
j_reset = jax.jit(functools.partial(reset, PARAMS))
j_step = jax.jit(functools.partial(step, PARAMS))


def run_actions(level: MazeLevel, actions, params: MazeParams = PARAMS):
    """Step through ``actions``; returns the list of (state, reward, done) after each step."""
    stepper = j_step if params == PARAMS else jax.jit(functools.partial(step, params))
    _, state = j_reset(level.to_arrays())
    out = []
    for a in actions:
        _, state, reward, done = stepper(state, jnp.int32(a))
        out.append((state, float(reward), bool(done)))
    return out


def grid_pos(state) -> tuple[int, int]:
    return tuple(int(x) for x in state.agent_pos)


# --- dynamics ---------------------------------------------------------------------------------------
def test_num_actions_and_reset_state():
    assert NUM_ACTIONS == 3
    level = level_of(VIEW_ROWS, agent_dir=3)
    obs, state = j_reset(level.to_arrays())
    assert grid_pos(state) == (3, 3)  # interior (2, 2) + the outer wall
    assert int(state.agent_dir) == 3 and int(state.t) == 0
    assert obs.image.shape == (5, 5, 3) and obs.image.dtype == jnp.uint8
    assert obs.direction.dtype == jnp.int32 and int(obs.direction) == 3


@pytest.mark.parametrize(
    "start, action, expected",
    [(0, TURN_LEFT, 3), (0, TURN_RIGHT, 1), (3, TURN_RIGHT, 0), (2, TURN_LEFT, 1), (1, FORWARD, 1)],
)
def test_turns_change_direction(start, action, expected):
    [(state, reward, done)] = run_actions(level_of(VIEW_ROWS, agent_dir=start), [action])
    assert int(state.agent_dir) == expected and reward == 0.0 and not done


@pytest.mark.parametrize("direction, delta", [(0, (0, 1)), (1, (1, 0)), (2, (0, -1)), (3, (-1, 0))])
def test_forward_moves_one_cell_along_direction(direction, delta):
    [(state, _, _)] = run_actions(level_of(layout({(6, 6): "A", (0, 0): "G"}), agent_dir=direction), [FORWARD])
    assert grid_pos(state) == (7 + delta[0], 7 + delta[1])
    assert int(state.t) == 1


def test_interior_wall_blocks_forward():
    rows = layout({(5, 5): "A", (5, 6): "#", (0, 0): "G"})
    [(state, _, _)] = run_actions(level_of(rows, agent_dir=0), [FORWARD])
    assert grid_pos(state) == (6, 6) and int(state.t) == 1  # blocked, but time passes


@pytest.mark.parametrize("pos, direction", [((0, 0), 3), ((0, 0), 2), ((12, 12), 0), ((12, 12), 1)])
def test_outer_wall_blocks_forward(pos, direction):
    rows = layout({pos: "A", (6, 6): "G"})
    states = run_actions(level_of(rows, agent_dir=direction), [FORWARD, FORWARD])
    assert all(grid_pos(s) == (pos[0] + 1, pos[1] + 1) for s, _, _ in states)


def test_invalid_action_is_a_noop_that_takes_time():
    [(state, _, done)] = run_actions(level_of(VIEW_ROWS, agent_dir=1), [5])
    assert grid_pos(state) == (3, 3) and int(state.agent_dir) == 1 and int(state.t) == 1 and not done


@pytest.mark.parametrize("c, t_max", [(1.0, 250), (0.9, 250), (1.0, 10)])
def test_goal_reward_is_one_minus_c_t_over_tmax(c, t_max):
    # Goal 3 cells ahead after one turn: reached on step t = 4 (turn, then 3 moves; dcd counts the step).
    rows = layout({(5, 5): "A", (2, 5): "G"})
    out = run_actions(
        level_of(rows, agent_dir=0, max_steps=t_max), [TURN_LEFT] + [FORWARD] * 3, MazeParams(reward_penalty=c)
    )
    rewards, dones = [r for _, r, _ in out], [d for _, _, d in out]
    assert dones == [False, False, False, True]
    assert rewards[:3] == [0.0, 0.0, 0.0]
    assert rewards[3] == pytest.approx(1.0 - c * 4 / t_max, abs=1e-6)
    assert np.float32(rewards[3]) == np.float32(1.0 - c * 4 / t_max)


def test_reaching_goal_auto_resets_to_the_same_level():
    level = level_of(layout({(5, 5): "A", (5, 7): "G", (3, 3): "#"}), agent_dir=0)
    obs0, state0 = j_reset(level.to_arrays())
    _, state, _, _ = j_step(state0, jnp.int32(FORWARD))
    obs, state, reward, done = j_step(state, jnp.int32(FORWARD))
    assert bool(done) and float(reward) > 0
    assert grid_pos(state) == (6, 6) and int(state.agent_dir) == 0 and int(state.t) == 0
    np.testing.assert_array_equal(obs.image, obs0.image)
    for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(state0), strict=True):
        np.testing.assert_array_equal(a, b)


def test_timeout_ends_episode_with_zero_reward_and_resets():
    level = level_of(layout({(5, 5): "A", (0, 0): "G"}), agent_dir=2, max_steps=5)
    out = run_actions(level, [TURN_RIGHT, FORWARD, FORWARD, TURN_LEFT, FORWARD, FORWARD])
    assert [d for _, _, d in out] == [False, False, False, False, True, False]
    assert all(r == 0.0 for _, r, _ in out)
    state = out[4][0]
    assert grid_pos(state) == (6, 6) and int(state.agent_dir) == 2 and int(state.t) == 0
    assert int(out[5][0].t) == 1  # the next episode runs on


def test_goal_on_last_step_gives_zero_reward_with_c_1():
    # c = 1: reaching the goal at t = T_max is worth 1 - 1 = 0, so it does not count as solved.
    level = level_of(layout({(5, 5): "A", (5, 7): "G"}), agent_dir=0, max_steps=2)
    out = run_actions(level, [FORWARD, FORWARD])
    assert out[1][1:] == (0.0, True)


def test_params_max_steps_is_the_fallback_for_levels_without_a_limit():
    arrays = level_of(layout({(5, 5): "A", (0, 0): "G"})).to_arrays()._replace(max_steps=jnp.int32(0))
    stepper = jax.jit(functools.partial(step, MazeParams(max_steps=3)))
    _, state = j_reset(arrays)
    dones = []
    for _ in range(3):
        _, state, _, done = stepper(state, jnp.int32(TURN_LEFT))
        dones.append(bool(done))
    assert dones == [False, False, True]


def test_params_are_static_for_jit_and_validated():
    level = level_of(VIEW_ROWS, agent_dir=3).to_arrays()
    obs, state = jax.jit(reset)(MazeParams(view_size=3), level)  # params as an ordinary argument
    assert obs.image.shape == (3, 3, 3)
    _, state, _, _ = jax.jit(step)(PARAMS, state, FORWARD)
    assert grid_pos(state) == (2, 3)  # moved up into the free interior cell (1, 2)
    assert MazeParams() == PARAMS and hash(MazeParams()) == hash(PARAMS)
    for bad in (dict(view_size=4), dict(view_size=0), dict(max_steps=0)):
        with pytest.raises(ValueError):
            MazeParams(**bad)


# --- observation ------------------------------------------------------------------------------------
CODES = {".": (1, 0, 0), "#": (2, 5, 0), "G": (8, 1, 0)}


def expected_image(picture: list[str]) -> np.ndarray:
    return np.array([[CODES[ch] for ch in row] for row in picture], dtype=np.uint8)


@pytest.mark.parametrize(
    "direction, picture",
    [
        # Facing up: two rows of wall (outside the grid, then the outer wall), then interior rows 0..2.
        (3, ["#####", "#####", ".#...", "...G.", "....."]),
        # Facing right: the goal at interior (1, 3) is on the agent's left, the block (4, 5) on its right.
        (0, ["#....", "....#", ".....", ".G...", "....."]),
        # Facing left: the block at (0, 1) is on the agent's right.
        (2, ["#####", "#####", ".....", "....#", "....."]),
        (1, [".....", ".....", ".....", ".....", "....."]),
    ],
)
def test_egocentric_view_contents(direction, picture):
    obs, _ = j_reset(level_of(VIEW_ROWS, agent_dir=direction).to_arrays())
    np.testing.assert_array_equal(np.asarray(obs.image), expected_image(picture))
    assert int(obs.direction) == direction


def test_view_follows_the_agent_after_a_move():
    level = level_of(VIEW_ROWS, agent_dir=3)
    _, state = j_reset(level.to_arrays())
    obs, state, _, _ = j_step(state, jnp.int32(TURN_RIGHT))  # now facing right at (2, 2)
    obs, _, _, _ = j_step(state, jnp.int32(FORWARD))  # at (2, 3): the goal (1, 3) is directly left
    picture = [".....", "#....", "....#", ".....", ".G..."]
    np.testing.assert_array_equal(np.asarray(obs.image), expected_image(picture))


def test_view_size_is_a_param():
    obs, _ = jax.jit(functools.partial(reset, MazeParams(view_size=3)))(level_of(VIEW_ROWS, 3).to_arrays())
    np.testing.assert_array_equal(np.asarray(obs.image), expected_image(["#..", "..G", "..."]))


# --- batching ---------------------------------------------------------------------------------------
def test_vmap_over_a_batch_of_levels_matches_single_levels():
    family = MazeFamily()
    rng = np.random.default_rng(3)
    levels = [family.sample_uniform(rng) for _ in range(6)]
    batch = family.stack(levels)
    actions = jnp.array([FORWARD, TURN_LEFT, FORWARD, TURN_RIGHT, FORWARD, FORWARD], jnp.int32)
    v_reset = jax.jit(jax.vmap(functools.partial(reset, PARAMS)))
    v_step = jax.jit(jax.vmap(functools.partial(step, PARAMS)))
    obs, state = v_reset(batch)
    obs, state, reward, done = v_step(state, actions)
    assert obs.image.shape == (6, 5, 5, 3) and reward.shape == (6,) and done.shape == (6,)
    for i, level in enumerate(levels):
        _, s = j_reset(level.to_arrays())
        o, s, r, d = j_step(s, actions[i])
        np.testing.assert_array_equal(obs.image[i], o.image)
        np.testing.assert_array_equal(state.agent_pos[i], s.agent_pos)
        assert float(reward[i]) == float(r) and bool(done[i]) == bool(d)


# --- BFS ------------------------------------------------------------------------------------------
def test_jax_bfs_equals_numpy_bfs_on_random_levels():
    # Up to 120 blocks so that some levels are unsolvable.
    family = MazeFamily(max_blocks=120)
    rng = np.random.default_rng(0)
    levels = [family.sample_uniform(rng) for _ in range(150)]
    batch = stack_levels(levels)
    lengths = jax.jit(jax.vmap(shortest_path_length))(batch.walls, batch.agent_pos, batch.goal_pos)
    maps = jax.jit(jax.vmap(distance_map))(batch.walls, batch.goal_pos)
    unsolvable = 0
    for i, level in enumerate(levels):
        ref = shortest_path_length_np(level.walls, level.agent_pos, level.goal_pos)
        assert int(lengths[i]) == ref
        goal = (level.goal_pos[0] + 1, level.goal_pos[1] + 1)  # full-grid coordinates
        np.testing.assert_array_equal(np.asarray(maps[i]), distance_map_np(level.full_walls(), goal))
        unsolvable += ref == -1
    assert 0 < unsolvable < len(levels)


def test_numpy_bfs_small_cases():
    walls = np.array([[0, 1, 0], [0, 1, 0], [0, 0, 0]], dtype=bool)
    assert shortest_path_length_np(walls, (0, 0), (0, 2)) == 6
    assert shortest_path_length_np(walls, (0, 0), (0, 0)) == 0
    walls[2, 1] = True
    assert shortest_path_length_np(walls, (0, 0), (0, 2)) == -1
    assert distance_map_np(walls, (0, 2))[0, 0] == UNREACHABLE


# --- oracle ---------------------------------------------------------------------------------------
@functools.partial(jax.jit, static_argnums=1)
def oracle_first_returns(levels, num_steps):
    """Return of the first episode per level when the oracle plays (lax.scan over steps, vmap over levels)."""
    _, state = jax.vmap(functools.partial(reset, PARAMS))(levels)
    n = levels.walls.shape[0]

    def body(carry, _):
        state, ret, finished = carry
        action = jax.vmap(oracle_action)(state)
        _, state, reward, done = jax.vmap(functools.partial(step, PARAMS))(state, action)
        return (state, ret + jnp.where(finished, 0.0, reward), finished | done), None

    init = (state, jnp.zeros(n, jnp.float32), jnp.zeros(n, bool))
    (_, ret, finished), _ = jax.lax.scan(body, init, None, length=num_steps)
    return ret, finished


@pytest.fixture(scope="module")
def oracle_results():
    """Robustness layouts and 50 DR levels, in one compiled batch."""
    rng = np.random.default_rng(7)
    robust = list(robustness_layouts().values())
    random = [MazeFamily().sample_uniform(rng) for _ in range(50)]
    levels = robust + random
    ret, finished = oracle_first_returns(stack_levels(levels), 450)
    return levels, np.asarray(ret), np.asarray(finished)


def test_oracle_solves_all_robustness_layouts(oracle_results):
    levels, ret, finished = oracle_results
    assert finished[:10].all()
    assert (ret[:10] > 0).all(), ret[:10]


def test_oracle_solves_every_solvable_dr_level(oracle_results):
    levels, ret, finished = oracle_results
    family = MazeFamily()
    solvable = np.array([family.complexity(level)["solvable"] for level in levels[10:]], dtype=bool)
    assert solvable.sum() >= 40
    assert finished[10:].all()  # each episode ends: goal for the solvable ones, timeout otherwise
    assert (ret[10:][solvable] > 0).all()
    assert (ret[10:][~solvable] == 0).all()


# --- rendering ------------------------------------------------------------------------------------
def test_render_level_shape_and_colours():
    level = level_of(VIEW_ROWS, agent_dir=0)
    img = render_level(level, tile=8)
    assert img.shape == (120, 120, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img[4, 4], (100, 100, 100))  # outer wall
    np.testing.assert_array_equal(img[(1 + 1) * 8 + 4, (3 + 1) * 8 + 4], (0, 255, 0))  # goal at (1, 3)
    agent_tile = img[3 * 8 : 4 * 8, 3 * 8 : 4 * 8]
    red = (agent_tile == (255, 0, 0)).all(axis=-1)
    assert red.any()
    cols = np.nonzero(red)[1]
    assert cols.mean() < 3.0  # tile centre 3.5: the bulk is behind the apex, which points right


@pytest.mark.parametrize("solved, color", [(True, (0, 190, 0)), (False, (220, 0, 0))])
def test_render_level_frame(solved, color):
    img = render_level(level_of(VIEW_ROWS), solved=solved, tile=16)
    assert img.shape == (248, 248, 3)
    np.testing.assert_array_equal(img[0, 0], color)
    np.testing.assert_array_equal(img[-1, 124], color)


def test_render_episode_and_png_files(tmp_path):
    level = level_of(layout({(5, 5): "A", (5, 8): "G"}), agent_dir=0)
    trace = [(6, 6), (6, 7), (6, 8)]
    img = render_episode(level, trace, solved=True, tile=8)
    assert img.shape == (124, 124, 3) and img.dtype == np.uint8
    assert not np.array_equal(img, render_level(level, solved=True, tile=8))
    with pytest.raises(ValueError, match="full-grid"):
        render_episode(level, [(15, 0)])
    path = save_png(img, tmp_path / "sub" / "episode.png")
    back = mpimg.imread(path)
    assert back.shape[:2] == (124, 124)
    with pytest.raises(ValueError, match="uint8"):
        save_png(img.astype(np.float32), tmp_path / "bad.png")


def test_save_layout_grid(tmp_path):
    layouts = robustness_layouts()
    flags = [True, False] * 5
    path = save_layout_grid(list(layouts.values()), list(layouts), flags, tmp_path / "grid.png")
    back = mpimg.imread(path)
    assert back.ndim == 3 and back.shape[1] > back.shape[0] > 100  # 2 rows of 5
    with pytest.raises(ValueError, match="names"):
        save_layout_grid(list(layouts.values()), ["x"], None, tmp_path / "bad.png")
