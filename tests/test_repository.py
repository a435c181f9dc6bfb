"""What the repository itself holds: no stray large files (tools, wheels, data, run outputs).

A tracked file stays in every clone's history for good, so large files need a reason: the
shipped weights and the README's figures are the allowed ones. Development tools are
installed from the registry (``pip install -e .[dev]``, ``make dev``), never committed.
"""
from __future__ import annotations

import fnmatch
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MAX_BYTES = 1024 * 1024  # ~1 MB: larger than any source file, figure or config here
ALLOWED_LARGE = (
    "src/vs_lightning/weights/*.pt",  # the shipped model (package data; see models/release.py)
    "docs/figures/*",  # the README's figures
)


def large_tracked_files(repo: Path = REPO, max_bytes: int = MAX_BYTES) -> list[tuple[str, int]]:
    """(path, size) of every git-tracked file over ``max_bytes`` not matched by ALLOWED_LARGE."""
    out = subprocess.run(["git", "-C", str(repo), "ls-files", "-z"], capture_output=True, check=True).stdout
    found = []
    for name in filter(None, out.decode().split("\0")):
        path = repo / name
        if path.is_file() and not path.is_symlink():  # a file deleted but not yet staged: nothing to ship
            size = path.stat().st_size
            if size > max_bytes and not any(fnmatch.fnmatch(name, pat) for pat in ALLOWED_LARGE):
                found.append((name, size))
    return found


def _is_checkout() -> bool:
    if shutil.which("git") is None:
        return False
    probe = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--show-toplevel"], capture_output=True, text=True)
    return probe.returncode == 0 and Path(probe.stdout.strip()).resolve() == REPO.resolve()


@pytest.mark.skipif(not _is_checkout(), reason="not a git checkout (an sdist or a copied tree)")
def test_no_large_tracked_file_outside_the_allow_list():
    big = large_tracked_files()
    assert not big, ("tracked files over 1 MiB outside the allow-list (remove them, or add a pattern "
                     f"with a reason to ALLOWED_LARGE in {Path(__file__).name}): "
                     + ", ".join(f"{name} ({size / 2**20:.1f} MiB)" for name, size in big))


def test_the_check_finds_a_large_file(tmp_path):
    """The check itself: a new 2 MiB file is reported once tracked, an allowed one is not."""
    if shutil.which("git") is None:
        pytest.skip("git not installed")
    git = ["git", "-C", str(tmp_path), "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run([*git, "init", "-q"], check=True)
    (tmp_path / "tool.whl").write_bytes(b"\0" * (2 * MAX_BYTES))
    (tmp_path / "docs" / "figures").mkdir(parents=True)
    (tmp_path / "docs" / "figures" / "grid.png").write_bytes(b"\0" * (2 * MAX_BYTES))
    (tmp_path / "small.py").write_text("x = 1\n")
    subprocess.run([*git, "add", "."], check=True)
    assert large_tracked_files(tmp_path) == [("tool.whl", 2 * MAX_BYTES)]


def test_dev_tools_are_pinned_extras_not_files():
    """ruff comes from pyproject's [dev] extra, pinned (make dev installs it); its pytest and
    import-linter (tests/test_imports.py) are the lock's, with import-linter's grimp."""
    import tomllib

    dev = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]["dev"]
    pins = dict(req.split("==") for req in dev)
    assert set(pins) >= {"ruff", "pytest", "import-linter"}, dev
    lock = (REPO / "requirements.lock").read_text().splitlines()
    assert f"pytest=={pins['pytest']}" in lock and f"import-linter=={pins['import-linter']}" in lock
    assert any(line.startswith("grimp==") for line in lock)
    assert not list(REPO.glob("*.whl"))
