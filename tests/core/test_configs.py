"""Every YAML under configs/ validates, and configs/localizers/<name>.yaml mirrors the model defaults."""

from pathlib import Path

import pytest

from locbench.config import load_yaml
from locbench.plugins import load_plugins
from locbench.runner import load_run_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
REGISTRY = load_plugins(autoload=False).registry


@pytest.mark.parametrize("name", sorted(REGISTRY.localizers))
def test_localizer_yaml_mirrors_model_defaults(name):
    path = CONFIGS / "localizers" / f"{name}.yaml"
    assert path.is_file(), f"{path} is missing: every localizer documents its defaults there"
    spec = REGISTRY.localizer(name)
    from_yaml = spec.make_config(load_yaml(path), where=str(path))
    assert from_yaml == spec.make_config({}), f"{path} differs from {spec.config_model.__name__}'s defaults"


@pytest.mark.parametrize("path", sorted([CONFIGS / "default.yaml", *(CONFIGS / "experiments").glob("*.yaml")]),
                         ids=lambda p: p.name)
def test_run_configs_validate_and_name_registered_methods(path):
    config = load_run_config(path)
    for entry in config.method_entries():
        spec = REGISTRY.localizer(entry.localizer_name)
        spec.make_config(entry.config, where=f"{path}: method {entry.name}")
