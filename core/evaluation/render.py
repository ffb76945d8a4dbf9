"""The evaluation results as markdown tables (the protocols return JSON-ready dicts)."""
from __future__ import annotations

from pathlib import Path


def _cell_text(cell: dict) -> str:
    if cell["mean_cm"] is None:
        return "—" if not cell["failures"] else "failed"
    text = f"{cell['mean_cm']:.2f} ({cell['p95_cm']:.1f})"
    if cell["failures"]:
        text += f" ⚠{cell['failures']}"
    return text


def markdown_table(results: dict) -> str:
    """Rows scenario × method, columns gap lengths: mean error in cm with the p95 in brackets.

    A ⚠n after a cell counts removed samples the method left unfilled (excluded from the errors).
    """
    lengths = results["config"]["lengths"]
    by_key = {(c["method"], c["scenario"], c["length"]): c for c in results["cells"]}
    header = "| scenario | method | " + " | ".join(f"{l:g} s" for l in lengths) + " |"
    lines = [header, "|" + "---|" * (2 + len(lengths))]
    for scenario in results["config"]["scenarios"]:
        for method in results["config"]["methods"]:
            cells = [by_key[(method, scenario, float(l))] for l in lengths]
            lines.append(f"| {scenario} | {method} | " + " | ".join(_cell_text(c) for c in cells) + " |")
    return "\n".join(lines)


def timing_table(results: dict) -> str:
    """ms of fill time per second of gap, per method and gap length (all scenarios pooled)."""
    lengths = results["config"]["lengths"]
    lines = ["| method | " + " | ".join(f"{l:g} s" for l in lengths) + " | failures | observed changed |",
             "|" + "---|" * (3 + len(lengths))]
    for method in results["config"]["methods"]:
        row, failures, changed = [], 0, 0
        for l in lengths:
            cells = [c for c in results["cells"] if c["method"] == method and c["length"] == float(l)]
            seconds = sum(c["fill_seconds"] for c in cells)
            gap_seconds = sum(c["gap_seconds"] for c in cells)
            row.append(f"{1000.0 * seconds / gap_seconds:.1f}" if gap_seconds else "—")
            failures += sum(c["failures"] for c in cells)
            changed += sum(c["changed_observed"] for c in cells)
        lines.append(f"| {method} | " + " | ".join(row) + f" | {failures} | {changed} |")
    return "\n".join(lines)


def plausibility_table(results: dict) -> str:
    """Rows file × method: p95 rigid-pair deviation of the filled samples (mm), share of missing
    samples filled (%), overall and in interior gaps ≤ 2 s, and the fill time."""
    fmt = lambda v, spec: "—" if v is None else format(v, spec)  # noqa: E731
    lines = ["| file | method | p95 deviation mm | filled % | interior ≤ 2 s filled % | seconds |",
             "|---|---|---|---|---|---|"]
    for r in results["rows"]:
        lines.append(f"| {r['file']} | {r['method']} | {fmt(r['p95_deviation_mm'], '.1f')} | "
                     f"{fmt(r['filled_percent'], '.1f')} | {fmt(r['short_interior_filled_percent'], '.1f')} | "
                     f"{r['seconds']:.1f} |")
    return "\n".join(lines)


def mask_table(results: dict) -> str:
    """Rows mask × method: mean error in cm (p95) over what the method filled and over the samples
    every method filled, share of removed samples filled, ms per marker-gap-second."""
    lines = ["| mask | method | mean cm (p95) | on samples all filled: mean cm (p95) | filled % "
             "| ms per marker-gap-second | observed changed |",
             "|---|---|---|---|---|---|---|"]
    for c in results["cells"]:
        filled = 100.0 * (1 - c["failures"] / c["removed_samples"]) if c["removed_samples"] else None
        error = "—" if c["mean_cm"] is None else f"{c['mean_cm']:.2f} ({c['p95_cm']:.1f})"
        shared = "—" if c["common_mean_cm"] is None else f"{c['common_mean_cm']:.2f} ({c['common_p95_cm']:.1f})"
        lines.append(f"| {Path(c['mask']).stem} | {c['method']} | {error} | {shared} | "
                     f"{'—' if filled is None else format(filled, '.1f')} | "
                     f"{c['ms_per_gap_second']:.1f} | {c['changed_observed']} |")
    return "\n".join(lines)
