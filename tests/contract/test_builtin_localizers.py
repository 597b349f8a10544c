"""Every built-in localizer passes the contract suite (locbench.testing), one test per method and check.

Methods come from the registry, so a newly registered built-in is picked up without editing this
file. Each method runs with the `test_config` its plugin declared in `registry.add_localizer`
(its smallest config); a method that trains and declares none fails here instead of training at
full size. A check that does not apply (single_shot of a sequential method) is a skip with reason.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from locbench.plugins import BUILTIN_PLUGINS, load_plugins
from locbench.testing import CHECKS, CheckNotApplicable, LocalizerContract, contract_for_registered

REPO = Path(__file__).resolve().parents[2]
BUILTINS = load_plugins(autoload=False)  # built-ins only: installed third-party plugins are not ours
METHODS = sorted(BUILTINS.registry.localizers)
_contracts: dict[str, LocalizerContract] = {}


def _contract(method: str) -> LocalizerContract:
    if method not in _contracts:
        spec = BUILTINS.registry.localizer(method)
        if spec.test_config is None and getattr(BUILTINS.registry.create(spec), "trains", False):
            pytest.fail(f"method {method!r} (plugin {spec.plugin!r}) trains but declares no test_config: "
                        "pass registry.add_localizer(..., test_config={...}) with its smallest config "
                        "(a few steps, a tiny model) so the contract suite stays fast")
        _contracts[method] = contract_for_registered(method, BUILTINS.registry)
    return _contracts[method]


@pytest.mark.parametrize("check", CHECKS)
@pytest.mark.parametrize("method", METHODS)
def test_builtin_localizer_contract(method: str, check: str) -> None:
    contract = _contract(method)
    try:
        contract.assert_check(check)
    except CheckNotApplicable as exc:
        pytest.skip(f"{method}: contract check {check!r} not applicable: {exc}")
    finally:
        if check == CHECKS[-1]:  # the method's last check: free its fitted state
            _contracts.pop(method).close()


def test_the_baseline_is_among_the_checked_methods():
    assert "mean-pose" in METHODS, f"registered built-in methods: {METHODS}"


@pytest.mark.parametrize("plugin_name,module_path", BUILTIN_PLUGINS)
def test_every_builtin_plugin_present_in_the_tree_is_loaded(plugin_name: str, module_path: str) -> None:
    """load_plugins() skips a built-in whose package is not installed; in this checkout that would
    silently drop its methods from the suite above, so a package that exists must load."""
    package = module_path.split(".")[0]
    in_tree = any((root / package / "plugin.py").is_file() for root in (REPO / "plugins", REPO))
    loaded = {p.name for p in BUILTINS.plugins}
    try:
        importable = importlib.util.find_spec(module_path) is not None
    except ModuleNotFoundError:
        importable = False
    if not (in_tree or importable):
        pytest.skip(f"built-in plugin {plugin_name!r}: package {package!r} is not in this checkout yet")
    assert plugin_name in loaded, (f"built-in plugin {plugin_name!r} ({module_path}) exists but was not "
                                   f"loaded; loaded: {sorted(loaded)} (stale editable install?)")
