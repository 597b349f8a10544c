"""Shared fixtures of the classical-method tests: small ray-cast street scenes with known poses."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

_PLUGINS = Path(__file__).resolve().parents[2] / "plugins"
if str(_PLUGINS) not in sys.path:  # the editable install may predate the plugin packages
    sys.path.insert(0, str(_PLUGINS))


def shared_data_dir() -> Path:
    env = os.environ.get("LOCBENCH_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture(scope="session")
def street():
    from tests.classical.scene import make_street
    return make_street()
