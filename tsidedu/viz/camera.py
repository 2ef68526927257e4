"""Camera framing for the meshcat views: where the eye goes so that a motion fills the view.

meshcat's default camera is a perspective camera with a 75 deg vertical field of view whose
orbit controls turn about the world origin; the viewers therefore shift the robot so that
the framed point sits at the origin (:func:`scene_shift`) and put the eye on a preset
direction (:data:`CAMERA_PRESETS`) at the distance where the farthest point of the motion
reaches a share of the half-frame (:func:`fit_distance`) on a 4:3 viewport (:data:`ASPECT`;
notebook iframes and screens are wider). A recording also carries the distances for narrower
viewports (:data:`ASPECTS`, down to a phone held upright), which its page picks on load.
:func:`place` puts a viewer's scene and camera there; :func:`fit_distances` frames a motion.
"""
from __future__ import annotations

import numpy as np

from .scene import ROOT, chain, transform, up_rotation

__all__ = ["CAMERA_PRESETS", "FOV", "ASPECT", "ASPECTS", "eye_position", "extent", "fit_distance", "scene_shift",
           "fit_distances", "home", "is_planar", "meshcat_coordinates", "place"]

#: eye directions (world, z up) of the camera presets; the camera looks at the framed point
CAMERA_PRESETS = {"front": (0.0, -1.0, 0.25), "iso": (1.0, -1.0, 0.75),
                  "side": (1.0, 0.0, 0.25), "top": (0.0, -0.05, 1.0)}
FOV = np.deg2rad(75.0)                  # meshcat's default perspective camera (vertical field of view)
#: width / height of the viewport a view is framed for (notebook iframes and screens are wider)
ASPECT = 4 / 3
#: the narrower viewports a recording is also framed for, down to a phone upright (390 x 844 CSS px)
ASPECTS = (ASPECT, 1.0, 0.75, 0.6, 390 / 844, 0.35)
AXES_LENGTH = 0.5                       # meshcat's world axes helper (three.js AxesHelper(0.5))


def eye_position(preset, distance):
    """The eye (world, z up) at ``distance`` from the origin along the ``preset`` direction."""
    if preset not in CAMERA_PRESETS:
        raise ValueError(f"preset must be one of {sorted(CAMERA_PRESETS)}, got {preset!r}")
    d = np.array(CAMERA_PRESETS[preset], dtype=float)
    return distance * d / np.linalg.norm(d)


def scene_shift(robot, centre):
    """The 4 x 4 transform robot coordinates -> meshcat world: -gravity up, ``centre`` at the origin."""
    R = up_rotation(robot)
    return transform(R, -R @ np.asarray(centre, dtype=float))


def extent(world, eye, aspect=ASPECT):
    """Largest |normalised device coordinate| of ``world`` points seen from ``eye`` (looking at the
    origin, :data:`FOV` vertical field of view, ``aspect`` = width / height); inf behind the eye."""
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rays = world - eye
    depth = rays @ forward
    if (depth <= 0).any():
        return np.inf
    f = 1.0 / np.tan(FOV / 2)
    return float(max(np.abs(f / aspect * (rays @ right) / depth).max(), np.abs(f * (rays @ up) / depth).max()))


def fit_distance(world, preset, fill, aspect=ASPECT):
    """Eye distance along ``preset`` at which the farthest of the ``world`` points reaches
    ``fill`` of the half-frame (bisection: the extent shrinks as the eye moves away)."""
    size = max(float(np.ptp(world, axis=0).max()), 1e-6)
    lo, hi = 1e-3 * size, 1e3 * size
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if extent(world, eye_position(preset, mid), aspect) > fill else (lo, mid)
    return hi


def fit_distances(world, preset, fill):
    """{aspect: :func:`fit_distance`} for every viewport shape of :data:`ASPECTS`."""
    return {aspect: fit_distance(world, preset, fill, aspect) for aspect in ASPECTS}


def is_planar(robot, q):
    """True when the arm's points stay in the z = 0 plane (the 2R): at ``q`` and three random
    configurations (a fixed seed), asked of the robot's forward kinematics."""
    rng = np.random.default_rng(0)
    qs = [q] + [rng.uniform(-np.pi, np.pi, robot.nq) for _ in range(3)]
    return bool(all(np.abs(chain(robot, qk)[:, 2]).max() < 1e-12 for qk in qs))


def home(robot, reach, planar):
    """The default framed point (robot coordinates) and eye distance: a planar arm sweeps its
    whole disc (centre at 0.4 of the ``reach`` up, the reach at 1.05 of the half-frame), a 3-D arm
    stays nearer its base (0.3 and 0.65)."""
    height, spread = (0.4, 1.05) if planar else (0.3, 0.65)
    return up_rotation(robot).T @ [0.0, 0.0, height * reach], spread * reach / np.tan(FOV / 2)


def meshcat_coordinates(eye):
    """meshcat's camera node is y-up: the world eye (z up) in its coordinates."""
    return [float(eye[0]), float(eye[2]), float(-eye[1])]


def place(vis, robot, preset, centre, distance, lengths):
    """Shift the ``tsidedu`` node, the grid and the axes of the visualizer ``vis`` so that
    ``centre`` (robot coordinates) is at the world origin (:func:`scene_shift`), shrink the axes
    to a fifth of the shortest link (``lengths``), and put the eye at ``distance`` along
    ``preset``. Returns the shift (4 x 4) and the eye (world coordinates)."""
    eye = eye_position(preset, distance)
    root = scene_shift(robot, centre)
    vis[ROOT].set_transform(root)
    vis["/Grid"].set_transform(transform(p=root[:3, 3]))
    triad = min(1.0, 0.2 * min(lengths) / AXES_LENGTH)              # never longer than a link
    vis["/Axes"].set_transform(transform(triad * np.eye(3), root[:3, 3]))
    vis["/Cameras/default"].set_transform(np.eye(4))
    vis["/Cameras/default/rotated/<object>"].set_property("position", meshcat_coordinates(eye))
    return root, eye
