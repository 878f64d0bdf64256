"""Results as a terminal table, Markdown, JSON and a success-vs-samples plot."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

#: Where ``l2o report`` writes without ``--out``: never beside its inputs, which may be
#: committed results (relative to the working directory, as ``l2o eval``'s ``runs/``).
REPORT_DIR = Path("runs") / "report"


def report_path(source: str | Path, name: str, out: str | Path | None = None) -> Path:
    """Where a report named ``name`` (e.g. ``compare_l2o_vs_mppi.md``) of the results read
    from ``source`` (an ``eval.json``) goes: ``out`` when given, else
    ``REPORT_DIR/<the results folder's name>/<name>``, its folder created (an ``out``
    in a missing folder is left to fail: most likely a typo)."""
    if out:
        return Path(out)
    path = REPORT_DIR / Path(source).parent.name / name
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _pivot(results: dict[str, Any]) -> tuple[list[str], list[int], dict]:
    rows = results["rows"]
    methods = list(dict.fromkeys(r["method"] for r in rows))
    samples = sorted({r["num_samples"] for r in rows}, reverse=True)
    cell = {(r["method"], r["num_samples"]): r for r in rows}
    return methods, samples, cell


def table(results: dict[str, Any], markdown: bool = False) -> str:
    """Success rate (and time per step) per sample count, one column pair per method; a
    method with a non-finite update (a step that kept its shifted distribution because
    no sample cost or no output of the rule was finite) gets a third column counting them."""
    methods, samples, cell = _pivot(results)
    flagged = {
        m
        for m in methods
        if any(r.get("nonfinite_updates", 0) for k, r in cell.items() if k[0] == m)
    }
    header = ["# samples"]
    for m in methods:
        header += [f"{m} success %", f"{m} ms/step"]
        if m in flagged:
            header.append(f"{m} non-finite updates")
    lines = []
    for n in samples:
        line = [str(n)]
        for m in methods:
            r = cell.get((m, n))
            if r is None:
                line += ["-", "-"] + (["-"] if m in flagged else [])
            else:
                line += [f"{100 * r['success_rate']:.2f}", f"{r['step_time_ms']:.2f}"]
                if m in flagged:
                    steps = r.get("update_steps")
                    line.append(f"{r['nonfinite_updates']}" + (f"/{steps}" if steps else ""))
        lines.append(line)
    if markdown:
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(line) + " |" for line in lines]
        return "\n".join(out)
    widths = [max(len(r[i]) for r in [header, *lines]) for i in range(len(header))]
    fmt = "  ".join(f"{{:>{w}}}" for w in widths)
    return "\n".join(fmt.format(*r) for r in [header, *lines])


def provenance(results: dict[str, Any]) -> str:
    """One paragraph: task version, split, seed, command, machine, date."""
    changed = results.get("task_overrides") or {}
    modified = (
        " (modified: " + ", ".join(f"{k}={v}" for k, v in changed.items()) + ")" if changed else ""
    )
    machine = results.get("machine", "?")
    cpu = (results.get("provenance") or {}).get("cpu")
    if cpu and cpu not in machine:  # files written before the machine line named the CPU
        machine = f"{machine}, CPU {cpu}"
    return (
        f"Task `{results['task_version']}`{modified}, {results['split']} seed {results['seed']}, "
        f"{results['rows'][0]['episodes'] if results['rows'] else 0} episodes per cell. "
        f"Command: `{results.get('command', '')}`. Machine: {machine}. "
        f"Date: {results.get('date', '?')}."
    )


def _interval(row: dict[str, Any]) -> tuple[float, float]:
    """A row's Wilson 95 % interval in percent."""
    from l2o.eval.significance import wilson_interval

    # Results written before the count was stored carry only the rate.
    successes = row.get("successes", round(row["success_rate"] * row["episodes"]))
    low, high = wilson_interval(int(successes), int(row["episodes"]))
    return 100 * low, 100 * high


def plot(results: dict[str, Any], path: str | Path, x: str = "num_samples") -> Path:
    """Success rate against ``x`` ("num_samples" or "step_time_ms"), one curve per method,
    with each point's Wilson 95 % interval as an error bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods, samples, cell = _pivot(results)
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=120)
    for i, m in enumerate(methods):
        # Methods side by side at each N (a small shift on the log axis) so that their
        # error bars do not hide each other.
        dodge = 2 ** (0.05 * (i - (len(methods) - 1) / 2)) if x == "num_samples" else 1.0
        pts = sorted(
            (cell[m, n][x], 100 * cell[m, n]["success_rate"], _interval(cell[m, n]))
            for n in samples
            if (m, n) in cell
        )
        ax.errorbar(
            [p[0] * dodge for p in pts],
            [p[1] for p in pts],
            # max(0, ...): float rounding at a rate of 0 or 1 must not give a negative bar.
            yerr=[[max(0.0, p[1] - p[2][0]) for p in pts], [max(0.0, p[2][1] - p[1]) for p in pts]],
            marker="o",
            capsize=3,
            label=m,
        )
        if x == "step_time_ms":
            for n in samples:
                if (m, n) in cell:
                    ax.annotate(
                        f"N={n}", (cell[m, n][x], 100 * cell[m, n]["success_rate"]), fontsize=7
                    )
    ax.set_xscale("log", base=2 if x == "num_samples" else 10)
    if x == "num_samples":
        ax.set_xticks(samples, [str(n) for n in samples])
        ax.minorticks_off()
    ax.set_xlabel("samples per step" if x == "num_samples" else "ms per control step (all envs)")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(-3, 103)
    ax.set_title(
        f"{results['task_version']} ({results['split']}, {results['rows'][0]['episodes']} "
        "episodes, Wilson 95 % CI)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def write_all(results: dict[str, Any], out_dir: str | Path, stem: str = "eval") -> dict[str, Path]:
    """JSON, Markdown and the two PNG plots into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / f"{stem}.json",
        "markdown": out_dir / f"{stem}.md",
        "plot": out_dir / f"{stem}_success_vs_samples.png",
        "plot_time": out_dir / f"{stem}_success_vs_time.png",
    }
    paths["json"].write_text(json.dumps(results, indent=2))
    paths["markdown"].write_text(
        table(results, markdown=True) + "\n\n" + provenance(results) + "\n"
    )
    plot(results, paths["plot"])
    plot(results, paths["plot_time"], x="step_time_ms")
    return paths
