"""The import contracts of docs/architecture.md: the floors and no import circle, checked by
import-linter (``lint-imports``, contracts in pyproject's ``[tool.importlinter]``) over every import
statement, those inside functions included; and the module map names every module."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINT = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"


def _lint(root: Path, src: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(src), os.environ.get("PYTHONPATH")) if p)}
    return subprocess.run([sys.executable, "-c", LINT, "--no-cache", "--no-logo", str(root / "pyproject.toml")],
                          cwd=root, env=env, capture_output=True, text=True, timeout=120)


def test_import_contracts_hold():
    p = _lint(REPO, REPO / "src")
    assert p.returncode == 0, (p.stdout + p.stderr)[-4000:]
    assert re.search(r"Contracts: 3 kept, 0 broken", p.stdout), p.stdout[-2000:]


def test_a_deferred_import_up_a_floor_or_round_a_circle_is_caught(tmp_path):
    """The check is real: a function-level import from sim up into servo, one that closes a circle
    inside servo, and one from data into servo each break a contract."""
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    shutil.copytree(REPO / "src" / "vs_lightning", tmp_path / "src" / "vs_lightning",
                    ignore=shutil.ignore_patterns("*.pt", "__pycache__"))
    with (tmp_path / "src" / "vs_lightning" / "sim" / "scenes.py").open("a") as f:
        f.write("\n\ndef _up():\n    from vs_lightning.servo.runner import run_episode  # noqa: F401\n")
    with (tmp_path / "src" / "vs_lightning" / "servo" / "task.py").open("a") as f:
        f.write("\n\ndef _round():\n    from vs_lightning.servo.controllers import pbvs_task  # noqa: F401\n")
    with (tmp_path / "src" / "vs_lightning" / "data" / "render.py").open("a") as f:
        f.write("\n\ndef _servo():\n    from vs_lightning.servo.features import Observation  # noqa: F401\n")
    p = _lint(tmp_path, tmp_path / "src")
    assert p.returncode != 0 and "Contracts: 0 kept, 3 broken" in p.stdout, p.stdout[-3000:]
    assert "vs_lightning.data.render -> vs_lightning.servo.features" in p.stdout
    assert "vs_lightning.sim.scenes -> vs_lightning.servo.runner" in p.stdout
    assert ".task -> .controllers" in p.stdout or ".controllers -> .task" in p.stdout


def test_architecture_map_names_every_module():
    """docs/architecture.md's module table names every module of the package (a row names
    ``vs_lightning.pkg.mod``, or ``vs_lightning.pkg.other`` / ``mod``)."""
    rows = [line for line in (REPO / "docs" / "architecture.md").read_text().splitlines() if line.startswith("| `")]
    missing = []
    for path in sorted((REPO / "src" / "vs_lightning").rglob("*.py")):
        parts = path.relative_to(REPO / "src").with_suffix("").parts
        if parts[-1] == "__init__" or parts[-1].startswith("_"):
            continue
        name, package, leaf = ".".join(parts), ".".join(parts[:-1]), parts[-1]
        named = any(f"`{name}`" in r or (f"`{package}." in r.split("|")[1] and f"`{leaf}`" in r.split("|")[1])
                    for r in rows)
        if not named:
            missing.append(name)
    assert not missing, f"docs/architecture.md's module map misses {missing}"
