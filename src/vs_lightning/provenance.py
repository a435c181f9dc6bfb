"""Content digests that decide whether a resumable job may reuse what an earlier run wrote.

A resumed render or benchmark keeps its finished parts only when they came from the same code,
settings and inputs; these digests are what is compared (the renderer's ``generator.json``, the
benchmark's ``run.json``).
"""
from __future__ import annotations

import hashlib
from pathlib import Path

PACKAGE_ROOT = Path(__file__).resolve().parent

__all__ = ["source_digest", "file_digest"]


def source_digest(*parts: str) -> str:
    """SHA-256 (hex, 16 characters) of the package's Python sources under ``parts`` (paths
    relative to the package, files or folders; none: the whole package)."""
    files: list[Path] = []
    for part in parts or (".",):
        p = PACKAGE_ROOT / part
        files += sorted(p.rglob("*.py")) if p.is_dir() else [p]
    h = hashlib.sha256()
    for f in sorted(set(files)):
        h.update(f.relative_to(PACKAGE_ROOT).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def file_digest(path: str | Path) -> str:
    """SHA-256 (hex) of a file's content, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
