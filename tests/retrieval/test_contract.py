"""locbench's localizer contract (lifecycle, determinism, save/load, storage, bad input) on both methods."""

import pytest

from locbench.registry import Registry
from locbench.testing import LocalizerContractTests
from locbench_retrieval import plugin


def _create(name):
    registry = Registry()
    plugin.locbench_register_localizers(registry)
    spec = registry.localizer(name)
    return registry.create(spec, spec.test_config)


class TestScanContextContract(LocalizerContractTests):
    name = "scancontext"

    def make_localizer(self):
        return _create("scancontext")


class TestVladContract(LocalizerContractTests):
    name = "vlad"

    def make_localizer(self):
        torch = pytest.importorskip("torch")
        torch.set_num_threads(1)  # 2 shared cores: one thread is far faster than two here
        return _create("vlad")
