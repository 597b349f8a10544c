"""The built-in simulated-worlds plugin: registers synthetic-town and synthetic-room. Imports
cheaply (no numpy-heavy or open3d imports at module level); each factory imports the world when
called. The loaders (kitti:, folder:, ...) are registered by locbench.datasets.plugin."""

from __future__ import annotations

from typing import TYPE_CHECKING

from locbench.hookspecs import hookimpl

if TYPE_CHECKING:
    from locbench.registry import DatasetOptions, Registry
    from locbench.types import Dataset

WORLD_DESCRIPTIONS = {
    "synthetic-town": "simulated town, ~600 m loop, 9 traversals (4 map, 1 val, 4 query)",
    "synthetic-room": "simulated 5 m x 4 m room, 18 sequences, persons walking in 11-18",
}


def _world(world: str):
    def factory(options: DatasetOptions) -> Dataset:
        from locbench.sim.worlds import open_world

        return open_world(world, size=options.size, seed=options.seed, params=options.params,
                          cache_dir=options.cache_dir, progress=options.progress)

    factory.__name__ = f"open_{world.replace('-', '_')}"
    return factory


@hookimpl
def locbench_register_datasets(registry: Registry) -> None:
    for world, description in WORLD_DESCRIPTIONS.items():
        registry.add_dataset(world, _world(world), takes_path=False, description=description)
