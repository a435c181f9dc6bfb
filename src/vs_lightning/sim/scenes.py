"""The one way to build an evaluation scene from its config (``conf/scene/*.yaml``).

``scene.kind`` says which builder draws it:

* ``vssd`` — one of the five held-out VSSD scenes (``scene.name``, :mod:`vs_lightning.sim.vssd`);
* ``cad`` — ``scene=cad/tabletop``, the table-top of textured CAD assets (:mod:`vs_lightning.sim.cad_scene`);
* ``mesh`` — a user's mesh file (``scene.path``, ``scale``, ``framing``, ``up``; :mod:`vs_lightning.sim.mesh_scene`);
* ``all`` — ``scene.scenes``, a list of built-in scene names (VSSD and CAD), one after the other.

The benchmark (``servo/benchmark/evaluate.py``), the contraction diagnostic (``servo/contraction/``) and
the live loop's simulated camera (``servo/live.py``) all build their scenes here, with one camera
model (:func:`scene_camera`), so a scene is the same scene whichever of them renders it.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vs_lightning.camera import PinholeCamera
from vs_lightning.errors import VSLightningError
from vs_lightning.sim.vssd import BUILDERS, SCENES

__all__ = ["KINDS", "BUILT_IN", "CAD_SCENES", "built_in", "builtin_kind", "scene_camera", "scene_list", "check_scenes", "build_scene"]

KINDS = ("vssd", "cad", "mesh", "all")
#: built-in scenes drawn from CAD assets (``scene=cad/…``); every other registered one is a VSSD-style scene
CAD_SCENES = frozenset({"tabletop"})


def built_in() -> dict[str, str]:
    """The built-in held-out scenes by name, in registry order: their ``scene.kind``. Read from
    :data:`vs_lightning.sim.vssd.BUILDERS` at each call, so a scene registered there (the recipe of
    docs/extending.md) is one everywhere."""
    return {name: "cad" if name in CAD_SCENES else "vssd" for name in BUILDERS}


#: the built-in scenes as registered at import (a mesh scene is named by its file)
BUILT_IN = built_in()
#: clipping planes of every evaluation camera (metres)
NEAR_M, FAR_M = 0.02, 80.0


def builtin_kind(name: str) -> str:
    """``scene.kind`` of a built-in scene; a :class:`VSLightningError` listing every built-in
    scene when ``name`` is none of them."""
    kinds = built_in()
    if name not in kinds:
        raise VSLightningError(f"no scene {name!r}; expected one of {list(kinds)} (or scene=mesh scene.path=FILE)")
    return kinds[name]


def scene_camera(camera: PinholeCamera | Mapping[str, Any] | Any) -> PinholeCamera:
    """The evaluation camera: a :class:`PinholeCamera` as it is, or one from a config with
    ``width``, ``height`` (pixels) and ``fovy_deg`` (vertical field of view, degrees)."""
    if isinstance(camera, PinholeCamera):
        return camera
    get = camera.get if isinstance(camera, Mapping) or hasattr(camera, "get") else lambda k: getattr(camera, k)
    return PinholeCamera.from_fov(int(get("width")), int(get("height")), float(get("fovy_deg")), NEAR_M, FAR_M)


def scene_list(scene, level_camera: bool = False) -> list[tuple[str, str]]:
    """``(kind, name)`` of every scene a ``scene`` config names, in order (a mesh scene's name is
    its file's path). ``scene=all`` with ``scenes: null``: every held-out scene of the registry
    (:func:`vs_lightning.sim.vssd.held_out_scenes`), less those a ``level_camera`` (the
    quadrotor's) has no view of. Unknown names are left to :func:`check_scenes`."""
    kind = str(scene.get("kind", "vssd"))
    if kind == "all":
        names = scene.get("scenes")
        if names is None:
            from vs_lightning.sim.vssd import held_out_scenes

            names = held_out_scenes(level_camera)
        kinds = built_in()
        return [(kinds.get(str(s), "vssd"), str(s)) for s in names]
    if kind == "mesh":
        return [("mesh", str(scene.path))]
    if kind not in ("vssd", "cad"):
        raise VSLightningError(f"scene.kind={kind!r}: expected one of {list(KINDS)}")
    return [(kind, str(scene.name))]


def check_scenes(scene, scenes: list[tuple[str, str]]) -> None:
    """Every scene of ``scene_list(scene)`` exists (of its kind) and a mesh scene's file and
    settings are usable; nothing is built."""
    key = "scene.scenes" if scene.get("kind") == "all" else "scene.name"
    for kind, name in scenes:
        if kind == "mesh":
            continue
        try:
            own = builtin_kind(name)
        except VSLightningError as exc:
            raise VSLightningError(f"{key}: {exc}") from None
        if own != kind:
            raise VSLightningError(f"{key}={name}: a {own} scene (scene={own}/{name}), not scene.kind={kind}")
    if any(kind == "mesh" for kind, _ in scenes):
        from vs_lightning.sim.mesh_scene import check_mesh_path

        check_mesh_path(scenes[0][1])
        scale = scene.get("scale", 1.0)
        if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not 0 < scale < float("inf"):
            raise VSLightningError(f"scene.scale={scale!r}: expected a positive number (file units → metres)")
        if str(scene.get("up", "auto")) not in ("auto", "y", "z"):
            raise VSLightningError(f"scene.up={scene.get('up')!r}: expected auto, y or z")
        if str(scene.get("framing", "auto")) not in ("auto", "object", "environment"):
            raise VSLightningError(f"scene.framing={scene.get('framing')!r}: expected auto, object or environment")


def build_scene(kind: str, name: str, camera, scene=None, seed: int = 0):
    """``(Renderer, SceneInfo)`` of one scene of :func:`scene_list`.

    Args:
        kind, name: ``("vssd" | "cad", scene name)`` or ``("mesh", file path)``.
        camera: a :class:`PinholeCamera`, or a config with ``width``, ``height``, ``fovy_deg``.
        scene: the ``scene`` config (a mesh scene's ``scale``, ``framing``, ``up``); ignored otherwise.
        seed: a mesh scene draws the surface points its desired views look at with it.
    """
    from vs_lightning.sim.render import Renderer

    cam = scene_camera(camera)
    if kind == "mesh":
        from vs_lightning.sim.mesh_scene import build_mesh_scene, load_mesh_geometry

        sc = scene if scene is not None else {}
        mesh = load_mesh_geometry(name)  # a bad file fails here, before the renderer starts
        r = Renderer(cam, background=(0.45, 0.5, 0.6))
        return r, build_mesh_scene(name, r, float(sc.get("scale", 1.0)), cam.fovy_deg, str(sc.get("framing", "auto")),
                                   str(sc.get("up", "auto")), int(seed), mesh=mesh)
    from vs_lightning.sim.vssd import BACKGROUND, build_vssd_scene

    if builtin_kind(name) != kind:
        raise VSLightningError(f"scene {name!r} is a {builtin_kind(name)} scene, not {kind}")
    r = Renderer(cam, background=BACKGROUND.get(name))
    return r, build_vssd_scene(name, r)
