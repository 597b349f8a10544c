import os
from pathlib import Path

import pytest


def shared_data_dir() -> Path:
    env = os.environ.get("LOCBENCH_SHARED_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[2].parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    root = shared_data_dir()
    if not root.is_dir():
        pytest.skip(f"shared sample data not found at {root}")
    return root


@pytest.fixture(scope="session")
def sim_cache(tmp_path_factory) -> Path:
    """A private cache root, so the tests neither depend on nor pollute the user's cache."""
    return tmp_path_factory.mktemp("locbench-cache")


@pytest.fixture(scope="session")
def quick_town(sim_cache):
    from locbench.sim.worlds import open_world

    return open_world("synthetic-town", size="quick", seed=0, cache_dir=sim_cache)


@pytest.fixture(scope="session")
def quick_room(sim_cache):
    from locbench.sim.worlds import open_world

    return open_world("synthetic-room", size="quick", seed=0, cache_dir=sim_cache)
