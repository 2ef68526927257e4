"""Camera framing for the meshcat views: where the eye goes so that a motion fills the view.

meshcat's default camera is a perspective camera with a 75 deg vertical field of view whose
orbit controls turn about the world origin; the viewers therefore shift the robot so that
the framed point sits at the origin (:func:`scene_shift`) and put the eye on a preset
direction (:data:`CAMERA_PRESETS`) at the distance where the farthest point of the motion
reaches a share of the half-frame (:func:`fit_distance`) on a 4:3 viewport (:data:`ASPECT`;
notebook iframes and screens are wider). A recording also carries the distances for narrower
viewports (:data:`ASPECTS`, down to a phone held upright), which its page picks on load.
"""
from __future__ import annotations

import numpy as np

from .scene import transform, up_rotation

__all__ = ["CAMERA_PRESETS", "FOV", "ASPECT", "ASPECTS", "eye_position", "extent", "fit_distance", "scene_shift"]

#: eye directions (world, z up) of the camera presets; the camera looks at the framed point
CAMERA_PRESETS = {"front": (0.0, -1.0, 0.25), "iso": (1.0, -1.0, 0.75),
                  "side": (1.0, 0.0, 0.25), "top": (0.0, -0.05, 1.0)}
FOV = np.deg2rad(75.0)                  # meshcat's default perspective camera (vertical field of view)
#: width / height of the viewport a view is framed for (notebook iframes and screens are wider)
ASPECT = 4 / 3
#: the narrower viewports a recording is also framed for, down to a phone upright (390 x 844 CSS px)
ASPECTS = (ASPECT, 1.0, 0.75, 0.6, 390 / 844, 0.35)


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
