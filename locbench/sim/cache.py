"""On-disk cache of generated worlds.

A world is written once in the plain-folder layout (see locbench.datasets.folder) under
`<cache root>/sim/<world>-<size>-<key>/`, where key hashes the generator version, the world's
parameters and the seed. It is written into a temporary sibling folder and renamed into place, so
a half-written world is never read; it is regenerated only when the key changes.

Cache root: DatasetOptions.cache_dir, else $LOCBENCH_CACHE_DIR, else ~/.cache/locbench.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable

CACHE_ENV = "LOCBENCH_CACHE_DIR"
GENERATOR_VERSION = "2"  # bump when the output of any world generator changes
MANIFEST = "generator.json"


def cache_root(cache_dir: str | os.PathLike | None = None) -> Path:
    """The cache root: the argument, else $LOCBENCH_CACHE_DIR, else ~/.cache/locbench."""
    if cache_dir is not None:
        return Path(cache_dir).expanduser()
    env = os.environ.get(CACHE_ENV, "").strip()
    if env:
        return Path(env).expanduser()
    return Path.home() / ".cache" / "locbench"


def cache_key(world: str, params: dict[str, Any], seed: int) -> str:
    """16 hex digits hashing generator version, world name, parameters (JSON) and seed."""
    blob = json.dumps({"generator_version": GENERATOR_VERSION, "world": world, "params": params,
                       "seed": int(seed)}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def cached_world(world: str, size: str, params: dict[str, Any], seed: int,
                 generate: Callable[[Path], None], *, cache_dir: str | os.PathLike | None = None,
                 force: bool = False) -> tuple[Path, bool]:
    """Return (folder, generated_now). `generate(tmp_dir)` writes the world into an empty folder;
    it runs only when the folder for this key is missing (or `force`)."""
    root = cache_root(cache_dir) / "sim"
    key = cache_key(world, params, seed)
    target = root / f"{world}-{size}-{key}"
    if target.is_dir() and (target / MANIFEST).is_file() and not force:
        return target, False
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{world}-{size}-{key}-", dir=root))
    try:
        tmp.chmod(0o755)  # mkdtemp makes it private; the cache is meant to be shared read-only
        generate(tmp)
        manifest = {"generator_version": GENERATOR_VERSION, "world": world, "size": size,
                    "seed": int(seed), "key": key, "params": params}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True, default=str))
        if target.exists():
            if not force and (target / MANIFEST).is_file():
                shutil.rmtree(tmp, ignore_errors=True)  # another process finished first
                return target, False
            shutil.rmtree(target)
        try:
            os.rename(tmp, target)
        except OSError:
            if (target / MANIFEST).is_file():  # lost a race against a concurrent writer
                shutil.rmtree(tmp, ignore_errors=True)
                return target, False
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target, True
