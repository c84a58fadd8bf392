"""Leaper dynamics against the C++ rules (spec leaper.md section 10, items 1-11)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pathcl.envs.leaper import (
    DOWN,
    LEFT,
    NOOP,
    NUM_ACTIONS,
    RIGHT,
    UP,
    WORLD_DIM,
    LeaperContext,
    LeaperLevel,
    LeaperParams,
    build_level_arrays,
    observe,
    reset,
    step,
    transition,
)
from pathcl.envs.leaper.dataset import paper_dataset, sample_levels
from pathcl.envs.leaper.level import FINISH, ROAD, SAFE, WATER, warmup_iterations
from pathcl.envs.leaper.raster import (
    BACKGROUND_COLORS,
    CAR_COLORS,
    CAR_NOSE,
    CAR_NOSE_COLORS,
    FINISH_COLOR,
    FROG_COLOR,
    LOG_COLOR,
    ROAD_COLOR,
    STRIPE_COLOR,
    WATER_COLOR,
    draw_world,
    frog_window_shape,
)
from pathcl.envs.leaper.traffic import (
    CAR_RX,
    CAR_RY,
    CAR_SLOTS,
    FROG_R,
    LOG_R,
    LOG_SLOTS,
    MAX_LANES,
    empty_traffic,
    erase_offscreen,
    road_lane_y,
    spawn_traffic,
    water_lane_y,
)

PARAMS = LeaperParams()
TRANSITION = jax.jit(transition, static_argnums=0)
STEP = jax.jit(step, static_argnums=0)
RESET = jax.jit(reset, static_argnums=0)
OBSERVE = jax.jit(observe, static_argnums=0)
F32 = np.float32


def _one(arrays, i=0):
    return jax.tree.map(lambda a: a[i], arrays)


def make_state(n_road=3, n_water=2, frog=(4.5, 0.4), road=(0.0, 0.0, 0.0), water=(0.0, 0.0, 0.0), cars=(), logs=()):
    """A controlled state: chosen lane speeds (0 = static lane, which never spawns), the given cars and logs
    ``(lane, x)`` only, the frog at rest at ``frog``."""
    level = _one(build_level_arrays([LeaperLevel(LeaperContext(n_road, n_water, 0.03, 0.12, 0.025, 0.075), 7)]))
    traffic = empty_traffic()
    for k, (lane, x) in enumerate(cars):
        traffic = traffic._replace(
            car_x=traffic.car_x.at[lane, k].set(x), car_alive=traffic.car_alive.at[lane, k].set(True)
        )
    for k, (lane, x) in enumerate(logs):
        traffic = traffic._replace(
            log_x=traffic.log_x.at[lane, k].set(x), log_alive=traffic.log_alive.at[lane, k].set(True)
        )
    level = level._replace(
        road_speed=jnp.asarray(road, jnp.float32), water_speed=jnp.asarray(water, jnp.float32), traffic0=traffic
    )
    _, state = reset(PARAMS, level)
    return state._replace(x=jnp.float32(frog[0]), y=jnp.float32(frog[1]))


def run(state, actions, params=PARAMS):
    """Play ``actions``; return the list of (state, reward, done, info) after each step."""
    out = []
    for a in actions:
        state, r, d, info = TRANSITION(params, state, jnp.int32(a))
        out.append((state, float(r), bool(d), info))
    return out


# --- 1. hop timing -------------------------------------------------------------------------------
def test_hop_takes_six_steps_in_float32():
    s0 = make_state()
    trace = run(s0, [UP] + [NOOP] * 6)
    ys = [float(s0.y)] + [float(s.y) for s, *_ in trace]
    dy = np.diff(ys)
    np.testing.assert_allclose(dy[:4], [0.4, 0.3, 0.2, 0.1], atol=1e-6)
    assert abs(dy[4]) < 1e-6 and abs(dy[5]) < 1e-6  # the last step is the landing snap (env docstring)
    vys = [float(s.vy) for s, *_ in trace]
    assert all(v != 0 for v in vys[:5]) and vys[5] == 0.0  # v == 0 first at the end of step 6
    assert 0 < vys[4] < 1e-7  # the float32 residue 1.49e-8 that makes it 6 steps, not 5
    assert abs(ys[6] - ys[0] - 1.0) <= 1e-6 and ys[6] == float(F32(1.4))
    assert not any(d for *_, d, _ in trace)


def test_holding_up_starts_hops_at_steps_1_7_13():
    trace = run(make_state(), [UP] * 15)
    starts = [t + 1 for t, (s, *_) in enumerate(trace) if abs(float(s.vy) - 0.4) < 1e-6]
    assert starts == [1, 7, 13]


def test_input_ignored_mid_hop_and_diagonal_is_horizontal():
    trace = run(make_state(), [UP, LEFT, RIGHT, DOWN, LEFT, NOOP])
    assert all(float(s.vx) == 0 for s, *_ in trace)
    assert float(trace[-1][0].y) == pytest.approx(1.4, abs=1e-6)
    s = make_state()
    ((s1, *_),) = run(s, [0])  # action 0 = (ax, ay) = (-1, -1): a left hop
    assert float(s1.vx) == pytest.approx(-0.4) and float(s1.vy) == 0
    ((s1, *_),) = run(s, [8])  # (1, 1): right
    assert float(s1.vx) == pytest.approx(0.4) and float(s1.vy) == 0
    for a in (4, 9, 10, 14):  # no-ops (a >= 9 is a special action: stand still)
        ((s1, *_),) = run(s, [a])
        assert float(s1.vx) == 0 and float(s1.vy) == 0


# --- 2. car collision mid-hop --------------------------------------------------------------------
def test_car_kills_mid_hop():
    trace = run(make_state(frog=(4.5, 0.4), cars=[(0, 4.5)]), [UP, NOOP])
    assert not trace[0][2]  # y = 0.8: |dy| = 0.7 >= 0.65
    assert trace[1][2] and bool(trace[1][3].terminated) and trace[1][1] == 0.0  # y = 1.1: |dy| = 0.4


@pytest.mark.parametrize(("dx", "dies"), [(0.89, True), (0.91, False), (-0.89, True), (-0.91, False)])
def test_car_overlap_threshold(dx, dies):
    ((_, _, done, _),) = run(make_state(frog=(4.5, 1.4), cars=[(0, 4.5 + dx)]), [NOOP])
    assert done is dies


# --- 3. drowning only on landing -----------------------------------------------------------------
def test_drowning_only_on_landing():
    # n_road = 1: median row 2, water rows 3-4
    trace = run(make_state(n_road=1, n_water=2, frog=(4.5, 2.4)), [UP] + [NOOP] * 5)
    assert [d for *_, d, _ in trace] == [False] * 5 + [True]
    assert bool(trace[-1][3].terminated)


@pytest.mark.parametrize(("offset", "drowns"), [(0.44, False), (0.46, True), (-0.44, False), (-0.46, True)])
def test_landing_next_to_a_static_log(offset, drowns):
    trace = run(make_state(n_road=1, n_water=2, frog=(4.5, 2.4), logs=[(0, 4.5 + offset)]), [UP] + [NOOP] * 6)
    assert any(d for *_, d, _ in trace) is drowns


# --- 4. log carry --------------------------------------------------------------------------------
def test_log_carries_every_step_and_mid_hop():
    v = F32(0.05)
    s = make_state(n_road=1, n_water=2, frog=(4.5, 3.4), water=(v, -v, 0.0), logs=[(0, 4.5)])
    trace = run(s, [NOOP] * 3 + [UP])
    xs = [float(s.x)] + [float(t[0].x) for t in trace]
    np.testing.assert_allclose(np.diff(xs), v, atol=1e-6)  # including the first hop step (y 3.8, |dy| 0.3)
    assert float(trace[-1][0].vy) > 0


# --- 5. edge blocking ----------------------------------------------------------------------------
def test_hop_into_the_edge():
    ((s1, *_),) = run(make_state(frog=(0.4, 0.4)), [LEFT])
    assert float(s1.x) == pytest.approx(0.4) and float(s1.vx) == 0
    trace = run(make_state(frog=(1.0, 0.4)), [LEFT, NOOP, NOOP])
    assert float(trace[1][0].vx) != 0 and float(trace[2][0].vx) == 0
    assert float(trace[2][0].x) == pytest.approx(0.4, abs=1e-6)
    ((s1, *_),) = run(make_state(frog=(8.6, 0.4)), [RIGHT])
    assert float(s1.x) == pytest.approx(8.6, abs=1e-6) and float(s1.vx) == 0
    ((s1, _, done, _),) = run(make_state(frog=(4.5, 0.4)), [DOWN])
    assert float(s1.y) == pytest.approx(0.4) and float(s1.vy) == 0 and not done


def test_carried_past_the_edge_ends_only_when_out_of_bounds():
    # frog and log move together (x = 0.48 - 0.1 k); the log is erased only once x < -0.45, after the frog
    # has left the bounds at x < -0.4 (k = 9: x = -0.42); likewise on the right edge
    for x0, v in ((0.48, F32(-0.1)), (8.52, F32(0.1))):
        s = make_state(n_road=1, n_water=2, frog=(x0, 3.4), water=(v, 0.0, 0.0), logs=[(0, x0)])
        trace = run(s, [NOOP] * 9)
        assert [d for *_, d, _ in trace] == [False] * 8 + [True]
        assert float(trace[7][0].x) == pytest.approx(x0 + 8 * float(v), abs=1e-5)  # -0.32 / 9.32: in bounds
        assert float(trace[7][0].y) == pytest.approx(3.4)  # the blocked zero-move sub-steps leave y alone


# --- 6. spawn law --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def spawn_batch():
    """``spawn_traffic`` on empty lanes for 20000 uniform draws (vmapped once)."""
    level = make_state(water=(0.1, -0.06, 0.02), road=(0.12, -0.05, 0.2)).level
    u = jax.random.uniform(jax.random.PRNGKey(3), (20000, 3, 3))
    fn = jax.jit(jax.vmap(lambda uu: spawn_traffic(empty_traffic(), level, uu, F32(4.5), F32(0.4))))
    return level, fn(u)


def test_spawn_attempt_rates(spawn_batch):
    level, out = spawn_batch
    n = out.car_alive.shape[0]
    for rate, p in [
        (np.asarray(out.car_alive.any(axis=2).mean(axis=0)), np.abs(np.asarray(level.road_speed)) / 6),
        (np.asarray(out.log_alive.any(axis=2).mean(axis=0))[:2], np.abs(np.asarray(level.water_speed))[:2] / 2),
    ]:
        np.testing.assert_array_less(np.abs(rate - p), 4 * np.sqrt(p * (1 - p) / n) + 1e-9)
    assert not np.asarray(out.log_alive[:, 2]).any()  # n_water = 2: the third lane never spawns


def test_spawn_positions(spawn_batch):
    _, out = spawn_batch
    car_x = np.asarray(out.car_x)[np.asarray(out.car_alive)]
    assert np.all(np.isclose(car_x, -0.25) | np.isclose(car_x, WORLD_DIM + 0.25))
    log_x = np.asarray(out.log_x)[np.asarray(out.log_alive)]
    assert np.all(np.isclose(log_x, -0.45) | np.isclose(log_x, WORLD_DIM + 0.45))
    lanes = np.asarray(out.car_alive).any(axis=2).mean(axis=0) > 0
    assert lanes.all()  # right-moving lanes spawn at -0.25, left-moving ones at W + 0.25 (checked below)
    assert np.allclose(np.asarray(out.car_x)[:, 1][np.asarray(out.car_alive)[:, 1]], WORLD_DIM + 0.25)


def test_spawn_rejected_on_overlap():
    level = make_state(road=(0.6, 0.0, 0.0), water=(1.2, 0.0, 0.0), n_road=1, n_water=1).level
    u = jnp.zeros((3, 3))  # every attempt happens (u = 0 < p)
    assert bool(spawn_traffic(empty_traffic(), level, u, F32(4.5), F32(0.4)).car_alive[0].any())
    # the frog at the spawn point of road lane 0 (y 1.5) and of water lane 0 (row 3, y 3.5)
    assert not bool(spawn_traffic(empty_traffic(), level, u, F32(0.3), F32(1.4)).car_alive.any())
    assert not bool(spawn_traffic(empty_traffic(), level, u, F32(0.3), F32(3.4)).log_alive.any())
    t = empty_traffic()
    near = t._replace(car_x=t.car_x.at[0, 3].set(0.74), car_alive=t.car_alive.at[0, 3].set(True))
    assert int(spawn_traffic(near, level, u, F32(4.5), F32(0.4)).car_alive[0].sum()) == 1  # 0.99 apart
    far = t._replace(car_x=t.car_x.at[0, 3].set(0.76), car_alive=t.car_alive.at[0, 3].set(True))
    assert int(spawn_traffic(far, level, u, F32(4.5), F32(0.4)).car_alive[0].sum()) == 2  # 1.01 apart


@pytest.fixture(scope="module")
def train_arrays():
    return build_level_arrays(list(paper_dataset().train))


def _min_gaps(x, alive):
    gaps = []
    xs_all, alive_all = np.asarray(x).reshape(-1, x.shape[-1]), np.asarray(alive).reshape(-1, x.shape[-1])
    for lane_x, lane_alive in zip(xs_all, alive_all, strict=True):
        xs = np.sort(lane_x[lane_alive])
        if len(xs) > 1:
            gaps.append(np.diff(xs).min())
    return np.array(gaps)


def test_no_same_lane_pair_too_close(train_arrays):
    traffic = train_arrays.traffic0
    assert _min_gaps(traffic.car_x, traffic.car_alive).min() >= 1.0 - 1e-5
    assert _min_gaps(traffic.log_x, traffic.log_alive).min() >= 0.9 - 1e-5
    assert int(traffic.car_alive.sum(axis=2).max()) < CAR_SLOTS  # capacity never reached
    assert int(traffic.log_alive.sum(axis=2).max()) < LOG_SLOTS


def test_mean_car_count_is_speed_independent():
    def counts(speed):
        levels = [LeaperLevel(LeaperContext(1, 1, speed, speed, 0.025, 0.025), s) for s in range(400)]
        return np.asarray(build_level_arrays(levels).traffic0.car_alive[:, 0].sum(axis=1), float)

    slow, fast = counts(0.05), counts(0.2)
    se = np.sqrt(slow.var() / len(slow) + fast.var() / len(fast))
    assert abs(slow.mean() - fast.mean()) < 4 * se
    assert 1.0 < slow.mean() < 1.8  # a gap of ~7 cells over a W + 0.75 span


def test_erase_bounds():
    t = empty_traffic()
    xs = jnp.array([-0.51, -0.49, 9.49, 9.51])
    t = t._replace(car_x=t.car_x.at[0, :4].set(xs), car_alive=t.car_alive.at[0, :4].set(True))
    t = t._replace(log_x=t.log_x.at[0, :4].set(xs + jnp.array([0.05, 0.05, -0.05, -0.05])))
    t = t._replace(log_alive=t.log_alive.at[0, :4].set(True))
    out = erase_offscreen(t)
    assert np.asarray(out.car_alive[0, :4]).tolist() == [False, True, True, False]
    assert np.asarray(out.log_alive[0, :4]).tolist() == [False, True, True, False]  # +-0.46, +-0.44 past edges


# --- 7. goal and timeout -------------------------------------------------------------------------
def test_goal_reward_once_and_reset():
    trace = run(make_state(n_road=0, n_water=0, frog=(4.5, 1.4)), [UP] + [NOOP] * 5)
    assert [r for _, r, _, _ in trace] == [0.0] * 5 + [10.0]  # mid-hop overlap of the finish does not count
    assert [d for *_, d, _ in trace] == [False] * 5 + [True]
    last, _, _, info = trace[-1]
    assert bool(info.terminated) and bool(info.success) and not bool(info.truncated)
    assert int(last.t) == 0 and float(last.y) == pytest.approx(0.4)  # auto-reset to the same level


def test_timeout_truncates_without_reward():
    s = make_state(n_road=0, n_water=0, frog=(4.5, 0.4))

    def body(state, _):
        state, r, d, info = transition(PARAMS, state, jnp.int32(NOOP))
        return state, (r, d, info.truncated, info.terminated)

    _, (r, d, trunc, term) = jax.jit(lambda st: jax.lax.scan(body, st, None, length=PARAMS.max_episode_steps))(s)
    assert not np.asarray(d[:-1]).any() and bool(d[-1]) and bool(trunc[-1]) and not bool(term[-1])
    assert float(np.asarray(r).sum()) == 0.0


# --- 8. layout and speeds match the context -------------------------------------------------------
def test_layout_and_speeds_match_context():
    ds = paper_dataset()
    levels = list(ds.train) + list(ds.test)
    arrays = build_level_arrays(levels)
    row_type, road, water = (np.asarray(a) for a in (arrays.row_type, arrays.road_speed, arrays.water_speed))
    for i, lv in enumerate(levels):
        c = lv.context
        expected = [SAFE] + [ROAD] * c.n_road + [SAFE] + [WATER] * c.n_water + [FINISH]
        expected += [SAFE] * (WORLD_DIM - len(expected))
        assert row_type[i].tolist() == expected
        assert int(arrays.finish_row[i]) == c.n_road + c.n_water + 2
        r, w = np.abs(road[i, : c.n_road]), water[i, : c.n_water]
        assert np.all((r >= F32(c.min_car_speed)) & (r < F32(c.max_car_speed) + 1e-7))
        assert np.all((np.abs(w) >= F32(c.min_log_speed)) & (np.abs(w) < F32(c.max_log_speed) + 1e-7))
        assert np.all(road[i, c.n_road :] == 0) and np.all(water[i, c.n_water :] == 0)
        assert np.all(np.sign(w[1:]) == -np.sign(w[:-1]))  # water directions alternate
        assert 0.4 <= float(arrays.frog_x0[i]) < WORLD_DIM - 0.4
    assert int(warmup_iterations(F32(0.03), F32(0.025))) == 360


# --- 9-10. determinism, vmap ---------------------------------------------------------------------
def _play(level, actions):
    obs, state = RESET(PARAMS, level)
    out = [obs]
    for a in actions:
        obs, state, r, d = STEP(PARAMS, state, jnp.int32(a))
        out.append((obs, r, d))
    return out, state


def test_determinism_and_replay():
    level = _one(build_level_arrays([paper_dataset().train[5]]))
    actions = np.asarray(jax.random.randint(jax.random.PRNGKey(0), (40,), 0, NUM_ACTIONS))
    a, sa = _play(level, actions)
    b, sb = _play(level, actions)
    for x, y in zip(jax.tree.leaves((a, sa)), jax.tree.leaves((b, sb)), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    o1, s1 = RESET(PARAMS, level)
    o2, s2 = RESET(PARAMS, level)
    np.testing.assert_array_equal(np.asarray(o1), np.asarray(o2))
    # a replay of the level sees the same traffic: the state after an auto-reset equals reset()
    state = make_state(n_road=0, n_water=0, frog=(4.5, 1.4))
    state = state._replace(level=level._replace(row_type=state.level.row_type, finish_row=state.level.finish_row))
    for _ in range(6):
        state, *_ = TRANSITION(PARAMS, state, jnp.int32(UP))
    _, fresh = RESET(PARAMS, state.level)
    for x, y in zip(jax.tree.leaves(state), jax.tree.leaves(fresh), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_vmap_equals_single_levels():
    levels = build_level_arrays(list(paper_dataset().test[:8]))
    actions = jax.random.randint(jax.random.PRNGKey(1), (30, 8), 0, NUM_ACTIONS)
    vreset = jax.jit(jax.vmap(reset, in_axes=(None, 0)), static_argnums=0)
    vstep = jax.jit(jax.vmap(step, in_axes=(None, 0, 0)), static_argnums=0)
    obs, states = vreset(PARAMS, levels)
    batch = [obs]
    for t in range(30):
        obs, states, r, d = vstep(PARAMS, states, actions[t])
        batch.append((obs, r, d))
    for i in range(8):
        single, _ = _play(_one(levels, i), np.asarray(actions[:, i]))
        for x, y in zip(
            jax.tree.leaves(single), jax.tree.leaves(jax.tree.map(lambda a, i=i: a[i], batch)), strict=True
        ):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# --- 11. rendering -------------------------------------------------------------------------------
def _pixel(world_x, world_y, size=64):
    """(row, col) of the pixel whose centre is nearest the world point."""
    return int((WORLD_DIM - world_y) * size / WORLD_DIM), int(world_x * size / WORLD_DIM)


def test_observation_pixels():
    state = make_state(
        n_road=1, n_water=1, frog=(6.5, 0.4), road=(0.05, 0, 0), water=(0.05, 0, 0), cars=[(0, 2.0)], logs=[(0, 5.0)]
    )
    car_color = int(state.traffic.car_color[0, 0])
    obs = np.asarray(observe(PARAMS, state))
    assert obs.shape == (64, 64, 3) and obs.dtype == np.uint8
    np.testing.assert_array_equal(obs[_pixel(6.5, 0.4)], FROG_COLOR)
    np.testing.assert_array_equal(obs[_pixel(5.0, 3.5)], LOG_COLOR)  # water row 3
    np.testing.assert_array_equal(obs[_pixel(1.0, 3.5)], WATER_COLOR)
    np.testing.assert_array_equal(obs[_pixel(7.0, 1.5)], ROAD_COLOR)
    np.testing.assert_array_equal(obs[_pixel(7.0, 1.05)], STRIPE_COLOR)
    np.testing.assert_array_equal(obs[_pixel(1.8, 1.5)], CAR_COLORS[car_color])
    np.testing.assert_array_equal(obs[_pixel(2.4, 1.5)], CAR_NOSE_COLORS[car_color])  # moving right: nose at +x
    np.testing.assert_array_equal(obs[_pixel(1.6, 1.5)], CAR_COLORS[car_color])
    left = state._replace(level=state.level._replace(road_speed=jnp.array([-0.05, 0.0, 0.0])))
    obs = np.asarray(observe(PARAMS, left))
    np.testing.assert_array_equal(obs[_pixel(1.6, 1.5)], CAR_NOSE_COLORS[car_color])  # moving left: nose at -x
    np.testing.assert_array_equal(obs[_pixel(2.4, 1.5)], CAR_COLORS[car_color])


# The observation must not change a pixel when the rasteriser is optimised: the first version, kept here.
def _ref_pixel_centres(size: int) -> tuple[np.ndarray, np.ndarray]:
    """World x of each pixel column and world y of each pixel row (row 0 at the top: y flipped)."""
    scale = F32(WORLD_DIM) / F32(size)
    cx = (np.arange(size, dtype=np.float32) + F32(0.5)) * scale
    cy = F32(WORLD_DIM) - (np.arange(size, dtype=np.float32) + F32(0.5)) * scale
    return cx, cy


def _reference_draw_world(level, traffic, frog_x, frog_y, size: int) -> jnp.ndarray:
    """The rasteriser as first written (five full-image ``where``s, per-pixel gathers): the pixel reference."""
    cx_np, cy_np = _ref_pixel_centres(size)
    cx, cy = jnp.asarray(cx_np), jnp.asarray(cy_np)
    row = jnp.clip(jnp.floor(cy).astype(jnp.int32), 0, WORLD_DIM - 1)  # world row of each pixel row
    frac = cy - row.astype(jnp.float32)
    rtype = level.row_type[row]  # [size]

    # 1-2: background, tiles
    bg = jnp.asarray(BACKGROUND_COLORS)[level.background]
    stripe = (frac < F32(1 / 6)) | (frac >= F32(5 / 6))
    road = jnp.where(stripe[:, None], jnp.asarray(STRIPE_COLOR), jnp.asarray(ROAD_COLOR))  # [size, 3]
    checker = ((jnp.floor(cx * 2).astype(jnp.int32)[None, :] + jnp.floor(cy * 2).astype(jnp.int32)[:, None]) % 2) == 0
    img = jnp.broadcast_to(bg, (size, size, 3))
    img = jnp.where((rtype == ROAD)[:, None, None], road[:, None, :], img)
    img = jnp.where((rtype == WATER)[:, None, None], jnp.asarray(WATER_COLOR), img)
    img = jnp.where(((rtype == FINISH)[:, None] & checker)[..., None], jnp.asarray(FINISH_COLOR), img)

    # 3: cars, per (road lane, pixel column), then gathered onto pixel rows
    cover = traffic.car_alive[:, None, :] & (jnp.abs(cx[None, :, None] - traffic.car_x[:, None, :]) < CAR_RX)
    car_idx = jnp.argmax(cover, axis=2)  # first covering car
    color = jnp.take_along_axis(traffic.car_color, car_idx, axis=1)  # [3, size]
    v = level.road_speed[:, None, None]
    lead = jnp.where(
        v > 0,
        cx[None, :, None] > traffic.car_x[:, None, :] + (CAR_RX - CAR_NOSE),
        cx[None, :, None] < traffic.car_x[:, None, :] - (CAR_RX - CAR_NOSE),
    )
    nose = jnp.any(cover & lead, axis=2)
    car_rgb = jnp.where(nose[..., None], jnp.asarray(CAR_NOSE_COLORS)[color], jnp.asarray(CAR_COLORS)[color])
    lane = jnp.clip(row - 1, 0, MAX_LANES - 1)
    in_band = (rtype == ROAD) & (jnp.abs(cy - road_lane_y(level)[lane]) < CAR_RY)
    car_px = in_band[:, None] & jnp.any(cover, axis=2)[lane]
    img = jnp.where(car_px[..., None], car_rgb[lane], img)

    # 3: logs
    cover = traffic.log_alive[:, None, :] & (jnp.abs(cx[None, :, None] - traffic.log_x[:, None, :]) < LOG_R)
    lane = jnp.clip(row - level.n_road - 2, 0, MAX_LANES - 1)
    in_band = (rtype == WATER) & (jnp.abs(cy - water_lane_y(level)[lane]) < LOG_R)
    log_px = in_band[:, None] & jnp.any(cover, axis=2)[lane]
    img = jnp.where(log_px[..., None], jnp.asarray(LOG_COLOR), img)

    # 4: frog
    frog = (jnp.abs(cy - frog_y) < FROG_R)[:, None] & (jnp.abs(cx - frog_x) < FROG_R)[None, :]
    img = jnp.where(frog[..., None], jnp.asarray(FROG_COLOR), img)
    return img.astype(jnp.uint8)


def _random_states(n_levels=48, steps=80, every=8):
    """Batched states of ``n_levels`` levels (all lane counts) after random play: frogs mid-hop, on logs,
    carried to the edge, cars entering and leaving; one batch every ``every`` steps."""
    levels = sample_levels(jax.random.PRNGKey(11), n_levels, "procgen-easy")
    levels = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), levels, build_level_arrays(paper_dataset().test[:16]))
    vtrans = jax.jit(jax.vmap(transition, in_axes=(None, 0, 0)), static_argnums=0)
    _, states = jax.vmap(reset, in_axes=(None, 0))(PARAMS, levels)
    out = [states]
    for t in range(steps):
        a = jax.random.randint(jax.random.PRNGKey(100 + t), (states.x.shape[0],), 0, NUM_ACTIONS)
        states, *_ = vtrans(PARAMS, states, a)
        if (t + 1) % every == 0:
            out.append(states)
    return out


@pytest.mark.parametrize("size", [64, 18, 144, 37, 5])
def test_draw_world_equals_reference(size):
    draw = lambda s: draw_world(s.level, s.traffic, s.x, s.y, size)  # noqa: E731
    ref = lambda s: _reference_draw_world(s.level, s.traffic, s.x, s.y, size)  # noqa: E731
    vnew, vref = jax.jit(jax.vmap(draw)), jax.jit(jax.vmap(ref))
    batches = _random_states()
    for states in batches:
        a, b = np.asarray(vnew(states)), np.asarray(vref(states))
        assert a.shape == (states.x.shape[0], size, size, 3) and a.dtype == np.uint8
        np.testing.assert_array_equal(a, b)
    # unbatched calls agree with the vmapped ones (and so with the reference)
    one = jax.jit(draw)
    for i in (0, 7, 30, 50):
        s = _one(batches[-1], i)
        np.testing.assert_array_equal(np.asarray(one(s)), np.asarray(vref(batches[-1]))[i])
    # dense traffic, frogs everywhere (off the grid too): states no dynamics reach in a few steps
    states = batches[-1]
    key = jax.random.PRNGKey(5)
    k1, k2, k3, k4 = jax.random.split(key, 4)
    shape_c, shape_l = states.traffic.car_x.shape, states.traffic.log_x.shape
    states = states._replace(
        x=jax.random.uniform(k1, states.x.shape, jnp.float32, -0.5, 9.5),
        y=jax.random.uniform(k2, states.y.shape, jnp.float32, -0.5, 9.5),
        traffic=states.traffic._replace(
            car_x=jax.random.uniform(k3, shape_c, jnp.float32, -1.0, 10.0),
            car_alive=jnp.ones(shape_c, bool),
            log_x=jax.random.uniform(k4, shape_l, jnp.float32, -1.0, 10.0),
            log_alive=jnp.ones(shape_l, bool),
        ),
    )
    np.testing.assert_array_equal(np.asarray(vnew(states)), np.asarray(vref(states)))


@pytest.mark.parametrize("ppc", [2, 4])
def test_frog_view_is_the_world_picture_around_the_frog(ppc):
    """``view="frog"``: a window of the whole-world picture that keeps the frog's cell at a fixed place
    (column 4 of 9, row 1 from the bottom of 5), black outside the world, equal to a crop of the world view."""
    size = WORLD_DIM * ppc
    world, frog = LeaperParams(obs_size=size), LeaperParams(obs_size=size, view="frog")
    assert frog.obs_shape == frog_window_shape(ppc) == (5 * ppc, 9 * ppc, 3) and world.obs_shape == (size, size, 3)
    for fx, fy in [(4.5, 0.4), (0.4, 0.4), (8.6, 3.4), (2.0, 6.4), (5.25, 1.9)]:
        state = make_state(frog=(fx, fy), cars=((0, 1.0), (1, 7.5)), logs=((0, 3.0),))
        img, win = np.asarray(OBSERVE(world, state)), np.asarray(OBSERVE(frog, state))
        assert win.shape == frog.obs_shape and win.dtype == np.uint8
        # the window's pixel (r, c) is the world picture's (r + r0, c + c0), or black outside it
        r0 = int(np.round((WORLD_DIM - (fy - 0.4 + 4)) * ppc))
        c0 = int(np.round((fx - 4.5) * ppc))
        for r in range(win.shape[0]):
            for c in range(win.shape[1]):
                rr, cc = r + r0, c + c0
                inside = 0 <= rr < size and 0 <= cc < size
                expected = img[rr, cc] if inside else np.zeros(3, np.uint8)
                np.testing.assert_array_equal(win[r, c], expected)
        if fy == 0.4 or fy == 3.4:  # at rest: the frog's own pixels are at the window's fixed frog cell
            cell = win[3 * ppc:4 * ppc, int(4.5 * ppc) - 1:int(4.5 * ppc) + 1]
            assert (cell == FROG_COLOR).all(axis=-1).any()
    with pytest.raises(ValueError, match="view"):
        LeaperParams(view="ego")
    with pytest.raises(ValueError, match="multiple of 9"):
        LeaperParams(obs_size=64, view="frog")
    # reset and step give the frog view's shape, also batched
    levels = sample_levels(jax.random.PRNGKey(0), 3, "paper-train")
    obs, state = jax.jit(jax.vmap(reset, in_axes=(None, 0)), static_argnums=0)(frog, levels)
    assert obs.shape == (3, *frog.obs_shape)
    obs, *_ = jax.jit(jax.vmap(step, in_axes=(None, 0, None)), static_argnums=0)(frog, state, jnp.int32(UP))
    assert obs.shape == (3, *frog.obs_shape)


def test_render_level_and_episode_png(tmp_path):
    from pathcl.envs.leaper.render import render_episode, render_level, save_level_grid, save_png

    level = paper_dataset().train[0]
    img = render_level(level, size=144)
    assert img.shape == (144, 144, 3) and img.dtype == np.uint8
    sheet = render_episode(level, [UP] * 60, every=12, size=72)
    assert sheet.ndim == 3 and sheet.dtype == np.uint8
    path = save_png(sheet, tmp_path / "episode.png")
    assert path.stat().st_size > 0
    grid = save_level_grid(list(paper_dataset().test[:4]), tmp_path / "levels.png", solved=[True, False, True, False])
    assert grid.exists()
