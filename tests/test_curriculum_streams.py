"""Same seed, same batches: every curriculum's stream of batches against digests recorded before the hot-path work.

Each case runs a curriculum with fixed seeds and fixed random feedback and hashes, per batch, its kind, train
flag, slots and levels, then the final ``state_dict`` (buffer, weights/scores, generator state). The digests in
``EXPECTED`` were recorded with the code of main at 0359356 (before issue 16's vectorisation), so a match means
the optimised curricula and families (ExplicitDAG, pathcl.sim.LayeredDAG) make the same draws, batch for batch,
and end in the same state.

To re-record after a deliberate behaviour change (or a numpy release that changes ``Generator`` streams):
``PYTHONPATH=src python3 tests/test_curriculum_streams.py`` prints the table.
"""

import hashlib
import json
import warnings

import numpy as np
import pytest

from pathcl.curricula import NAMES, make_curriculum, paper_hparams
from pathcl.dag import ExplicitDAG
from pathcl.sim import LayeredDAG

ALL = NAMES


def layered(layers, width, children, seed, k_max=1, names=False):
    """An ExplicitDAG of ``layers x width`` nodes, ``children`` distinct children each in the next layer."""
    rng = np.random.default_rng([seed, 0xE7])
    edges = []
    for layer in range(layers - 1):
        for i in range(width):
            for k in rng.choice(width, size=children, replace=False).tolist():
                u, v = layer * width + i, (layer + 1) * width + k
                edges.append((f"n{u}", f"n{v}") if names else (u, v))
    return ExplicitDAG(edges, k_max=k_max)


FAMILIES = {
    "ints": lambda: layered(8, 60, 3, seed=1),
    "names_k2": lambda: layered(6, 12, 2, seed=3, k_max=2, names=True),
    "regime": lambda: layered(20, 2000, 3, seed=0),  # issue 16's regime: 40k nodes, N = 4000, B = 32
    "sim": lambda: LayeredDAG(6, 40, 2, 3),  # pathcl.sim's numpy-backed DAG (the overhead bench's family)
    "bench": lambda: LayeredDAG(),  # the overhead bench's family: 10^5 nodes, N = 4000, B = 32
}


def _cases():
    cases = []
    for name in ALL:
        small = {} if name == "dr" else {"buffer_size": 64}
        if name == "path":
            small.update(switch_after=2, switch_check_interval=20)  # switches mid-run
        for mode in ("plain", "ties", "episodes"):
            cases.append(("ints", name, small, 8, 250, mode))
        cases.append(("names_k2", name, {**small, **({} if name == "dr" else {"buffer_size": 32})}, 5, 200, "plain"))
        regime = {} if name == "dr" else {"buffer_size": 4000}
        if name == "path":
            regime.update(switch_after=0, switch_check_interval=1)
        cases.append(("regime", name, regime, 32, 150, "plain"))
        cases.append(("sim", name, small, 8, 250, "ties"))
        cases.append(("bench", name, regime, 32, 150, "plain"))
    variants = [("path-active", {"fresh_branch": "rollout"}), ("path-active", {"new_weight_rule": "parent"}),
                ("path-active", {"mastered_pointer": "stay"}), ("path-active", {"eps_es": None}),
                ("path-active", {"score_transform": "proportional", "staleness": 0.0}),
                ("plr", {"eviction": "score"}), ("plr", {"score_transform": "power"}),
                ("accel", {"edit_base": "batch"}), ("accel", {"edit_base": "lowest-score"}),
                ("accel", {"generator": "uniform"})]
    for name, hp in variants:
        for mode in ("plain", "ties"):
            cases.append(("ints", name, {"buffer_size": 64, **hp}, 8, 250, mode))
    return cases


CASES = _cases()
_BUILT: dict = {}


def _family(key):
    if key not in _BUILT:
        _BUILT[key] = FAMILIES[key]()
    return _BUILT[key]


def _feedback(rng, b, mode):
    returns, scores, episodes = rng.random(b), rng.random(b), np.ones(b, dtype=np.int64)
    if mode == "ties":  # many equal scores: exercises the tie rules of ranks and evictions
        returns, scores = np.round(returns, 1), np.round(scores, 1)
    elif mode == "episodes":  # 0 to 2 episodes per slot: slots with no early-stop decision
        episodes = rng.integers(0, 3, size=b)
    return returns, scores, episodes


def stream_digest(family_key, name, hparams, batch_size, batches, mode, seed=0):
    """sha256 of the batch stream (kind, train, slots, levels per batch) and of the final state_dict."""
    family = _family(family_key)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # small buffers on small families may warn (CurriculumWarning)
        cur = make_curriculum(name, family, batch_size=batch_size, seed=seed,
                              **{**paper_hparams("minigrid", name), **hparams})
        rng = np.random.default_rng([seed, 99])
        h = hashlib.sha256()
        for _ in range(batches):
            batch = cur.sample()
            r, s, e = _feedback(rng, len(batch.levels), mode)
            h.update(json.dumps([batch.kind, bool(batch.train), batch.slots.tolist(),
                                 [family.encode(lv) for lv in batch.levels]]).encode())
            cur.update(batch, returns=r, scores=s, episodes=e)
    h.update(json.dumps(cur.state_dict(), sort_keys=True).encode())
    return h.hexdigest()[:16]


def case_id(case):
    family_key, name, hparams, batch_size, batches, mode = case
    extra = ",".join(f"{k}={v}" for k, v in hparams.items() if k != "buffer_size")
    return f"{family_key}-{name}-{mode}" + (f"-{extra}" if extra else "")


# recorded with main at 0359356 (PYTHONPATH=<main>/src python3 tests/test_curriculum_streams.py)
EXPECTED = {
    'ints-dr-plain': 'd4100566f1e4a3c8',
    'ints-dr-ties': 'd4100566f1e4a3c8',
    'ints-dr-episodes': 'd4100566f1e4a3c8',
    'names_k2-dr-plain': '36c8024e3021977e',
    'regime-dr-plain': '5d98b4ed71d671e7',
    'sim-dr-ties': '616caa8ea9659f80',
    'bench-dr-plain': 'b47e8d50610958a3',
    'ints-plr-plain': 'c65f6e2ddd3c3700',
    'ints-plr-ties': '413b91f67bad16d8',
    'ints-plr-episodes': '8d3a011eb91d5984',
    'names_k2-plr-plain': '8ef74c9568da7d95',
    'regime-plr-plain': '9edd64248e96f645',
    'sim-plr-ties': '7dd5ad3969885ed5',
    'bench-plr-plain': '4d91b15f5f78a093',
    'ints-robust-plr-plain': 'dfabbc12ed94cb97',
    'ints-robust-plr-ties': '06b29d320bc0d841',
    'ints-robust-plr-episodes': '1c002538e8fc2552',
    'names_k2-robust-plr-plain': 'ffc40ab0bf3b6511',
    'regime-robust-plr-plain': '6c261c0598ef8f8f',
    'sim-robust-plr-ties': '80cedb3cb67624e6',
    'bench-robust-plr-plain': '723782da415a42d5',
    'ints-accel-plain': '2928db2d185c402b',
    'ints-accel-ties': 'd1d494583378ccad',
    'ints-accel-episodes': '0ea5704bd64a8a06',
    'names_k2-accel-plain': '951a5e2d360f2400',
    'regime-accel-plain': '928088eebe8f4102',
    'sim-accel-ties': '28651fa7abc14fc1',
    'bench-accel-plain': '69a8760c38e31755',
    'ints-path-random-plain': '672a89e95fc71804',
    'ints-path-random-ties': 'c9970462e2c3ef09',
    'ints-path-random-episodes': 'e46250ccf0e217b0',
    'names_k2-path-random-plain': '61667fbd7e2cb9d0',
    'regime-path-random-plain': 'dd275037c2ec4d46',
    'sim-path-random-ties': '4eaa5f4bb737778f',
    'bench-path-random-plain': '89288a8d3980358e',
    'ints-path-active-plain': 'b0f166685a9cf1ab',
    'ints-path-active-ties': '8b28c5958c2b8a3b',
    'ints-path-active-episodes': '30c4b01ba5e62aef',
    'names_k2-path-active-plain': '9a064ede2beb6063',
    'regime-path-active-plain': '326900d4a1c94063',
    'sim-path-active-ties': '5b2ace216791dde4',
    'bench-path-active-plain': 'a7c669326784aa16',
    'ints-path-plain-switch_after=2,switch_check_interval=20': 'c7ad5e03f9e3b30f',
    'ints-path-ties-switch_after=2,switch_check_interval=20': 'c64f82facd5b2e94',
    'ints-path-episodes-switch_after=2,switch_check_interval=20': '788b6fb360a567e1',
    'names_k2-path-plain-switch_after=2,switch_check_interval=20': '4f3f591a5d50200d',
    'regime-path-plain-switch_after=0,switch_check_interval=1': '3c7e74daa1a70b29',
    'sim-path-ties-switch_after=2,switch_check_interval=20': 'dd4b886d74836569',
    'bench-path-plain-switch_after=0,switch_check_interval=1': '9269227074950b39',
    'ints-path-active-plain-fresh_branch=rollout': 'e240e9ae09239695',
    'ints-path-active-ties-fresh_branch=rollout': '88bbaee092fafdff',
    'ints-path-active-plain-new_weight_rule=parent': '3c01e3a62e2b8d1f',
    'ints-path-active-ties-new_weight_rule=parent': '49ef495c9593c83d',
    'ints-path-active-plain-mastered_pointer=stay': 'bf719a95de9d1824',
    'ints-path-active-ties-mastered_pointer=stay': 'f571b949d68470a1',
    'ints-path-active-plain-eps_es=None': '95c572bcaff84cc3',
    'ints-path-active-ties-eps_es=None': '81f4275f4e7f6fd7',
    'ints-path-active-plain-score_transform=proportional,staleness=0.0': '73959db06457a9b3',
    'ints-path-active-ties-score_transform=proportional,staleness=0.0': '761f4854684871d8',
    'ints-plr-plain-eviction=score': 'cea6e4d0d36073fe',
    'ints-plr-ties-eviction=score': 'b63665a7c13a4a47',
    'ints-plr-plain-score_transform=power': '67e317478495cda0',
    'ints-plr-ties-score_transform=power': '7877b518814de58d',
    'ints-accel-plain-edit_base=batch': '6e4623f462fcdc15',
    'ints-accel-ties-edit_base=batch': 'c6b13dcf1df97671',
    'ints-accel-plain-edit_base=lowest-score': 'e8cc9a04f46894bf',
    'ints-accel-ties-edit_base=lowest-score': '92b36f724210d2fc',
    'ints-accel-plain-generator=uniform': '585a68fd1aaf6475',
    'ints-accel-ties-generator=uniform': '28d10955c38cfaad',
}


@pytest.mark.parametrize("case", CASES, ids=[case_id(c) for c in CASES])
def test_batches_match_the_recorded_stream(case):
    assert stream_digest(*case) == EXPECTED[case_id(case)]


if __name__ == "__main__":
    print("EXPECTED = {")
    for c in CASES:
        print(f"    {case_id(c)!r}: {stream_digest(*c)!r},")
    print("}")
