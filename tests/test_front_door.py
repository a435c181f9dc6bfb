"""What a newcomer meets first: a short README with one results table, programs whose --help
describes them, a licence that matches the package metadata, a citation file."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]

#: each program's --help must name these options (its main ones), and where it writes by default
HELP_MUST_NAME = {
    "train.py": ["experiment=", "model=", "data=", "data.root=", "loss.beta=", "optim.lr=", "trainer=",
                 "trainer.max_steps=", "logger=", "max_minutes=", "ckpt_path=", "init_weights=", "hydra.run.dir=",
                 "outputs/runs/train/"],
    "evaluate.py": ["scene=", "scene.scenes=", "scene.path=", "controller=", "controller.names=", "controller.ckpt=",
                    "tier=", "episodes=", "seed=", "episode=", "episode.lighting=", "robot=", "max_iterations=",
                    "out_dir=", "restart_stale=", "outputs/runs/evaluate/"],
    "diagnose.py": ["ckpt=", "estimator=", "scenes=", "views_per_scene=", "seed=", "lighting=", "out_dir=",
                    "outputs/runs/diagnose/"],
}


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("HYDRA_FULL_ERROR", "VS_LIGHTNING_DEBUG")}
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_help_describes_the_program_and_its_main_options():
    def run(script):
        return script, subprocess.run([sys.executable, script, "--help"], cwd=REPO, env=_env(), capture_output=True,
                                      text=True, timeout=120)

    with ThreadPoolExecutor(3) as pool:
        for script, p in pool.map(run, HELP_MUST_NAME):
            assert p.returncode == 0, p.stderr[-2000:]
            text = p.stdout
            assert text.startswith(f"{script}: "), text[:200]  # what the program does, first
            assert "Configuration groups" not in text and "powered by Hydra" not in text, text[:500]
            missing = [o for o in HELP_MUST_NAME[script] if o not in text]
            assert not missing, f"{script} --help does not name {missing}"
            assert "--cfg job" in text and "--hydra-help" in text
            assert len(text.splitlines()) < 45, f"{script} --help is a page, not a manual"


def test_readme_is_short_with_one_results_table():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    assert text.count("<!-- results:begin -->") == 1 and text.count("<!-- results:end -->") == 1
    results = text.split("<!-- results:begin -->", 1)[1].split("<!-- results:end -->", 1)[0]
    assert re.search(r"\b20\d\d-\d\d-\d\d\b", results), "the results say when they were measured"
    assert "machine" in results, "the results say on what"
    separators = [line for line in results.splitlines() if re.match(r"^\|(-+\|)+$", line.replace(" ", ""))]
    assert len(separators) == 1, "one table inside the results markers"
    for link in re.findall(r"\]\(([^)#]+)", text):  # every linked file exists
        if not link.startswith("http"):
            assert (REPO / link).exists(), link


def test_docs_link_to_files_that_exist():
    for page in (REPO / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([^)#]+)", page.read_text()):
            if not link.startswith("http"):
                assert (page.parent / link).exists(), (page.name, link)


def test_licence_matches_the_package_metadata():
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    licence = (REPO / "LICENSE").read_text()
    assert meta["license"]["text"] == "MIT" and licence.startswith("MIT License")
    assert "the vs_lightning authors" in licence


def test_citation_file_cites_the_project_and_the_paper():
    cff = yaml.safe_load((REPO / "CITATION.cff").read_text())
    meta = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == meta["version"] and cff["license"] == "MIT"
    assert cff["authors"] and cff["title"] and cff["message"]
    paper = cff["references"][0]
    assert paper["title"] == "Exploring Convolutional Networks for End-to-End Visual Servoing"
    assert paper["year"] == 2017 and "ICRA" in paper["collection-title"]
    assert [a["family-names"] for a in paper["authors"]] == ["Saxena", "Pandya", "Kumar", "Gaud", "Krishna"]
