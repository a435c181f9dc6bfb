"""Figures and videos of servo episodes, benchmark metrics and training curves.

Light on import: matplotlib and imageio are imported only when a function is called, and the
figures are drawn on an Agg canvas (headless, no global backend switch, no pyplot state).
"""
from __future__ import annotations

_EXPORTS = {
    "plot_episode": "plots",
    "save_episode_images": "plots",
    "qualitative_grid": "plots",
    "grid_size": "plots",
    "bar_chart": "plots",
    "success_by_scene_chart": "plots",
    "training_curves": "plots",
    "abs_diff": "plots",
    "episode_video": "video",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
