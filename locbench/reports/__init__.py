"""Reports of finished runs: tables, Markdown/HTML/JSON, plots, the compare gate, the scaling study.

Reports read only run-folder files (results.json, per-frame CSVs, pose files); matplotlib is
imported only inside `locbench.reports.plots` functions.
"""

from locbench.results import RunResults, load_run
from locbench.reports.writer import write_reports

__all__ = ["RunResults", "load_run", "write_reports"]
