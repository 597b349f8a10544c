"""Make the plugin package importable when locbench was installed before plugins/ existed."""

import sys
from pathlib import Path

PLUGINS = Path(__file__).resolve().parents[2] / "plugins"
try:
    import locbench_retrieval  # noqa: F401
except ModuleNotFoundError:
    sys.path.insert(0, str(PLUGINS))
