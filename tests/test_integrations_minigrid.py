"""A real client (issue 14, item 8): a CleanRL-style numpy loop with PATH on Farama MiniGrid, through
``pathcl.integrations.CurriculumVectorEnv`` over ``KwargsLevels`` sub-envs, in both switching modes
(``examples/cleanrl_minigrid.py``).

Asserted: PATH's pointers advance; per rollout, each sub-env's resets are onto its slot's level (levels stick
across autoresets) and every ``curriculum.update`` gets, per slot, the mean return and count of exactly the
episodes that slot's env completed on that level; per episode, every episode a sub-env finishes was played on the
level dealt to it and reaches the curriculum once, at its own slot, with its return. A few seconds of CPU;
skipped without ``minigrid``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("minigrid")

from test_integrations import spy  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cleanrl_minigrid.py"


def _example():
    spec = importlib.util.spec_from_file_location("cleanrl_minigrid", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["cleanrl_minigrid"] = module
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("switch", ["rollout", "episode"])
def test_path_on_minigrid_from_a_cleanrl_style_loop(switch):
    ex = _example()
    # per-rollout: rollouts long enough for episodes to end in them; per-episode: far shorter than an episode
    steps = 64 if switch == "rollout" else 16
    args = ex.Args(num_envs=4, num_steps=steps, total_timesteps=4 * steps * (12 if switch == "rollout" else 100),
                   switch=switch, eps_es=0.05)
    envs, cur = ex.make_envs(args)
    calls = spy(cur)
    subs = list(envs.unwrapped.envs)  # the Recorders (the levels live in the KwargsLevels inside)
    # per update: the first reset index of each sub-env on the batch's levels
    marks = [[0] * args.num_envs]
    seen_levels: list[list] = []
    seen_finished = [0] * args.num_envs
    refs = []

    def check(iteration, result):
        if switch == "episode":
            # each episode that ended reached the curriculum at once, at its own slot, with its return, and every
            # sub-env's episodes since the last rollout are exactly those: none waited, none was dropped
            for i, sub in enumerate(subs):
                mine = [(lv, r) for lv, e, r in zip(result.levels, result.envs, result.returns, strict=True) if e == i]
                new = sub.finished[seen_finished[i]:]
                seen_finished[i] = len(sub.finished)
                assert [lv for lv, _ in mine] == [lv for lv, _, _ in new]
                assert [r for _, r in mine] == pytest.approx([r for _, r, _ in new])
                assert all(sub.resets[start] == lv for lv, _, start in new)  # played on the level it was dealt
            refs.extend(zip(result.tokens.tolist(), result.index.tolist(), strict=True))
            seen_levels.append(list(result.levels))
            return
        call = calls[-1]
        for i, sub in enumerate(subs):
            # the episodes begun in this rollout
            mine = [(lv, ret) for lv, ret, start in sub.finished if start >= marks[-1][i]]
            assert set(sub.resets[marks[-1][i]:]) == {call["levels"][i]}  # every reset since: the slot's level
            assert {lv for lv, _ in mine} <= {call["levels"][i]}
            assert call["episodes"][i] == len(mine)
            assert call["returns"][i] == pytest.approx(np.mean([r for _, r in mine]) if mine else 0.0)
        seen_levels.append(call["levels"])
        # the next rollout's reset begins the next batch's levels
        marks.append([len(sub.resets) for sub in subs])

    result = ex.train(args, envs=envs, curriculum=cur, on_rollout_end=check)
    assert cur.stats()["advances"] > 0  # pointers moved on from the sources
    assert len({lv for levels in seen_levels for lv in levels}) > args.num_envs  # and new levels were played
    assert all(np.all(np.isfinite(c["scores"])) and np.all(c["scores"] >= 0) for c in calls)
    assert sum(int(c["episodes"].sum()) for c in calls) > 0
    if switch == "rollout":
        assert len(calls) == result["updates"] >= 3
    else:
        finished = sum(len(s.finished) for s in subs)
        assert finished == len(refs) == len(set(refs)) == sum(int(c["mask"].sum()) for c in calls) >= 10
        assert result["episodes_delivered"] == finished
        assert cur.num_updates >= 3  # batches whose every slot is in
