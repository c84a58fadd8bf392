"""Plot PATH's instruments over training from run directories' ``metrics.jsonl`` (one line per run).

    python examples/plot_path_instruments.py RUN_DIR... --out instruments.png

Panels: the training solved rate and the blocks of the sampled levels (the trainer's log), and the curriculum's
instruments (``pathcl.curricula.path``: ``stats()``): mean DAG depth of the buffer, the share of replay draws
that went to unscored entries, the share of the buffer holding a measured score, and the share of evictions
that removed a scored entry. A vertical tick marks each run's switch to the active phase.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

PANELS = (("solved_rate", "training solved rate", None), ("level_blocks", "blocks (sampled levels)", None),
          ("depth_mean", "buffer depth (DAG steps)", "curriculum"),
          ("replay_to_unscored", "replay draws to unscored entries (cumulative)", "curriculum"),
          ("scored_share", "buffer share with a measured score", "curriculum"),
          ("evicted_scored_share", "evictions that removed a scored entry (cumul.)", "curriculum"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dirs", nargs="+")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    for d in map(Path, args.run_dirs):
        rows = [json.loads(line) for line in (d / "metrics.jsonl").read_text().splitlines() if line.strip()]
        x = [r["update"] for r in rows]
        switch = next((r["curriculum"].get("switched_at") for r in rows
                       if r.get("curriculum", {}).get("switched_at") is not None), None)
        for ax, (key, title, sub) in zip(axes.flat, PANELS, strict=True):
            y = [(r.get(sub) or {}).get(key) if sub else r.get(key) for r in rows]
            pts = [(a, b) for a, b in zip(x, y, strict=True) if b is not None]
            if pts:
                line, = ax.plot(*zip(*pts, strict=True), label=d.name, lw=1.2)
                if switch is not None:
                    ax.axvline(switch, color=line.get_color(), ls=":", lw=0.8)
            ax.set_title(title, fontsize=10)
            ax.set_xlabel("PPO update")
    axes.flat[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
