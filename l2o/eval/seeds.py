"""Is a learned method above its baseline in every training seed, or only in the lucky one?

A learned optimizer trained twice with different seeds (``train.seed``) can differ by more
than a Table 1 cell's noise (Franka Obstacles at 16 samples: 18.67 to 37.33 % over five
seeds of one recipe). This module sets several seeds' evals beside one baseline eval of
the same episodes, per sample count N:

* the baseline's success rate;
* each seed's success rate with its paired comparison against the baseline
  (:func:`l2o.eval.significance.paired_rows`: discordant episodes, exact McNemar p);
* over the seeds: mean, minimum, maximum, and how many seeds are above the baseline, at
  or above it, and above it with p < ``alpha``.

The rows of the learned method are taken only from the seeds' files and the baseline's
only from the baseline's files, so an eval that ran both methods can be given in either
role. Episode counts may differ between sample counts (150 at one N, 300 at another) but
not between a seed and the baseline at the same N.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from l2o.config import ConfigError
from l2o.eval.significance import paired_rows
from l2o.eval.table2 import load_results, merge_results


def _rows_of(paths: list[str | Path], method: str) -> dict[str, Any]:
    """The merged results of ``paths`` keeping only ``method``'s rows (ConfigError if none)."""
    merged = merge_results(list(paths))
    own = [row for row in merged["rows"] if row["method"] == method]
    if not own:
        present = sorted({row["method"] for row in merged["rows"]})
        raise ConfigError(
            f"{', '.join(map(str, paths))}: no rows of method {method!r} (has {', '.join(present)})"
        )
    return {**merged, "rows": own}


def seed_table(
    baseline_paths: list[str | Path],
    seed_paths: list[list[str | Path]],
    learned: str = "l2o",
    baseline: str = "mppi",
    alpha: float = 0.05,
) -> list[dict[str, Any]]:
    """One dict per sample count N that the baseline and at least one seed ran, most first.

    Args:
        baseline_paths: ``l2o eval`` results (files or folders) holding the baseline's rows.
        seed_paths: one list of results per training seed, holding that seed's rows of the
            learned method (e.g. one file per N).
        learned, baseline: the method names.
        alpha: the level below which a seed's McNemar p counts as "beyond chance".

    Returns: dicts with ``num_samples``, ``episodes``, ``baseline_rate``, ``seeds`` (one
    entry per seed, in order: :func:`~l2o.eval.significance.paired_rows`'s dict, or None
    where that seed did not run N), ``mean``, ``min``, ``max`` (learned rates over the seeds
    that ran N), ``ran``, ``above``, ``at_or_above`` and ``above_significant`` (seed counts).
    """
    if not seed_paths:
        raise ConfigError("no seed results given (--seed RESULTS... once per training seed)")
    # merge_results is the one check that every eval ran the same episodes (task version,
    # split, seed); the rows are then taken per role below.
    merge_results([*baseline_paths, *(p for paths in seed_paths for p in paths)])
    base = _rows_of(baseline_paths, baseline)
    per_seed = []
    for paths in seed_paths:
        own = _rows_of(paths, learned)
        pair = {**base, "rows": base["rows"] + own["rows"]}
        try:
            paired = paired_rows(pair, learned, baseline)
        except ConfigError as err:
            raise ConfigError(f"{own['source']} against {base['source']}: {err}") from None
        per_seed.append({r["num_samples"]: r for r in paired})
    counts = sorted({n for rows in per_seed for n in rows}, reverse=True)
    out = []
    for n in counts:
        seeds = [rows.get(n) for rows in per_seed]
        present = [s for s in seeds if s is not None]
        rates = [s["learned_rate"] for s in present]
        first = present[0]
        out.append(
            {
                "num_samples": n,
                "episodes": first["episodes"],
                "baseline_rate": first["baseline_rate"],
                "seeds": seeds,
                "mean": sum(rates) / len(rates),
                "min": min(rates),
                "max": max(rates),
                "ran": len(present),
                "above": sum(s["learned_rate"] > s["baseline_rate"] for s in present),
                "at_or_above": sum(s["learned_rate"] >= s["baseline_rate"] for s in present),
                "above_significant": sum(
                    s["learned_rate"] > s["baseline_rate"] and s["p_value"] < alpha for s in present
                ),
            }
        )
    return out


def provenance(paths: list[str | Path]) -> str:
    """One line naming the episodes (task, split, seed) and every machine and date of the
    evals behind a seed table."""
    loaded = [load_results(p) for p in paths]
    first = loaded[0]
    machines = sorted({str(r.get("machine", "?")) for r in loaded})
    dates = sorted(str(r.get("date", "?")) for r in loaded)
    return (
        f"Task `{first.get('task_version', '?')}`, {first.get('split', '?')} seed "
        f"{first.get('seed', '?')}; {len(loaded)} evals (their commands are in each eval.json) "
        f"on {'; '.join(machines)}, {dates[0]} to {dates[-1]}."
    )


def _p(value: float) -> str:
    return f"{value:.3f}" if value >= 1e-3 else f"{value:.1e}"


def seeds_markdown(
    rows: list[dict[str, Any]],
    learned: str = "l2o",
    baseline: str = "mppi",
    labels: list[str] | None = None,
    alpha: float = 0.05,
    command: str = "",
    source: str = "",
) -> str:
    """:func:`seed_table`'s rows as Markdown: one row per N, a column per seed, then how to
    read it, ``source`` (e.g. :func:`provenance`) and the command."""
    n_seeds = len(rows[0]["seeds"]) if rows else 0
    labels = labels or [f"seed {k}" for k in range(n_seeds)]
    head = ["# samples", "episodes", f"{baseline} %", *(f"{learned} {lab} %" for lab in labels)]
    head += ["mean %", "min / max %", f"seeds above {baseline} (p < {alpha:g})"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [str(r["num_samples"]), str(r["episodes"]), f"{100 * r['baseline_rate']:.2f}"]
        for s in r["seeds"]:
            cells.append(
                "-"
                if s is None
                else f"{100 * s['learned_rate']:.2f} ({s['learned_only']} / "
                f"{s['baseline_only']}, p {_p(s['p_value'])})"
            )
        cells += [
            f"{100 * r['mean']:.2f}",
            f"{100 * r['min']:.2f} / {100 * r['max']:.2f}",
            f"{r['above']} of {r['ran']} ({r['above_significant']})",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    notes = [
        f"Per seed: success % ({learned} only / {baseline} only discordant episodes, exact "
        f"McNemar p), paired with {baseline} on the same episodes; the last column counts the "
        f"seeds strictly above {baseline}, in brackets those with p < {alpha:g}."
    ]
    if source:
        notes.append(source)
    if command:
        notes.append(f"Table command: `{command}`.")
    return "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


def plot_seeds(
    rows: list[dict[str, Any]],
    path: str | Path,
    learned: str = "l2o",
    baseline: str = "mppi",
    title: str = "",
) -> Path:
    """Success against N: the baseline's line, each seed as a dot, the seeds' mean as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    counts = sorted(r["num_samples"] for r in rows)
    by_n = {r["num_samples"]: r for r in rows}
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    ax.plot(
        counts, [100 * by_n[n]["baseline_rate"] for n in counts], "s-", color="C0", label=baseline
    )
    ax.plot(
        counts,
        [100 * by_n[n]["mean"] for n in counts],
        "o-",
        color="C1",
        label=f"{learned}, seed mean",
    )
    for n in counts:
        rates = [100 * s["learned_rate"] for s in by_n[n]["seeds"] if s is not None]
        ax.scatter([n * 1.04] * len(rates), rates, s=12, color="C1", alpha=0.6, zorder=3)
    ax.scatter([], [], s=12, color="C1", alpha=0.6, label=f"{learned}, each seed")
    ax.set_xscale("log", base=2)
    ax.set_xticks(counts, [str(n) for n in counts])
    ax.minorticks_off()
    ax.set_xlabel("samples per step")
    ax.set_ylabel("success rate (%)")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["seed_table", "seeds_markdown", "plot_seeds", "provenance"]
