"""What a viewer draws in its meshcat scene besides the arm: the tip marker, tip paths, target
frames, walls and the ghost arms of a comparison.

Each function checks its input (a ``ValueError`` naming it) and sends its geometry below the
``tsidedu`` node (:data:`tsidedu.viz.scene.ROOT`) of the meshcat visualizer ``vis``; sizes are
shares of the arm's ``reach`` (the sum of its link lengths), so the 2R and the UR5 look alike.
"""
from __future__ import annotations

import numpy as np

from .._checks import as_array, as_positive
from .scene import COLORS, CONTROLLER_COLORS, ROOT, Skeleton, frame_from_axis, pad3, transform, tube

__all__ = ["PATH_RADIUS", "draw_tip", "draw_path", "draw_frame", "draw_wall", "draw_ghosts"]

#: radius of a drawn tip path, a share of the arm's reach (>= 3 px when the motion fills a 1080p screen)
PATH_RADIUS = 0.004


def draw_tip(vis, reach):
    """The tip marker: a sphere of 2 % of the reach in the tip's colour at ``tsidedu/tip``."""
    import meshcat.geometry as mg

    vis[f"{ROOT}/tip"].set_object(mg.Sphere(0.02 * reach), mg.MeshPhongMaterial(color=COLORS["tip"]))


def draw_path(vis, points, name, color, reach):
    """A tube through tip positions ``points`` (N x 2 or N x 3, robot coordinates) at
    ``tsidedu/paths/NAME``, unlit so that it shows exactly ``color`` (the legend's)."""
    import meshcat.geometry as mg

    pts = as_array(points, "points")
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2:
        raise ValueError(f"points must be a finite N x 2 or N x 3 array with N >= 2, got shape {pts.shape}")
    vertices, faces = tube(pad3(pts), PATH_RADIUS * reach)
    vis[f"{ROOT}/paths/{name}"].set_object(mg.TriangularMeshGeometry(vertices, faces),
                                           mg.MeshBasicMaterial(color=color))


def draw_frame(vis, pose, name, scale):
    """A target frame at ``tsidedu/targets/NAME``: axes of length ``scale`` and a ball; ``pose``
    is a 4 x 4 transform or a 2/3-vector position. Returns its origin and axis tips (4 x 3),
    which the camera frames with the motion."""
    import meshcat.geometry as mg

    pose = as_array(pose, "pose")
    if pose.shape not in ((4, 4), (2,), (3,)):
        raise ValueError(f"pose must be a finite 4 x 4 transform or a 2- or 3-vector, got shape {pose.shape}")
    T = pose if pose.shape == (4, 4) else transform(p=pad3(pose))
    node = vis[f"{ROOT}/targets/{name}"]
    node["axes"].set_object(mg.triad(scale))
    node["ball"].set_object(mg.Sphere(0.15 * scale),
                            mg.MeshPhongMaterial(color=COLORS["target"], opacity=0.6, transparent=True))
    node.set_transform(T)
    return (T[:3, :3] @ (scale * np.vstack([np.zeros(3), np.eye(3)])).T).T + T[:3, 3]


def draw_wall(vis, wall, name, size, reach):
    """A :class:`tsidedu.contact.SpringWall` (a line for the 2R, a plane for the 6R) as a translucent
    slab ``size`` wide and 1 % of the reach thick at ``tsidedu/env/NAME``, its face on the wall."""
    import meshcat.geometry as mg

    if not (hasattr(wall, "normal") and hasattr(wall, "point")):
        raise ValueError(f"wall must be a tsidedu.contact.SpringWall (with normal and point), "
                         f"got {type(wall).__name__}")
    size = as_positive(size, "size")
    n, p = pad3(wall.normal), pad3(wall.point)
    thickness = 0.01 * reach
    node = vis[f"{ROOT}/env/{name}"]
    node.set_object(mg.Box([thickness, size, size]),
                    mg.MeshPhongMaterial(color=COLORS["wall"], opacity=0.5, transparent=True))
    node.set_transform(transform(frame_from_axis(n, 0), p - 0.5 * thickness * n))


def draw_ghosts(vis, robot, q, count):
    """``count`` translucent skeleton arms at ``tsidedu/ghosts/k`` (k = 1, 2, ...) in the
    controllers' colours C1, C2, ..., thinner than the arm so that they stay inside it where they
    meet; the earlier ghosts are removed. Returns their :class:`~tsidedu.viz.scene.Skeleton`-s."""
    vis[f"{ROOT}/ghosts"].delete()
    ghosts = []
    for k in range(1, count + 1):
        ghost = Skeleton(robot, q, CONTROLLER_COLORS[k % len(CONTROLLER_COLORS)],
                         node=f"{ROOT}/ghosts/{k}", opacity=0.55, thickness=0.7)
        ghost.load(vis)
        ghosts.append(ghost)
    return ghosts
