"""The plugin manager: built-ins, entry points (a real dist-info on sys.path), duplicates, autoload switch."""

import sys
import textwrap
import types

import pytest

from locbench import hookimpl
from locbench.errors import PluginError, UnknownNameError
from locbench.plugins import load_plugins


def _install_fake_distribution(tmp_path, monkeypatch, *, dist="locbench-fake-plugin", entry="fake",
                               module="locbench_fake_plugin", method="fake-mean"):
    """Write an importable module and its .dist-info with a `locbench` entry point onto sys.path."""
    (tmp_path / f"{module}.py").write_text(textwrap.dedent(f'''
        from locbench import hookimpl
        from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer

        @hookimpl
        def locbench_register_localizers(registry):
            registry.add_localizer("{method}", MeanPoseLocalizer, MeanPoseConfig, description="fake")
    '''))
    info = tmp_path / f"{dist.replace('-', '_')}-1.2.3.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.2.3\n")
    (info / "entry_points.txt").write_text(f"[locbench]\n{entry} = {module}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, module, raising=False)


def test_builtins_are_registered():
    loaded = load_plugins(autoload=False)
    assert "mean-pose" in loaded.registry.localizers
    assert loaded.registry.localizer("mean-pose").plugin == "baselines"
    info = {p.name: p for p in loaded.plugins}
    assert info["baselines"].source == "builtin" and "mean-pose" in info["baselines"].localizers


def test_simulated_worlds_register_from_sim_and_loaders_from_datasets():
    loaded = load_plugins(autoload=False)
    info = {p.name: p for p in loaded.plugins}
    assert info["sim"].datasets == ["synthetic-town", "synthetic-room"]
    assert info["datasets"].datasets == ["kitti", "oxford", "vreloc", "nclt", "mulran", "rosbag", "folder"]
    assert not loaded.registry.dataset("synthetic-town").takes_path
    assert loaded.registry.dataset("kitti").takes_path


def test_entry_point_plugin_is_loaded_with_its_distribution(tmp_path, monkeypatch):
    _install_fake_distribution(tmp_path, monkeypatch)
    loaded = load_plugins()
    spec = loaded.registry.localizer("fake-mean")
    assert spec.plugin == "fake"
    info = {p.name: p for p in loaded.plugins}["fake"]
    assert (info.source, info.distribution, info.version) == ("entry point", "locbench-fake-plugin", "1.2.3")


def test_autoload_can_be_switched_off_and_allow_listed(tmp_path, monkeypatch):
    _install_fake_distribution(tmp_path, monkeypatch)
    monkeypatch.setenv("LOCBENCH_DISABLE_PLUGIN_AUTOLOAD", "1")
    assert "fake-mean" not in load_plugins().registry.localizers
    monkeypatch.delenv("LOCBENCH_DISABLE_PLUGIN_AUTOLOAD")
    monkeypatch.setenv("LOCBENCH_PLUGINS", "someone-else")
    assert "fake-mean" not in load_plugins().registry.localizers
    monkeypatch.setenv("LOCBENCH_PLUGINS", "fake")
    assert "fake-mean" in load_plugins().registry.localizers


def test_duplicate_names_name_both_plugins():
    clash = types.ModuleType("clash")

    @hookimpl
    def locbench_register_localizers(registry):
        from locbench_baselines.mean_pose import MeanPoseConfig, MeanPoseLocalizer

        registry.add_localizer("mean-pose", MeanPoseLocalizer, MeanPoseConfig)

    clash.locbench_register_localizers = locbench_register_localizers
    with pytest.raises(PluginError, match=r"'mean-pose' is registered by two plugins: 'baselines' and 'clash'"):
        load_plugins(autoload=False, extra_plugins=[("clash", clash)])


def test_unknown_hook_is_rejected_by_check_pending():
    typo = types.ModuleType("typo")

    @hookimpl
    def locbench_register_localiser(registry):  # misspelt hook name
        pass

    typo.locbench_register_localiser = locbench_register_localiser
    with pytest.raises(PluginError, match="typo"):
        load_plugins(autoload=False, extra_plugins=[("typo", typo)])


def test_unknown_method_lists_valid_names():
    registry = load_plugins(autoload=False).registry
    with pytest.raises(UnknownNameError, match="valid methods: .*mean-pose"):
        registry.localizer("no-such-method")
