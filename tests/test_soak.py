"""The soak (slow): 5 controllers × the 6 held-out scenes × the hard tier × 20 episodes = 600 episodes,
0 unexpected exceptions, every failure with its reason, memory flat (benchmarks/soak.py)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_soak_600_hard_episodes(tmp_path):
    spec = importlib.util.spec_from_file_location("soak", ROOT / "benchmarks" / "soak.py")
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    result = soak.soak(20, "hard", tmp_path, "shipped")
    assert result["episodes"] == 600 and set(result["episodes_per_controller"].values()) == {120}
    assert result["unexpected_exceptions"] == 0, result["failures_by_reason"]
    assert result["unfailed_reason_missing"] == 0
    assert not (tmp_path / "errors.log").exists()
    assert result["rss_mb"]["end"] - result["rss_mb"]["after_first_fifth"] < 200, result["rss_mb"]
