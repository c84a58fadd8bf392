"""Per-task numbers of one evaluation record (``eval/update_<N>.json``), as the report's tables and figures read them.

A record holds a dict of per-task numbers under ``robustness`` (which key: the environment's
:attr:`pathcl.registry.ReportSpec.task_key`, e.g. a solved rate per layout or a mean return per class);
aggregate statistics use scores in [0, 1] (:func:`score_values`).
"""

from __future__ import annotations

from pathcl.registry import report_spec

__all__ = ["task_values", "score_values"]


def task_values(env: str, ev: dict) -> dict[str, float]:
    """Per-task numbers of one evaluation (``ReportSpec.task_key`` of its ``task_suite`` part, ``robustness`` by
    default; else the part's first per-task dict)."""
    spec = report_spec(env)
    rob = ev.get(spec.task_suite) or {}
    vals = rob.get(spec.task_key)
    if not isinstance(vals, dict):
        vals = next((v for v in rob.values() if isinstance(v, dict)), {})
    return {k: float(v) for k, v in vals.items()}


def score_values(env: str, ev: dict) -> dict[str, float]:
    """Per-task scores in [0, 1] for aggregate statistics: the task values themselves, or (``ReportSpec.
    normalized_scores``) returns min-max normalized from [-100, 300] (the record's ``robustness["normalized"]``
    when present)."""
    if not report_spec(env).normalized_scores:
        return task_values(env, ev)
    from pathcl.evaluate.metrics import normalized_return

    rob = ev.get(report_spec(env).task_suite) or {}
    if isinstance(rob.get("normalized"), dict):
        return {k: float(v) for k, v in rob["normalized"].items()}
    return {k: float(normalized_return(v)) for k, v in task_values(env, ev).items()}
