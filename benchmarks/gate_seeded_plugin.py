"""A wrapper localizer that seeds known regressions into a real method, for measuring the gate.

Registered as `gate-seeded` through `locbench.plugins.load_plugins(extra_plugins=[PLUGIN])`
(never by editing a built-in). A run config names it per method, keeping the method's name:

    methods:
      - {name: icp, localizer: gate-seeded, config: {inner: icp, latency_factor: 1.25}}

Seeded regressions (all deterministic):
- `latency_factor` f >= 1: after each inner `localize()` call, spin on the CPU until the call has
  used f times the inner call's process CPU time, so wall and CPU time both grow by about f;
- `extra_ms`: spin this many more milliseconds of CPU per call (a fixed cost, e.g. 30 ms);
- `offset_m`: every answer is moved by this many metres along the map's x axis;
- `miss_every` k > 0: every k-th answer (1-based frame count per sequence) is moved by
  `miss_offset_m` along x, so a method that localized it within the tightest recall threshold
  now misses it (with k = 20, a 5-point recall drop for a method at 100 %).
Every call also reports its process CPU time as the `wrapper_cpu_ms` frame diagnostic (the runner
records its own `cpu_ms` column for every method).

`gate-interleaved` holds several such variants of one method in one process and times them frame
by frame, alternating their order: the measurement a runner could make of two variants in one job.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from locbench import hookimpl
from locbench.config import StrictModel
from locbench.protocols import FitContext, Localizer
from locbench.registry import Dependency
from locbench.types import PointCloud, Pose, Sequence

NAME = "gate-seeded"
INTERLEAVED = "gate-interleaved"


class SeededConfig(StrictModel):
    inner: str = "icp"
    inner_config: dict[str, Any] = Field(default_factory=dict)
    latency_factor: float = Field(1.0, ge=1.0)
    extra_ms: float = Field(0.0, ge=0.0)
    offset_m: float = 0.0
    miss_every: int = Field(0, ge=0)
    miss_offset_m: float = 0.3


def _spin_cpu_until(target_process_time: float) -> None:
    while time.process_time() < target_process_time:
        pass


class SeededLocalizer(Localizer):
    """Delegates everything to the inner method; changes only what its config seeds."""

    def __init__(self, config: SeededConfig, inner: Localizer):
        """inner: the wrapped method, built by the registry (a declared dependency)."""
        super().__init__(config)
        self.inner = inner
        self.sequential = type(self.inner).sequential
        self.trains = type(self.inner).trains
        self._count = 0
        self._cpu_ms = float("nan")

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        self.inner.fit(map_sequences, context)

    def reset(self, sequence: Sequence) -> None:
        self._count = 0
        self.inner.reset(sequence)

    def localize(self, cloud: PointCloud) -> Pose:
        cfg = self.config
        cpu_start = time.process_time()
        pose = self.inner.localize(cloud)
        inner_cpu = time.process_time() - cpu_start
        if cfg.latency_factor > 1.0 or cfg.extra_ms > 0:
            _spin_cpu_until(cpu_start + inner_cpu * cfg.latency_factor + cfg.extra_ms / 1000.0)
        self._cpu_ms = 1000.0 * (time.process_time() - cpu_start)
        self._count += 1
        shift = cfg.offset_m + (cfg.miss_offset_m if cfg.miss_every and self._count % cfg.miss_every == 0 else 0.0)
        if shift:
            matrix = np.array(pose.matrix, dtype=np.float64)
            matrix[0, 3] += shift
            pose = Pose(matrix)
        return pose

    def frame_diagnostics(self) -> dict:
        return {**dict(self.inner.frame_diagnostics()), "wrapper_cpu_ms": self._cpu_ms}

    def last_candidates(self):
        return self.inner.last_candidates()

    def sequence_outputs(self) -> dict:
        return self.inner.sequence_outputs()

    def storage_bytes(self) -> int:
        return self.inner.storage_bytes()

    def save(self, directory: Path) -> None:
        self.inner.save(directory)

    def load(self, directory: Path) -> None:
        self.inner.load(directory)


class InterleavedConfig(StrictModel):
    inner: str = "icp"
    variants: dict[str, dict[str, Any]] = Field(default_factory=lambda: {"a": {}, "b": {}})


class InterleavedLocalizer(Localizer):
    """Several seeded variants of one method measured frame by frame in one process: every call
    runs each variant once, the order rotating from call to call, and reports each variant's CPU
    time as the diagnostic `cpu_ms@<variant>`; it answers with the first variant's pose."""

    def __init__(self, config: InterleavedConfig, inners: dict[str, Localizer]):
        """inners: one built instance of the wrapped method per variant (declared dependencies)."""
        super().__init__(config)
        if not config.variants:
            raise ValueError("gate-interleaved needs at least one variant")
        self.variants = {name: SeededLocalizer(SeededConfig(inner=config.inner, **changes), inners[name])
                         for name, changes in config.variants.items()}
        self.first = next(iter(self.variants))
        self._count = 0
        self._cpu: dict[str, float] = {}

    def fit(self, map_sequences: list[Sequence], context: FitContext) -> None:
        for variant in self.variants.values():
            variant.fit(map_sequences, context)

    def reset(self, sequence: Sequence) -> None:
        for variant in self.variants.values():
            variant.reset(sequence)

    def localize(self, cloud: PointCloud) -> Pose:
        names = list(self.variants)
        shift = self._count % len(names)
        self._count += 1
        poses = {}
        for name in names[shift:] + names[:shift]:
            poses[name] = self.variants[name].localize(cloud)
            self._cpu[name] = self.variants[name]._cpu_ms
        return poses[self.first]

    def frame_diagnostics(self) -> dict:
        return {f"cpu_ms@{name}": value for name, value in self._cpu.items()}

    def storage_bytes(self) -> int:
        return self.variants[self.first].storage_bytes()

    def save(self, directory: Path) -> None:
        for name, variant in self.variants.items():
            (directory / name).mkdir()
            variant.save(directory / name)

    def load(self, directory: Path) -> None:
        for name, variant in self.variants.items():
            variant.load(directory / name)


class _Plugin:
    """The pluggy plugin object handed to `load_plugins(extra_plugins=[(NAME, PLUGIN)])`."""

    @hookimpl
    def locbench_register_localizers(self, registry) -> None:
        registry.add_localizer(NAME, SeededLocalizer, SeededConfig,
                               dependencies=lambda cfg: {"inner": Dependency(cfg.inner, cfg.inner_config)},
                               description="wraps a method and seeds a known regression (gate benchmark)")
        registry.add_localizer(INTERLEAVED, lambda config, **inners: InterleavedLocalizer(config, inners),
                               InterleavedConfig,
                               dependencies=lambda cfg: {name: Dependency(cfg.inner) for name in cfg.variants},
                               description="seeded variants of a method timed frame by frame in one process")


PLUGIN = (NAME, _Plugin())
