"""The registry that plugins fill: method and dataset names -> factories and config models.

A composite method (icp seeded by Scan Context, kiss fixed by icp) declares what it is built
from with `dependencies`: a function of its validated config returning {factory keyword:
Dependency(method, config overrides)}. The registry builds those sub-localizers and hands them to
the factory, so no plugin reaches for a process-global registry, and the fit cache can key a fit
by the code and config of the whole closure (`Registry.closure`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

from locbench.config import StrictModel, build_config
from locbench.errors import ConfigError, PluginError, UnknownNameError
from locbench.protocols import Localizer
from locbench.types import Dataset


@dataclass(frozen=True)
class DatasetOptions:
    """What a dataset factory is given. `path` is set for loaders (`KIND:PATH`); `size` picks a
    simulated world's size; `cache_dir` overrides where generated data lives; `params` carries
    loader-specific options (from the run config's `dataset_options`)."""

    path: Path | None = None
    size: Literal["quick", "default"] = "default"
    seed: int = 0
    cache_dir: Path | None = None
    progress: bool = True
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Dependency:
    """A sub-localizer a composite method is built from: a registered method name and the
    overrides of its config (validated against that method's model, defaults filled in)."""

    method: str
    config: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ClosureNode:
    """One localizer of a method's dependency closure: where it sits (`path`, e.g.
    'icp/guess_provider'), its spec and its validated config."""

    path: str
    spec: LocalizerSpec
    config: StrictModel


MAX_DEPENDENCY_DEPTH = 8


@dataclass(frozen=True)
class LocalizerSpec:
    name: str
    factory: Callable[[Any], Localizer]
    config_model: type[StrictModel]
    description: str
    plugin: str
    sequential: bool | None = None  # None: ask the class
    code_packages: tuple[str, ...] = ()  # extra packages whose source keys the fit cache
    test_config: dict[str, Any] | None = None  # smallest config for locbench.testing (fast fit)
    dependencies: Callable[[Any], dict[str, Dependency]] | None = None  # composite methods

    def make_config(self, values: dict[str, Any] | None = None, *, where: str | None = None) -> StrictModel:
        return build_config(self.config_model, values, where=where or f"config of method {self.name!r}")



@dataclass(frozen=True)
class DatasetSpec:
    name: str
    factory: Callable[[DatasetOptions], Dataset]
    description: str
    plugin: str
    takes_path: bool


class Registry:
    """Name -> spec maps for localizers and datasets. `current_plugin` is set by the plugin manager
    while a plugin's hook runs, so a duplicate name can be blamed on both plugins."""

    def __init__(self) -> None:
        self.localizers: dict[str, LocalizerSpec] = {}
        self.datasets: dict[str, DatasetSpec] = {}
        self.current_plugin: str = "(direct)"

    def add_localizer(self, name: str, factory: Callable[[Any], Localizer],
                      config_model: type[StrictModel], *, description: str = "",
                      sequential: bool | None = None, code_packages: tuple[str, ...] = (),
                      test_config: dict[str, Any] | None = None,
                      dependencies: Callable[[Any], dict[str, Dependency]] | None = None) -> None:
        """Register a method. `dependencies(config)` names the sub-localizers a composite method
        is built from; they are created by the registry and passed to `factory(config, **deps)`."""
        self._check_name(name, self.localizers, "method")
        if not (isinstance(config_model, type) and issubclass(config_model, StrictModel)):
            raise PluginError(f"plugin {self.current_plugin!r}: config model of {name!r} must be a "
                              "locbench.config.StrictModel subclass")
        required = [f for f, info in config_model.model_fields.items() if info.is_required()]
        if required:
            raise PluginError(f"plugin {self.current_plugin!r}: config model {config_model.__name__} of "
                              f"{name!r} has fields without a default ({', '.join(required)}); every "
                              "field needs one, so `--methods NAME` works alone")
        if test_config is not None:
            try:
                build_config(config_model, test_config, where=f"test_config of method {name!r}")
            except ConfigError as exc:
                raise PluginError(f"plugin {self.current_plugin!r}: {exc}") from None
        self.localizers[name] = LocalizerSpec(name, factory, config_model, description,
                                              self.current_plugin, sequential, tuple(code_packages),
                                              dict(test_config) if test_config is not None else None,
                                              dependencies)

    def add_dataset(self, name: str, factory: Callable[[DatasetOptions], Dataset], *,
                    description: str = "", takes_path: bool = False) -> None:
        self._check_name(name, self.datasets, "dataset")
        self.datasets[name] = DatasetSpec(name, factory, description, self.current_plugin, takes_path)

    def _check_name(self, name: str, table: dict, kind: str) -> None:
        if not name or ":" in name or "," in name or name != name.strip():
            raise PluginError(f"plugin {self.current_plugin!r}: invalid {kind} name {name!r}")
        if name in table:
            raise PluginError(f"{kind} {name!r} is registered by two plugins: "
                              f"{table[name].plugin!r} and {self.current_plugin!r}")

    def localizer(self, name: str) -> LocalizerSpec:
        try:
            return self.localizers[name]
        except KeyError:
            raise UnknownNameError("method", name, list(self.localizers)) from None

    def closure(self, spec: LocalizerSpec | str, config: StrictModel | dict[str, Any] | None = None,
                *, _path: str | None = None, _depth: int = 0) -> list[ClosureNode]:
        """The method and every localizer it is built from, depth first (the method itself first),
        each with its validated config. Raises PluginError on unknown names, bad configs or
        cycles."""
        spec = self.localizer(spec) if isinstance(spec, str) else spec
        if not isinstance(config, StrictModel):
            config = spec.make_config(config)
        path = _path or spec.name
        if _depth > MAX_DEPENDENCY_DEPTH:
            raise PluginError(f"method dependencies nest deeper than {MAX_DEPENDENCY_DEPTH} ({path}): a cycle?")
        nodes = [ClosureNode(path, spec, config)]
        for keyword, dep in self._dependencies(spec, config).items():
            try:
                sub_spec = self.localizer(dep.method)
            except UnknownNameError as exc:
                raise PluginError(f"method {path!r} is built from {dep.method!r} ({keyword}), which is not "
                                  f"registered: {exc}") from None
            sub_config = sub_spec.make_config(dict(dep.config), where=f"config of {path}/{keyword} "
                                                                      f"({dep.method!r})")
            nodes += self.closure(sub_spec, sub_config, _path=f"{path}/{keyword}", _depth=_depth + 1)
        return nodes

    def create(self, spec: LocalizerSpec | str, config: StrictModel | dict[str, Any] | None = None) -> Localizer:
        """A fresh, unfitted localizer, its dependencies built first and handed to its factory."""
        spec = self.localizer(spec) if isinstance(spec, str) else spec
        if not isinstance(config, StrictModel):
            config = spec.make_config(config)
        self.closure(spec, config)  # unknown names, bad configs and cycles fail before anything is built
        kwargs = {}
        for keyword, dep in self._dependencies(spec, config).items():
            sub_spec = self.localizer(dep.method)
            kwargs[keyword] = self.create(sub_spec, sub_spec.make_config(dict(dep.config)))
        return spec.factory(config, **kwargs)

    @staticmethod
    def _dependencies(spec: LocalizerSpec, config: StrictModel) -> dict[str, Dependency]:
        if spec.dependencies is None:
            return {}
        deps = spec.dependencies(config)
        if not isinstance(deps, dict) or not all(isinstance(d, Dependency) for d in deps.values()):
            raise PluginError(f"method {spec.name!r}: dependencies() must return {{keyword: Dependency}}")
        return deps

    def dataset(self, name: str) -> DatasetSpec:
        try:
            return self.datasets[name]
        except KeyError:
            raise UnknownNameError("dataset", name, list(self.datasets)) from None

    def open_dataset(self, selector: str, options: DatasetOptions | None = None) -> Dataset:
        """Open `NAME` (built-in) or `KIND:PATH` (loader)."""
        options = options or DatasetOptions()
        kind, sep, path = selector.partition(":")
        spec = self.dataset(kind)
        if spec.takes_path and not sep:
            raise PluginError(f"dataset {kind!r} is a loader: give it a path, as {kind}:PATH")
        if sep and not spec.takes_path:
            raise PluginError(f"dataset {kind!r} takes no path (got {selector!r})")
        if sep:
            options = DatasetOptions(Path(path).expanduser(), options.size, options.seed,
                                     options.cache_dir, options.progress, options.params)
        return spec.factory(options)
