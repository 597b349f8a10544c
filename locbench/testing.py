"""Contract test kit for localizer plugins: a tiny simulated dataset and the checks every method passes.

Use it from plain code or pytest::

    from locbench.testing import check_localizer
    check_localizer(lambda: MyLocalizer(MyConfig()), name="my-method")   # raises ContractFailure

    from locbench.testing import LocalizerContractTests
    class TestMyMethod(LocalizerContractTests):                            # one pytest test per check
        name = "my-method"
        def make_localizer(self):
            return MyLocalizer(MyConfig())

    check_registered("my-method")      # a registered method, built with its declared test_config

The checks (see `CHECKS`) drive the lifecycle the runner uses (fit, save, reset, localize) on
`tiny_dataset()`, a deterministic numpy-only world of boxes and walls with known poses, and fail
with a message naming the check, the query sequence and frame, and what differed.
Only numpy is needed at import time; pytest is imported only when a test class skips a check.
"""

from __future__ import annotations

import functools
import logging
import numbers
import random
import sys
import sysconfig
import tempfile
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from locbench.geometry import euler_to_rotation
from locbench.errors import LocalizerError, LocbenchError
from locbench.protocols import Candidate, Localizer
from locbench.types import Dataset, PointCloud, Pose, Sequence, Splits, pose_problem

CHECKS: tuple[str, ...] = (
    "lifecycle",       # fit, save, reset and localize run; localize returns Pose or LocalizerError
    "valid_pose",      # every answer (and candidate) is a finite SE(3) transform
    "unfitted",        # localize before fit raises a LocbenchError (or answers), never crashes
    "determinism",     # two fits with the same seed answer the same, whatever the global RNGs hold
    "save_load",       # a fresh instance loaded from save() answers as the fitted one did
    "storage_bytes",   # an int, at least the bytes of the saved state (and not absurdly more)
    "single_shot",     # a method with sequential=False answers a frame the same whatever came before
    "bad_input",       # empty, NaN/inf, wrong shape, wrong dtype clouds -> a LocbenchError subclass
    "sealed_ground_truth",  # nothing handed to fit/reset/localize leads to query poses, scans or paths
)

DEFAULT_TOLERANCE_M = 1e-4     # translation difference accepted between "identical" answers
DEFAULT_TOLERANCE_RAD = 1e-4   # rotation difference accepted between "identical" answers
STORAGE_SLACK_BYTES = 4096     # file-format overhead (headers, JSON, pickles) storage_bytes may
STORAGE_SLACK_FRACTION = 0.05  # leave out: 4 KiB + 5 % of the saved bytes
STORAGE_MAX_FACTOR = 64        # storage_bytes above 64 x the saved bytes + 1 MiB is implausible


# ---------------------------------------------------------------------------------------------
# The tiny simulated dataset
# ---------------------------------------------------------------------------------------------

# (centre x, centre y, size x, size y, height) of the boxes; deliberately asymmetric.
_BOXES = ((6.0, 3.0, 2.0, 3.0, 2.5), (-5.0, 7.0, 4.0, 1.5, 4.0), (-8.0, -6.0, 2.5, 2.5, 1.5),
          (3.0, -9.0, 5.0, 2.0, 3.0), (11.0, -2.0, 1.0, 6.0, 2.0), (-1.0, 1.0, 1.0, 1.0, 1.0))
# (x0, y0, x1, y1, height) of the walls.
_WALLS = ((-16.0, -16.0, 16.0, -16.0, 3.0), (-16.0, 12.0, 4.0, 16.0, 5.0))


def _sample_rectangle(rng: np.random.Generator, origin, edge_u, edge_v, density: float) -> np.ndarray:
    origin, edge_u, edge_v = (np.asarray(a, dtype=np.float64) for a in (origin, edge_u, edge_v))
    area = np.linalg.norm(np.cross(edge_u, edge_v))
    count = max(1, int(area * density))
    uv = rng.random((count, 2))
    return origin + uv[:, :1] * edge_u + uv[:, 1:] * edge_v


def _world_points(seed: int, density: float) -> np.ndarray:
    """Points sampled on a ground plane, boxes and walls (world frame, metres, z up)."""
    rng = np.random.default_rng([seed, 7])
    parts = [_sample_rectangle(rng, (-20, -20, 0), (40, 0, 0), (0, 40, 0), density * 0.15)]
    for cx, cy, sx, sy, h in _BOXES:
        x0, y0 = cx - sx / 2, cy - sy / 2
        corners = [(x0, y0), (x0 + sx, y0), (x0 + sx, y0 + sy), (x0, y0 + sy)]
        for (ax, ay), (bx, by) in zip(corners, corners[1:] + corners[:1]):
            parts.append(_sample_rectangle(rng, (ax, ay, 0), (bx - ax, by - ay, 0), (0, 0, h), density))
        parts.append(_sample_rectangle(rng, (x0, y0, h), (sx, 0, 0), (0, sy, 0), density))
    for x0, y0, x1, y1, h in _WALLS:
        parts.append(_sample_rectangle(rng, (x0, y0, 0), (x1 - x0, y1 - y0, 0), (0, 0, h), density))
    return np.concatenate(parts)


def _loop_poses(count: int, radius: float, phase: float, rng: np.random.Generator) -> np.ndarray:
    """Poses (count, 4, 4) on a loop around the origin, heading along it, slightly tilted."""
    poses = np.zeros((count, 4, 4))
    for i in range(count):
        angle = phase + 2 * np.pi * i / count
        yaw = angle + np.pi / 2 + rng.normal(0, 0.05)
        poses[i] = np.eye(4)
        pitch, roll = rng.normal(0, 0.01), rng.normal(0, 0.01)
        poses[i, :3, :3] = euler_to_rotation(roll, pitch, yaw)
        poses[i, :3, 3] = [radius * np.cos(angle), radius * np.sin(angle), 1.8]
    return poses


def _scan(world: np.ndarray, pose: np.ndarray, rng: np.random.Generator, points_per_scan: int,
          max_range: float) -> np.ndarray:
    """Points within max_range of the sensor, subsampled, in the sensor frame, float32 (N, 4)."""
    offsets = world - pose[:3, 3]
    near = offsets[np.linalg.norm(offsets, axis=1) < max_range]
    pick = rng.choice(len(near), size=min(points_per_scan, len(near)), replace=False)
    local = near[np.sort(pick)] @ pose[:3, :3]            # R^T (x - t), row-wise
    local += rng.normal(0, 0.01, local.shape)
    intensity = rng.random((len(local), 1))
    return np.hstack([local, intensity]).astype(np.float32)


def _make_sequence(name: str, poses: np.ndarray, world: np.ndarray, seed: int, salt: int,
                   points_per_scan: int, max_range: float) -> Sequence:
    clouds = [_scan(world, pose, np.random.default_rng([seed, salt, i]), points_per_scan, max_range)
              for i, pose in enumerate(poses)]
    return Sequence(name, poses, 0.1 * np.arange(len(poses)), lambda i: clouds[i].copy(),
                    metadata={"environment": "outdoor", "simulated": "locbench.testing"},
                    sources=[f"tiny {name} frame {i}" for i in range(len(poses))])


@functools.lru_cache(maxsize=8)
def tiny_dataset(seed: int = 0, *, map_frames: int = 16, query_frames: int = 8,
                 points_per_scan: int = 512, max_range: float = 20.0) -> Dataset:
    """44 deterministic scans of boxes and walls with known poses (numpy only, well under a second).

    Splits: map = two traversals of a loop of radius 8 m (`map-a`, and `map-b` 0.2 m further out,
    a quarter step later, so learned methods find positives across traversals), validation
    (`validation`, 4 frames) and query (`query`, 0.3 m further out, half a step later). Points are
    (N, 4) float32 with a random intensity column. Cached per arguments: treat it as read-only.
    """
    world = _world_points(seed, density=6.0)
    rng = np.random.default_rng([seed, 1])
    step = 2 * np.pi / map_frames
    poses = {"map-a": _loop_poses(map_frames, 8.0, 0.0, rng),
             "map-b": _loop_poses(map_frames, 8.2, step / 4, rng),
             "validation": _loop_poses(4, 8.15, step / 3, rng),
             "query": _loop_poses(query_frames, 8.3, step / 2, rng)}
    sequences = {name: _make_sequence(name, p, world, seed, salt, points_per_scan, max_range)
                 for salt, (name, p) in enumerate(poses.items(), start=1)}
    return Dataset("locbench-tiny", sequences, Splits(("map-a", "map-b"), ("validation",), ("query",)),
                   metadata={"environment": "outdoor", "recall_radius_m": 3.0, "positive_radius_m": 1.5,
                             "negative_radius_m": 4.0, "seed": seed})


# ---------------------------------------------------------------------------------------------
# Sealed ground truth: what can be reached from the objects handed to a method
# ---------------------------------------------------------------------------------------------
MAX_REACHABLE_OBJECTS = 200_000


def _referents(obj: Any) -> list[tuple[str, Any]]:
    """(label, object) pairs one step from obj through data a method can read: attributes,
    containers, closures and defaults of functions, bound methods' self. Not through modules,
    classes or function globals (those reach the whole process, which in-process code can
    always do on purpose; the platform must not hand it over)."""
    import types

    if isinstance(obj, (types.ModuleType, type)):
        return []
    if isinstance(obj, dict):
        return [(f"[{k!r}]", v) for k, v in obj.items()] + [(f"<key {k!r}>", k) for k in obj]
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [(f"[{i}]", v) for i, v in enumerate(obj)]
    if isinstance(obj, types.MethodType):
        return [(".__self__", obj.__self__), (".__func__", obj.__func__)]
    if isinstance(obj, functools.partial):
        return [(".func", obj.func), (".args", obj.args), (".keywords", obj.keywords)]
    if isinstance(obj, types.FunctionType):
        out = [(f".<closure {n}>", c.cell_contents) for n, c in zip(obj.__code__.co_freevars, obj.__closure__ or ())
               if _cell_filled(c)]
        return out + [(".__defaults__", obj.__defaults__), (".__kwdefaults__", obj.__kwdefaults__)]
    if isinstance(obj, np.ndarray):
        return [(".base", obj.base)] if obj.base is not None else []
    out = []
    if hasattr(obj, "__dict__") and isinstance(vars(obj), dict):
        out += [(f".{k}", v) for k, v in vars(obj).items()]
    for slot in getattr(type(obj), "__slots__", ()) or ():
        if isinstance(slot, str) and hasattr(obj, slot):
            out.append((f".{slot}", getattr(obj, slot)))
    return out


def _cell_filled(cell: Any) -> bool:
    try:
        cell.cell_contents
    except ValueError:
        return False
    return True


def ground_truth_leaks(roots: dict[str, Any], query: list[Sequence]) -> list[str]:
    """Paths from `roots` (label -> object handed to a method) to the query split's ground truth:
    a query pose (as any float array holding it), a query scan file path, or a query Sequence or
    Dataset object. Empty when nothing leaks."""
    poses = np.concatenate([q.frame_poses.reshape(-1, 16) for q in query if q.poses is not None] or
                           [np.zeros((0, 16))])
    sources = {s for q in query for s in (q.sources or []) if s}
    query_ids = {id(q) for q in query}
    leaks: list[str] = []
    seen: set[int] = set()
    todo: list[tuple[str, Any]] = list(roots.items())
    while todo and len(seen) < MAX_REACHABLE_OBJECTS and len(leaks) < 5:
        path, obj = todo.pop()
        if obj is None or isinstance(obj, (bool, int, float, complex, bytes)) or id(obj) in seen:
            continue
        seen.add(id(obj))
        if isinstance(obj, str):
            if obj in sources or any(obj.endswith(s) or (len(obj) > 8 and s.endswith(obj)) for s in sources):
                leaks.append(f"{path} is the query scan path {obj!r}")
            continue
        if id(obj) in query_ids or isinstance(obj, Dataset):
            leaks.append(f"{path} is the {'query sequence' if id(obj) in query_ids else 'whole dataset'} "
                         f"({type(obj).__name__}, with its ground truth)")
            continue
        if isinstance(obj, np.ndarray):
            if len(poses) and obj.dtype.kind == "f" and obj.size >= 16 and obj.size % 16 == 0:
                flat = obj.reshape(-1, 16).astype(np.float64, copy=False)
                hit = np.isclose(flat[:, None, :], poses[None, :, :], atol=1e-9).all(axis=2).any()
                if hit:
                    leaks.append(f"{path} (array {obj.shape}) holds query ground-truth poses")
                    continue
        if isinstance(obj, logging.Logger):
            continue
        todo.extend((path + label, child) for label, child in _referents(obj))
    return leaks


# ---------------------------------------------------------------------------------------------
# Results and failures
# ---------------------------------------------------------------------------------------------

class ContractFailure(AssertionError):
    """A localizer broke the contract; the message names the check, the frame and what differed."""

    def __init__(self, localizer: str, results: list[CheckResult]):
        self.localizer = localizer
        self.results = results
        lines = [f"localizer {localizer!r} failed {len(results)} contract check(s):"]
        lines += [f"  [{r.check}] {r.message}" for r in results]
        super().__init__("\n".join(lines))


class CheckNotApplicable(Exception):
    """A check that does not apply to this localizer (e.g. `single_shot` for a sequential method)."""


class _CheckFailed(Exception):
    """Raised inside a check; turned into a failed CheckResult."""


@dataclass(frozen=True)
class CheckResult:
    check: str
    status: str  # "passed", "failed" or "not applicable"
    message: str = ""

    @property
    def passed(self) -> bool:
        return self.status != "failed"


@dataclass
class ContractReport:
    localizer: str
    results: list[CheckResult] = field(default_factory=list)

    @property
    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if r.status == "failed"]

    @property
    def passed(self) -> bool:
        return not self.failures

    def raise_on_failure(self) -> ContractReport:
        if self.failures:
            raise ContractFailure(self.localizer, self.failures)
        return self

    def summary(self) -> str:
        return "\n".join(f"{r.check:14s} {r.status}{': ' + r.message if r.message else ''}"
                         for r in self.results)


@dataclass
class _Answer:
    """What localize() did for one frame: a pose matrix, or the LocalizerError it raised."""

    matrix: np.ndarray | None
    error: str | None = None
    candidates: list = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)


_LIBRARY_PACKAGES = ("numpy", "scipy", "torch", "open3d", "sklearn", "pydantic", "pydantic_core",
                     "small_gicp", "kiss_icp", "gtsam", "pluggy")
_STDLIB = sysconfig.get_paths()["stdlib"]


def _is_library_frame(filename: str) -> bool:
    parts = Path(filename).parts
    return filename.startswith(_STDLIB) or any(p in _LIBRARY_PACKAGES for p in parts[-4:-1])


def _where(exc: BaseException) -> str:
    """file:line of the innermost traceback entry, and of the innermost one in the method's own
    code when that entry is inside numpy, torch, the standard library, ..."""
    frames = traceback.extract_tb(exc.__traceback__)
    if not frames:
        return ""
    last = frames[-1]
    text = f" at {Path(last.filename).name}:{last.lineno} ({last.name})"
    if _is_library_frame(last.filename):
        own = [f for f in frames if not _is_library_frame(f.filename)]
        if own:
            text += f", called from {Path(own[-1].filename).name}:{own[-1].lineno} ({own[-1].name})"
    return text


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}{_where(exc)}"


def _pose_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(translation distance in m, rotation angle in rad) between two 4x4 matrices."""
    translation = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    cos = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return translation, float(np.arccos(np.clip(cos, -1.0, 1.0)))


def _short(matrix: np.ndarray | None) -> str:
    if matrix is None:
        return "None"
    return f"t={np.round(matrix[:3, 3], 4).tolist()}"


# ---------------------------------------------------------------------------------------------
# The contract
# ---------------------------------------------------------------------------------------------

def _bad_clouds(good: np.ndarray) -> list[tuple[str, Any]]:
    """(description, points) of clouds every localizer must refuse with a LocbenchError."""
    with_nan = good.copy()
    with_nan[::7, 0] = np.nan
    with_inf = good.copy()
    with_inf[3, 2] = np.inf
    return [
        ("empty cloud, shape (0, 3)", np.zeros((0, 3), np.float32)),
        ("empty cloud, shape (0, 4)", np.zeros((0, 4), np.float32)),
        ("cloud with NaN coordinates", with_nan),
        ("cloud with an inf coordinate", with_inf),
        ("wrong shape (N, 2)", np.ascontiguousarray(good[:, :2])),
        ("wrong shape (N, 5)", np.hstack([good, good[:, :1]])),
        ("wrong shape: 1-D array", good[:, :3].ravel()),
        ("wrong shape (1, N, 3)", good[None, :, :3]),
        ("wrong dtype complex64", good[:, :3].astype(np.complex64)),
        ("wrong dtype: strings", good[:, :3].astype(str)),
        ("wrong dtype: bool", good[:, :3] > 0),
        ("not an array: a list of lists", good[:, :3].tolist()),
    ]


class LocalizerContract:
    """The contract checks for one localizer factory, sharing one fitted instance between checks.

    factory() returns a fresh, unfitted Localizer. sequential overrides the flag the instance
    declares (the registry's `sequential`, when set). tolerance_m / tolerance_rad bound the
    difference accepted between answers that must be identical. Temporary files live in a
    directory removed when the contract object is garbage-collected (or at `close()`).
    """

    def __init__(self, factory: Callable[[], Localizer], *, name: str = "localizer",
                 dataset: Dataset | None = None, seed: int = 0, sequential: bool | None = None,
                 tolerance_m: float = DEFAULT_TOLERANCE_M, tolerance_rad: float = DEFAULT_TOLERANCE_RAD,
                 device: str = "cpu", threads: int | None = 1):
        self.factory = factory
        self.name = name
        self.dataset = dataset if dataset is not None else tiny_dataset()
        self.seed = seed
        self.tolerance_m = tolerance_m
        self.tolerance_rad = tolerance_rad
        self.device = device
        self.threads = threads
        self._sequential_override = sequential
        self._tmp = tempfile.TemporaryDirectory(prefix="locbench-contract-")
        self._dirs = 0
        self._reference: tuple[Localizer, dict[str, list[_Answer]], Path] | None = None
        self._reference_error: str | None = None
        self._handed: dict[str, Any] = {}

    # -- plumbing ---------------------------------------------------------------------------
    def close(self) -> None:
        self._tmp.cleanup()

    def __enter__(self) -> LocalizerContract:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _new_dir(self, label: str) -> Path:
        self._dirs += 1
        path = Path(self._tmp.name) / f"{self._dirs:02d}-{label}"
        path.mkdir(parents=True)
        return path

    @property
    def query_sequences(self) -> list[Sequence]:
        """The query split as the kit reads it (with ground truth): localize() gets its frames'
        clouds, reset() the sealed `query_view` of it, as in the runner."""
        return self.dataset.split("query")

    def _hand(self, label: str, obj: Any) -> None:
        """Remember (a few of) the objects handed to the method, for `sealed_ground_truth`."""
        if len(self._handed) < 64:
            self._handed.setdefault(label, obj)

    def _make(self, stage: str) -> Localizer:
        try:
            localizer = self.factory()
        except Exception as exc:
            raise _CheckFailed(f"{stage}: the factory raised {_describe(exc)}") from exc
        if not isinstance(localizer, Localizer):
            raise _CheckFailed(f"{stage}: the factory returned {type(localizer).__name__}, "
                               "not a locbench.protocols.Localizer")
        return localizer

    def is_sequential(self, localizer: Localizer) -> bool:
        if self._sequential_override is not None:
            return bool(self._sequential_override)
        return bool(getattr(localizer, "sequential", False))

    @staticmethod
    def _scramble_global_rngs(value: int) -> None:
        """Put the global RNGs in a state a method must not depend on (it has context.seed)."""
        random.seed(value)
        np.random.seed(value)
        torch = sys.modules.get("torch")
        if torch is not None:
            torch.manual_seed(value)

    def _fit(self, stage: str, rng_scramble: int) -> Localizer:
        from locbench.runner.fitting import build_fit_context

        localizer = self._make(stage)
        context = build_fit_context(self.dataset, self._new_dir("fit"), seed=self.seed, device=self.device,
                                    threads=self.threads, progress=False)
        maps = self.dataset.split("map")
        self._hand("fit(context)", context)
        self._hand("fit(map_sequences)", maps)
        self._scramble_global_rngs(rng_scramble)
        try:
            localizer.fit(maps, context)
        except Exception as exc:
            raise _CheckFailed(f"{stage}: fit() raised {_describe(exc)}") from exc
        return localizer

    def _localize(self, localizer: Localizer, cloud: PointCloud, where: str) -> _Answer:
        self._hand("localize(cloud)", cloud)
        try:
            pose = localizer.localize(cloud)
        except LocalizerError as exc:
            return _Answer(None, f"{type(exc).__name__}: {exc}")
        except Exception as exc:
            raise _CheckFailed(f"{where}: localize() raised {_describe(exc)}; it must return a Pose "
                               "or raise locbench.errors.LocalizerError") from exc
        if not isinstance(pose, Pose):
            raise _CheckFailed(f"{where}: localize() returned {type(pose).__name__}, not a "
                               "locbench.types.Pose")
        try:
            candidates = list(localizer.last_candidates())
            diagnostics = dict(localizer.frame_diagnostics())
        except Exception as exc:
            raise _CheckFailed(f"{where}: last_candidates()/frame_diagnostics() raised "
                               f"{_describe(exc)}") from exc
        return _Answer(np.array(pose.matrix, dtype=np.float64), None, candidates, diagnostics)

    def _reset(self, localizer: Localizer, sequence: Sequence, stage: str) -> None:
        from locbench.runner.frames import query_view

        view = query_view(sequence)
        self._hand("reset(sequence)", view)
        try:
            localizer.reset(view)
        except Exception as exc:
            hint = " (reset() is handed the sequence without ground truth)" if isinstance(
                exc, (TypeError, AttributeError, LocbenchError)) else ""
            raise _CheckFailed(f"{stage}: reset({sequence.name!r}) raised {_describe(exc)}{hint}") from exc

    def _run_queries(self, localizer: Localizer, stage: str,
                     order: Callable[[int], list[int]] | None = None) -> dict[str, list[_Answer]]:
        """reset() then localize() every query frame (in `order(len)` when given); answers by index."""
        answers: dict[str, list[_Answer]] = {}
        for sequence in self.query_sequences:
            self._reset(localizer, sequence, stage)
            indices = order(len(sequence)) if order else list(range(len(sequence)))
            by_index: dict[int, _Answer] = {}
            for i in indices:
                frame = sequence[i]
                by_index[i] = self._localize(localizer, frame.cloud,
                                             f"{stage}: frame {i} of query sequence {sequence.name!r}")
            answers[sequence.name] = [by_index[i] for i in sorted(by_index)]
        return answers

    def _ensure_reference(self) -> tuple[Localizer, dict[str, list[_Answer]], Path]:
        """Fit once, save (as the runner does), then answer every query frame in order."""
        if self._reference is not None:
            return self._reference
        if self._reference_error is not None:
            raise _CheckFailed(self._reference_error)
        try:
            localizer = self._fit("reference fit", rng_scramble=12345)
            saved = self._new_dir("saved")
            try:
                localizer.save(saved)
            except Exception as exc:
                raise _CheckFailed(f"reference fit: save() raised {_describe(exc)}") from exc
            answers = self._run_queries(localizer, "reference run")
        except _CheckFailed as exc:
            self._reference_error = str(exc)
            raise
        self._reference = (localizer, answers, saved)
        return self._reference

    def _compare(self, expected: dict[str, list[_Answer]], actual: dict[str, list[_Answer]],
                 what: str) -> None:
        """Fail on the first frame where `actual` differs from `expected`, saying how."""
        for seq_name, exp_list in expected.items():
            for i, (exp, act) in enumerate(zip(exp_list, actual[seq_name])):
                where = f"frame {i} of query sequence {seq_name!r}"
                if exp.matrix is None or act.matrix is None:
                    if (exp.matrix is None) != (act.matrix is None):
                        raise _CheckFailed(f"{where}: {what}: one answer is a pose "
                                           f"({_short(exp.matrix if exp.matrix is not None else act.matrix)}), "
                                           f"the other an error ({exp.error or act.error})")
                    continue
                if np.array_equal(exp.matrix, act.matrix, equal_nan=True):
                    continue  # identical, even if invalid: valid_pose reports that
                dt, dr = _pose_difference(exp.matrix, act.matrix)
                if not (dt <= self.tolerance_m and dr <= self.tolerance_rad):  # NaN fails too
                    raise _CheckFailed(
                        f"{where}: {what}: translation differs by {dt:.3g} m (tolerance "
                        f"{self.tolerance_m:g}), rotation by {np.degrees(dr):.3g} deg; expected "
                        f"{_short(exp.matrix)}, got {_short(act.matrix)}")

    # -- the checks -------------------------------------------------------------------------
    def check_lifecycle(self) -> str:
        _, answers, _ = self._ensure_reference()
        total = sum(len(a) for a in answers.values())
        answered = sum(a.matrix is not None for lst in answers.values() for a in lst)
        if answered == 0:
            first = next(a.error for lst in answers.values() for a in lst)
            raise _CheckFailed(f"localize() raised LocalizerError on all {total} query frames of the "
                               f"tiny dataset (first: {first}); nothing else can be checked")
        return f"{answered} of {total} query frames answered; " + self.accuracy_note(answers)

    def accuracy_note(self, answers: dict[str, list[_Answer]]) -> str:
        """Median error and recall on the tiny dataset: information, not a pass mark, so that a
        method that keeps the contract but answers nonsense is seen."""
        from locbench.metrics import rotation_errors_deg, translation_errors

        t_err, r_err, total = [], [], 0
        for seq in self.query_sequences:
            gt = seq.frame_poses
            for i, answer in enumerate(answers.get(seq.name, [])):
                total += 1
                if answer.matrix is not None and not pose_problem(answer.matrix):
                    t_err.append(float(translation_errors(answer.matrix, gt[i])[0]))
                    r_err.append(float(rotation_errors_deg(answer.matrix, gt[i])[0]))
        if not t_err:
            return "no valid answer to score"
        within = sum(t <= 1.0 and r <= 10.0 for t, r in zip(t_err, r_err))
        return (f"median error {np.median(t_err):.3f} m / {np.median(r_err):.2f} deg, "
                f"{within / max(total, 1):.0%} within 1 m & 10 deg (informational: tiny dataset)")

    def check_valid_pose(self) -> str:
        _, answers, _ = self._ensure_reference()
        for seq_name, lst in answers.items():
            for i, answer in enumerate(lst):
                where = f"frame {i} of query sequence {seq_name!r}"
                if answer.matrix is not None:
                    problem = pose_problem(answer.matrix)
                    if problem:
                        raise _CheckFailed(f"{where}: localize() returned an invalid pose: {problem}; "
                                           f"matrix {np.round(answer.matrix, 4).tolist()}")
                self._check_candidates(answer.candidates, where)
                for key, value in answer.diagnostics.items():
                    if not isinstance(key, str) or not isinstance(value, (numbers.Number, str, bool)):
                        raise _CheckFailed(f"{where}: frame_diagnostics() entry {key!r}: {value!r} is "
                                           "not a str -> number/str/bool item")
        return ""

    @staticmethod
    def _check_candidates(candidates: list, where: str) -> None:
        scores = []
        for rank, candidate in enumerate(candidates):
            if not isinstance(candidate, Candidate):
                raise _CheckFailed(f"{where}: last_candidates()[{rank}] is {type(candidate).__name__}, "
                                   "not a locbench.protocols.Candidate")
            problem = pose_problem(np.asarray(candidate.pose.matrix))
            if problem:
                raise _CheckFailed(f"{where}: last_candidates()[{rank}] has an invalid pose: {problem}")
            if not isinstance(candidate.map_index, numbers.Integral) or candidate.map_index < 0:
                raise _CheckFailed(f"{where}: last_candidates()[{rank}].map_index is "
                                   f"{candidate.map_index!r}, not a non-negative int")
            scores.append(float(candidate.score))
        if scores and not np.all(np.isfinite(scores)):
            raise _CheckFailed(f"{where}: last_candidates() scores must be finite, got "
                               f"{np.round(scores[:10], 4).tolist()}...")
        drops = np.flatnonzero(np.diff(scores) < 0)
        if len(drops):
            k = int(drops[0])
            raise _CheckFailed(f"{where}: last_candidates() must be ranked best first by score (a "
                               f"distance, lower is better), but rank {k + 1} (score {scores[k + 1]:.4g}) "
                               f"comes after rank {k} (score {scores[k]:.4g}); {len(drops)} such "
                               f"inversion(s) in {len(scores)} candidates")

    def check_unfitted(self) -> str:
        localizer = self._make("unfitted")
        sequence = self.query_sequences[0]
        answer = self._localize(localizer, sequence[0].cloud,
                                "unfitted: frame 0 of query sequence "
                                f"{sequence.name!r}, before fit() or load()")
        if answer.matrix is not None and pose_problem(answer.matrix):
            raise _CheckFailed(f"unfitted: localize() before fit() returned an invalid pose: "
                               f"{pose_problem(answer.matrix)}; raise LocalizerError instead")
        return "raised " + answer.error if answer.error else "answered a valid pose"

    def check_determinism(self) -> str:
        _, expected, _ = self._ensure_reference()
        second = self._fit("second fit with the same seed", rng_scramble=54321)
        actual = self._run_queries(second, "second fit with the same seed")
        self._compare(expected, actual, f"two fits with seed {self.seed} (and different global "
                      "random/numpy/torch RNG states) answer differently")
        return ""

    def check_save_load(self) -> str:
        _, expected, saved = self._ensure_reference()
        fresh = self._make("save/load")
        try:
            fresh.load(saved)
        except Exception as exc:
            raise _CheckFailed(f"save/load: load() of what save() wrote raised {_describe(exc)}") from exc
        actual = self._run_queries(fresh, "save/load: fresh instance after load()")
        self._compare(expected, actual, "a fresh instance loaded from save() answers differently "
                      "from the fitted one (the saved state is incomplete?)")
        return f"{_directory_bytes(saved)} bytes saved"

    def check_storage_bytes(self) -> str:
        localizer, _, saved = self._ensure_reference()
        try:
            value = localizer.storage_bytes()
        except Exception as exc:
            raise _CheckFailed(f"storage_bytes() raised {_describe(exc)}") from exc
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise _CheckFailed(f"storage_bytes() returned {value!r} ({type(value).__name__}), not an int")
        value = int(value)
        saved_bytes = _directory_bytes(saved)
        slack = STORAGE_SLACK_BYTES + int(STORAGE_SLACK_FRACTION * saved_bytes)
        lower = saved_bytes - slack
        upper = STORAGE_MAX_FACTOR * saved_bytes + 2**20
        if value < 0 or value < lower:
            raise _CheckFailed(f"storage_bytes() is {value}, but save() wrote {saved_bytes} bytes; a "
                               f"deployment needs at least the saved state (format overhead allowed: {slack} bytes)")
        if value > upper:
            raise _CheckFailed(f"storage_bytes() is {value}, implausibly more than the {saved_bytes} "
                               f"bytes save() wrote (limit {upper}); it should count the fitted state "
                               "a deployment ships, not process memory")
        return f"{value} bytes (saved state: {saved_bytes} bytes)"

    def check_single_shot(self) -> str:
        localizer, expected, _ = self._ensure_reference()
        if self.is_sequential(localizer):
            raise CheckNotApplicable(f"{self.name!r} declares sequential=True: its answers may depend "
                                     "on earlier frames")
        actual = self._run_queries(localizer, "single-shot: frames in reverse order",
                                   order=lambda n: list(range(n - 1, -1, -1)))
        self._compare(expected, actual, "sequential=False, but the answer depends on the frames "
                      "localized before it (first run in order 0..K-1, then in reverse order K-1..0)")
        return ""

    def check_bad_input(self) -> str:
        localizer, expected, _ = self._ensure_reference()
        sequence = self.query_sequences[0]
        good = sequence[0].points
        single_shot = not self.is_sequential(localizer)
        for description, points in _bad_clouds(good):
            self._reset(localizer, sequence, "bad input")
            cloud = PointCloud(points, float(sequence.frame_timestamps[0]))
            try:
                result = localizer.localize(cloud)
            except LocbenchError:
                pass
            except Exception as exc:
                raise _CheckFailed(f"bad input ({description}): localize() raised {_describe(exc)}; "
                                   "expected a LocbenchError subclass such as InvalidInputError "
                                   "(locbench.types.validate_points does the checks)") from exc
            else:
                raise _CheckFailed(f"bad input ({description}): localize() returned "
                                   f"{result!r} instead of raising InvalidInputError")
            after = self._localize(localizer, sequence[0].cloud,
                                   f"bad input ({description}): the next, valid frame 0 of "
                                   f"query sequence {sequence.name!r}")
            if single_shot:
                self._compare({sequence.name: expected[sequence.name][:1]}, {sequence.name: [after]},
                              f"after refusing a {description}, the answer to a valid frame changed")
        return f"{len(_bad_clouds(good))} bad clouds refused"

    def check_sealed_ground_truth(self) -> str:
        self._ensure_reference()
        if self.dataset.split("query") and all(q.poses is None for q in self.dataset.split("query")):
            raise CheckNotApplicable("the dataset's query split has no ground truth to leak")
        leaks = ground_truth_leaks(self._handed, self.dataset.split("query"))
        if leaks:
            raise _CheckFailed("query ground truth is reachable from what the method was handed: "
                               + "; ".join(leaks))
        return f"{len(self._handed)} handed objects walked; no path to query poses, scans or paths"

    # -- running ----------------------------------------------------------------------------
    def run(self, check: str) -> CheckResult:
        if check not in CHECKS:
            raise ValueError(f"unknown contract check {check!r}; checks: {', '.join(CHECKS)}")
        try:
            message = getattr(self, f"check_{check}")()
        except CheckNotApplicable as exc:
            return CheckResult(check, "not applicable", str(exc))
        except _CheckFailed as exc:
            return CheckResult(check, "failed", str(exc))
        return CheckResult(check, "passed", message or "")

    def assert_check(self, check: str) -> CheckResult:
        """Run one check; raise ContractFailure if it fails, CheckNotApplicable if it does not apply."""
        result = self.run(check)
        if result.status == "failed":
            raise ContractFailure(self.name, [result])
        if result.status == "not applicable":
            raise CheckNotApplicable(result.message)
        return result

    def run_all(self, checks: tuple[str, ...] = CHECKS) -> ContractReport:
        return ContractReport(self.name, [self.run(c) for c in checks])


def _directory_bytes(directory: Path) -> int:
    return sum(p.stat().st_size for p in Path(directory).rglob("*") if p.is_file())


def check_localizer(factory: Callable[[], Localizer], *, name: str = "localizer",
                    checks: tuple[str, ...] = CHECKS, **options: Any) -> ContractReport:
    """Run the contract checks on `factory()` instances; raise ContractFailure listing every failure.

    options go to LocalizerContract (dataset, seed, sequential, tolerance_m, tolerance_rad, ...).
    Returns the report (with "not applicable" entries) when every check passes.
    """
    with LocalizerContract(factory, name=name, **options) as contract:
        return contract.run_all(checks).raise_on_failure()


def contract_for_registered(name: str, registry: Any = None, *,
                            overrides: dict[str, Any] | None = None, **options: Any) -> LocalizerContract:
    """A LocalizerContract for a registered method, configured by its spec's `test_config`
    (the smallest config that exercises it, declared at registration) merged with `overrides`."""
    from locbench.config import merge

    if registry is None:
        from locbench.plugins import get_registry
        registry = get_registry()
    spec = registry.localizer(name)
    values = merge(dict(spec.test_config or {}), overrides or {})
    config = spec.make_config(values, where=f"test config of method {name!r}")
    options.setdefault("sequential", spec.sequential)
    return LocalizerContract(lambda: registry.create(spec, config.model_copy(deep=True)), name=name, **options)


def check_registered(name: str, registry: Any = None, *, overrides: dict[str, Any] | None = None,
                     checks: tuple[str, ...] = CHECKS, **options: Any) -> ContractReport:
    """check_localizer for a method in the registry (the process-wide one by default)."""
    with contract_for_registered(name, registry, overrides=overrides, **options) as contract:
        return contract.run_all(checks).raise_on_failure()


# ---------------------------------------------------------------------------------------------
# pytest integration
# ---------------------------------------------------------------------------------------------

class LocalizerContractTests:
    """Subclass as `TestSomething` and define `make_localizer()`: pytest runs one test per check.

    Class attributes: `name` (for messages), `contract_options` (LocalizerContract keywords).
    The fitted instance is shared by the checks of one class (fit twice in all: reference and
    determinism). A check that does not apply is reported as a pytest skip with its reason.
    """

    name: str = "localizer"
    contract_options: dict[str, Any] = {}
    _contracts: dict[type, LocalizerContract] = {}

    def make_localizer(self) -> Localizer:
        raise NotImplementedError("define make_localizer() returning a fresh, unfitted Localizer")

    def _contract(self) -> LocalizerContract:
        cls = type(self)
        if cls not in LocalizerContractTests._contracts:
            LocalizerContractTests._contracts[cls] = LocalizerContract(
                self.make_localizer, name=self.name, **self.contract_options)
        return LocalizerContractTests._contracts[cls]

    def _check(self, check: str) -> None:
        try:
            self._contract().assert_check(check)
        except CheckNotApplicable as exc:
            import pytest
            pytest.skip(f"contract check {check!r} not applicable: {exc}")

    def test_lifecycle(self) -> None:
        self._check("lifecycle")

    def test_valid_pose(self) -> None:
        self._check("valid_pose")

    def test_unfitted(self) -> None:
        self._check("unfitted")

    def test_determinism(self) -> None:
        self._check("determinism")

    def test_save_load(self) -> None:
        self._check("save_load")

    def test_storage_bytes(self) -> None:
        self._check("storage_bytes")

    def test_single_shot(self) -> None:
        self._check("single_shot")

    def test_bad_input(self) -> None:
        self._check("bad_input")

    def test_sealed_ground_truth(self) -> None:
        self._check("sealed_ground_truth")


# ---------------------------------------------------------------------------------------------
# Hook reference (docs/plugins.md is checked against this by tests/contract/test_plugin_docs.py)
# ---------------------------------------------------------------------------------------------

HOOK_REFERENCE_START = "<!-- hook-reference:start (generated from locbench/hookspecs.py; do not edit) -->"
HOOK_REFERENCE_END = "<!-- hook-reference:end -->"


def hook_specs() -> dict[str, Callable]:
    """The hook specifications of locbench.hookspecs, by name, in source order."""
    from locbench import hookspecs

    marker = f"{hookspecs.PROJECT}_spec"
    found = [(name, fn) for name, fn in vars(hookspecs).items() if callable(fn) and hasattr(fn, marker)]
    return dict(sorted(found, key=lambda item: item[1].__code__.co_firstlineno))


def hook_doc_problems(fn: Callable) -> list[str]:
    """What a hookspec's docstring lacks: a summary line, `:param NAME:` per argument, "Added in"."""
    import inspect

    doc = inspect.cleandoc(fn.__doc__ or "")
    problems = [] if doc.split("\n", 1)[0].strip() else ["no docstring summary line"]
    problems += [f"argument {arg!r} has no ':param {arg}:' line" for arg in inspect.signature(fn).parameters
                 if f":param {arg}:" not in doc]
    if "Added in locbench" not in doc:
        problems.append("no 'Added in locbench X.Y' line")
    return problems


def _rst_to_markdown(text: str) -> str:
    import re

    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    text = re.sub(r"^:param (\w+):\s*", r"- `\1`: ", text, flags=re.MULTILINE)
    return re.sub(r"\n(Added in [^\n]+)", r"\n\n*\1*", text)


def hook_reference_markdown() -> str:
    """The "Hook reference" section of docs/plugins.md, rendered from the hookspec docstrings."""
    import inspect

    parts = [HOOK_REFERENCE_START]
    for name, fn in hook_specs().items():
        doc = inspect.cleandoc(fn.__doc__ or "")
        arguments = ", ".join(inspect.signature(fn).parameters)
        parts.append(f"### `{name}({arguments})`\n\n{_rst_to_markdown(doc)}\n")
    parts.append(HOOK_REFERENCE_END)
    return "\n\n".join(parts).replace("\n\n\n", "\n\n")


def update_hook_reference(path: str | Path) -> bool:
    """Rewrite the generated section of `path` between the markers; True when it changed."""
    path = Path(path)
    text = path.read_text()
    start, end = text.find(HOOK_REFERENCE_START), text.find(HOOK_REFERENCE_END)
    if start < 0 or end < start:
        raise ValueError(f"{path}: no hook-reference markers ({HOOK_REFERENCE_START!r} ... {HOOK_REFERENCE_END!r})")
    new = text[:start] + hook_reference_markdown() + text[end + len(HOOK_REFERENCE_END):]
    if new != text:
        path.write_text(new)
    return new != text


if __name__ == "__main__":  # python -m locbench.testing [docs/plugins.md]: regenerate the hook reference
    target = sys.argv[1] if len(sys.argv) > 1 else "docs/plugins.md"
    print(f"{target}: {'updated' if update_hook_reference(target) else 'already in sync'}")
