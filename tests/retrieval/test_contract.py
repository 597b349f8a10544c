"""locbench's localizer contract (lifecycle, determinism, save/load, storage, bad input) on both methods."""

import pytest

from locbench.registry import Registry
from locbench.testing import LocalizerContractTests
from locbench_retrieval import plugin


def _spec(name):
    registry = Registry()
    plugin.locbench_register_localizers(registry)
    return registry.localizer(name)


class TestScanContextContract(LocalizerContractTests):
    name = "scancontext"

    def make_localizer(self):
        spec = _spec("scancontext")
        return spec.create(spec.test_config)


class TestVladContract(LocalizerContractTests):
    name = "vlad"

    def make_localizer(self):
        torch = pytest.importorskip("torch")
        torch.set_num_threads(1)  # 2 shared cores: one thread is far faster than two here
        spec = _spec("vlad")
        return spec.create(spec.test_config)
