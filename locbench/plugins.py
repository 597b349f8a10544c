"""Plugin manager: built-in plugins first, then the `locbench` entry-point group, then
`check_pending()`. The result is a filled `Registry`.

Environment variables:
- LOCBENCH_DISABLE_PLUGIN_AUTOLOAD=1: load only the built-ins (no entry points).
- LOCBENCH_PLUGINS=name1,name2: load only the entry points with these names (an allow-list).
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
from dataclasses import dataclass, field

import pluggy

from locbench import hookspecs
from locbench.errors import PluginError
from locbench.registry import Registry

ENTRY_POINT_GROUP = "locbench"
DISABLE_AUTOLOAD_ENV = "LOCBENCH_DISABLE_PLUGIN_AUTOLOAD"
ALLOW_LIST_ENV = "LOCBENCH_PLUGINS"

# Module paths of the plugins shipped with locbench. Importing them must stay cheap: heavy
# libraries (torch, open3d, gtsam, kiss-icp) are imported inside factories, not at module level.
BUILTIN_PLUGINS: tuple[tuple[str, str], ...] = (
    ("sim", "locbench.sim.plugin"),
    ("datasets", "locbench.datasets.plugin"),
    ("baselines", "locbench_baselines.plugin"),
    ("pointloc", "locbench_pointloc.plugin"),
    ("retrieval", "locbench_retrieval.plugin"),
    ("icp", "locbench_icp.plugin"),
    ("kiss", "locbench_kiss.plugin"),
    ("scr", "locbench_scr.plugin"),
)

HOOKS = ("locbench_register_localizers", "locbench_register_datasets")


@dataclass
class PluginInfo:
    name: str
    source: str  # "builtin" or "entry point"
    module: str
    distribution: str | None = None
    version: str | None = None
    location: str | None = None
    localizers: list[str] = field(default_factory=list)
    datasets: list[str] = field(default_factory=list)


@dataclass
class BrokenPlugin:
    """A third-party plugin that failed to load or to register; the others still load."""

    name: str
    module: str
    message: str


@dataclass
class LoadedPlugins:
    registry: Registry
    plugins: list[PluginInfo]
    manager: pluggy.PluginManager
    broken: list[BrokenPlugin] = field(default_factory=list)


def _hook_hint(plugin: object) -> str:
    """' (did you mean locbench_register_localizers?)' for a misspelt hook implementation."""
    import difflib

    names = [n for n in dir(plugin) if n.startswith("locbench")]
    for name in names:
        if name not in HOOKS:
            close = difflib.get_close_matches(name, HOOKS, n=1)
            if close:
                return f" ({name!r}: did you mean {close[0]!r}?)"
    return ""


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


def _distribution_version(dist_name: str | None) -> str | None:
    if not dist_name:
        return None
    try:
        return importlib.metadata.version(dist_name)
    except importlib.metadata.PackageNotFoundError:
        return None


def _module_location(module: object) -> str | None:
    return getattr(module, "__file__", None)


def load_plugins(*, autoload: bool | None = None, extra_plugins: list[tuple[str, object]] = (),
                 strict: bool = False) -> LoadedPlugins:
    """Build a registry from the built-ins, entry points (unless disabled) and `extra_plugins`.

    A third-party plugin (entry point) that fails to import, implements an unknown hook or raises
    in a hook is listed in `broken` with its error, and the rest load; with strict=True it raises
    PluginError. A broken built-in always raises."""
    import locbench

    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    infos: dict[str, PluginInfo] = {}
    broken: list[BrokenPlugin] = []

    def fail(name: str, module: str, message: str) -> None:
        if strict:
            raise PluginError(message)
        broken.append(BrokenPlugin(name, module, message))

    for name, module_path in BUILTIN_PLUGINS:
        try:
            module = importlib.import_module(module_path)
        except ModuleNotFoundError as exc:
            # A built-in whose package is not installed (e.g. a trimmed install) is skipped, but only
            # when the missing module is the plugin package itself, not one of its imports.
            if exc.name and module_path.startswith(exc.name):
                continue
            raise PluginError(f"built-in plugin {name!r} ({module_path}) failed to import: {exc}") from exc
        pm.register(module, name=name)
        infos[name] = PluginInfo(name, "builtin", module_path, "locbench", locbench.__version__,
                                 _module_location(module))

    if autoload is None:
        autoload = not _env_flag(DISABLE_AUTOLOAD_ENV)
    if autoload:
        allow = {s.strip() for s in os.environ.get(ALLOW_LIST_ENV, "").split(",") if s.strip()}
        for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
            if allow and ep.name not in allow:
                continue
            if pm.get_plugin(ep.name) is not None or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # a broken third-party plugin is named, not a traceback
                fail(ep.name, ep.value, f"plugin {ep.name!r} (entry point {ep.value}) failed to load: "
                     f"{type(exc).__name__}: {exc}")
                continue
            try:
                pm.register(plugin, name=ep.name)
                pm.check_pending()
            except (ValueError, pluggy.PluginValidationError) as exc:
                if pm.is_registered(plugin):
                    pm.unregister(plugin)
                fail(ep.name, ep.value, f"plugin {ep.name!r} (entry point {ep.value}) implements an unknown "
                     f"hook{_hook_hint(plugin)}: {exc}")
                continue
            dist = ep.dist.metadata["Name"] if ep.dist is not None else None
            infos[ep.name] = PluginInfo(ep.name, "entry point", ep.value, dist,
                                        _distribution_version(dist), _module_location(plugin))

    for name, plugin in extra_plugins:
        pm.register(plugin, name=name)
        infos[name] = PluginInfo(name, "extra", getattr(plugin, "__name__", repr(plugin)),
                                 location=_module_location(plugin))

    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(f"plugin {exc.plugin!r} implements an unknown hook: {exc}") from exc

    registry = Registry()
    third_party = {n for n, info in infos.items() if info.source == "entry point"}
    failed: set[str] = set()
    for hook_name in HOOKS:
        caller = getattr(pm.hook, hook_name)
        # Call each plugin's implementation alone, so the registry knows who registered what.
        for impl in caller.get_hookimpls():  # in registration order: built-ins first
            if impl.plugin_name in failed:
                continue
            registry.current_plugin = impl.plugin_name
            before = (dict(registry.localizers), dict(registry.datasets))
            try:
                impl.function(**{arg: registry for arg in impl.argnames if arg == "registry"})
            except Exception as exc:
                message = str(exc) if isinstance(exc, PluginError) else (
                    f"plugin {impl.plugin_name!r} failed in {hook_name}: {type(exc).__name__}: {exc}")
                if impl.plugin_name not in third_party:
                    raise PluginError(message) from exc
                registry.localizers, registry.datasets = before  # nothing half-registered stays
                failed.add(impl.plugin_name)
                fail(impl.plugin_name, infos[impl.plugin_name].module, message)
    registry.current_plugin = "(direct)"

    for spec in registry.localizers.values():
        if spec.plugin in infos:
            infos[spec.plugin].localizers.append(spec.name)
    for spec in registry.datasets.values():
        if spec.plugin in infos:
            infos[spec.plugin].datasets.append(spec.name)
    return LoadedPlugins(registry, [i for n, i in infos.items() if n not in failed], pm, broken)


_cached: LoadedPlugins | None = None


def get_registry() -> Registry:
    """The process-wide registry (loaded once)."""
    global _cached
    if _cached is None:
        _cached = load_plugins()
    return _cached.registry
