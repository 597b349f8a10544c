"""Read a finished run folder (results.json, per-frame CSVs, pose files) for the reports.

Reports read only these files; nothing here imports the runner. Unknown extra keys are tolerated;
an unknown `schema_version` or a malformed file raises ResultsError naming the file.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from locbench.errors import ResultsError
from locbench.results import RunFolder, safe_name

SUPPORTED_SCHEMA_VERSIONS = (1,)
RESULTS_FILE = "results.json"
MANIFEST_FILE = "manifest.json"
REPORTS_DIR = "reports"


def file_stem(name: str) -> str:
    """File-name form of a method or sequence name ("/" becomes "__"), as the run folder writes it."""
    return safe_name(name)


def stat(stats: dict | None, *keys: str) -> float | None:
    """A nested statistic as float, or None when missing, null or not finite."""
    value: Any = stats
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            return None
        value = value[key]
    if value is None or isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


@dataclass
class MethodResult:
    """One method's entry of results.json."""

    name: str
    localizer: str
    sequential: bool
    trains: bool
    status: str
    error: str | None
    storage_bytes: float | None
    fit_seconds: float | None
    fit_cached: bool
    peak_rss_bytes: float | None
    summary: dict
    sequences: dict[str, dict]
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def ok(self) -> bool:
        """Has results: "ok", or "incomplete" (some query sequences not run yet, e.g. mid-resume)."""
        return self.status in ("ok", "incomplete")


@dataclass
class RunResults:
    """A run folder's results.json (and manifest.json, when present)."""

    path: Path
    name: str
    created: str
    dataset: str
    environment: str
    map_frames: int | None
    methods: dict[str, MethodResult]
    manifest: dict
    raw: dict = field(repr=False, default_factory=dict)

    @property
    def error_statistic(self) -> str:
        """The paper's convention: mean error outdoors, median error indoors."""
        return "median" if self.environment == "indoor" else "mean"

    def method_names(self, sequential: bool | None = None) -> list[str]:
        return [n for n, m in self.methods.items() if sequential is None or m.sequential == sequential]

    @property
    def sequence_names(self) -> list[str]:
        """Query sequences in first-seen order over all methods."""
        names: list[str] = []
        for method in self.methods.values():
            for seq in method.sequences:
                if seq not in names:
                    names.append(seq)
        return names

    @property
    def calibration(self) -> dict | None:
        cal = self.manifest.get("calibration")
        if isinstance(cal, dict) and stat(cal, "seconds") and stat(cal, "seconds") > 0:
            return cal
        return None

    def frames_path(self, method: str, sequence: str, seed: int | None = None) -> Path:
        return RunFolder(self.path).frames_path(method, sequence, seed)

    def poses_path(self, method: str, sequence: str, fmt: str = "kitti", seed: int | None = None) -> Path:
        return RunFolder(self.path).poses_path(method, sequence, fmt, seed)

    @property
    def config_path(self) -> Path:
        """config.yaml: the resolved run config."""
        return self.path / "config.yaml"

    @property
    def reports_dir(self) -> Path:
        return self.path / REPORTS_DIR


MAX_JSON_BYTES = 64 * 1024 * 1024  # results.json of the largest runs is a few MB


def _read_json(path: Path) -> Any:
    """The one guarded JSON reader of reports: a missing, oversized (> MAX_JSON_BYTES), non-UTF-8,
    malformed or too deeply nested file raises ResultsError naming it, never another exception."""
    try:
        size = path.stat().st_size
        if size > MAX_JSON_BYTES:
            raise ResultsError(f"{path}: {size:,} bytes, over the {MAX_JSON_BYTES:,}-byte limit for a "
                               "locbench JSON file")
        data = path.read_bytes()
    except FileNotFoundError:
        raise ResultsError(f"{path}: not found; is this a locbench run folder?") from None
    except OSError as exc:
        raise ResultsError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise ResultsError(f"{path}: JSON nested too deeply to be a locbench file") from None
    except ValueError as exc:  # e.g. an integer with more digits than Python converts
        raise ResultsError(f"{path}: unreadable JSON ({exc})") from None


def _method(name: str, entry: Any, where: Path) -> MethodResult:
    if not isinstance(entry, dict):
        raise ResultsError(f"{where}: methods.{name} must be an object, got {type(entry).__name__}")
    sequences = entry.get("sequences") or {}
    if not isinstance(sequences, dict):
        raise ResultsError(f"{where}: methods.{name}.sequences must be an object")
    summary = entry.get("summary") or {}
    if not isinstance(summary, dict):
        raise ResultsError(f"{where}: methods.{name}.summary must be an object")
    status = str(entry.get("status", "ok"))
    return MethodResult(
        name=name, localizer=str(entry.get("localizer", name)),
        sequential=bool(entry.get("sequential", False)), trains=bool(entry.get("trains", False)),
        status=status, error=entry.get("error"),
        storage_bytes=stat(entry, "storage_bytes"), fit_seconds=stat(entry, "fit_seconds"),
        fit_cached=bool(entry.get("fit_cached", False)), peak_rss_bytes=stat(entry, "peak_rss_bytes"),
        summary=summary, sequences={str(k): (v if isinstance(v, dict) else {}) for k, v in sequences.items()},
        raw=entry)


def load_run(run_dir: str | Path) -> RunResults:
    """Load a run folder (or the path of its results.json); raises ResultsError when unusable."""
    path = Path(run_dir).expanduser()
    results_path = path if path.is_file() else path / RESULTS_FILE
    folder = results_path.parent
    if not folder.exists():
        raise ResultsError(f"{folder}: no such run folder")
    data = _read_json(results_path)
    if not isinstance(data, dict):
        raise ResultsError(f"{results_path}: the top level must be an object")
    version = data.get("schema_version")
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise ResultsError(f"{results_path}: unknown schema_version {version!r}; this locbench reads "
                           f"{', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))}")
    methods_raw = data.get("methods")
    if not isinstance(methods_raw, dict):
        raise ResultsError(f"{results_path}: 'methods' must be an object of method name -> results")
    methods = {str(n): _method(str(n), e, results_path) for n, e in methods_raw.items()}
    manifest: dict = {}
    if (folder / MANIFEST_FILE).exists():
        loaded = _read_json(folder / MANIFEST_FILE)
        manifest = loaded if isinstance(loaded, dict) else {}
    environment = str(data.get("environment") or "outdoor")
    if environment not in ("outdoor", "indoor"):
        raise ResultsError(f"{results_path}: environment must be 'outdoor' or 'indoor', got {environment!r}")
    map_frames = data.get("map_frames")
    return RunResults(path=folder, name=str(data.get("name") or folder.name),
                      created=str(data.get("created") or ""), dataset=str(data.get("dataset") or "?"),
                      environment=environment,
                      map_frames=int(map_frames) if isinstance(map_frames, (int, float)) else None,
                      methods=methods, manifest=manifest, raw=data)


FLOAT_COLUMNS = ("timestamp", "latency_ms", "cpu_ms", "translation_error_m", "rotation_error_deg",
                 "tx", "ty", "tz", "qw", "qx", "qy", "qz",
                 "gt_tx", "gt_ty", "gt_tz", "gt_qw", "gt_qx", "gt_qy", "gt_qz")


def _to_float(text: str) -> float:
    try:
        return float(text) if text not in ("", "nan", "None", "null") else math.nan
    except ValueError:
        return math.nan


def read_frames(path: str | Path) -> dict[str, np.ndarray]:
    """A per-frame CSV as columns: numeric columns as float arrays (NaN when empty), `status`,
    `reason` and other text columns as string arrays. Raises ResultsError when unreadable."""
    p = Path(path)
    try:
        with p.open(newline="") as handle:
            reader = csv.DictReader(handle)
            if not reader.fieldnames:
                raise ResultsError(f"{p}: empty per-frame CSV (no header)")
            rows = list(reader)
            names = list(reader.fieldnames)
    except FileNotFoundError:
        raise ResultsError(f"{p}: per-frame CSV not found") from None
    except (OSError, csv.Error) as exc:
        raise ResultsError(f"{p}: cannot read per-frame CSV ({exc})") from None
    columns: dict[str, np.ndarray] = {}
    for name in names:
        values = [row.get(name) or "" for row in rows]
        if name in FLOAT_COLUMNS:
            columns[name] = np.array([_to_float(v) for v in values], dtype=np.float64)
        elif name == "frame":
            columns[name] = np.array([int(_to_float(v)) if v else -1 for v in values], dtype=np.int64)
        else:
            columns[name] = np.array(values, dtype=object)
    return columns


def read_kitti_poses(path: str | Path) -> np.ndarray:
    """Poses (K, 4, 4) from a KITTI pose file (12 numbers per line, row-major 3x4)."""
    p = Path(path)
    try:
        data = np.loadtxt(p, ndmin=2)
    except FileNotFoundError:
        raise ResultsError(f"{p}: pose file not found") from None
    except ValueError as exc:
        raise ResultsError(f"{p}: not a KITTI pose file ({exc})") from None
    if data.size == 0:
        return np.zeros((0, 4, 4))
    if data.shape[1] != 12:
        raise ResultsError(f"{p}: KITTI pose lines need 12 numbers, got {data.shape[1]}")
    poses = np.tile(np.eye(4), (len(data), 1, 1))
    poses[:, :3, :] = data.reshape(-1, 3, 4)
    return poses
