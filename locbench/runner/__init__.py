"""The runner: fit each method once (cached), localize every query frame under the same clock,
and write results as they are produced.

Modules, one concern each:
    config       RunConfig, MethodEntry, loading and selecting methods
    environment  threads, peak memory, git SHA, CPU, manifest
    fitcache     the fit-cache key (code, config, data content) and the entries on disk
    fitting      the one place a FitContext is built and a method fitted or loaded
    deadline     SIGALRM deadlines for plugin code (fit, warm-up, frames)
    frames       reset, warm-up and timed localize() calls on sealed query views
    isolation    one method in a fresh process, with a watchdog
    summary      statistics of the frame records and results.json
    run          the orchestration: run_benchmark, fit_only
"""

from locbench.runner.config import (MethodEntry, RunConfig, SplitOverrides, cache_root, load_run_config,
                                    resolve_method, select_methods)
from locbench.runner.environment import apply_threads, build_manifest, peak_rss_bytes, reset_peak_rss
from locbench.runner.fitcache import FitCache, fit_key
from locbench.runner.fitting import FitOutcome, build_fit_context, fit_method, fit_metadata
from locbench.runner.frames import localize_frame, query_view, run_sequence, warm_up
from locbench.runner.run import RunOutcome, fit_only, open_run_dataset, run_benchmark
from locbench.runner.summary import ResultsBuilder, stats_from_records

__all__ = [
    "FitCache", "FitOutcome", "MethodEntry", "ResultsBuilder", "RunConfig", "RunOutcome", "SplitOverrides",
    "apply_threads", "build_fit_context", "build_manifest", "cache_root", "fit_key", "fit_metadata", "fit_method",
    "fit_only", "load_run_config", "localize_frame", "open_run_dataset", "peak_rss_bytes", "query_view",
    "reset_peak_rss", "resolve_method", "run_benchmark", "run_sequence", "select_methods", "stats_from_records",
    "warm_up",
]
