"""The soak (benchmarks/soak.py): every controller × the held-out scenes × the hard tier along
three axes (mixed lighting, the quadrotor, a user's mesh file), 600 episodes, 0 unexpected
exceptions, every failure with its reason, memory flat (slow); and a one-episode-per-axis run of
the same code that checks what it counts (fast)."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _soak_module():
    spec = importlib.util.spec_from_file_location("soak", ROOT / "benchmarks" / "soak.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    return soak


def test_soak_covers_every_axis_and_counts_what_it_ran(tmp_path):
    """One scene, the oracle, one episode per axis: the rows of each axis are counted, the mesh
    axis servos in the user's file, RSS is measured after every scene."""
    soak = _soak_module()
    result = soak.soak(tmp_path, episodes=1, tier="easy", scenes=["objects"], controllers=["oracle"],
                       camera=(64, 48), log=lambda *a, **k: None)
    assert result["episodes_per_axis"] == {"mixed_lighting": 1, "quadrotor": 1, "mesh": 1}
    assert [(s["axis"], s["scene"]) for s in result["per_scene"]] == [
        ("mixed_lighting", "objects"), ("quadrotor", "objects"), ("mesh", "mesh")]
    assert all(s["rss_mb"] > 0 for s in result["per_scene"])
    assert result["episodes_per_lighting"] == {"dim": 2, "same": 1}  # mixed: episode 0 is dim
    assert result["mesh"].endswith("statue.glb")
    assert (tmp_path / "quadrotor" / "objects" / "episodes.csv").is_file()
    assert json.loads((tmp_path / "soak.json").read_text()) == result and result["complete"]
    assert result["unexpected_exceptions"] == 0 and result["failures_without_reason"] == 0, result


@pytest.mark.slow
def test_soak_600_hard_episodes(tmp_path):
    result = _soak_module().soak(tmp_path, episodes=10, tier="hard", ckpt="shipped")
    assert result["episodes"] == 600 and set(result["episodes_per_controller"].values()) == {120}
    assert result["episodes_per_axis"] == {"mixed_lighting": 300, "quadrotor": 250, "mesh": 50}
    assert result["unexpected_exceptions"] == 0, (result["failures_by_reason"], result["exceptions_out_of_evaluate"])
    assert result["failures_without_reason"] == 0
    assert not list(tmp_path.rglob("errors.log"))
    assert result["rss_mb"]["end"] - result["rss_mb"]["after_first_scene"] < 200, result["rss_mb"]
