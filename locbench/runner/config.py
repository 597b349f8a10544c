"""Run configuration: what a run compares (methods), on what (dataset, splits) and how (seeds,
threads, deadlines). YAML files under configs/ (default.yaml, experiments/*.yaml) use this shape."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator

from locbench.config import StrictModel, build_config, load_yaml, merge
from locbench.errors import ConfigError
from locbench.metrics import DEFAULT_RECALL_THRESHOLDS
from locbench.registry import LocalizerSpec, Registry

# Method names become file and folder names of the run folder: one safe spelling, so two names
# can never write to the same file ('x/y' and 'x__y' did) and none is too long for a filesystem.
METHOD_NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,79}$")


def check_method_name(name: str, where: str = "method name") -> str:
    """The name unchanged, or ConfigError saying why it cannot name a method."""
    if not isinstance(name, str) or not METHOD_NAME_PATTERN.match(name):
        raise ConfigError(f"{where} {name!r}: a method name is 1-80 characters of letters, digits and "
                          "'.', '_', '+', '-', starting with a letter or digit (it names files of the run folder)")
    return name


class MethodEntry(StrictModel):
    """One column of the comparison: a registered localizer under a name, with config overrides."""

    name: str
    localizer: str | None = None  # registered localizer; defaults to `name`
    config: dict[str, Any] = Field(default_factory=dict)
    config_file: str | None = None  # YAML with overrides, applied before `config`

    @field_validator("name")
    @classmethod
    def _safe_name(cls, value: str) -> str:
        if not METHOD_NAME_PATTERN.match(value):
            raise ValueError("1-80 characters of letters, digits and '.', '_', '+', '-', starting with a "
                             "letter or digit (it names files of the run folder)")
        return value

    @property
    def localizer_name(self) -> str:
        return self.localizer or self.name


class SplitOverrides(StrictModel):
    map: list[str] | None = None
    validation: list[str] | None = None
    query: list[str] | None = None
    query_every: int | None = Field(default=None, ge=2)


class RunConfig(StrictModel):
    """A benchmark run."""

    name: str | None = None
    dataset: str = "synthetic-town"  # NAME, or KIND:PATH for a loader
    size: Literal["quick", "default"] = "default"
    dataset_options: dict[str, Any] = Field(default_factory=dict)
    splits: SplitOverrides = Field(default_factory=SplitOverrides)
    methods: list[str | MethodEntry] = Field(default_factory=lambda: ["mean-pose"])
    seed: int = 0  # the dataset's seed (simulated worlds), and the fit seed when `seeds` is not given
    seeds: list[int] | None = Field(default=None, min_length=1)  # fit and run every method once per seed
    threads: int | None = Field(default=None, ge=1)  # None: all cores
    device: str = "auto"
    warmup_frames: int = Field(default=2, ge=0)
    max_query_frames: int | None = Field(default=None, ge=1)  # per sequence; None: all
    frame_timeout_s: float | None = Field(default=120.0, gt=0)  # localize() and warm-up calls
    fit_timeout_s: float | None = Field(default=None, gt=0)  # fit(); None: no limit
    max_failed_fraction: float = Field(default=0.5, ge=0, le=1)  # more failed query frames: method failed
    recall_thresholds: list[tuple[float, float]] = Field(default_factory=lambda: list(DEFAULT_RECALL_THRESHOLDS))
    rpe_distances_m: list[float] | None = None  # None: 10/50/100 m outdoors, 0.5/1/2 m indoors
    align: Literal["none", "se3"] = "none"  # SE(3) Umeyama alignment, for odometry-only comparisons
    cache_dir: str | None = None  # root of fits/ and sim/ caches; default $LOCBENCH_CACHE_DIR or ~/.cache/locbench
    use_fit_cache: bool = True
    # Each method in its own process: crash- and hang-proof, and its peak memory is its own.
    # 'auto': isolated when every method can be rebuilt in a fresh process (registered by a
    # built-in or an entry-point plugin), in-process otherwise (then memory is marked shared).
    isolate: bool | Literal["auto"] = "auto"
    reports: bool = True

    @field_validator("seeds")
    @classmethod
    def _unique_seeds(cls, value: list[int] | None) -> list[int] | None:
        if value is not None and len(set(value)) != len(value):
            raise ValueError(f"seeds must be distinct, got {value}")
        return value

    @property
    def fit_seeds(self) -> list[int]:
        """The seeds every method is fitted with: `seeds`, else [`seed`]."""
        return list(self.seeds) if self.seeds else [self.seed]

    @property
    def seed_units(self) -> list[int | None]:
        """How results are kept: one unit per seed with several seeds (their files under
        seed-<s>/), else the single unit None (the plain layout)."""
        return list(self.seeds) if self.seeds and len(self.seeds) > 1 else [None]

    def fit_seed(self, unit: int | None) -> int:
        return unit if unit is not None else self.fit_seeds[0]

    def method_entries(self) -> list[MethodEntry]:
        entries = [MethodEntry(name=check_method_name(m, "method")) if isinstance(m, str) else m
                   for m in self.methods]
        folded = [e.name.lower() for e in entries]  # case-insensitive filesystems
        dupes = sorted({e.name for e in entries if folded.count(e.name.lower()) > 1})
        if dupes:
            raise ConfigError(f"run config: method names must be unique (ignoring case), repeated: "
                              f"{', '.join(dupes)}")
        return entries


# Keys of a run config that may differ when a run is resumed: they change no result.
RESUMABLE_CHANGES = frozenset({"reports", "cache_dir", "use_fit_cache"})


def config_differences(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """Human-readable 'key: old -> new' lines between two resolved config dicts."""
    out = []
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key, "(absent)"), new.get(key, "(absent)")
        if isinstance(a, dict) and isinstance(b, dict):
            out += config_differences(a, b, f"{prefix}{key}.")
        elif a != b:
            out.append(f"{prefix}{key}: {a!r} -> {b!r}")
    return out


def resolve_method(entry: MethodEntry, registry: Registry) -> tuple[LocalizerSpec, StrictModel]:
    """The registered localizer of a method entry and its validated config: the model's defaults,
    then `config_file`, then `config` overrides. The dependency closure is validated too."""
    spec = registry.localizer(entry.localizer_name)
    values = load_yaml(entry.config_file) if entry.config_file else {}
    config = spec.make_config(merge(values, entry.config), where=f"config of method {entry.name!r}")
    registry.closure(spec, config)
    return spec, config


def load_run_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> RunConfig:
    """The run config of a YAML file (or the defaults) with `overrides` applied."""
    values: dict[str, Any] = load_yaml(path) if path else {}
    values = merge(values, overrides or {})
    config = build_config(RunConfig, values, where=str(path) if path else "run config")
    config.method_entries()  # unique, safe names
    return config


def select_methods(config: RunConfig, names: list[str]) -> RunConfig:
    """The run config with only the methods `names` (the CLI's --methods), in that order: a name
    the config defines keeps the config's definition, any other is the registered method of that
    name. Validate the config's own methods (`resolve_method`) before selecting among them."""
    defined = {e.name: e for e in config.method_entries()}
    chosen = [defined.get(check_method_name(name, "--methods:"), name) for name in names]
    values = config.model_dump(mode="json")
    values["methods"] = [c.model_dump(mode="json") if isinstance(c, MethodEntry) else c for c in chosen]
    selected = build_config(RunConfig, values, where="run config with --methods")
    selected.method_entries()
    return selected


def cache_root(config: RunConfig | None = None) -> Path:
    """Root of the fit and simulation caches: the config's cache_dir, else $LOCBENCH_CACHE_DIR,
    else ~/.cache/locbench."""
    if config is not None and config.cache_dir:
        return Path(config.cache_dir).expanduser()
    env = os.environ.get("LOCBENCH_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "locbench"
