"""Print the first-party import graph of a package and its cycles (static: reads the source with ast).

    python scripts/import_graph.py                    # module -> imported locbench modules, then cycles
    python scripts/import_graph.py --depth 2          # collapsed to packages (locbench.sim, locbench.datasets, ...)
    python scripts/import_graph.py --json             # {"graph": {module: [imports]}, "cycles": [[...]]}

Every import counts, at module level or inside a function (a lazy import is still a dependency);
imports under `if TYPE_CHECKING:` do not (they never run). A cycle is a strongly connected set of
two or more modules. Exit code 1 when there is a cycle (usable as a CI check), else 0.
"""

from __future__ import annotations

import argparse
import ast
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def module_files(root: Path, package: str) -> dict[str, Path]:
    """Dotted module name -> source file, for every .py file of `package` under `root`."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imported_names(tree: ast.AST, module: str, is_package: bool, modules: set[str]) -> set[str]:
    """Dotted names this module imports, skipping `if TYPE_CHECKING:` blocks: `from a.b import c`
    gives a.b.c when that is a module, else a.b; relative imports are resolved against `module`."""
    names: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = module.split(".") if is_package else module.split(".")[:-1]
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                submodule = f"{base}.{alias.name}"
                names.add(submodule if submodule in modules else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return names


def import_graph(root: Path, package: str) -> dict[str, list[str]]:
    """module -> sorted first-party modules it imports (each name resolved to the deepest module)."""
    files = module_files(root, package)
    graph = {}
    for module, path in files.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        targets = set()
        for name in _imported_names(tree, module, path.name == "__init__.py", set(files)):
            while name and name not in files:  # `from a.b import func` -> a.b
                name = name.rpartition(".")[0]
            if name and name != module:
                targets.add(name)
        graph[module] = sorted(targets)
    return graph


def collapse(graph: dict[str, list[str]], depth: int) -> dict[str, list[str]]:
    """The graph with module names cut to `depth` dotted parts (locbench.sim.town -> locbench.sim)."""
    cut = lambda name: ".".join(name.split(".")[:depth])  # noqa: E731
    out: dict[str, set[str]] = {}
    for module, targets in graph.items():
        node = out.setdefault(cut(module), set())
        node.update(cut(t) for t in targets if cut(t) != cut(module))
    return {k: sorted(v) for k, v in sorted(out.items())}


def cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def strongconnect(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(10_000, sys.getrecursionlimit()))
    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return sorted(found)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--package", default="locbench", help="top-level package to read (default locbench)")
    parser.add_argument("--root", type=Path, default=REPO, help="folder holding the package (default: the repo)")
    parser.add_argument("--depth", type=int, default=None, help="collapse module names to this many parts")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    graph = import_graph(args.root, args.package)
    if args.depth:
        graph = collapse(graph, args.depth)
    loops = cycles(graph)
    if args.json:
        print(json.dumps({"graph": graph, "cycles": loops}, indent=1))
    else:
        width = max(map(len, graph), default=0)
        for module, targets in graph.items():
            print(f"{module:<{width}} -> {', '.join(targets) or '-'}")
        print(f"\ncycles ({len(loops)}):")
        for loop in loops:
            print("  " + " <-> ".join(loop))
    return 1 if loops else 0


if __name__ == "__main__":
    sys.exit(main())
