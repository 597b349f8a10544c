"""scr tests: the pointloc tests' setup (one torch thread, plugins/ importable)."""

from tests.pointloc.conftest import _one_torch_thread  # noqa: F401 - an autouse fixture
