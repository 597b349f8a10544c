"""A run's report as one self-contained HTML page (inline CSS, plots embedded as base64 PNG)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from locbench.results import RunResults
from locbench.reports.tables import Table, run_tables

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 0.3em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #f2f2f2; }
tr.rule td { border-top: 2px solid #555; }
td.best { font-weight: bold; }
p.note { font-size: 0.8em; color: #555; margin: 0 0 1.2em; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.5em 0; }
pre { background: #f7f7f7; padding: 0.6em; overflow-x: auto; font-size: 0.8em; }
"""


def table_to_html(table: Table) -> str:
    out = [f"<h3>{html.escape(table.title)}</h3>", "<table>", "<tr>"]
    out += [f"<th>{html.escape(c)}</th>" for c in table.columns]
    out.append("</tr>")
    for r, row in enumerate(table.rows):
        out.append('<tr class="rule">' if r in table.separator_before else "<tr>")
        for c, cell in enumerate(row):
            css = ' class="best"' if (r, c) in table.emphasis else ""
            out.append(f"<td{css}>{html.escape(cell)}</td>")
        out.append("</tr>")
    out.append("</table>")
    out += [f'<p class="note">{html.escape(n)}</p>' for n in table.notes]
    return "\n".join(out)


def embed_png(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f"data:image/png;base64,{data}"


def render_html(run: RunResults, plots: dict[str, Path] | None = None) -> str:
    """The whole report as one HTML page; every plot is embedded, nothing is linked."""
    title = f"locbench report: {run.name}"
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             f"<p>dataset <b>{html.escape(run.dataset)}</b> ({html.escape(run.environment)}), "
             f"{run.map_frames if run.map_frames is not None else '?'} map frames, "
             f"{len(run.sequence_names)} query sequences. {html.escape(run.created)}</p>"]
    parts += [table_to_html(t) for t in run_tables(run)]
    failed = [m for m in run.methods.values() if not m.ok]
    if failed:
        parts.append("<h3>Failed methods</h3>")
        for method in failed:
            parts.append(f"<details><summary>{html.escape(method.name)}</summary>"
                         f"<pre>{html.escape(method.error or 'no error text recorded')}</pre></details>")
    configs = [(m.name, m.localizer, m.raw.get("config")) for m in run.methods.values()]
    configs = [c for c in configs if c[2] is not None]
    if configs:
        import json

        parts.append("<h2>Method configs</h2>")
        for name, localizer, config in configs:
            parts.append(f"<details><summary>{html.escape(name)} (localizer {html.escape(localizer)})</summary>"
                         f"<pre>{html.escape(json.dumps(config, indent=2, sort_keys=True, default=str))}</pre>"
                         "</details>")
    if plots:
        parts.append("<h2>Plots</h2>")
        for name, path in plots.items():
            parts.append(f'<figure><img alt="{html.escape(name)}" src="{embed_png(path)}">'
                         f"<figcaption>{html.escape(name)}</figcaption></figure>")
    if run.manifest:
        import json

        parts.append("<details><summary>manifest.json</summary><pre>"
                     f"{html.escape(json.dumps(run.manifest, indent=2, default=str))}</pre></details>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"
