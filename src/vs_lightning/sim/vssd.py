"""The five held-out evaluation scenes (VSSD after the paper); user meshes: :mod:`vs_lightning.sim.mesh_scene`.

Criteria (the paper's): indoor, outdoor and object-centric scenes; large enough for large
motions; non-homogeneous lighting; varied texture, with ``kitchen`` largely textureless.

Held out from training by construction: these layouts are hand-designed here (the training
generator in :mod:`vs_lightning.sim.training_scenes` places random clutter in random rooms/yards), and
every texture comes from the ``EVAL_DOMAIN`` seed space, disjoint from ``TRAIN_DOMAIN``
(see :mod:`vs_lightning.sim.textures`). No mesh files are shared (training uses none).
"""
from __future__ import annotations

import numpy as np

from vs_lightning.errors import VSLightningError
from vs_lightning.sim.builders import SceneInfo, TextureSource, add_room, box_top_and_faces, obstacle_box, yaw_matrix
from vs_lightning.sim.render import Material, Renderer
from vs_lightning.sim.textures import EVAL_DOMAIN

SCENES = ("house", "kitchen", "outdoor", "office", "objects")
_INDEX = {name: 500 + i for i, name in enumerate(SCENES)}  # texture index block per scene


class _Builder:
    def __init__(self, r: Renderer, name: str):
        self.r, self.name = r, name
        self.tex = TextureSource(EVAL_DOMAIN, _INDEX.get(name, 900))
        self.rng = np.random.default_rng(np.random.SeedSequence([EVAL_DOMAIN, _INDEX.get(name, 900)]))
        self.targets: list[np.ndarray] = []
        self.obstacles: list[np.ndarray] = []

    def mat(self, families, scale=0.6, color=(1, 1, 1), **kw) -> Material:
        fam, tex = self.tex.next(families)
        return Material(color=color, texture=tex, texture_scale=scale, **kw)

    def box(self, center, half, material, yaw=0.0, target=True, obstacle=True):
        self.r.add_box(center, half, yaw_matrix(yaw) if yaw else None, material)
        if target:
            self.targets.append(box_top_and_faces(center, half, yaw))
        if obstacle:
            self.obstacles.append(obstacle_box(center, half, margin=0.2))

    def info(self, cam_lo, cam_hi, scene_lo, scene_hi, dist=(0.8, 3.0), **meta) -> SceneInfo:
        return SceneInfo(self.name, np.asarray(cam_lo, float), np.asarray(cam_hi, float),
                         np.concatenate(self.targets), np.asarray(scene_lo, float), np.asarray(scene_hi, float),
                         dist, dict(meta), np.asarray(self.obstacles).reshape(-1, 2, 3))


def _house(r: Renderer) -> SceneInfo:
    """A furnished living room, 7 × 6 × 3 m, warm uneven light from two lamps and a window."""
    b = _Builder(r, "house")
    size = np.array([7.0, 6.0, 3.0])
    walls = [b.mat(("marble",), 1.2), b.mat(("stripes",), 0.8), b.mat(("bricks",), 1.0), b.mat(("noise",), 1.5)]
    add_room(r, size, walls, b.mat(("wood",), 1.0), Material(color=(0.9, 0.9, 0.85)))
    b.targets.append(np.array([[0.0, 3.0, 1.5], [7.0, 3.0, 1.5], [3.5, 0.0, 1.5], [3.5, 6.0, 1.5],
                               [2.0, 6.0, 1.0], [5.0, 0.0, 1.2]]))
    b.box((1.2, 4.8, 0.4), (0.9, 0.45, 0.4), b.mat(("checker",), 0.3))  # sofa
    b.box((1.2, 5.25, 0.8), (0.9, 0.08, 0.4), b.mat(("checker",), 0.3))  # sofa back
    b.box((3.2, 3.0, 0.25), (0.6, 0.4, 0.25), b.mat(("wood",), 0.4))  # coffee table
    b.box((6.7, 2.5, 1.0), (0.25, 0.9, 1.0), b.mat(("tiles",), 0.5))  # shelf
    b.box((5.5, 5.5, 0.5), (0.4, 0.4, 0.5), b.mat(("dots",), 0.3), yaw=0.4)  # cabinet
    b.box((3.5, 0.1, 1.6), (0.8, 0.05, 0.5), Material(color=(0, 0, 0), emission=(1.6, 1.6, 1.4)), target=False)  # window
    b.box((0.4, 0.6, 0.9), (0.15, 0.15, 0.9), b.mat(("noise",), 0.2))  # lamp post
    r.add_ambient_light((0.18, 0.16, 0.14))
    r.add_point_light((0.5, 0.7, 2.2), (6.0, 4.5, 3.0))
    r.add_point_light((5.8, 4.8, 2.4), (3.0, 3.0, 3.5))
    r.add_spot_light((3.5, 0.4, 2.0), (0.0, 1.0, -0.5), (8.0, 8.0, 7.0), 30, 80)
    return b.info((0.8, 0.8, 0.8), (6.2, 5.0, 2.4), (0.0, 0.0, 0.0), size, (1.0, 3.0), kind="indoor")


def _kitchen(r: Renderer) -> SceneInfo:
    """A largely textureless white kitchen: plain cabinets, counters and walls, one tiled splash-back."""
    b = _Builder(r, "kitchen")
    size = np.array([5.0, 4.0, 2.8])
    plain = lambda c: Material(color=c, roughness=0.7, specular=0.3)  # noqa: E731  (no texture at all)
    add_room(r, size, [plain((0.92, 0.92, 0.9)), plain((0.9, 0.9, 0.92)), plain((0.95, 0.95, 0.95)),
                       plain((0.9, 0.92, 0.9))], plain((0.75, 0.75, 0.72)), plain((0.97, 0.97, 0.97)))
    b.box((2.5, 0.35, 0.45), (2.2, 0.3, 0.45), plain((0.85, 0.85, 0.88)))  # lower cabinets
    b.box((2.5, 0.35, 0.93), (2.3, 0.33, 0.03), plain((0.3, 0.3, 0.32)))  # counter top
    b.box((2.5, 0.02, 1.25), (1.5, 0.02, 0.3), b.mat(("tiles",), 0.4, color=(0.9, 0.9, 0.9)), obstacle=False)
    b.box((2.5, 0.2, 2.0), (2.2, 0.2, 0.35), plain((0.88, 0.88, 0.9)))  # upper cabinets
    b.box((4.55, 2.5, 0.95), (0.4, 0.4, 0.95), plain((0.8, 0.82, 0.85)))  # fridge
    b.box((2.5, 2.6, 0.45), (0.7, 0.5, 0.45), plain((0.6, 0.5, 0.4)))  # island
    b.targets.append(np.array([[0.0, 2.0, 1.4], [2.5, 4.0, 1.4], [1.0, 0.0, 1.3]]))
    r.add_ambient_light((0.3, 0.3, 0.3))
    r.add_point_light((1.0, 1.5, 2.5), (3.0, 3.0, 2.8))
    r.add_spot_light((3.5, 2.0, 2.7), (-0.3, -0.6, -1.0), (6.0, 6.0, 5.5), 25, 70)
    return b.info((0.7, 1.1, 1.0), (4.0, 3.5, 2.2), (0.0, 0.0, 0.0), size, (0.9, 2.6), kind="indoor_textureless")


def _outdoor(r: Renderer) -> SceneInfo:
    """A small street: facades, a low wall, bins and a bench under a low sun and a sky."""
    b = _Builder(r, "outdoor")
    r.add_box((0, 0, -0.05), (25, 25, 0.05), material=b.mat(("tiles",), 1.5))
    for x, w, h, fam in ((-6.0, 2.5, 4.0, "bricks"), (-1.0, 2.2, 6.0, "stripes"), (4.0, 2.8, 5.0, "tiles")):
        b.box((x, 6.0, h / 2), (w, 1.5, h / 2), b.mat((fam,), 1.0))
    b.box((0.0, -5.0, 0.6), (6.0, 0.2, 0.6), b.mat(("marble",), 1.2))  # low wall
    b.box((-3.0, 3.0, 0.5), (0.3, 0.3, 0.5), b.mat(("dots",), 0.3))  # bin
    b.box((2.0, 3.5, 0.25), (1.0, 0.3, 0.25), b.mat(("wood",), 0.5))  # bench
    b.box((6.0, 0.0, 1.5), (0.4, 0.4, 1.5), b.mat(("checker",), 0.6), yaw=0.5)  # kiosk
    b.targets.append(np.array([[0.0, 0.0, 0.0], [-2.0, 2.0, 0.0], [3.0, -2.0, 0.0]]))
    r.add_ambient_light((0.3, 0.32, 0.36))
    r.add_directional_light((0.6, 0.8, -0.35), (1.3, 1.2, 1.0))
    r.add_point_light((0.0, 2.0, 3.0), (5.0, 4.0, 3.0))
    return b.info((-4.5, -3.5, 1.0), (4.5, 3.5, 3.0), (-25.0, -25.0, 0.0), (25.0, 25.0, 15.0), (1.2, 3.5),
                  kind="outdoor")


def _office(r: Renderer) -> SceneInfo:
    """An open office: carpet tiles, desks with monitors, a whiteboard, ceiling panels."""
    b = _Builder(r, "office")
    size = np.array([8.0, 6.0, 2.9])
    add_room(r, size, [b.mat(("noise",), 2.0), b.mat(("stripes",), 0.5), b.mat(("plain",), 2.0),
                       b.mat(("marble",), 2.0)], b.mat(("checker",), 0.5), Material(color=(0.85, 0.85, 0.85)))
    for i, (x, y) in enumerate(((2.0, 2.0), (5.0, 2.0), (2.0, 4.2), (5.0, 4.2))):
        b.box((x, y, 0.74), (0.75, 0.4, 0.02), b.mat(("wood",), 0.6))  # desk top
        b.box((x, y, 0.36), (0.7, 0.35, 0.36), Material(color=(0.3, 0.3, 0.35)), target=False)
        b.box((x, y + 0.25, 1.0), (0.28, 0.03, 0.18), b.mat((("dots", "tiles")[i % 2],), 0.15))  # monitor
    b.box((0.03, 3.0, 1.4), (0.02, 1.2, 0.6), b.mat(("plain",), 3.0, color=(1, 1, 1)), obstacle=False)  # whiteboard
    b.box((7.6, 5.4, 1.0), (0.3, 0.5, 1.0), b.mat(("bricks",), 0.4))  # cabinet
    for x in (2.0, 6.0):
        b.box((x, 3.0, 2.88), (0.6, 0.3, 0.01), Material(color=(0, 0, 0), emission=(2, 2, 2)), target=False,
              obstacle=False)
    r.add_ambient_light((0.25, 0.25, 0.27))
    r.add_point_light((2.0, 3.0, 2.6), (4.0, 4.0, 4.2))
    r.add_point_light((6.0, 3.0, 2.6), (2.0, 2.0, 2.2))
    r.add_spot_light((7.5, 0.5, 2.5), (-1.0, 1.0, -0.8), (6.0, 5.0, 4.0), 25, 70)
    return b.info((0.8, 0.8, 1.2), (7.2, 5.2, 2.4), (0.0, 0.0, 0.0), size, (1.0, 3.0), kind="indoor")


def _objects(r: Renderer) -> SceneInfo:
    """Object-centric: a table-top arrangement of textured objects in front of a backdrop."""
    b = _Builder(r, "objects")
    r.add_box((0, 0, -0.05), (6, 6, 0.05), material=b.mat(("noise",), 1.0))
    b.box((0.0, 0.0, 0.35), (0.8, 0.6, 0.35), b.mat(("wood",), 0.5))  # table
    items = [((-0.4, -0.2), (0.12, 0.12, 0.12), "checker"), ((0.1, 0.1), (0.08, 0.15, 0.2), "stripes"),
             ((0.45, -0.25), (0.1, 0.1, 0.06), "dots"), ((-0.1, 0.35), (0.2, 0.06, 0.1), "bricks"),
             ((0.5, 0.3), (0.06, 0.06, 0.25), "marble"), ((-0.55, 0.3), (0.1, 0.08, 0.08), "tiles")]
    for i, ((x, y), h, fam) in enumerate(items):
        b.box((x, y, 0.7 + h[2]), h, b.mat((fam,), 0.15), yaw=0.3 * i)
    b.box((0.0, 1.5, 1.0), (2.0, 0.05, 1.0), b.mat(("stripes",), 0.6), obstacle=False)  # backdrop
    r.add_ambient_light((0.2, 0.2, 0.2))
    r.add_spot_light((1.2, -1.2, 2.0), (-1.0, 1.0, -1.3), (7.0, 6.5, 6.0), 20, 60)
    r.add_point_light((-1.5, 0.0, 1.5), (2.0, 2.0, 3.0))
    return b.info((-1.3, -1.6, 0.9), (1.3, 0.9, 1.9), (-6.0, -6.0, 0.0), (6.0, 6.0, 5.0), (0.7, 1.6),
                  kind="object")


BUILDERS = {"house": _house, "kitchen": _kitchen, "outdoor": _outdoor, "office": _office, "objects": _objects}
BACKGROUND = {"outdoor": (0.55, 0.7, 0.95), "objects": (0.3, 0.3, 0.32)}


def _tabletop(r: Renderer) -> SceneInfo:
    from vs_lightning.sim.cad_scene import build_tabletop

    return build_tabletop(r)


#: held-out scenes beyond the five procedural ones (scene=cad/NAME)
BUILDERS["tabletop"] = _tabletop
BACKGROUND["tabletop"] = (0.35, 0.35, 0.38)
#: scenes whose desired views look down at their content: a level camera (the quadrotor's) has
#: no view of them (sample_desired finds none), so they run with the free flyer only
NO_LEVEL_VIEW = frozenset({"tabletop"})


def held_out_scenes(level_camera: bool = False) -> list[str]:
    """Every registered held-out scene, in :data:`BUILDERS` order (what ``scene=all`` and
    ``diagnose.py`` run by default); a level camera (the quadrotor's) leaves out :data:`NO_LEVEL_VIEW`."""
    return [name for name in BUILDERS if not (level_camera and name in NO_LEVEL_VIEW)]


def build_vssd_scene(name: str, renderer: Renderer) -> SceneInfo:
    """Populate ``renderer`` with VSSD scene ``name`` (one of :data:`SCENES`, or ``tabletop``)."""
    if name not in BUILDERS:
        raise VSLightningError(f"no scene {name!r}; expected one of {list(BUILDERS)}")
    return BUILDERS[name](renderer)
