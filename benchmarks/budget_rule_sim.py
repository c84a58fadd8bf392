"""The budget rule on the simulated student: the paper's scale, the cpu scale with the paper's buffers, and the
cpu scale under the rule, side by side (issue: experiments that can tell the curricula apart at CPU scale).

For PATH:Random, PATH (natural switch) and Robust PLR it prints, per setting: the resolved buffer size, T_switch
and switch-check interval, draws per buffer slot (B * U / N), terminated paths per pointer, the update at which
PATH switched as a fraction of the run, PLR replays per slot, and the coverage of the simulated student
(:mod:`pathcl.sim`). For PATH and PATH:Active it compares the new-entry weight rules, fresh branches
and mastered-pointer rules (``pathcl.curricula.path``) with the instruments of ``stats()``.

    python benchmarks/budget_rule_sim.py [--seeds 2] [--json OUT.json]

Each run is ~1-30 s on one core (the paper-scale runs are the long ones).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from pathcl.curricula import hyperparameters, paper_hparams
from pathcl.sim import DEFAULT_GRAPH, DEFAULT_STUDENT, SimulatedStudent, make_graph, run_coverage

SCALES = {  # name: (B, U, apply the rule)
    "paper 32x20000": (32, 20_000, True),
    "cpu 16x1600, paper buffers": (16, 1600, False),
    "cpu 16x1600, rule": (16, 1600, True),
}


ACTIVE_VARIANTS = {
    "literal (constant, rollout, stay)": dict(new_weight_rule="constant", fresh_branch="rollout",
                                              mastered_pointer="stay"),
    "constant, append, stay": dict(new_weight_rule="constant", fresh_branch="append", mastered_pointer="stay"),
    "constant, append, advance (default)": dict(new_weight_rule="constant", fresh_branch="append",
                                                mastered_pointer="advance"),
    "parent, append, stay": dict(new_weight_rule="parent", fresh_branch="append", mastered_pointer="stay"),
    "parent, append, advance": dict(new_weight_rule="parent", fresh_branch="append", mastered_pointer="advance"),
    "parent, rollout, advance": dict(new_weight_rule="parent", fresh_branch="rollout", mastered_pointer="advance"),
}


def _hparams(name: str, b: int, u: int, rule: bool, **extra) -> dict:
    hp = paper_hparams("minigrid", name, batch_size=b if rule else None, updates=u if rule else None)
    allowed = hyperparameters(name)
    return {k: v for k, v in {**hp, **extra}.items() if k in allowed}


def _row(name: str, scale: str, b: int, u: int, hp: dict, curves: list) -> dict:
    n = hp.get("buffer_size")
    stats = [c.final_stats for c in curves]
    row = {"curriculum": name, "scale": scale, "B": b, "U": u, "buffer_size": n,
           "switch_after": hp.get("switch_after"), "switch_check_interval": hp.get("switch_check_interval"),
           "top_k": hp.get("top_k"), "draws_per_slot": b * u / n if n else None,
           "coverage": float(np.mean([c.coverage[-1] for c in curves])),
           "coverage_se": float(np.std([c.coverage[-1] for c in curves]) / max(1, np.sqrt(len(curves) - 1)))}
    if name.startswith("path"):
        row["terminated_per_pointer"] = float(np.mean([s["terminated_paths"] for s in stats])) / n
        sw = [c.switch_update for c in curves]
        row["switch_fraction"] = [None if x is None else round(x / u, 3) for x in sw]
        for key in ("depth_mean", "scored_share", "replay_to_unscored", "anchors_per_batch", "evicted_scored_share"):
            vals = [s.get(key) for s in stats if s.get(key) is not None]
            row[key] = float(np.mean(vals)) if vals else None
    else:
        row["replays_per_slot"] = float(np.mean([s.get("replays_per_slot", 0.0) for s in stats]))
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-paper", action="store_true", help="leave out the (slow) paper-scale runs")
    args = ap.parse_args(argv)
    graph = make_graph("layered", **DEFAULT_GRAPH)
    student = SimulatedStudent(graph, **DEFAULT_STUDENT)
    rows = []

    def run(name, scale, b, u, hp):
        t0 = time.perf_counter()
        curves = [run_coverage(name, graph, student, u, batch_size=b, seed=s, **hp) for s in range(args.seeds)]
        row = _row(name, scale, b, u, hp, curves)
        rows.append(row)
        print(f"{name:12s} {scale:28s} " + " ".join(f"{k}={_fmt(v)}" for k, v in row.items()
                                                       if k not in ("curriculum", "scale")),
              f"[{time.perf_counter() - t0:.0f}s]", flush=True)

    print("== the budget rule: same draws per slot and switch point at both scales")
    for scale, (b, u, rule) in SCALES.items():
        if args.skip_paper and scale.startswith("paper"):
            continue
        for name in ("path-random", "path", "robust-plr"):
            run(name, scale, b, u, _hparams(name, b, u, rule))
    print("== PATH and PATH:Active, B = 32 x 4000 updates under the rule: new-entry weights x fresh branch x "
          "mastered pointer (the measurement behind pathcl.curricula.path's defaults)")
    b, u = 32, 4000
    for name in ("path", "path-active"):
        for label, extra in ACTIVE_VARIANTS.items():
            run(name, label, b, u, _hparams(name, b, u, True, **extra))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


if __name__ == "__main__":
    sys.exit(main())
