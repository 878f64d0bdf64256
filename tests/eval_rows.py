"""Hand-made rows of ``l2o eval`` results, for the report tests (tables, comparisons, seeds)."""

from __future__ import annotations


def eval_row(method: str, n: int, success: list[bool], **extra) -> dict:
    """One results row of ``method`` at ``n`` samples with per-episode ``success`` (episode
    k at index k); ``extra`` adds keys (e.g. ``metrics_per_episode``)."""
    return {
        "method": method,
        "num_samples": n,
        "success_rate": sum(success) / len(success),
        "successes": sum(success),
        "episodes": len(success),
        "step_time_ms": 1.0,
        "success_per_episode": success,
        **extra,
    }
