"""Entry points that turn (world, size, seed, params) into a cached folder and open it.

    open_world("synthetic-town", size="quick", seed=0) -> Dataset
    generate_traversals(n_traversals, ...)             -> Dataset of many town traversals (scaling)
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from locbench.errors import ConfigError
from locbench.types import Dataset

WORLDS = ("synthetic-town", "synthetic-room")
# Parameters added after generator version 2 whose default leaves the output unchanged: left out of
# the cache key at that default, so worlds cached before they existed stay valid.
KEY_NEUTRAL_DEFAULTS: dict[str, Any] = {"rolling_shutter": False}


def key_params(model) -> dict[str, Any]:
    """The parameters a world's cache key hashes (JSON values)."""
    values = model.model_dump(mode="json")
    return {k: v for k, v in values.items() if not (k in KEY_NEUTRAL_DEFAULTS and v == KEY_NEUTRAL_DEFAULTS[k])}


def world_params(world: str, size: str, overrides: dict[str, Any] | None = None):
    """The validated parameter model of a world at a size, with overrides applied."""
    if world == "synthetic-town":
        from locbench.sim.town import town_params

        return town_params(size, overrides)
    if world == "synthetic-room":
        from locbench.sim.room import room_params

        return room_params(size, overrides)
    raise ConfigError(f"unknown simulated world {world!r}; worlds: {', '.join(WORLDS)}")


def world_folder(world: str, *, size: str = "default", seed: int = 0,
                 params: dict[str, Any] | None = None, cache_dir: str | os.PathLike | None = None,
                 progress: bool = False, force: bool = False) -> tuple[Path, bool]:
    """Generate (or reuse) the world's cached folder. Returns (folder, generated_now)."""
    from locbench.sim.cache import cached_world

    model = world_params(world, size, params)

    def generate(tmp: Path) -> None:
        if world == "synthetic-town":
            from locbench.sim.town import generate_town

            generate_town(tmp, model, seed, progress=progress)
        else:
            from locbench.sim.room import generate_room

            generate_room(tmp, model, seed, progress=progress)

    return cached_world(world, size, key_params(model), seed, generate,
                        cache_dir=cache_dir, force=force)


def open_world(world: str, *, size: str = "default", seed: int = 0,
               params: dict[str, Any] | None = None, cache_dir: str | os.PathLike | None = None,
               progress: bool = False) -> Dataset:
    """The world as a Dataset read back through the folder loader (frames load lazily)."""
    from locbench.datasets.folder import load_folder

    folder, generated = world_folder(world, size=size, seed=seed, params=params,
                                     cache_dir=cache_dir, progress=progress)
    extra = {"size": size, "cache_folder": str(folder), "generated_now": generated}
    return load_folder(folder, name=world, metadata=extra)


def generate_traversals(n_traversals: int, *, size: str = "quick", seed: int = 0,
                        cache_dir: str | os.PathLike | None = None, progress: bool = False,
                        **overrides: Any) -> Dataset:
    """synthetic-town with `n_traversals` traversals (full1..fullN), for map-size scaling studies.

    Splits: the last 4 are query, the one before validation, the rest map (n >= 9). Per traversal
    the quick size gives ~35 scans (150 m of route), the default size ~400 (the full loop).
    `overrides` are TownParams fields, e.g. azimuth_steps=450, keep_every=1, route_length_m=None.
    """
    return open_world("synthetic-town", size=size, seed=seed, cache_dir=cache_dir, progress=progress,
                      params={"traversals": int(n_traversals), **overrides})
