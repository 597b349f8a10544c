"""One test per hook in locbench.hookspecs (test_plugin_docs checks that each hook has one)."""

from __future__ import annotations

import pytest

from locbench import hookimpl
from locbench.errors import PluginError
from locbench.plugins import load_plugins
from locbench.registry import DatasetOptions
from locbench.testing import tiny_dataset

from . import localizers as L


class LocalizerPlugin:
    @hookimpl
    def locbench_register_localizers(self, registry):
        registry.add_localizer("hook-test-nn", L.NearestFrameLocalizer, L.NearestFrameConfig,
                               description="from a test plugin", test_config={"bins": 4})


class DatasetPlugin:
    @hookimpl
    def locbench_register_datasets(self, registry):
        registry.add_dataset("hook-test-tiny", lambda options: tiny_dataset(options.seed),
                             description="tiny world")
        registry.add_dataset("hook-test-loader", lambda options: tiny_dataset(len(str(options.path))),
                             takes_path=True)


def test_hook_locbench_register_localizers():
    loaded = load_plugins(autoload=False, extra_plugins=[("mine", LocalizerPlugin())])
    spec = loaded.registry.localizer("hook-test-nn")
    assert (spec.plugin, spec.description, spec.test_config) == ("mine", "from a test plugin", {"bins": 4})
    assert isinstance(loaded.registry.create(spec, {"bins": 8}), L.NearestFrameLocalizer)
    assert next(p for p in loaded.plugins if p.name == "mine").localizers == ["hook-test-nn"]


def test_hook_locbench_register_datasets():
    loaded = load_plugins(autoload=False, extra_plugins=[("data", DatasetPlugin())])
    dataset = loaded.registry.open_dataset("hook-test-tiny", DatasetOptions(seed=2))
    assert dataset.metadata["seed"] == 2
    assert loaded.registry.open_dataset("hook-test-loader:/a/b").metadata["seed"] == len("/a/b")
    with pytest.raises(PluginError, match="is a loader: give it a path"):
        loaded.registry.open_dataset("hook-test-loader")
    with pytest.raises(PluginError, match="takes no path"):
        loaded.registry.open_dataset("hook-test-tiny:/x")


def test_a_name_registered_twice_blames_both_plugins():
    with pytest.raises(PluginError, match="'hook-test-nn' is registered by two plugins: 'one' and 'two'"):
        load_plugins(autoload=False, extra_plugins=[("one", LocalizerPlugin()), ("two", LocalizerPlugin())])


def test_a_hook_that_raises_is_a_plugin_error_naming_it():
    class Raises:
        @hookimpl
        def locbench_register_localizers(self, registry):
            raise RuntimeError("boom")

    with pytest.raises(PluginError, match="plugin 'bad' failed in locbench_register_localizers: RuntimeError: boom"):
        load_plugins(autoload=False, extra_plugins=[("bad", Raises())])


def test_an_unknown_hook_is_a_plugin_error():
    class Typo:
        @hookimpl
        def locbench_register_localisers(self, registry):
            pass

    with pytest.raises(PluginError, match="unknown hook"):
        load_plugins(autoload=False, extra_plugins=[("typo", Typo())])
