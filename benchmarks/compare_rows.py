"""Are two benchmark runs the same, episode by episode? (A refactor's behaviour check.)

    python benchmarks/compare_rows.py RUN_A RUN_B

RUN_A / RUN_B: benchmark output folders (each with ``episodes.csv``) or folders of them (e.g.
``outputs/evaluate`` with ``medium/``, ``lighting/``, ...). Rows are matched by
(controller, episode key); every column but the timings (``ms_*``) must be equal as written.
Exit status 0 when every row matches, 1 otherwise (the differing rows and columns are listed).

The fixed run used for the servo-core refactor (2026-12-15; 205 rows, ≈ 4 min on 2 cores)::

    python evaluate.py scene=all controller=all tier=medium episodes=3 out_dir=R/medium progress=false outputs.video=false
    python evaluate.py scene=all controller=all tier=hard episodes=2 episode.lighting=mixed out_dir=R/lighting progress=false outputs.video=false
    python evaluate.py scene=all controller=all robot=quadrotor 'scene.scenes=[house,kitchen,outdoor,office,objects]' episodes=2 out_dir=R/quad progress=false outputs.video=false
    python evaluate.py scene=vssd/house episode=paper_house controller=all out_dir=R/paper progress=false outputs.video=false
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path


def runs(root: Path) -> dict[str, Path]:
    """``{name: episodes.csv}`` of a run folder or of the run folders inside it."""
    if (root / "episodes.csv").is_file():
        return {".": root / "episodes.csv"}
    return {f.parent.name: f for f in sorted(root.glob("*/episodes.csv"))}


def rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    with path.open(newline="") as f:
        return {(r["controller"], r["key"]): r for r in csv.DictReader(f)}


def compare(a: Path, b: Path) -> list[str]:
    """The differences between two runs, one line each (empty: identical but for timings)."""
    out = []
    ra, rb = runs(a), runs(b)
    for name in sorted(set(ra) | set(rb)):
        if name not in ra or name not in rb:
            out.append(f"{name}: only in {a if name in ra else b}")
            continue
        x, y = rows(ra[name]), rows(rb[name])
        for key in sorted(set(x) ^ set(y)):
            out.append(f"{name} {key}: only in {a if key in x else b}")
        for key in sorted(set(x) & set(y)):
            diff = {c: (x[key][c], y[key].get(c)) for c in x[key] if not c.startswith("ms_") and x[key][c] != y[key].get(c)}
            if diff:
                out.append(f"{name} {key}: {diff}")
    return out


def main(argv: list[str]) -> int:
    if argv in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    a, b = map(Path, argv)
    for p in (a, b):
        if not runs(p):
            print(f"error: no episodes.csv in {p} or its subfolders", file=sys.stderr)
            return 2
    diffs = compare(a, b)
    n = sum(len(rows(f)) for f in runs(a).values())
    print("\n".join(diffs) if diffs else f"{n} rows identical (timings excluded)")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
