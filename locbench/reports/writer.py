"""Write a run folder's reports: reports/report.md, report.html, report.json and plots/*.png."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from locbench.errors import ResultsError
from locbench.reports.html import render_html
from locbench.reports.markdown import render_markdown
from locbench.results import RunResults, load_run
from locbench.reports.tables import accuracy_data, method_data

REPORT_JSON_VERSION = 1


def report_data(run: RunResults) -> dict:
    """The derived numbers behind the tables (plain JSON)."""
    return {"report_version": REPORT_JSON_VERSION, "name": run.name, "dataset": run.dataset,
            "environment": run.environment, "map_frames": run.map_frames,
            "accuracy": accuracy_data(run), "methods": method_data(run)}


def write_plots(run: RunResults, plots_dir: Path) -> dict[str, Path]:
    """Trajectory, error-along-route, error-per-frame, error-CDF and Pareto PNGs; name -> path."""
    from locbench.reports import plots

    written = plots.plot_trajectories(run, plots_dir)
    written.update(plots.plot_error_along_route(run, plots_dir))
    written.update(plots.plot_error_over_frames(run, plots_dir))
    for name, plot in (("error_cdf", plots.plot_error_cdfs), ("pareto", plots.plot_pareto)):
        path = plot(run, plots_dir / f"{name}.png")
        if path is not None:
            written[name] = path
    return written


def write_reports(run_dir: str | Path, *, with_plots: bool = True) -> dict[str, Path]:
    """Render every report of a finished run into `run_dir/reports/`.

    Returns {"markdown": ..., "html": ..., "json": ..., "plot:<name>": ...} of written paths.
    Raises ResultsError when the run folder is unusable."""
    run = load_run(run_dir)
    out_dir = run.reports_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    plots: dict[str, Path] = {}
    if with_plots:
        try:
            plots = write_plots(run, out_dir / "plots")
        except (ResultsError, OSError, ValueError) as exc:  # the tables still get written
            warnings.warn(f"{run.path}: plots skipped ({exc})", stacklevel=2)
    paths = {"markdown": out_dir / "report.md", "html": out_dir / "report.html",
             "json": out_dir / "report.json"}
    paths["markdown"].write_text(render_markdown(run, plots, relative_to=out_dir))
    paths["html"].write_text(render_html(run, plots))
    paths["json"].write_text(json.dumps(report_data(run), indent=2) + "\n")
    paths.update({f"plot:{name}": path for name, path in plots.items()})
    return paths
