"""A run's report as GitHub-flavoured Markdown, short enough for a pull-request comment."""

from __future__ import annotations

import html
import re
from pathlib import Path

from locbench.results import RunResults
from locbench.reports.tables import escape_markdown, run_tables, table_to_markdown

GITHUB_COMMENT_LIMIT = 65536  # characters GitHub accepts in one comment body
MAX_ERROR_LINES = 15


def _header(run: RunResults) -> list[str]:
    manifest = run.manifest
    facts = [f"dataset **{escape_markdown(run.dataset)}** ({run.environment})",
             f"{run.map_frames if run.map_frames is not None else '?'} map frames",
             f"{len(run.sequence_names)} query sequences"]
    if run.created:
        facts.append(f"created {run.created}")
    git = manifest.get("git") if isinstance(manifest.get("git"), dict) else {}
    sha = manifest.get("git_sha") or git.get("sha")
    if sha:
        facts.append(f"commit `{str(sha)[:10]}`")
    return [f"## locbench report: {escape_markdown(run.name)}", "", ", ".join(facts) + ".", ""]


def _failures(run: RunResults) -> list[str]:
    failed = [m for m in run.methods.values() if not m.ok]
    if not failed:
        return []
    lines = ["### Failed methods", ""]
    for method in failed:
        text = (method.error or "no error text recorded").strip().splitlines()
        tail = "\n".join(text[-MAX_ERROR_LINES:])
        # a fence longer than any backtick run in the text, so the text cannot close it
        fence = "`" * max(3, 1 + max((len(m) for m in re.findall(r"`+", tail)), default=0))
        summary = html.escape(f"{method.name}: {text[-1][:120] if text else ''}")
        lines += [f"<details><summary>{summary}</summary>", "", fence, tail, fence, "", "</details>", ""]
    return lines


def render_markdown(run: RunResults, plots: dict[str, Path] | None = None, *,
                    relative_to: Path | None = None) -> str:
    """The whole report; `plots` (name -> PNG path) that exist are linked relative to
    `relative_to` (pass no plots for text that travels without the run folder, e.g. a PR comment)."""
    lines = _header(run)
    for table in run_tables(run):
        lines.append(table_to_markdown(table))
    lines += _failures(run)
    if plots:
        lines += ["### Plots", ""]
        for name, path in plots.items():
            if not Path(path).is_file():
                continue
            target = Path(path)
            if relative_to is not None:
                try:
                    target = target.relative_to(relative_to)
                except ValueError:
                    pass
            lines.append(f"![{escape_markdown(name)}]({target.as_posix()})")
        lines.append("")
    text = "\n".join(lines).rstrip() + "\n"
    if len(text) > GITHUB_COMMENT_LIMIT:
        cut = "\n\n_(report truncated to fit a pull-request comment; see report.html)_\n"
        text = text[:GITHUB_COMMENT_LIMIT - len(cut)] + cut
    return text
