"""Every DVC stage lists the code it runs: a change to a module a stage imports reruns the stage.

For each stage command (``python X.py`` or ``python -m module``), the modules its entry point
imports — at the top or inside its functions — are imported in a fresh interpreter, and every
``vs_lightning`` file that import loads must be covered by the stage's ``deps`` (a listed file, or
a listed folder above it). Package ``__init__`` files are left out (they hold lazy name maps and
docstrings). What deeper functions import lazily is not traced: list such code by folder, as the
stages do (``src/vs_lightning/models``, ``src/vs_lightning/sim``).
"""
from __future__ import annotations

import ast
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"

def _entry_points(cmd: str) -> list[tuple[Path, str | None]]:
    """(source file, module name or None) of each python program a stage command runs."""
    words = shlex.split(cmd)
    out = []
    for k, w in enumerate(words):
        if w.startswith(("python ", "python3 ")):  # a quoted command of `python -m vs_lightning.side_by_side`
            out += _entry_points(w)
        elif w in ("python", "python3") and k + 1 < len(words):
            if words[k + 1] == "-m":
                mod = words[k + 2]
                out.append((SRC / (mod.replace(".", "/") + ".py"), mod))
            else:
                out.append((REPO / words[k + 1], None))
    return out


def _direct_imports(path: Path) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vs_lightning"):
            mods.add(node.module)
        elif isinstance(node, ast.Import):
            mods |= {a.name for a in node.names if a.name.startswith("vs_lightning")}
    return mods


def _loaded_files(modules: set[str]) -> set[str]:
    """The vs_lightning source files (relative to the repository) that importing ``modules`` loads."""
    code = ("import importlib, json, sys\n"
            f"for m in {sorted(modules)!r}: importlib.import_module(m)\n"
            "print(json.dumps([getattr(m, '__file__', None) for n, m in sys.modules.items() "
            "if n.startswith('vs_lightning')]))")
    env = dict(os.environ, PYTHONPATH=str(SRC) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    files = {Path(f).resolve() for f in json.loads(p.stdout.strip().splitlines()[-1]) if f}
    return {f.relative_to(REPO).as_posix() for f in files if f.name != "__init__.py" and SRC in f.parents}


def _covered(path: str, deps: list[str]) -> bool:
    return any(path == d or path.startswith(d.rstrip("/") + "/") for d in deps)


def test_every_stage_lists_the_modules_it_imports():
    pipeline = yaml.safe_load((REPO / "dvc.yaml").read_text())
    problems = []
    for name, stage in pipeline["stages"].items():
        cmds = stage["cmd"] if isinstance(stage["cmd"], list) else [stage["cmd"]]
        deps = [str(d) for d in stage.get("deps", [])]
        for source, module in {e for c in cmds for e in _entry_points(c)}:
            assert source.is_file(), (name, source)
            modules = _direct_imports(source) | ({module} if module else set())
            rel = source.relative_to(REPO).as_posix()
            missing = sorted(f for f in _loaded_files(modules) | {rel} if not _covered(f, deps))
            if missing:
                problems.append(f"stage {name} ({rel}) imports {missing} but does not list them in deps")
    assert not problems, "\n".join(problems)
