"""meshcat views of the course arms: the 2R as simple geometry, the UR5 with its meshes.

:func:`viewer` returns a :class:`Viewer` on the process's meshcat server
(:mod:`tsidedu.viz.server`, 127.0.0.1) or, when grading or in headless tests, a
:class:`NullViewer` with the same methods that starts nothing and only records.

Scene layout (meshcat paths below ``/meshcat``)::

    tsidedu                 robot coordinates -> meshcat's z-up world (the 2R's +y goes up)
    tsidedu/robot/...       links (cylinders), joints (spheres) or pinocchio meshes
    tsidedu/tip             tip marker
    tsidedu/paths/NAME      lines (reference and actual tip paths)
    tsidedu/targets/NAME    target frames
    tsidedu/env/NAME        walls / planes of the force lectures

A recording (``play``) is a meshcat animation, played by the browser at real speed
and embedded by :meth:`Viewer.save_html` in a self-contained HTML file.
"""
from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np

from .._checks import as_array, as_positive, as_vector
from ..robots import PinRobot, Planar2R
from . import recording
from .camera import ASPECT, ASPECTS, CAMERA_PRESETS, FOV, eye_position, fit_distance, scene_shift
from .scene import (
    COLORS,
    CONTROLLER_COLORS,
    ROOT,
    Meshes,
    RecordingWindow,
    Skeleton,
    chain,
    frame_from_axis,
    has_meshes,
    pad3,
    transform,
    tube,
    up_rotation,
)
from .server import get_server, headless, meshcat_package

__all__ = ["viewer", "Viewer", "NullViewer", "CAMERA_PRESETS"]

#: radius of a drawn tip path, a share of the arm's reach (>= 3 px when the motion fills a 1080p screen)
PATH_RADIUS = 0.004
AXES_LENGTH = 0.5                       # meshcat's world axes helper (three.js AxesHelper(0.5))


# ---------------------------------------------------------------- viewers
class Viewer:
    """A robot in meshcat: ``display(q)``, ``play(log)``, paths, targets, walls, camera, HTML export.

    Parameters
    ----------
    robot : Planar2R or PinRobot (e.g. ``PinRobot.planar2r()``, ``PinRobot.ur5()``).
    window : None (the process's meshcat server on ``host``, started once and reused) or a
        meshcat window such as :class:`RecordingWindow` (no server).
    host : interface of the server, "127.0.0.1" unless asked otherwise explicitly.
    geometry : "auto" (meshes when the model has them, else links and joints),
        "meshes" or "skeleton". A mesh that does not load is reported and the arm is
        completed with the (orange) skeleton.
    q0 : configuration displayed first (default zeros).

    >>> from tsidedu.robots import Planar2R
    >>> from tsidedu.sim import simulate
    >>> arm = Planar2R()
    >>> v = Viewer(arm, window=RecordingWindow())        # no server: the scene stays in-process
    >>> v.display([0.3, -0.6])
    >>> sorted({path for kind, path in v.window.commands if kind == "set_object"})[:2]
    ['/meshcat/tsidedu/robot/joint1', '/meshcat/tsidedu/robot/link0']
    >>> log = simulate(arm, lambda t, q, dq: arm.g(q), [0.3, 0.2], [0.0, 0.0], T=1.0, dt=0.01)
    >>> v.play(log, fps=10)                               # 11 frames; returns at once without a server
    >>> page = v.html()                                   # everything inlined, nothing fetched
    >>> 'name="viewport"' in page and "http" not in page.split("<script>")[0]
    True
    """

    live = True

    def __init__(self, robot, window=None, host="127.0.0.1", geometry="auto", q0=None):
        meshcat = meshcat_package()
        q0 = _checked_options(robot, geometry, q0)
        self.robot = robot
        self.server = get_server(host) if window is None else None
        self.vis = self.server.visualizer if window is None else meshcat.Visualizer(window=window)
        self.window = self.vis.window
        self.live = window is None
        self._animation = None
        self.title, self.caption, self.legend = None, None, []
        self.marks = {}                 # target frames shown: origin and axis tips, framed with the motion
        self.in_panel = False           # a slider panel shows the live view (widgets.GainSliders)
        self.q = q0
        self.failed_meshes = []
        self.view = self.server.claim(getattr(robot, "name", type(robot).__name__)) if self.live else None
        self.vis[ROOT].delete()
        self._skeleton = Skeleton(robot, self.q, COLORS["link"])
        use_meshes = geometry == "meshes" or (geometry == "auto" and has_meshes(robot))
        self.parts = []
        if use_meshes:
            self.parts.append(Meshes(robot))
            self.failed_meshes = self.parts[0].load(self.vis)
        if self.failed_meshes:
            warnings.warn(f"meshcat could not load the meshes {self.failed_meshes}: "
                          "the arm is completed with its skeleton (orange links)", stacklevel=2)
            self.parts.append(Skeleton(robot, self.q, COLORS["skeleton_fallback"]))
        elif not use_meshes:
            self.parts.append(self._skeleton)
        for part in self.parts:
            if isinstance(part, Skeleton):
                part.load(self.vis)
        self._load_tip()
        self.set_camera()
        self.display(self.q)

    def __repr__(self):
        where = self.url if self.live else "no server"
        return f"{type(self).__name__}({self.robot!r}, {where})"

    @property
    def url(self):
        """This viewer's page (None without a server): the scene, or, once a later viewer has
        taken the server over, a notice saying so (:meth:`MeshcatServer.claim
        <tsidedu.viz.server.MeshcatServer.claim>`)."""
        return self.view

    def _q(self, q):
        return as_vector(q, "q", self.robot.nq)

    def wait_for_browser(self, timeout=20.0):
        """Wait until a browser shows the live page (True) or ``timeout`` s passed (False; always
        False without a server)."""
        return self.live and self.server.wait_for_clients(timeout)

    def _load_tip(self):
        import meshcat.geometry as mg

        self.vis[f"{ROOT}/tip"].set_object(mg.Sphere(0.02 * self._skeleton.reach),
                                            mg.MeshPhongMaterial(color=COLORS["tip"]))

    def poses(self, q):
        """Transform (4 x 4, relative to the ``tsidedu`` node) of every moving node at ``q``."""
        q = self._q(q)
        points = chain(self.robot, q)
        out = {f"{ROOT}/tip": transform(p=points[-1])}
        for part in self.parts:
            out.update(part.poses(q, points))
        return out

    def display(self, q):
        """Show the arm at configuration ``q`` (its forward kinematics); a motion played before
        is dropped, so a page opened later shows this pose too."""
        import meshcat.animation as ma

        self.q = self._q(q)
        if self._animation is not None:
            self._animation = None
            self.vis[f"{ROOT}/ghosts"].delete()
            self.vis.set_animation(ma.Animation(), play=False)
        self._set_poses(self.poses(self.q))

    def _set_poses(self, poses):
        for path, T in poses.items():
            self.vis[path].set_transform(T)

    def _frames(self, log, speed, fps):
        if not (hasattr(log, "t") and hasattr(log, "q")):
            raise ValueError(f"log must be a simulation log with t and q (tsidedu.sim.simulate), "
                             f"got {type(log).__name__}")
        t = np.asarray(log.t, dtype=float)
        q = np.asarray(log.q, dtype=float)
        if t.ndim != 1 or t.size < 1 or q.shape != (t.size, self.robot.nq):
            raise ValueError(f"log must have t (N,) and q (N, {self.robot.nq}), got {t.shape} and {q.shape}")
        speed, fps = as_positive(speed, "speed"), max(1, int(round(as_positive(fps, "fps"))))
        n = int(np.floor((t[-1] - t[0]) / speed * fps + 1e-9)) + 1
        idx = np.searchsorted(t, t[0] + np.arange(n) * speed / fps - 1e-12).clip(0, t.size - 1)
        return q[idx], fps

    def play(self, log, speed=1.0, fps=30, wait=None, path=True, frame=True):
        """Play a simulation log (``t``, ``q``) at real time times ``speed``; ``log`` may be a
        dict ``{label: log}`` to compare controllers side by side: the first drives the arm,
        each other one a translucent ghost arm in its own colour (matplotlib's C1, C2, ...,
        as in the plots), all in one animation, with a legend in the recording.

        The motion is sent as a meshcat animation (the browser plays it at real speed,
        with play/pause/time controls), kept for :meth:`save_html`; ``path=True``
        also draws each tip path in its controller's colour; ``frame=True`` points the
        camera at the swept volume of every configuration played (:meth:`frame`).
        ``wait`` (default: when a server runs) blocks for the duration of the motion.
        """
        import meshcat.animation as ma

        logs = dict(log) if isinstance(log, dict) else {"": log}
        if not logs:
            raise ValueError("log must be a simulation log or a non-empty dict {label: log}")
        frames = {label: self._frames(one, speed, fps) for label, one in logs.items()}
        fps = next(iter(frames.values()))[1]
        ghosts = self._ghosts(len(logs) - 1)
        n = max(len(q) for q, _ in frames.values())
        anim = ma.Animation(default_framerate=fps)
        for k in range(n):
            with anim.at_frame(self.vis, k) as at:
                for node, T in self._frame_poses(frames, ghosts, k).items():
                    at[node].set_transform(T)
        self._set_poses(self._frame_poses(frames, ghosts, 0))      # a page opened later starts here
        self._animation = anim
        arm = "tip path; the arm in its own colours" if isinstance(self.parts[0], Meshes) else "arm and tip path"
        self.legend = [(label or "actual", CONTROLLER_COLORS[j % len(CONTROLLER_COLORS)],
                        "ghost arm and tip path" if j else arm) for j, label in enumerate(logs)]
        if path:
            for j, one in enumerate(logs.values()):
                tips = [chain(self.robot, q)[-1] for q in np.asarray(one.q)]
                self.show_path(tips, "actual" if j == 0 else f"ghost{j}",
                               color=CONTROLLER_COLORS[j % len(CONTROLLER_COLORS)])
        if frame:
            self.frame(np.vstack([np.asarray(one.q, dtype=float)[:: max(1, len(one.q) // 60)]
                                  for one in logs.values()]))
        self.q = next(iter(frames.values()))[0][0]
        self.vis.set_animation(anim, play=True, repetitions=1)
        if self.live if wait is None else wait:
            time.sleep((n - 1) / fps)

    def _frame_poses(self, frames, ghosts, k):
        """Poses of the arm and of every ghost at frame ``k`` (a shorter log holds its last frame)."""
        out = {}
        for j, (q, _) in enumerate(frames.values()):
            qk = q[min(k, len(q) - 1)]
            out.update(self.poses(qk) if j == 0 else ghosts[j - 1].poses(qk, chain(self.robot, qk)))
        return out

    def _ghosts(self, count):
        """``count`` translucent skeleton arms below ``tsidedu/ghosts/k`` (k = 1, 2, ...)."""
        self.vis[f"{ROOT}/ghosts"].delete()
        ghosts = []
        for k in range(1, count + 1):
            ghost = Skeleton(self.robot, self.q, CONTROLLER_COLORS[k % len(CONTROLLER_COLORS)],
                             node=f"{ROOT}/ghosts/{k}", opacity=0.55, thickness=0.7)   # inside the arm where they meet
            ghost.load(self.vis)
            ghosts.append(ghost)
        return ghosts

    def set_title(self, title, caption=None):
        """A page title and a caption (what is compared) shown over the recording (:meth:`html`)."""
        if not isinstance(title, str) or (caption is not None and not isinstance(caption, str)):
            raise ValueError(f"title and caption must be text, got {type(title).__name__} "
                             f"and {type(caption).__name__}")
        self.title, self.caption = title, caption

    def show_path(self, points, name="reference", color=None):
        """Draw a polyline through tip positions ``points`` (N x 2 or N x 3, robot coordinates)."""
        import meshcat.geometry as mg

        pts = as_array(points, "points")
        if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) < 2:
            raise ValueError(f"points must be a finite N x 2 or N x 3 array with N >= 2, got shape {pts.shape}")
        color = COLORS.get(name, COLORS["reference"]) if color is None else color
        vertices, faces = tube(pad3(pts), PATH_RADIUS * self._skeleton.reach)
        self.vis[f"{ROOT}/paths/{name}"].set_object(      # unlit: drawn in the legend's colour
            mg.TriangularMeshGeometry(vertices, faces), mg.MeshBasicMaterial(color=color))

    def show_frame(self, pose, name="target", scale=None):
        """Draw a target frame: ``pose`` is a 4 x 4 transform or a 2/3-vector position."""
        import meshcat.geometry as mg

        pose = as_array(pose, "pose")
        if pose.shape not in ((4, 4), (2,), (3,)):
            raise ValueError(f"pose must be a finite 4 x 4 transform or a 2- or 3-vector, got shape {pose.shape}")
        T = pose if pose.shape == (4, 4) else transform(p=pad3(pose))
        scale = 0.1 * self._skeleton.reach if scale is None else as_positive(scale, "scale")
        node = self.vis[f"{ROOT}/targets/{name}"]
        node["axes"].set_object(mg.triad(scale))
        node["ball"].set_object(mg.Sphere(0.15 * scale),
                                mg.MeshPhongMaterial(color=COLORS["target"], opacity=0.6, transparent=True))
        node.set_transform(T)
        self.marks[name] = (T[:3, :3] @ (scale * np.vstack([np.zeros(3), np.eye(3)])).T).T + T[:3, 3]

    def show_wall(self, wall, name="wall", size=None):
        """Draw a :class:`tsidedu.sim.SpringWall` (a line for the 2R, a plane for the 6R) as a thin slab."""
        import meshcat.geometry as mg

        if not (hasattr(wall, "normal") and hasattr(wall, "point")):
            raise ValueError(f"wall must be a tsidedu.sim.SpringWall (with normal and point), "
                             f"got {type(wall).__name__}")
        size = 1.5 * self._skeleton.reach if size is None else as_positive(size, "size")
        n, p = pad3(wall.normal), pad3(wall.point)
        thickness = 0.01 * self._skeleton.reach
        self.vis[f"{ROOT}/env/{name}"].set_object(
            mg.Box([thickness, size, size]),
            mg.MeshPhongMaterial(color=COLORS["wall"], opacity=0.5, transparent=True))
        self.vis[f"{ROOT}/env/{name}"].set_transform(transform(frame_from_axis(n, 0), p - 0.5 * thickness * n))

    def set_camera(self, preset=None, target=None, distance=None):
        """Point the camera at the arm: ``preset`` "front" (default for the 2R), "iso" (default
        for 3-D arms), "side" or "top"; ``target`` the framed point (robot coordinates);
        ``distance`` of the eye. meshcat's orbit controls turn about the world origin,
        so the robot, grid and axes are shifted to put ``target`` there (:mod:`.camera`).
        """
        planar = self._planar()
        preset = ("front" if planar else "iso") if preset is None else preset
        if preset not in CAMERA_PRESETS:
            raise ValueError(f"preset must be one of {sorted(CAMERA_PRESETS)}, got {preset!r}")
        R = up_rotation(self.robot)
        reach = self._skeleton.reach        # a planar arm sweeps its whole disc, a 3-D arm stays nearer its base
        height, spread = (0.4, 1.05) if planar else (0.3, 0.65)
        centre = R.T @ [0.0, 0.0, height * reach] if target is None else pad3(_coordinates(target, "target"))
        distance = spread * reach / np.tan(FOV / 2) if distance is None else as_positive(distance, "distance")
        self.root = scene_shift(self.robot, centre)
        self.vis[ROOT].set_transform(self.root)
        self.vis["/Grid"].set_transform(transform(p=self.root[:3, 3]))
        triad = min(1.0, 0.2 * min(self._skeleton.lengths) / AXES_LENGTH)   # never longer than a link
        self.vis["/Axes"].set_transform(transform(triad * np.eye(3), self.root[:3, 3]))
        self.preset = preset
        self.camera_position = eye_position(preset, distance)
        self.framing = None
        self.vis["/Cameras/default"].set_transform(np.eye(4))
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", _camera_coordinates(
            self.camera_position))

    def _planar(self):
        """True when the arm's points stay in the z = 0 plane (the 2R), asked of the robot."""
        rng = np.random.default_rng(0)
        qs = [self.q] + [rng.uniform(-np.pi, np.pi, self.robot.nq) for _ in range(3)]
        return bool(all(np.abs(chain(self.robot, q)[:, 2]).max() < 1e-12 for q in qs))

    def frame(self, qs, points=None, preset=None, fill=0.85):
        """Fit the camera to the swept volume of configurations ``qs`` (N x nq; every joint
        origin and tip), the target frames shown and extra ``points`` (robot coordinates): the box of all of them is
        centred and the eye moved along the ``preset`` direction until the farthest point
        reaches ``fill`` of the half-frame (the taller of width and height, a 4:3 viewport).
        A recording (:meth:`html`) also carries the distances for narrower viewports, down to a
        phone held upright (:data:`tsidedu.viz.camera.ASPECTS`).
        """
        qs = np.atleast_2d(as_array(qs, "qs"))
        if qs.shape[1] != self.robot.nq:
            raise ValueError(f"qs must hold configurations of {self.robot.nq} joints, got shape {qs.shape}")
        pts = np.vstack([chain(self.robot, q) for q in qs] + list(self.marks.values())
                        + ([] if points is None else [pad3(np.atleast_2d(_coordinates(points, "points")))]))
        centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        self.set_camera(preset, target=centre, distance=1.0)
        world = self.to_world(pts)
        distances = {aspect: fit_distance(world, self.preset, fill, aspect) for aspect in ASPECTS}
        self.set_camera(self.preset, target=centre, distance=distances[ASPECT])
        self.framing = [(aspect, _camera_coordinates(eye_position(self.preset, d))) for aspect, d in distances.items()]

    def to_world(self, points):
        """meshcat world coordinates of robot-frame ``points`` (N x 2 or N x 3); the camera
        is at ``camera_position`` and looks at the world origin."""
        pts = pad3(np.atleast_2d(_coordinates(points, "points")))
        return pts @ self.root[:3, :3].T + self.root[:3, 3]

    def html(self, loop=True):
        """The scene and the last recording as one self-contained HTML page (:func:`.recording.page`)."""
        if self._animation is not None:
            self.vis.set_animation(self._animation, play=True, repetitions=1_000_000 if loop else 1)
        return recording.page(self.vis.static_html(), self.title, self.caption, self.legend,
                              COLORS["reference"], self.framing)

    def save_html(self, path, loop=True):
        """Write :meth:`html` to ``path`` (folders created); it opens offline from file://."""
        if not isinstance(path, (str, os.PathLike)):
            raise ValueError(f"path must be a file name (str or pathlib.Path), got {type(path).__name__}")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.html(loop=loop), encoding="utf-8")
        return path

    def show(self, height=400):
        """The live viewer as a notebook cell output (an iframe on the server's page); once a
        slider panel (:func:`tsidedu.viz.gain_sliders`) shows it, a line saying so instead of a
        second view of the same scene."""
        from IPython.display import HTML

        height = as_positive(height, "height")
        if self.in_panel:
            return HTML("<p><em>The 3-D view of this viewer is in its slider panel.</em></p>")
        return HTML(self._repr_html_(height))

    def _repr_html_(self, height=400):
        return (f'<div style="height: {int(height)}px; width: 100%; resize: both; overflow: hidden">'
                f'<iframe class="tsidedu-meshcat" src="{self.url}" '
                'style="width: 100%; height: 100%; border: none"></iframe></div>')

    def clear(self):
        """Remove everything this viewer drew."""
        self.vis[ROOT].delete()
        self.marks = {}


def _camera_coordinates(eye):
    """meshcat's camera node is y-up: the world eye (z up) in its coordinates."""
    return [float(eye[0]), float(eye[2]), float(-eye[1])]


def _checked_options(robot, geometry, q0):
    """The checked initial configuration; the same checks for :class:`Viewer` and :class:`NullViewer`."""
    if not isinstance(robot, (Planar2R, PinRobot)):
        raise ValueError(f"robot must be a Planar2R or a PinRobot, got {type(robot).__name__}")
    if geometry not in ("auto", "meshes", "skeleton"):
        raise ValueError(f"geometry must be 'auto', 'meshes' or 'skeleton', got {geometry!r}")
    if geometry == "meshes" and not has_meshes(robot):
        raise ValueError("geometry='meshes' needs a PinRobot with a visual model (e.g. PinRobot.ur5())")
    return np.zeros(robot.nq) if q0 is None else as_vector(q0, "q0", robot.nq)


def _coordinates(x, name):
    """Finite robot-frame point(s): the last axis has 2 (planar arm) or 3 entries."""
    a = as_array(x, name)
    if a.ndim == 0 or a.shape[-1] not in (2, 3):
        raise ValueError(f"{name} must hold 2-D or 3-D points (a last axis of 2 or 3), got shape {a.shape}")
    return a


_RECORDED = ("display", "play", "show_path", "show_frame", "show_wall", "set_camera", "frame",
             "set_title", "clear")


class NullViewer:
    """The viewer used when grading or in headless runs: no server, no process, no port.

    It has the methods of :class:`Viewer`; each call is only recorded in ``calls``
    (``(name, args, kwargs)``) and :meth:`save_html` :meth:`replay`-s them into a
    server-less :class:`Viewer` on a :class:`RecordingWindow`, so recordings still export.

    >>> from tsidedu.robots import Planar2R
    >>> v = NullViewer(Planar2R())
    >>> v.display([0.1, 0.2]); v.url is None, [c[0] for c in v.calls]
    (True, ['display'])
    """

    live = False
    url = None
    server = None

    def __init__(self, robot, **options):
        _checked_options(robot, options.get("geometry", "auto"), options.get("q0"))
        self.robot = robot
        self.options = options
        self.calls = []

    def __repr__(self):
        return f"NullViewer({self.robot!r}, {len(self.calls)} calls recorded)"

    def replay(self):
        """A server-less :class:`Viewer` (on a :class:`RecordingWindow`) after the recorded calls."""
        v = Viewer(self.robot, window=RecordingWindow(), **self.options)
        for name, args, kwargs in self.calls:
            getattr(v, name)(*args, **kwargs)
        return v

    def html(self, loop=True):
        return self.replay().html(loop=loop)

    def save_html(self, path, loop=True):
        return self.replay().save_html(path, loop=loop)

    def show(self, height=400):
        from IPython.display import HTML

        return HTML(self._repr_html_())

    def wait_for_browser(self, timeout=20.0):
        """No server, no browser: False at once."""
        return False

    def _repr_html_(self, height=None):
        return "<p><em>meshcat viewer off (grading or headless run): nothing to show.</em></p>"


def _recorder(name):
    def record(self, *args, **kwargs):
        if name == "play":
            kwargs.setdefault("wait", False)
        self.calls.append((name, args, kwargs))

    record.__name__ = name
    record.__doc__ = f"Record a call to :meth:`Viewer.{name}` (no server)."
    return record


for _name in _RECORDED:
    setattr(NullViewer, _name, _recorder(_name))


def viewer(robot, host="127.0.0.1", geometry="auto", q0=None):
    """A meshcat viewer of ``robot``: :class:`Viewer` on the shared server, or a
    :class:`NullViewer` when :func:`tsidedu.viz.headless` (grading, headless tests).

    >>> import os
    >>> from unittest import mock
    >>> from tsidedu.robots import Planar2R
    >>> with mock.patch.dict(os.environ, {"NBGRADER_EXECUTION": "autograde"}):
    ...     type(viewer(Planar2R())).__name__
    'NullViewer'
    """
    if headless():
        return NullViewer(robot, geometry=geometry, q0=q0)
    return Viewer(robot, host=host, geometry=geometry, q0=q0)
