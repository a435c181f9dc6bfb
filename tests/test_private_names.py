"""No module reaches into another module's private names: a name our package defines with a
leading underscore (a function, class, method or attribute) is used only inside the module that
defines it. Third-party privates the package has to use (Hydra's and OmegaConf's internals) are
not ours to rename and are not counted."""
from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SOURCES = sorted((REPO / "src" / "vs_lightning").rglob("*.py")) + sorted((REPO / "benchmarks").glob("*.py")) + [
    REPO / "train.py", REPO / "evaluate.py", REPO / "diagnose.py"]


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__") and not name.endswith("_")  # _target_: Hydra's key


def _defined(tree: ast.AST) -> set[str]:
    """Private names a module defines: functions, classes, module or class assignments, ``self._x``."""
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Name, ast.Attribute)) and isinstance(node.ctx, ast.Store):
            names.add(node.id if isinstance(node, ast.Name) else node.attr)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return {n for n in names if _private(n)}


def test_no_module_uses_another_modules_private_names():
    trees = {p: ast.parse(p.read_text(), str(p)) for p in SOURCES}
    defined = {p: _defined(t) for p, t in trees.items()}
    ours = set().union(*defined.values())
    found = []
    for path, tree in trees.items():
        where = path.relative_to(REPO)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("vs_lightning"):
                found += [f"{where}:{node.lineno}: imports {a.name} from {node.module}"
                          for a in node.names if _private(a.name)]
            elif (isinstance(node, ast.Attribute) and _private(node.attr) and node.attr in ours
                  and node.attr not in defined[path]
                  and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))):
                found.append(f"{where}:{node.lineno}: {ast.unparse(node)}")
    assert not found, "private names used outside their module:\n" + "\n".join(found)


def test_the_check_finds_a_reach_into_another_module(tmp_path):
    # the rule itself, on two small modules: one defines a private method, the other calls it
    a = ast.parse("class A:\n    def _secret(self):\n        return 1\n")
    b = ast.parse("def use(a):\n    return a._secret()\n")
    assert "_secret" in _defined(a) and "_secret" not in _defined(b)
    reached = [n for n in ast.walk(b) if isinstance(n, ast.Attribute) and n.attr in _defined(a)]
    assert len(reached) == 1 and ast.unparse(reached[0]) == "a._secret"
