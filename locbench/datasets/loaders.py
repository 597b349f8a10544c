"""Dispatch from loader name to loader function, with DatasetOptions.params as keyword options."""

from __future__ import annotations

import inspect
from typing import Any

from locbench.errors import ConfigError
from locbench.registry import DatasetOptions
from locbench.types import Dataset


def _functions() -> dict[str, Any]:
    """Loader name -> function (imported on first use: `locbench --help` does not load them)."""
    from locbench.datasets.folder import load_folder
    from locbench.datasets.kitti import load_kitti
    from locbench.datasets.mulran import load_mulran
    from locbench.datasets.nclt import load_nclt
    from locbench.datasets.oxford import load_oxford
    from locbench.datasets.rosbag import load_rosbag
    from locbench.datasets.vreloc import load_vreloc

    return {"folder": load_folder, "kitti": load_kitti, "oxford": load_oxford, "vreloc": load_vreloc,
            "nclt": load_nclt, "mulran": load_mulran, "rosbag": load_rosbag}


def open_loader(kind: str, options: DatasetOptions) -> Dataset:
    """Open `kind:options.path`; options.params become keyword arguments of the loader."""
    table = _functions()
    if kind not in table:
        raise ConfigError(f"unknown loader {kind!r}; loaders: {', '.join(sorted(table))}")
    function = table[kind]
    accepted = set(inspect.signature(function).parameters) - {"path"}
    unknown = set(options.params) - accepted
    if unknown:
        raise ConfigError(f"dataset_options for {kind!r}: unknown keys {sorted(unknown)}; "
                          f"accepted: {', '.join(sorted(accepted)) or '(none)'}")
    return function(options.path, **options.params)
