"""The fit cache: fitted states on disk, keyed by everything a fit depends on, so a cached fit is
never stale and two runs never fit the same thing twice.

The key hashes
- every localizer of the method's dependency closure (`Registry.closure`): its name, its validated
  config (defaults filled in) and its code: the source of its plugin package, the packages it names
  in `code_packages`, and every first-party module those import (locbench's own included);
- the data: names, frame selection, timestamps and poses of the map and validation sequences, and
  the content of every scan (BLAKE2b of each scan file, memoised by (path, size, mtime_ns) in
  `<cache>/content-hashes/`, or of the loaded points when a scan has no file);
- the dataset selector's kind, its options and its loader's code, and the seed.

Layout under `<cache root>/fits/`: `<method>-<key>/` (`fit.json`, `state/`, `work/`), a lock file
`<method>-<key>.lock` held while the entry is fitted, and `.tmp-<method>-<key>-<host>-<pid>/` while
a fit is in progress. An entry is published by an atomic rename, under the lock, so two runs
fitting the same method at once end with one valid entry (the second uses the first's).
"""

from __future__ import annotations

import ast
import contextlib
import fcntl
import functools
import hashlib
import importlib.util
import json
import os
import shutil
import socket
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Iterator

import numpy as np

import locbench
from locbench.errors import ResultsError
from locbench.registry import ClosureNode, DatasetSpec
from locbench.results import write_json
from locbench.types import Dataset, Sequence, split_loaded

KEY_VERSION = 2  # bump when the key's recipe changes


# ------------------------------------------------------------------------------------------
# Code: a package's source and the first-party modules it imports
# ------------------------------------------------------------------------------------------
def _find_spec(name: str):
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError, AttributeError):
        return None


def _package_files(name: str) -> dict[Path, str]:
    """Every .py file of a package (or the file of a module), by module name."""
    spec = _find_spec(name)
    if spec is None:
        return {}
    if not spec.submodule_search_locations:
        return {Path(spec.origin): name} if spec.origin and spec.origin.endswith(".py") else {}
    out = {}
    for base in spec.submodule_search_locations:
        for path in sorted(Path(base).rglob("*.py")):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[path] = ".".join([name, *parts])
    return out


def _module_file(name: str) -> tuple[Path, str] | None:
    """The one file of a module (a package's __init__.py); for `pkg.mod.Name` (a name imported
    from a module), the module's file."""
    while name:
        spec = _find_spec(name)
        if spec is not None and spec.origin and spec.origin.endswith(".py"):
            return Path(spec.origin), name
        name = name.rpartition(".")[0]
    return None


def _imported_modules(path: Path, module: str) -> set[str]:
    """Absolute names a source file imports (modules, or module.Name for `from module import Name`)."""
    try:
        tree = ast.parse(path.read_bytes(), filename=str(path))
    except (OSError, SyntaxError, ValueError):
        return set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - (node.level - 1)] if node.level > 1 else parts
                base = ".".join(parts + ([node.module] if node.module else []))
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return {n for n in names if n}


def _root(module: str) -> str:
    """The package a module's code is keyed by: its top-level package, or for locbench's own
    modules (the built-in datasets and simulated worlds) its subpackage (`locbench.sim`)."""
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "locbench" and len(parts) > 1 else parts[0]


def source_files(*modules: str) -> dict[Path, str]:
    """Source files (path -> module name) behind the given modules: their whole packages (see
    `_root`) and every locbench module they import, transitively, one file each."""
    roots = {_root(m) for m in modules}
    files: dict[Path, str] = {}
    for root in sorted(roots):
        files.update(_package_files(root))
    todo = list(files.items())
    while todo:
        path, module = todo.pop()
        for imported in _imported_modules(path, module):
            if imported.split(".")[0] != "locbench" or any(
                    imported == r or imported.startswith(r + ".") for r in roots):
                continue  # third-party code is versioned by its package; the roots are hashed whole
            found = _module_file(imported)
            if found is not None and found[0] not in files:
                files[found[0]] = found[1]
                todo.append(found)
    return files


@functools.lru_cache(maxsize=256)
def source_hash(*modules: str) -> str:
    """Hash of `source_files(*modules)`, by content and module name (the same code hashes the same
    in any checkout)."""
    files = source_files(*modules)
    h = hashlib.blake2b(digest_size=16)
    for path in sorted(files, key=lambda p: files[p]):
        h.update(files[path].encode() + b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()


def code_version(node: ClosureNode) -> str:
    """locbench's version plus the source hash of a localizer's plugin and named packages."""
    modules = [getattr(node.spec.factory, "__module__", None) or node.spec.plugin, *node.spec.code_packages]
    return f"{locbench.__version__}+{source_hash(*modules)}"


# ------------------------------------------------------------------------------------------
# Data: scan content, memoised per file
# ------------------------------------------------------------------------------------------
class ContentHashStore:
    """BLAKE2b digests of files, memoised by (path, size, mtime_ns) in one JSON file per folder
    under `<cache root>/content-hashes/`, so a warm run stats each scan file instead of reading it.
    Sequences' content hashes are also kept for the store's lifetime (one run), so scans without a
    file of their own (bags, in-memory data) are read once per run, not once per fit."""

    def __init__(self, root: Path | None):
        self.root = Path(root) / "content-hashes" if root is not None else None
        self._tables: dict[Path, dict[str, list]] = {}
        self._dirty: set[Path] = set()
        self._sequences: dict[int, tuple[Sequence, str]] = {}  # id -> (the sequence, kept alive; hash)

    def _table_path(self, folder: Path) -> Path:
        assert self.root is not None
        return self.root / (hashlib.blake2b(str(folder).encode(), digest_size=12).hexdigest() + ".json")

    def _table(self, folder: Path) -> dict[str, list]:
        if folder not in self._tables:
            table: dict[str, list] = {}
            if self.root is not None:
                try:
                    loaded = json.loads(self._table_path(folder).read_text())
                    if isinstance(loaded, dict) and loaded.get("folder") == str(folder):
                        table = dict(loaded.get("files") or {})
                except (OSError, ValueError):
                    table = {}
            self._tables[folder] = table
        return self._tables[folder]

    def file_digest(self, path: Path) -> str:
        path = Path(path).resolve()
        st = path.stat()
        table = self._table(path.parent)
        known = table.get(path.name)
        if known is not None and known[0] == st.st_size and known[1] == st.st_mtime_ns:
            return str(known[2])
        h = hashlib.blake2b(digest_size=16)
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        digest = h.hexdigest()
        table[path.name] = [st.st_size, st.st_mtime_ns, digest]
        self._dirty.add(path.parent)
        return digest

    def flush(self) -> None:
        """Write the tables that gained digests (atomically; a lost race only costs a re-hash)."""
        if self.root is None:
            return
        for folder in sorted(self._dirty):
            write_json(self._table_path(folder), {"folder": str(folder), "files": self._tables[folder]})
        self._dirty.clear()


def sequence_content_hash(sequence: Sequence, store: ContentHashStore) -> str:
    """Hash of the scans a sequence's frames load: each scan file's digest, or the loaded points'
    (and per-point times') bytes when a frame has no file of its own (in-memory sequences, bags)."""
    known = store._sequences.get(id(sequence))
    if known is not None and known[0] is sequence:
        return known[1]
    h = hashlib.blake2b(digest_size=16)
    for i in range(len(sequence)):
        j = int(sequence.indices[i])
        source = sequence.sources[j] if sequence.sources is not None else None
        if source and os.path.isfile(source):
            h.update(store.file_digest(Path(source)).encode())
        else:
            for array in split_loaded(sequence.load_points(j)):  # points, and per-point times if any
                if array is not None:
                    array = np.ascontiguousarray(array)
                    h.update(str(array.dtype).encode() + str(array.shape).encode())
                    h.update(array.tobytes())
    store._sequences[id(sequence)] = (sequence, h.hexdigest())
    return h.hexdigest()


def data_fingerprint(dataset: Dataset, store: ContentHashStore,
                     roles: tuple[str, ...] = ("map", "validation")) -> str:
    """What a fit depends on in the data: the roles' sequences (names, frames, timestamps, poses)
    and the content of their scans."""
    h = hashlib.blake2b(digest_size=16)
    h.update(dataset.fingerprint(roles).encode())
    for role in roles:
        for seq in dataset.split(role):  # type: ignore[arg-type]
            h.update(sequence_content_hash(seq, store).encode())
    store.flush()
    return h.hexdigest()


def dataset_descriptor(selector: str, options: dict[str, Any], spec: DatasetSpec | None) -> dict[str, Any]:
    """The dataset part of a fit key that is not in the data itself: the loader's kind (not its
    path: the content is hashed), its options, and its code."""
    kind = selector.partition(":")[0]
    code = source_hash(getattr(spec.factory, "__module__", "locbench")) if spec is not None else None
    return {"kind": kind, "options": options, "code": code}


def fit_key(closure: list[ClosureNode], data: str, dataset: dict[str, Any], seed: int) -> str:
    """The cache key of a fit (20 hex digits)."""
    payload = {
        "version": KEY_VERSION,
        "closure": [{"path": n.path, "localizer": n.spec.name, "plugin": n.spec.plugin,
                     "config": json.loads(n.config.model_dump_json()), "code": code_version(n)}
                    for n in closure],
        "data": data,
        "dataset": dataset,
        "seed": seed,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:20]


# ------------------------------------------------------------------------------------------
# Entries on disk
# ------------------------------------------------------------------------------------------
@dataclass
class CacheEntry:
    """One cached fit: `<root>/fits/<method>-<key>/`."""

    path: Path
    method: str
    key: str
    fit_seconds: float | None
    created: str | None
    last_used: float  # epoch seconds
    size_bytes: int

    @property
    def state_dir(self) -> Path:
        return self.path / "state"


def directory_bytes(path: Path) -> int:
    """Bytes of the files under a folder."""
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())


class FitCache:
    """The fit cache under `<root>/fits/` (see the module docstring for the layout)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.fits = self.root / "fits"

    def entry_path(self, method: str, key: str) -> Path:
        return self.fits / f"{method}-{key}"

    def lock_path(self, method: str, key: str) -> Path:
        return self.fits / f"{method}-{key}.lock"

    def temp_path(self, method: str, key: str) -> Path:
        return self.fits / f".tmp-{method}-{key}-{socket.gethostname()}-{os.getpid()}"

    @staticmethod
    def is_complete(entry: Path) -> bool:
        return (entry / "fit.json").is_file() and (entry / "state").is_dir()

    @contextlib.contextmanager
    def locked(self, method: str, key: str) -> Iterator[None]:
        """Hold the entry's lock (blocking): one process fits a key at a time, the others wait
        and then find the entry complete."""
        self.fits.mkdir(parents=True, exist_ok=True)
        with open(self.lock_path(method, key), "a+") as fh:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
            try:
                self.remove_stale_temporaries(method, key, holding_lock=True)
                yield
            finally:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)

    def remove_stale_temporaries(self, method: str | None = None, key: str | None = None, *,
                                 holding_lock: bool = False) -> list[Path]:
        """Delete `.tmp-*` folders of fits that are no longer running (a killed process's).

        A temporary whose key's lock nobody holds is stale; with `holding_lock`, the caller holds
        the lock of (method, key) and every temporary of that key is stale."""
        if not self.fits.is_dir():
            return []
        removed = []
        prefix = f".tmp-{method}-{key}-" if method and key else ".tmp-"
        for tmp in sorted(self.fits.glob(prefix + "*")):
            if not tmp.is_dir():
                continue
            if holding_lock or not self._key_locked(tmp.name):
                shutil.rmtree(tmp, ignore_errors=True)
                removed.append(tmp)
        return removed

    def _key_locked(self, temp_name: str) -> bool:
        """Whether the lock of the entry a temporary belongs to is held by a running fit."""
        stem = temp_name[len(".tmp-"):]
        for lock in self.fits.glob("*.lock"):
            if stem.startswith(lock.stem + "-"):
                with open(lock, "a+") as fh:
                    try:
                        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                    except BlockingIOError:
                        return True
                    fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
                return False
        return False

    def touch(self, entry: Path) -> None:
        """Record a use of an entry (for `cache prune --older-than`)."""
        try:
            (entry / ".last-used").write_text(datetime.now(timezone.utc).isoformat(timespec="seconds") + "\n")
        except OSError:
            pass  # a read-only cache still serves fits

    def entries(self) -> list[CacheEntry]:
        """Complete entries, most recently used first."""
        out = []
        if not self.fits.is_dir():
            return out
        for path in self.fits.iterdir():
            if path.name.startswith(".") or not path.is_dir() or not self.is_complete(path):
                continue
            try:
                meta = json.loads((path / "fit.json").read_text())
            except (OSError, ValueError):
                meta = {}
            method, _, key = path.name.rpartition("-")
            used = path / ".last-used"
            last_used = used.stat().st_mtime if used.exists() else (path / "fit.json").stat().st_mtime
            out.append(CacheEntry(path, str(meta.get("localizer", method)), str(meta.get("key", key)),
                                  meta.get("fit_seconds"), meta.get("created"), last_used,
                                  directory_bytes(path)))
        return sorted(out, key=lambda e: -e.last_used)

    def prune(self, *, older_than_s: float | None = None, method: str | None = None,
              dry_run: bool = False) -> list[CacheEntry]:
        """Remove entries last used more than `older_than_s` ago and/or of one method (both
        filters apply when both are given; neither: every entry). Returns what was removed."""
        now = time.time()
        chosen = [e for e in self.entries()
                  if (older_than_s is None or now - e.last_used > older_than_s)
                  and (method is None or e.method == method)]
        if not dry_run:
            for entry in chosen:
                with self.locked(entry.method, entry.key):
                    shutil.rmtree(entry.path, ignore_errors=True)
                self.lock_path(entry.method, entry.key).unlink(missing_ok=True)
            self.remove_stale_temporaries()
        return chosen


def parse_age(text: str) -> float:
    """'30d', '12h', '90m', '45s' (or a bare number of days) -> seconds."""
    raw = str(text).strip().lower()
    units = {"d": 86400.0, "h": 3600.0, "m": 60.0, "s": 1.0, "w": 7 * 86400.0}
    unit = raw[-1] if raw and raw[-1] in units else "d"
    number = raw[:-1] if raw and raw[-1] in units else raw
    try:
        value = float(number)
    except ValueError:
        raise ResultsError(f"--older-than {text!r}: give an age such as 30d, 12h or 90m") from None
    if not value >= 0:
        raise ResultsError(f"--older-than {text!r}: the age must be >= 0")
    return value * units[unit]
