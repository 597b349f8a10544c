import subprocess
import sys
from pathlib import Path

import pytest

from locbench.config import build_config, load_yaml
from locbench.errors import ConfigError
from locbench.registry import Registry
from locbench_retrieval import plugin
from locbench_retrieval.config import ScanContextConfig, VladConfig

ROOT = Path(__file__).resolve().parents[2]


def test_plugin_registers_both_methods():
    registry = Registry()
    plugin.locbench_register_localizers(registry)
    assert set(registry.localizers) == {"scancontext", "vlad"}
    assert registry.create("scancontext", {}).__class__.__name__ == "ScanContextLocalizer"
    with pytest.raises(ConfigError, match="num_ringz"):
        registry.localizer("scancontext").make_config({"num_ringz": 3})


def test_importing_the_plugin_does_not_import_torch():
    code = ("import sys; sys.path.insert(0, %r); import locbench_retrieval.plugin; "
            "import locbench_retrieval.scancontext; print('torch' in sys.modules)") % str(ROOT / "plugins")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name, model", [("scancontext", ScanContextConfig), ("vlad", VladConfig)])
def test_yaml_mirrors_model_defaults(name, model):
    values = load_yaml(ROOT / "configs" / "localizers" / f"{name}.yaml")
    assert set(values) == set(model.model_fields)
    assert build_config(model, values).model_dump() == model().model_dump()
