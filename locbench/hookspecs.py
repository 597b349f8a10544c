"""Hook specifications: plugins *register* factories into a registry; the hot path is no hook.

A plugin is a module (or object) with functions marked by `locbench.hookimpl`, exposed through the
`locbench` entry-point group:

    [project.entry-points.locbench]
    my_plugin = "my_package.plugin"
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from locbench.registry import Registry

PROJECT = "locbench"
hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def locbench_register_localizers(registry: Registry) -> None:
    """Register localizer factories.

    Call ``registry.add_localizer(name, factory, config_model, description=...)`` once per method.
    ``factory(config)`` takes a validated instance of ``config_model`` (a
    ``locbench.config.StrictModel``) and returns a ``locbench.protocols.Localizer``; a composite
    method declares ``dependencies=`` and its factory receives the built sub-localizers as
    keywords. Names are global: registering a name that another plugin registered is a
    ``PluginError``.

    :param registry: the ``locbench.registry.Registry`` being filled.
    Added in locbench 0.1.
    """


@hookspec
def locbench_register_datasets(registry: Registry) -> None:
    """Register dataset factories.

    Call ``registry.add_dataset(name, factory, description=..., takes_path=...)``.
    ``factory(options)`` takes ``locbench.registry.DatasetOptions`` and returns a
    ``locbench.types.Dataset``. With ``takes_path=True`` the dataset is selected as ``NAME:PATH``
    on the command line (a loader); otherwise as ``NAME`` (a built-in or simulated world).

    :param registry: the ``locbench.registry.Registry`` being filled.
    Added in locbench 0.1.
    """
