"""The run folder, its one owner: writing and reading per-frame records, pose files, fit records and
results.json (the source of truth), with typed views of the results for the reports
(`RunResults`, `MethodResult`). Unknown extra keys are tolerated on reading; an unknown
`schema_version` or a malformed file raises ResultsError naming the file.

Layout of a run folder DIR:
    config.yaml                       the resolved run config
    manifest.json                     versions, git SHA, seeds, CPU, threads, calibration
    results.json                      schema_version 1 (docs/results-schema.md)
    methods/<method>.json             fit record of each method (status, storage, fit time, memory)
    frames/<method>/<seq>.csv         one row per query frame
    frames/<method>/<seq>.candidates.npz   retrieved map positions per frame (retrieval methods)
    poses/<method>/<seq>.kitti.txt|.tum.txt   estimated poses (evo reads both)
    poses/groundtruth/<seq>.kitti.txt|.tum.txt
Every file is written to a temporary name and renamed, so an interrupted run never leaves a
half-written file; results.json is rebuilt from the per-(method, sequence) files, so a resumed
run produces the same results as an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from locbench.errors import ResultsError
from locbench.geometry import quaternion_to_rotation, rotation_to_quaternion

SCHEMA_VERSION = 1
FRAME_COLUMNS = ("frame", "timestamp", "status", "reason", "latency_ms", "translation_error_m",
                 "rotation_error_deg", "tx", "ty", "tz", "qw", "qx", "qy", "qz",
                 "gt_tx", "gt_ty", "gt_tz", "gt_qw", "gt_qx", "gt_qy", "gt_qz", "cpu_ms")


def safe_name(name: str) -> str:
    """File-name form of a method or sequence name ('/' becomes '__')."""
    out = name.replace("/", "__").replace("\\", "__")
    if out in ("", ".", "..") or out.startswith("."):
        out = "_" + out
    return out


def atomic_write_text(path: Path, text: str) -> None:
    """Write text (UTF-8) to path via a temporary file and an atomic rename."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _umask() -> int:
    """The process umask (read by setting it and setting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write bytes to path via a temporary file in the same folder, fsync, and an atomic rename,
    so a reader (or a resumed run) never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes files private; results follow the umask
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def _finite_or_none(obj: Any) -> Any:
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    return obj


def write_json(path: Path, data: Any) -> None:
    atomic_write_text(path, json.dumps(_finite_or_none(data), indent=2, default=_json_default) + "\n")


MAX_JSON_BYTES = 64 * 1024 * 1024  # results.json of the largest runs is a few MB


def read_json(path: Path) -> Any:
    """The one guarded JSON reader of the run folder: a missing, oversized (> MAX_JSON_BYTES), non-UTF-8,
    malformed or too deeply nested file raises ResultsError naming it, never another exception."""
    path = Path(path)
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


@dataclass
class FrameRecord:
    """One localized (or failed) query frame. est/gt are 4x4 T_world_sensor or None."""

    frame: int
    timestamp: float
    status: str  # "ok" or "failed"
    reason: str
    latency_ms: float
    est: np.ndarray | None
    gt: np.ndarray | None
    diagnostics: dict[str, Any] = field(default_factory=dict)
    candidates: np.ndarray | None = None  # (K, 3) retrieved map positions, best first
    cpu_ms: float = float("nan")  # process CPU time of the localize() call (all its threads)

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def _pose_columns(m: np.ndarray | None) -> list[str]:
    if m is None:
        return [""] * 7
    q = rotation_to_quaternion(m[:3, :3])
    return [repr(float(v)) for v in (*m[:3, 3], *q)]


def _columns_pose(values: list[str]) -> np.ndarray | None:
    if not values[0]:
        return None


    t = np.array([float(v) for v in values[:3]])
    q = np.array([float(v) for v in values[3:7]])
    m = np.eye(4)
    m[:3, :3] = quaternion_to_rotation(q)
    m[:3, 3] = t
    return m


class RunFolder:
    """Reads and writes one run folder (see the module docstring for the layout)."""

    def __init__(self, root: Path):
        self.root = Path(root)

    # -- paths --------------------------------------------------------------------------------
    @property
    def results_path(self) -> Path:
        return self.root / "results.json"

    @staticmethod
    def _unit(method: str, seed: int | None) -> Path:
        """The folder part of a method's files: `<method>`, or `<method>/seed-<s>` in a run of
        several seeds."""
        return Path(safe_name(method)) / f"seed-{int(seed)}" if seed is not None else Path(safe_name(method))

    def frames_path(self, method: str, sequence: str, seed: int | None = None) -> Path:
        return self.root / "frames" / self._unit(method, seed) / f"{safe_name(sequence)}.csv"

    def candidates_path(self, method: str, sequence: str, seed: int | None = None) -> Path:
        return self.root / "frames" / self._unit(method, seed) / f"{safe_name(sequence)}.candidates.npz"

    def method_path(self, method: str, seed: int | None = None) -> Path:
        if seed is None:
            return self.root / "methods" / f"{safe_name(method)}.json"
        return self.root / "methods" / self._unit(method, seed).with_suffix(".json")

    def poses_path(self, method: str, sequence: str, fmt: str, seed: int | None = None) -> Path:
        """`poses/<method>[/seed-<s>]/<method>.<sequence>.<fmt>.txt`: the file name says the method,
        so evo's legends do (`evo_traj tum poses/*/*.tum.txt`)."""
        return (self.root / "poses" / self._unit(method, seed)
                / f"{safe_name(method)}.{safe_name(sequence)}.{fmt}.txt")

    def heartbeat_path(self, method: str, seed: int | None = None) -> Path:
        """Touched per frame by an isolated method's process (the parent's watchdog reads it)."""
        suffix = f".seed-{int(seed)}" if seed is not None else ""
        return self.root / "methods" / f".{safe_name(method)}{suffix}.heartbeat"

    def remove_temporaries(self) -> list[Path]:
        """Delete the `.NAME.XXXX.tmp` files of atomic writes that a killed process left behind."""
        stale = [p for p in self.root.rglob(".*.tmp") if p.is_file() and not p.is_symlink()]
        for p in stale:
            p.unlink(missing_ok=True)
        return stale

    # -- per (method, sequence) ---------------------------------------------------------------
    def write_sequence(self, method: str, sequence: str, records: list[FrameRecord],
                       extra_poses: dict[str, np.ndarray] | None = None, seed: int | None = None) -> None:
        """Write the frames CSV, candidates and pose files of one (method, sequence); the CSV last,
        since its presence marks the pair as done."""
        diag_keys = sorted({k for r in records for k in r.diagnostics} - set(FRAME_COLUMNS))
        if any(r.candidates is not None for r in records):
            arrays = {f"f{i}": (r.candidates if r.candidates is not None else np.zeros((0, 3)))
                      for i, r in enumerate(records)}
            arrays["present"] = np.array([r.candidates is not None for r in records])
            buf = io.BytesIO()
            np.savez_compressed(buf, **arrays)
            atomic_write_bytes(self.candidates_path(method, sequence, seed), buf.getvalue())
        est = [r.est for r in records]
        self._write_poses(method, sequence, [r.timestamp for r in records], est, seed)
        for label, poses in (extra_poses or {}).items():
            self._write_poses(f"{method}", f"{sequence}.{label}", [r.timestamp for r in records],
                              list(np.asarray(poses)), seed)
        gt = [r.gt for r in records]
        if all(g is not None for g in gt):
            self._write_poses("groundtruth", sequence, [r.timestamp for r in records], gt)
        from locbench.metrics import rotation_errors_deg, translation_errors

        out = io.StringIO()
        writer = csv.writer(out)
        writer.writerow([*FRAME_COLUMNS, *diag_keys])
        for r in records:
            t_err = r_err = ""
            if r.ok and r.est is not None and r.gt is not None:
                t_err = repr(float(translation_errors(r.est, r.gt)[0]))
                r_err = repr(float(rotation_errors_deg(r.est, r.gt)[0]))
            writer.writerow([r.frame, repr(float(r.timestamp)), r.status, r.reason,
                             repr(float(r.latency_ms)), t_err, r_err,
                             *_pose_columns(r.est if r.ok else None), *_pose_columns(r.gt),
                             repr(float(r.cpu_ms)), *[r.diagnostics.get(k, "") for k in diag_keys]])
        atomic_write_text(self.frames_path(method, sequence, seed), out.getvalue())

    def _write_poses(self, method: str, sequence: str, timestamps: list[float],
                     poses: list[np.ndarray | None], seed: int | None = None) -> None:
        from locbench.posefiles import kitti_text, tum_text

        kept = [(t, m) for t, m in zip(timestamps, poses) if m is not None]  # failed frames: in the CSV
        atomic_write_text(self.poses_path(method, sequence, "kitti", seed), kitti_text([m for _, m in kept]))
        atomic_write_text(self.poses_path(method, sequence, "tum", seed),
                          tum_text([t for t, _ in kept], [m for _, m in kept]))

    def has_sequence(self, method: str, sequence: str, seed: int | None = None) -> bool:
        return self.frames_path(method, sequence, seed).is_file()

    def read_sequence(self, method: str, sequence: str, seed: int | None = None) -> list[FrameRecord]:
        path = self.frames_path(method, sequence, seed)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise ResultsError(f"{path}: no frames recorded for {method!r} on {sequence!r}") from None
        rows = list(csv.reader(io.StringIO(text)))
        if not rows or tuple(rows[0][:len(FRAME_COLUMNS)]) != FRAME_COLUMNS:
            raise ResultsError(f"{path}: not a locbench frames CSV (unexpected header)")
        header = rows[0]
        diag_keys = header[len(FRAME_COLUMNS):]
        candidates: dict[int, np.ndarray] = {}
        cpath = self.candidates_path(method, sequence, seed)
        if cpath.is_file():
            with np.load(cpath) as data:
                present = data["present"]
                for i in range(len(present)):
                    if present[i]:
                        candidates[i] = data[f"f{i}"]
        records = []
        for i, row in enumerate(rows[1:]):
            if len(row) != len(header):
                raise ResultsError(f"{path}: line {i + 2} has {len(row)} fields, expected {len(header)}")
            diagnostics = {k: v for k, v in zip(diag_keys, row[len(FRAME_COLUMNS):]) if v != ""}
            records.append(FrameRecord(
                frame=int(row[0]), timestamp=float(row[1]), status=row[2], reason=row[3],
                latency_ms=float(row[4]), est=_columns_pose(row[7:14]), gt=_columns_pose(row[14:21]),
                diagnostics=diagnostics, candidates=candidates.get(i), cpu_ms=float(row[21])))
        return records

    # -- per method ---------------------------------------------------------------------------
    def write_method(self, method: str, record: dict, seed: int | None = None) -> None:
        write_json(self.method_path(method, seed), record)

    def read_method(self, method: str, seed: int | None = None) -> dict | None:
        path = self.method_path(method, seed)
        return read_json(path) if path.is_file() else None

    # -- results.json -------------------------------------------------------------------------
    def write_results(self, results: dict) -> None:
        results = {"schema_version": SCHEMA_VERSION, **results}
        write_json(self.results_path, results)

    def read_results(self) -> dict:
        return load_results(self.root)


def load_results(run_dir: Path) -> dict:
    """Read and check results.json of a run folder (or a results.json path)."""
    path = Path(run_dir)
    if path.is_dir():
        path = path / "results.json"
    data = read_json(path)
    if not isinstance(data, dict) or "schema_version" not in data:
        raise ResultsError(f"{path}: not a locbench results file (no schema_version)")
    if data["schema_version"] != SCHEMA_VERSION:
        raise ResultsError(f"{path}: schema_version {data['schema_version']!r} is not supported "
                           f"(this locbench reads {SCHEMA_VERSION})")
    if not isinstance(data.get("methods"), dict):
        raise ResultsError(f"{path}: 'methods' must be a mapping")
    return data


def validate_results(data: dict) -> list[str]:
    """Problems with a results dict (empty list when it has the documented shape)."""
    problems = []
    if data.get("schema_version") != SCHEMA_VERSION:
        problems.append(f"schema_version is {data.get('schema_version')!r}, expected {SCHEMA_VERSION}")
    for key in ("dataset", "environment", "methods"):
        if key not in data:
            problems.append(f"missing key {key!r}")
    for name, m in (data.get("methods") or {}).items():
        for key in ("sequential", "storage_bytes", "fit_seconds", "peak_rss_bytes", "status", "summary",
                    "sequences"):
            if key not in m:
                problems.append(f"method {name!r}: missing key {key!r}")
        summaries: Iterable = [m.get("summary") or {}] + list((m.get("sequences") or {}).values())
        for s in summaries:
            for key in ("frames", "failed_frames", "translation_error_m", "rotation_error_deg", "recall",
                        "latency_ms"):
                if s and key not in s:
                    problems.append(f"method {name!r}: a summary lacks {key!r}")
    return problems


# ------------------------------------------------------------------------------------------
# Typed views of a finished run (what the reports read)
# ------------------------------------------------------------------------------------------
SUPPORTED_SCHEMA_VERSIONS = (SCHEMA_VERSION,)
RESULTS_FILE = "results.json"
MANIFEST_FILE = "manifest.json"
REPORTS_DIR = "reports"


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
    data = read_json(results_path)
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
        loaded = read_json(folder / MANIFEST_FILE)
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
