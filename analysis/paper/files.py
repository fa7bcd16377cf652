"""Write table rows as CSV and Markdown, and the sensitivities as a PNG bar chart."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

Row = dict[str, Any]


def fmt(value: Any) -> str:
    """A cell: None as an em dash, floats with 4 significant digits (plain up to 1e5)."""
    if value is None:
        return "—"
    if isinstance(value, float):
        if value == 0.0 or 1e-3 <= abs(value) < 1e5:
            return f"{value:.4g}"
        return f"{value:.3e}"
    return str(value)


def markdown_table(rows: Sequence[Row], columns: Sequence[str] | None = None) -> str:
    """A GitHub Markdown table of ``rows`` (columns: the first row's keys unless given)."""
    if not rows:
        return "(no rows)\n"
    cols = list(columns or rows[0].keys())
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_table(rows: Sequence[Row], out_dir: Path, name: str, title: str) -> list[Path]:
    """``name``.csv (full precision) and ``name``.md (rounded, with a title)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / f"{name}.csv", out_dir / f"{name}.md"
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        if rows:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
            writer.writeheader()
            writer.writerows(rows)
    md_path.write_text(f"## {title}\n\n{markdown_table(rows)}", encoding="utf-8")
    return [csv_path, md_path]


def plot_sensitivities(
    phi_r_rows: Sequence[Row], phi_b_rows: Sequence[Row], path: Path, title: str
) -> Path:
    """Horizontal bars of max-minus-min (1e-6 G), ours vs the paper's, log scale; error bars:
    the resolution (spread over seeds). Phi_r at the first offset, Phi_B beside it."""
    from matplotlib.figure import Figure  # here: the Monte Carlo's workers never plot

    fig = Figure(figsize=(11, 4.8), layout="tight")
    axes = fig.subplots(1, 2)
    first = next((k for k in (phi_r_rows[0] if phi_r_rows else {}) if k.startswith("max_min")), "")
    offset = first.removeprefix("max_min_ppm_").replace("pct", " %")
    panels = (
        (axes[0], phi_r_rows, first, first.replace("max_min", "paper"), f"Phi_r ({offset} offset)"),
        (axes[1], phi_b_rows, "max_min_ppm", "paper_ppm", "Phi_B"),
    )
    for ax, rows, ours_key, paper_key, label in panels:
        names = [r["parameter"] for r in rows]
        y = np.arange(len(rows))
        ours = np.array([r[ours_key] for r in rows], float)
        err = np.array([r["resolution_ppm"] for r in rows], float)
        ax.barh(y - 0.2, ours, 0.4, xerr=err, label="ours", color="tab:blue")
        paper = np.array([np.nan if r[paper_key] is None else r[paper_key] for r in rows], float)
        if np.isfinite(paper).any():
            ax.barh(y + 0.2, paper, 0.4, label="paper", color="tab:orange")
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_xlabel("max - min (1e-6 G)")
        ax.set_title(label)
        ax.legend(loc="lower right")
        ax.grid(True, axis="x", which="both", alpha=0.3)
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path
