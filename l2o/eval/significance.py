"""Is one method's success rate really above another's? Paired statistics on shared episodes.

``l2o eval`` runs every method on the *same* episodes (episode k of a seed is one scenario
for all of them), so two methods' per-episode outcomes are paired. With 30 episodes one
episode is 3.33 points and a 70 % rate has a binomial standard error of ~8.4 points, so a
Table 1 cell alone rarely settles "is the learner at least MPPI here". For every sample
count N both methods ran at this module reports

* each method's success rate with its **Wilson 95 % interval** (binomial, per method);
* the **discordant episodes**: ``learned_only`` (the learned method succeeded, the
  baseline failed) and ``baseline_only`` (the reverse). Episodes both solve or both fail
  say nothing about which is better;
* the **exact McNemar test**: under "neither is better" each discordant episode is a fair
  coin, so ``p_value`` is the two-sided binomial test of ``learned_only`` out of
  ``learned_only + baseline_only`` at 1/2 (1.0 with no discordant episode).

Both come from :mod:`scipy.stats` (``binomtest`` and its Wilson ``proportion_ci``).
"""

from __future__ import annotations

from typing import Any

from l2o.config import ConfigError
from l2o.eval.table2 import shared_counts


def wilson_interval(successes: int, episodes: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate ``successes / episodes`` (in [0, 1])."""
    from scipy.stats import binomtest

    if episodes < 1 or not 0 <= successes <= episodes:
        raise ConfigError(f"need 0 <= successes <= episodes >= 1, got {successes}/{episodes}")
    ci = binomtest(successes, episodes).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mcnemar_exact(learned_only: int, baseline_only: int) -> float:
    """Two-sided exact McNemar p-value from the two discordant counts."""
    from scipy.stats import binomtest

    discordant = learned_only + baseline_only
    if discordant == 0:
        return 1.0
    return float(binomtest(learned_only, discordant, 0.5).pvalue)


def paired_rows(
    results: dict[str, Any],
    learned: str = "l2o",
    baseline: str = "mppi",
    confidence: float = 0.95,
) -> list[dict[str, Any]]:
    """One dict per sample count both methods ran at, most samples first.

    Args:
        results: an ``l2o eval`` results dict (``l2o.eval.table2.merge_results``), whose
            rows carry ``success_per_episode`` (a list of E bools, episode k of the seed
            at index k).
        learned, baseline: the two method names.
        confidence: level of the Wilson intervals.

    Returns: dicts with ``num_samples``, ``episodes`` (E), ``learned_successes``,
    ``baseline_successes``, ``learned_rate``, ``baseline_rate``, ``learned_ci``,
    ``baseline_ci`` ((low, high) rates), ``learned_only``, ``baseline_only`` and
    ``p_value`` (module docstring).
    """
    cell, counts = shared_counts(results, learned, baseline)
    out = []
    for n in counts:
        a = [bool(s) for s in cell[learned, n]["success_per_episode"]]
        b = [bool(s) for s in cell[baseline, n]["success_per_episode"]]
        if len(a) != len(b):
            raise ConfigError(
                f"N={n}: {learned} ran {len(a)} episodes and {baseline} {len(b)}; a paired "
                "comparison needs the same episodes (merge evals of the same episode count)"
            )
        learned_only = sum(x and not y for x, y in zip(a, b))
        baseline_only = sum(y and not x for x, y in zip(a, b))
        out.append(
            {
                "num_samples": n,
                "episodes": len(a),
                "learned_successes": sum(a),
                "baseline_successes": sum(b),
                "learned_rate": sum(a) / len(a),
                "baseline_rate": sum(b) / len(b),
                "learned_ci": wilson_interval(sum(a), len(a), confidence),
                "baseline_ci": wilson_interval(sum(b), len(b), confidence),
                "learned_only": learned_only,
                "baseline_only": baseline_only,
                "p_value": mcnemar_exact(learned_only, baseline_only),
            }
        )
    return out


def _p(value: float) -> str:
    return f"{value:.3f}" if value >= 1e-3 else f"{value:.1e}"


def _pct(rate: float, ci: tuple[float, float]) -> str:
    return f"{100 * rate:.2f} [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def compare_markdown(
    results: dict[str, Any],
    learned: str = "l2o",
    baseline: str = "mppi",
    command: str = "",
    confidence: float = 0.95,
) -> str:
    """The paired comparison as Markdown: one row per N, then how to read it and provenance."""
    rows = paired_rows(results, learned, baseline, confidence)
    level = f"{100 * confidence:g} %"
    lines = [
        f"| # samples | episodes | {learned} success % [{level} CI] | "
        f"{baseline} success % [{level} CI] | {learned} only | {baseline} only | McNemar p |",
        "|" + "---|" * 7,
    ]
    for r in rows:
        lines.append(
            f"| {r['num_samples']} | {r['episodes']} | {_pct(r['learned_rate'], r['learned_ci'])}"
            f" | {_pct(r['baseline_rate'], r['baseline_ci'])} | {r['learned_only']} | "
            f"{r['baseline_only']} | {_p(r['p_value'])} |"
        )
    notes = [
        f"Paired on the same episodes: '{learned} only' counts episodes {learned} solved and "
        f"{baseline} did not, '{baseline} only' the reverse; McNemar p is the two-sided exact "
        f"binomial test of those discordant episodes at 1/2 (small p: the difference is "
        f"unlikely to be chance). Intervals: Wilson, per method.",
        f"Task `{results.get('task_version', '?')}`, {results.get('split', '?')} seed "
        f"{results.get('seed', '?')}. Eval command: `{results.get('command', '')}`. "
        f"Eval machine: {results.get('machine', '?')}. Eval date: {results.get('date', '?')}.",
    ]
    if command:
        notes.append(f"Table command: `{command}`.")
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


__all__ = ["wilson_interval", "mcnemar_exact", "paired_rows", "compare_markdown"]
