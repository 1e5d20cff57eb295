"""The leaderboard as one static HTML page: a sortable table per track, the sample-efficiency curves
as inline SVG. No server, no script or style from elsewhere: the file opens from disk.

Each table cell carries its number in ``data-value`` (the score's IQM; empty where there is none),
and a few lines of inline JavaScript sort a table by the column whose header is clicked. On load
each table is sorted by its first agent column's ``data-value``, descending, and marked
``data-sorted``, so a headless browser's DOM shows that the script ran.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

from uavrl.experiments.board.page import agent_track, task_track
from uavrl.experiments.board.train_layouts import seen_text

from uavrl.tasks.registry import TaskSpec

COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
_SCRIPT = """
function sortBy(table, col, descending) {
  const body = table.tBodies[0];
  const rows = Array.from(body.rows);
  const key = r => { const v = r.cells[col].dataset.value; return v === "" ? -Infinity : parseFloat(v); };
  rows.sort((a, b) => descending ? key(b) - key(a) : key(a) - key(b));
  rows.forEach(r => body.appendChild(r));
  table.dataset.sorted = String(col) + (descending ? ":desc" : ":asc");
}
document.querySelectorAll("table.board").forEach(table => {
  table.querySelectorAll("th").forEach((th, col) => {
    th.addEventListener("click", () => sortBy(table, col, !table.dataset.sorted.endsWith(col + ":desc")));
  });
  sortBy(table, 2, true);
});
"""
_STYLE = (
    "body{font-family:sans-serif;max-width:80em;margin:1em auto;padding:0 1em}"
    "table{border-collapse:collapse;margin:1em 0}th,td{border:1px solid #ccc;padding:2px 6px}"
    "th{cursor:pointer;background:#f4f4f4}td.num{text-align:right}svg{margin:0.5em 1em 0.5em 0}"
)


def _num(x: Any) -> str:
    return "" if x is None or not isinstance(x, (int, float)) or not math.isfinite(x) else f"{x:.6g}"


def _cell(s: dict[str, float] | None) -> str:
    if not s or not math.isfinite(s.get("iqm", math.nan)):
        return '<td class="num" data-value="">n/a</td>'
    ci = f" [{s['low']:.2f}, {s['high']:.2f}]" if math.isfinite(s.get("low", math.nan)) else ""
    return f'<td class="num" data-value="{_num(s["iqm"])}">{s["iqm"]:.2f}{ci}</td>'


def track_table(
    track: str,
    rows: Sequence[tuple[TaskSpec, str, dict[str, float] | None, dict | None]],
    seen: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> str:
    """One sortable table: a row per (task, agent) with its score, absolute score, runs, track and
    the training layouts its runs saw (``seen``: :func:`.train_layouts.cell_layouts`; that cell's
    ``data-value`` is the most a run saw; the next column says whether any was a scored layout,
    its ``data-value`` how many were)."""
    out = [
        f'<table class="board" data-track="{html.escape(track)}" data-sorted="">',
        "<thead><tr><th>task</th><th>agent</th><th>score (IQM [95% CI])</th>"
        "<th>absolute score</th><th>runs</th><th>agent track</th><th>training layouts seen</th>"
        "<th>trained on a scored layout</th></tr></thead><tbody>",
    ]
    for task, agent, s, a in rows:
        runs = (s or {}).get("runs", 0)
        cell = (seen or {}).get(task.id, {}).get(agent)
        trained, scored = seen_text(cell)
        most, overlap = (cell["seen_max"], len(cell["evaluated"])) if cell else ("", "")
        out.append(
            f'<tr data-task="{html.escape(task.id)}" data-agent="{html.escape(agent)}">'
            f"<td>{html.escape(task.id)}</td><td>{html.escape(agent)}</td>{_cell(s)}{_cell(a)}"
            f'<td class="num" data-value="{runs}">{runs}</td><td>{html.escape(agent_track(agent))}</td>'
            f'<td data-value="{most}">{html.escape(trained)}</td>'
            f'<td data-value="{overlap}">{html.escape(scored)}</td></tr>'
        )
    out.append("</tbody></table>")
    return "\n".join(out)


def _x(point: dict[str, Any]) -> float:
    """log10 of a point's budget in UAV transitions (the nominal point; the mean transitions
    trained where the budget was in episodes)."""
    steps = point["budget"] if point.get("unit") == "uav_steps" else point["uav_steps"]
    return math.log10(max(float(steps), 1.0))


def curve_svg(
    task_id: str, curves: dict[str, list[dict[str, Any]]], width: int = 520, height: int = 260
) -> str:
    """The IQM score against log10(UAV transitions), one line and CI band per agent."""
    lines = {a: c for a, c in curves.items() if len(c) > 1}
    if not lines:
        return ""
    xs = [_x(p) for c in lines.values() for p in c]
    ys = [v for c in lines.values() for p in c for v in (p["iqm"], p["low"], p["high"]) if _num(v)]
    x0, x1 = min(xs), max(xs) if max(xs) > min(xs) else min(xs) + 1
    y0, y1 = min(0.0, *ys), max(1.0, *ys)
    pad, legend = 36, 110
    inner = width - 2 * pad - legend

    def px(x: float, y: float) -> str:
        return (
            f"{pad + (x - x0) / (x1 - x0) * inner:.1f},"
            f"{height - pad - (y - y0) / (y1 - y0) * (height - 2 * pad):.1f}"
        )

    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'data-task="{html.escape(task_id)}" role="img"><title>{html.escape(task_id)}: score against '
        "UAV transitions</title>",
        f'<rect x="{pad}" y="{pad}" width="{inner}" height="{height - 2 * pad}" fill="none" stroke="#999"/>',
        f'<text x="{pad}" y="{height - pad + 12}" font-size="10">{x0:.1f}</text>'
        f'<text x="{pad + inner}" y="{height - pad + 12}" font-size="10" text-anchor="end">{x1:.1f}</text>'
        f'<text x="{pad - 4}" y="{height - pad}" font-size="10" text-anchor="end">{y0:.1f}</text>'
        f'<text x="{pad - 4}" y="{pad + 8}" font-size="10" text-anchor="end">{y1:.1f}</text>',
        f'<text x="{pad + inner / 2}" y="{height - 6}" text-anchor="middle" font-size="11">log10 UAV '
        f'transitions</text><text x="{pad}" y="{pad - 8}" font-size="11">{html.escape(task_id)}: '
        "normalised score</text>",
    ]
    for y in (0.0, 1.0):
        parts.append(
            f'<polyline points="{px(x0, y)} {px(x1, y)}" stroke="#ccc" stroke-dasharray="3" fill="none"/>'
        )
    for i, (agent, c) in enumerate(sorted(lines.items())):
        colour = COLOURS[i % len(COLOURS)]
        pts = [(_x(p), p) for p in c]
        band = [px(x, p["high"]) for x, p in pts if _num(p["high"])]
        band += [px(x, p["low"]) for x, p in reversed(pts) if _num(p["low"])]
        if band:
            parts.append(f'<polygon points="{" ".join(band)}" fill="{colour}" fill-opacity="0.15"/>')
        line = " ".join(px(x, p["iqm"]) for x, p in pts if _num(p["iqm"]))
        parts.append(
            f'<polyline class="curve" data-agent="{html.escape(agent)}" points="{line}" stroke="{colour}" '
            'fill="none" stroke-width="2"/>'
        )
        parts.append(
            f'<text x="{pad + inner + 6}" y="{pad + 12 * (i + 1)}" font-size="10" fill="{colour}">'
            f"{html.escape(agent)}</text>"
        )
    parts.append("</svg>")
    return "".join(parts)


def render_html(
    task_specs: Sequence[TaskSpec],
    agent_names: Sequence[str],
    summaries: dict[str, dict[str, dict[str, float]]],
    absolute: dict[str, dict[str, dict[str, float]]],
    curves: dict[str, dict[str, list[dict[str, Any]]]],
    command: str,
    provenance: dict[str, Any],
    references: Sequence[str] = ("planner", "bound", "certified", "planner_static"),
    seen: dict[str, dict[str, dict[str, Any]]] | None = None,
) -> str:
    """The whole page (``seen``: per task and agent, the training layouts its runs saw)."""
    tracks: dict[str, list] = {}
    for t in task_specs:
        for a in [*agent_names, *references]:
            s = summaries.get(t.id, {}).get(a)
            if s is None and a in references:
                continue
            tracks.setdefault(task_track(t), []).append((t, a, s, absolute.get(t.id, {}).get(a)))
    body = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><title>uavrl leaderboard</title>'
        f"<style>{_STYLE}</style></head><body>",
        "<h1>Leaderboard</h1>",
        f"<p>Generated by <code>{html.escape(command)}</code> from {provenance.get('runs', 0)} stored "
        f"runs (runs digest <code>{html.escape(str(provenance.get('runs_digest', '')))}</code>). Score: "
        "0 = hovering at the deployment, 1 = the best placement known (the reference planner's, "
        "raised to any stored search placement that covers more); IQM over layouts x seeds with a "
        "95% two-level bootstrap CI (the layouts resampled, then each drawn layout's seeds). Click a "
        "column header to sort.</p>",
    ]
    for track, rows in tracks.items():
        body += [f"<h2>Track: {html.escape(track)}</h2>", track_table(track, rows, seen)]
    svgs = [curve_svg(t.id, curves.get(t.id, {})) for t in task_specs]
    if any(svgs):
        body += ["<h2>Sample efficiency</h2>", "<div>", *[s for s in svgs if s], "</div>"]
    body += [
        "<h2>Provenance</h2>",
        f"<p>{_wall(provenance)}; runs measured on "
        f"{html.escape(str(provenance.get('machine', 'unknown')))}.</p>",
        *([f"<p>{html.escape(str(provenance['regenerated']))}</p>"] if provenance.get("regenerated") else []),
        f"<script>{_SCRIPT}</script>",
        "</body></html>",
    ]
    return "\n".join(body) + "\n"


def _wall(provenance: dict[str, Any]) -> str:
    wall = provenance.get("wall_time_s")
    if provenance.get("read_only") or wall is None:
        return "Rendered from the stored runs alone"
    return f"Wall-clock {float(wall) / 60:.1f} min"
