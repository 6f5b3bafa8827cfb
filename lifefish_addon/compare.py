"""``compare``: any mix of recordings and simulations, overlaid, with a metric table."""

from __future__ import annotations

import json
import math
import os
from typing import Any

from . import report
from .core import analysis

METRICS: tuple[tuple[str, str], ...] = (
    ("speed_median", "BL/s"), ("speed_cv", ""), ("accel_skewness", ""),
    ("accel_kurtosis", "excess"), ("turn_rate_median", "rad/s"), ("burst_rate", "1/s"),
    ("burst_interval_cv", ""), ("burst_coast_time", "s"), ("burst_coast_power", ""),
    ("burst_rise_time", "s"), ("burst_turn_lead", "s"), ("burst_turn_after", "ratio"),
    ("spectrum_slope", ""), ("wall_share", "share"), ("height_used", "BL"),
    ("nn_distance_median", "BL"), ("polarisation_mean", ""),
)


def metric_table(sources: list[report.Source]) -> dict[str, Any]:
    """Every top-view metric per source, and each source's difference from the first."""
    rows = []
    for key, unit in METRICS:
        vals = [s.metrics["topview"].get(key) for s in sources]
        base = vals[0]
        diffs = [None if v is None or base is None else v - base for v in vals[1:]]
        rows.append({"metric": key, "unit": unit, "values": vals, "difference": diffs})
    return {"sources": [s.label for s in sources], "reference": sources[0].label,
            "rows": rows}


def _cell(v: Any, signed: bool = False) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:+.3g}" if signed else f"{v:.3g}"


def table_markdown(table: dict[str, Any]) -> str:
    """The table as markdown: values per source, then differences from the first."""
    names = table["sources"]
    head = ["metric", "unit", *names, *[f"{n} - {names[0]}" for n in names[1:]]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in table["rows"]:
        cells = [r["metric"], r["unit"], *map(_cell, r["values"]),
                 *(_cell(d, True) for d in r["difference"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def compare(paths: list[str], out_dir: str, **flags: Any) -> dict[str, Any]:
    """Write table.md, table.json and the overlay figures for ``paths`` into ``out_dir``.

    ``flags`` (fps, body_length, body_length_m, arena) apply to the recordings.
    """
    sources = [report.load_source(p, **flags) for p in paths]
    seen: dict[str, int] = {}
    for s in sources:  # two files of the same name stay apart in the legend
        seen[s.label] = seen.get(s.label, 0) + 1
        if seen[s.label] > 1:
            s.label = f"{s.label} ({seen[s.label]})"
    table = metric_table(sources)
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "table.json"), "w", encoding="utf-8") as fh:
        json.dump(analysis.jsonable(table), fh, indent=2, allow_nan=False)
    with open(os.path.join(out_dir, "table.md"), "w", encoding="utf-8") as fh:
        fh.write(table_markdown(analysis.jsonable(table)))
    plt = report.pyplot()
    report._plot_distributions(plt, sources, os.path.join(out_dir, "distributions.png"))
    report._plot_welch(plt, sources, os.path.join(out_dir, "spectra.png"))
    report._plot_occupancy(plt, sources, os.path.join(out_dir, "occupancy.png"))
    return table
