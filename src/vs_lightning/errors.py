"""The project's one exception type for bad input."""

from __future__ import annotations

__all__ = ["VSLightningError"]


class VSLightningError(Exception):
    """Raised for bad user input (files, settings, arguments).

    The message must name the offending file or setting and say what was
    expected, e.g. ``"data.root=/x: expected a 7-Scenes folder with scene dirs"``.
    """
