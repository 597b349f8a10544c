"""The source tree loads untrusted files safely, so that a future change cannot slip an unsafe call
in: every torch.load passes weights_only=True, YAML is read with a safe loader, no eval/exec, and
no pickle or np.load(allow_pickle=True). Calls are found in the syntax tree, not by text search,
so comments and strings do not count and a call split over lines is still seen."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("locbench", "pointloc", "plugins")


def source_files() -> list[Path]:
    files = [p for pkg in PACKAGES if (ROOT / pkg).is_dir() for p in sorted((ROOT / pkg).rglob("*.py"))]
    return [p for p in files if ".venv" not in p.parts and "site-packages" not in p.parts]


def dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{dotted(node.value)}.{node.attr}"
    return "?"


def keyword(call: ast.Call, name: str) -> ast.AST | None:
    return next((k.value for k in call.keywords if k.arg == name), None)


def is_true(node: ast.AST | None) -> bool:
    return isinstance(node, ast.Constant) and node.value is True


def problems_in(text: str, where: str) -> list[str]:
    """Unsafe loading calls in one module's source."""
    out = []
    tree = ast.parse(text, filename=where)
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = dotted(node.func)
        line = f"{where}:{node.lineno}"
        last = name.rsplit(".", 1)[-1]
        if name in ("eval", "exec", "builtins.eval", "builtins.exec", "compile"):
            out.append(f"{line}: {name}()")
        elif name.endswith("torch.load") or (last == "load" and name.split(".")[0] == "torch"):
            if not is_true(keyword(node, "weights_only")):
                out.append(f"{line}: {name}() without weights_only=True")
        elif name in ("yaml.load", "yaml.load_all", "yaml.unsafe_load", "yaml.full_load", "yaml.unsafe_load_all",
                      "yaml.full_load_all"):
            loader = keyword(node, "Loader") or (node.args[1] if len(node.args) > 1 else None)
            if name.endswith(("unsafe_load", "full_load", "unsafe_load_all", "full_load_all")) or \
                    loader is None or "Safe" not in dotted(loader):
                out.append(f"{line}: {name}() without a safe loader (use yaml.safe_load)")
        elif name in ("pickle.load", "pickle.loads", "cPickle.load", "dill.load", "joblib.load",
                      "pickle.Unpickler", "marshal.loads", "shelve.open"):
            out.append(f"{line}: {name}() unpickles untrusted data")
        elif last == "load" and name.split(".")[0] in ("np", "numpy") and is_true(keyword(node, "allow_pickle")):
            out.append(f"{line}: {name}(allow_pickle=True)")
    return out


def test_the_checker_sees_unsafe_calls():
    """The checker itself: each unsafe form is reported, the safe forms are not."""
    unsafe = '''
import torch, yaml, pickle, numpy as np
torch.load(p)
torch.load(p, weights_only=False)
torch.load(
    p, map_location="cpu")
yaml.load(text)
yaml.load(text, Loader=yaml.FullLoader)
yaml.unsafe_load(text)
eval(value)
exec(code)
pickle.loads(blob)
np.load(p, allow_pickle=True)
'''
    assert len(problems_in(unsafe, "x.py")) == 10
    safe = '''
import torch, yaml, numpy as np
torch.load(p, map_location="cpu", weights_only=True)
yaml.safe_load(text)
yaml.load(text, Loader=yaml.SafeLoader)
np.load(p, allow_pickle=False)
model.eval()  # a method named eval is not the builtin
# eval(x) in a comment
s = "torch.load(p)"
'''
    assert problems_in(safe, "y.py") == []


def test_source_tree_has_no_unsafe_loading():
    files = source_files()
    assert any(p.parts[-2:] == ("pointloc", "checkpoint.py") for p in files)  # the tree was found
    problems = [msg for p in files for msg in problems_in(p.read_text(), str(p.relative_to(ROOT)))]
    assert problems == [], "unsafe calls:\n" + "\n".join(problems)


def test_config_values_are_never_evaluated(tmp_path):
    """A config value that looks like code stays a string."""
    from locbench.runner import load_run_config

    marker = tmp_path / "pwned"
    path = tmp_path / "run.yaml"
    path.write_text(f"name: \"__import__('pathlib').Path('{marker}').touch()\"\nmethods: [mean-pose]\n"
                    "seed: 1\n")
    config = load_run_config(path)
    assert config.name.startswith("__import__") and not marker.exists()
