"""docs/plugins.md: its hook reference matches locbench.hookspecs; every hook is documented and tested."""

from __future__ import annotations

from pathlib import Path

import pytest

from locbench.plugins import HOOKS
from locbench.testing import (HOOK_REFERENCE_END, HOOK_REFERENCE_START, hook_doc_problems,
                              hook_reference_markdown, hook_specs)

from . import test_hooks

DOC = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"
HOOK_NAMES = list(hook_specs())


def test_the_plugin_manager_calls_exactly_the_specified_hooks():
    assert HOOK_NAMES, "locbench.hookspecs defines no hooks"
    assert sorted(HOOKS) == sorted(HOOK_NAMES), "locbench.plugins.HOOKS and locbench.hookspecs disagree"


def test_hook_reference_in_docs_is_in_sync():
    text = DOC.read_text()
    start, end = text.find(HOOK_REFERENCE_START), text.find(HOOK_REFERENCE_END)
    assert 0 <= start < end, f"{DOC}: the hook-reference markers are missing"
    assert text[start:end + len(HOOK_REFERENCE_END)] == hook_reference_markdown(), (
        f"{DOC}: the hook reference is out of date; run `python -m locbench.testing docs/plugins.md`")


@pytest.mark.parametrize("hook", HOOK_NAMES)
def test_every_hook_is_documented(hook):
    problems = hook_doc_problems(hook_specs()[hook])
    assert not problems, f"hookspec {hook}: " + "; ".join(problems)


@pytest.mark.parametrize("hook", HOOK_NAMES)
def test_every_hook_has_a_test_of_its_own(hook):
    assert callable(getattr(test_hooks, f"test_hook_{hook}", None)), (
        f"hook {hook} has no test: add test_hook_{hook} to {Path(test_hooks.__file__).name}")


def test_doc_problems_are_found_in_an_undocumented_hook():
    def locbench_undocumented(registry, extra):
        """Does things.

        :param registry: the registry.
        """

    assert hook_doc_problems(locbench_undocumented) == [
        "argument 'extra' has no ':param extra:' line", "no 'Added in locbench X.Y' line"]
    assert hook_doc_problems(lambda: None)[0] == "no docstring summary line"


def test_docs_name_what_the_kit_exports():
    import locbench.testing as kit

    text = DOC.read_text()
    for name in ("check_localizer", "check_registered", "LocalizerContractTests", "LocalizerContract",
                 "tiny_dataset", "test_config", "LOCBENCH_PLUGINS", "LOCBENCH_DISABLE_PLUGIN_AUTOLOAD",
                 "[project.entry-points.locbench]"):
        assert name in text, f"docs/plugins.md does not mention {name}"
    for check in kit.CHECKS:
        assert f"| `{check}` |" in text, f"docs/plugins.md's table of checks lacks {check!r}"
