"""A descriptor database: one global descriptor per map frame with that frame's pose, top-k search.

Shapes and units:
- descriptors: float32 (M, D), one row per map frame (any metric space where Euclidean distance
  ranks places; VLAD descriptors are L2-normalised, Scan Context ring keys are not).
- poses: T_world_sensor of each map frame, float64 (M, 4, 4); stored as (M, 3, 4) because the last
  row is always [0, 0, 0, 1].
- extras: optional per-entry arrays with leading dimension M (e.g. full Scan Context matrices).
- search returns Euclidean distances (float32, in descriptor units) and int64 indices, best first.

Backends (all exact; they differ only in speed):
- "brute": one matrix product against the whole database (|d|^2 - 2 q.d, norms cached) and a
  partial sort. Memory-bandwidth bound; O(M * D) per query.
- "cKDTree" (scipy) and "sklearn-kdtree" (scikit-learn KDTree): trees that prune well in low
  dimension and degrade towards a linear scan (with worse constants) in high dimension.
- "auto": picks by (size, dimension) following `choose_backend`, whose rule comes from
  `benchmarks/retrieval_database.py` measured on this project's 2-core CPU machine.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path
from typing import Literal

import numpy as np

from locbench.errors import InvalidInputError, LocalizerError

BackendName = Literal["auto", "brute", "cKDTree", "sklearn-kdtree"]
BACKENDS: tuple[str, ...] = ("brute", "cKDTree", "sklearn-kdtree")

# Most query-database score entries formed at once by the brute-force backend (float32 entries,
# 64 MiB): batches of queries are processed in chunks so memory stays bounded at any size.
BRUTE_FORCE_CHUNK_ENTRIES = 1 << 24

# Measured with benchmarks/retrieval_database.py on the project machine (2 shared cores, k = 25,
# median single-query latency, brute / cKDTree / sklearn KDTree, ms):
#   256-d uniform:     1k 0.06 / 0.16 / 0.43   10k 0.33 / 1.7 / 2.9   100k 2.9 / 46 / 63
#   256-d trajectory:  1k 0.08 / 0.28 / 0.25   10k 0.42 / 0.62 / 0.67 100k 2.7 / 2.4 / 1.8
#   20-d trajectory:   1k 0.045 / 0.031 / 0.13 10k 0.16 / 0.036 / 0.12 100k 0.53 / 0.088 / 0.24
#   20-d uniform:      1k 0.077 / 0.069 / 0.23 10k 0.11 / 0.48 / 0.63 100k 0.60 / 4.8 / 5.4
# So at 256-d brute force wins at 1k and 10k, and at 100k it wins by 15x on spread-out data and loses
# by at most 1.5x on a 1-d manifold: brute force at every size. Low-dimensional keys that follow a
# route (Scan Context's 20-d ring keys) favour cKDTree from a few thousand entries (5x at 10k).
KD_TREE_MAX_DIM = 32
KD_TREE_MIN_SIZE = 2_000


class DescriptorDatabaseError(LocalizerError):
    """The database is malformed, empty, cannot be read, or a query does not fit it."""


def choose_backend(size: int, dim: int) -> str:
    """The measured-fastest exact backend for `size` entries of `dim`-d descriptors."""
    if dim <= KD_TREE_MAX_DIM and size >= KD_TREE_MIN_SIZE:
        return "cKDTree"
    return "brute"


class _BruteForceIndex:
    def __init__(self, descriptors: np.ndarray):
        self.descriptors = descriptors
        self.squared_norms = np.einsum("ij,ij->i", descriptors, descriptors)

    def query(self, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        m = len(self.descriptors)
        out_d = np.empty((len(queries), k), dtype=np.float32)
        out_i = np.empty((len(queries), k), dtype=np.int64)
        chunk = max(1, BRUTE_FORCE_CHUNK_ENTRIES // m)
        for start in range(0, len(queries), chunk):
            q = queries[start:start + chunk]
            # Squared distance up to the per-query constant |q|^2, which does not change the order.
            scores = self.squared_norms[None, :] - 2.0 * (q @ self.descriptors.T)
            if k < m:
                part = np.argpartition(scores, k - 1, axis=1)[:, :k]
            else:
                part = np.broadcast_to(np.arange(m), (len(q), m))
            part_scores = np.take_along_axis(scores, part, axis=1)
            order = np.argsort(part_scores, axis=1, kind="stable")
            idx = np.take_along_axis(part, order, axis=1)
            sq = np.take_along_axis(part_scores, order, axis=1) + np.einsum("ij,ij->i", q, q)[:, None]
            out_d[start:start + chunk] = np.sqrt(np.maximum(sq, 0.0))
            out_i[start:start + chunk] = idx
        return out_d, out_i


class _CKDTreeIndex:
    def __init__(self, descriptors: np.ndarray):
        from scipy.spatial import cKDTree

        self.tree = cKDTree(descriptors)

    def query(self, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        d, i = self.tree.query(queries, k=k)
        d, i = np.asarray(d).reshape(len(queries), k), np.asarray(i).reshape(len(queries), k)
        return d.astype(np.float32), i.astype(np.int64)


class _SklearnKDTreeIndex:
    def __init__(self, descriptors: np.ndarray):
        from sklearn.neighbors import KDTree

        self.tree = KDTree(descriptors)

    def query(self, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        d, i = self.tree.query(queries, k=k)
        return d.astype(np.float32), i.astype(np.int64)


_INDEX_TYPES = {"brute": _BruteForceIndex, "cKDTree": _CKDTreeIndex,
                "sklearn-kdtree": _SklearnKDTreeIndex}


class DescriptorDatabase:
    """Map descriptors (M, D) float32 with their poses (M, 4, 4) and exact top-k search.

    The search index is built lazily on the first query and not stored (a KD-tree is rebuilt in
    well under a second at the sizes used here); `storage_bytes()` counts the stored arrays only.
    """

    def __init__(self, descriptors: np.ndarray, poses: np.ndarray,
                 extras: dict[str, np.ndarray] | None = None, backend: BackendName = "auto"):
        descriptors = np.asarray(descriptors)
        if descriptors.ndim != 2 or descriptors.shape[0] == 0 or descriptors.shape[1] == 0:
            raise DescriptorDatabaseError(
                f"descriptors must be a non-empty (M, D) array, got shape {descriptors.shape}")
        if not np.all(np.isfinite(descriptors)):
            raise DescriptorDatabaseError("descriptors contain NaN or inf")
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape[1:] == (3, 4):
            full = np.zeros((len(poses), 4, 4))
            full[:, :3] = poses
            full[:, 3, 3] = 1.0
            poses = full
        if poses.shape != (len(descriptors), 4, 4):
            raise DescriptorDatabaseError(
                f"poses must be ({len(descriptors)}, 4, 4) to match the descriptors, got {poses.shape}")
        if backend != "auto" and backend not in BACKENDS:
            raise DescriptorDatabaseError(
                f"unknown search backend {backend!r}; valid: auto, {', '.join(BACKENDS)}")
        self.descriptors = np.ascontiguousarray(descriptors, dtype=np.float32)
        self.poses = poses
        self.extras = {name: np.ascontiguousarray(a) for name, a in (extras or {}).items()}
        for name, array in self.extras.items():
            if array.shape[:1] != (len(descriptors),):
                raise DescriptorDatabaseError(
                    f"extra array {name!r} has shape {array.shape}; its first dimension must be "
                    f"{len(descriptors)} (one row per entry)")
        self.requested_backend = backend
        self._index = None

    # -- sizes ---------------------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.descriptors.shape[0])

    @property
    def dim(self) -> int:
        return int(self.descriptors.shape[1])

    @property
    def positions(self) -> np.ndarray:
        """Map frame positions in the world frame, metres, (M, 3)."""
        return self.poses[:, :3, 3]

    @property
    def backend(self) -> str:
        """The backend the search uses (resolves "auto" by size and dimension)."""
        if self.requested_backend == "auto":
            return choose_backend(len(self), self.dim)
        return self.requested_backend

    def storage_bytes(self) -> int:
        """Exact bytes of the stored state: descriptors, (M, 3, 4) float64 poses and extras.

        The npz file written by save() is this plus a fixed container overhead (headers, about
        0.3 KiB per array)."""
        return int(self.descriptors.nbytes + len(self) * 12 * 8
                   + sum(a.nbytes for a in self.extras.values()))

    # -- search --------------------------------------------------------------------------------
    def search(self, queries: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Top-k nearest entries of each query.

        queries: (D,) or (B, D). Returns (distances, indices), each (B, k') with k' = min(k, M),
        best first; distances are Euclidean (float32), indices int64 into the database.
        """
        q = np.asarray(queries, dtype=np.float32)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != self.dim:
            raise InvalidInputError(
                f"query descriptors must be (D,) or (B, D) with D = {self.dim}, got {np.shape(queries)}")
        if not np.all(np.isfinite(q)):
            raise InvalidInputError("query descriptor contains NaN or inf")
        if k < 1:
            raise DescriptorDatabaseError(f"k must be >= 1, got {k}")
        k = min(int(k), len(self))
        if self._index is None:
            self._index = _INDEX_TYPES[self.backend](self.descriptors)
        return self._index.query(np.ascontiguousarray(q), k)

    # -- persistence ---------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write an uncompressed .npz (written to a temporary file, then renamed into place)."""
        path = Path(path)
        arrays = {"descriptors": self.descriptors,
                  "poses_3x4": np.ascontiguousarray(self.poses[:, :3, :])}
        for name, array in self.extras.items():
            arrays[f"extra__{name}"] = array
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str | Path, backend: BackendName = "auto") -> DescriptorDatabase:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                names = set(data.files)
                if not {"descriptors", "poses_3x4"} <= names:
                    raise DescriptorDatabaseError(
                        f"{path}: not a descriptor database (arrays: {', '.join(sorted(names))})")
                descriptors = data["descriptors"]
                poses = data["poses_3x4"]
                extras = {n[len("extra__"):]: data[n] for n in names if n.startswith("extra__")}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise DescriptorDatabaseError(f"{path}: cannot read descriptor database ({exc})") from exc
        return cls(descriptors, poses, extras, backend)

    def __repr__(self) -> str:
        return f"DescriptorDatabase(entries={len(self)}, dim={self.dim}, backend={self.backend!r})"
