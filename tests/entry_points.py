"""Installing a throwaway entry-point plugin for a test: a module and its dist-info on sys.path (and
PYTHONPATH, so a spawned isolated child process finds it too)."""

import os
import sys
from pathlib import Path


def install_plugin(tmp_path: Path, monkeypatch, module: str, source: str, entry_point: str) -> None:
    """Write `module`.py with `source` and a dist-info whose `locbench` entry point `entry_point`
    names it; autoloading is switched on for the test."""
    (tmp_path / f"{module}.py").write_text(source)
    dist = module.replace("_", "-")
    info = tmp_path / f"{module}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[locbench]\n{entry_point} = {module}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH")) if p))
    monkeypatch.delitem(sys.modules, module, raising=False)
    monkeypatch.delenv("LOCBENCH_DISABLE_PLUGIN_AUTOLOAD", raising=False)
