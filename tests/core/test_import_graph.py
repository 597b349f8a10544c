"""The import direction of locbench's packages, read statically by scripts/import_graph.py."""

import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _load_script():
    spec = importlib.util.spec_from_file_location("import_graph", REPO / "scripts" / "import_graph.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_datasets_never_import_sim_and_sim_builds_on_datasets():
    graph = _load_script().import_graph(REPO, "locbench")
    upward = {m: [t for t in targets if t.startswith("locbench.sim")]
              for m, targets in graph.items() if m.startswith("locbench.datasets")}
    assert not any(upward.values()), upward
    assert "locbench.datasets.folder" in graph["locbench.sim.worlds"]


def test_no_cycle_through_the_core_geometry_environments_datasets_or_sim():
    script = _load_script()
    graph = script.import_graph(REPO, "locbench")
    watched = ("locbench.geometry", "locbench.environments", "locbench.types", "locbench.datasets", "locbench.sim")
    for depth in (None, 2):
        g = script.collapse(graph, depth) if depth else graph
        bad = [c for c in script.cycles(g) if any(m.startswith(watched) for m in c)]
        assert not bad, f"import cycles (depth {depth}): {bad}"


def test_the_cycle_finder_finds_cycles():
    script = _load_script()
    assert script.cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert script.cycles({"a": ["b"], "b": []}) == []
    assert script.collapse({"p.x.one": ["p.y.two"], "p.y.two": ["p.x.three"]}, 2) == {"p.x": ["p.y"],
                                                                                     "p.y": ["p.x"]}
