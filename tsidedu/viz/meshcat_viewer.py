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

A :class:`Viewer` holds the scene's state (pose, motion, title, targets) and composes three
modules: :mod:`.drawing` (tip, paths, targets, walls, ghost arms), :mod:`.camera` (where the
scene and the eye go) and :mod:`.recording` (the HTML page).
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from .._checks import as_array, as_positive, as_vector
from ..robots import PinRobot, Planar2R
from . import recording
from .camera import (
    ASPECT,
    CAMERA_PRESETS,
    eye_position,
    fit_distances,
    home,
    is_planar,
    meshcat_coordinates,
    place,
)
from .drawing import draw_frame, draw_ghosts, draw_path, draw_tip, draw_wall
from .scene import (
    COLORS,
    CONTROLLER_COLORS,
    ROOT,
    Meshes,
    RecordingWindow,
    Skeleton,
    chain,
    has_meshes,
    pad3,
    transform,
)
from .server import get_server, headless, meshcat_package

__all__ = ["viewer", "Viewer", "NullViewer", "CAMERA_PRESETS"]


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
        draw_tip(self.vis, self._skeleton.reach)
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
        ghosts = draw_ghosts(self.vis, self.robot, self.q, len(logs) - 1)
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

    def set_title(self, title, caption=None):
        """A page title and a caption (what is compared) shown over the recording (:meth:`html`)."""
        if not isinstance(title, str) or (caption is not None and not isinstance(caption, str)):
            raise ValueError(f"title and caption must be text, got {type(title).__name__} "
                             f"and {type(caption).__name__}")
        self.title, self.caption = title, caption

    def show_path(self, points, name="reference", color=None):
        """Draw a tube through tip positions ``points`` (N x 2 or N x 3, robot coordinates) in
        ``color`` (default: the colour of ``name``, else the reference's grey)."""
        color = COLORS.get(name, COLORS["reference"]) if color is None else color
        draw_path(self.vis, points, name, color, self._skeleton.reach)

    def show_frame(self, pose, name="target", scale=None):
        """Draw a target frame: ``pose`` is a 4 x 4 transform or a 2/3-vector position;
        :meth:`frame` keeps it in view."""
        scale = 0.1 * self._skeleton.reach if scale is None else as_positive(scale, "scale")
        self.marks[name] = draw_frame(self.vis, pose, name, scale)

    def show_wall(self, wall, name="wall", size=None):
        """Draw a :class:`tsidedu.contact.SpringWall` (a line for the 2R, a plane for the 6R) as a thin slab."""
        reach = self._skeleton.reach
        draw_wall(self.vis, wall, name, 1.5 * reach if size is None else size, reach)

    def set_camera(self, preset=None, target=None, distance=None):
        """Point the camera at the arm: ``preset`` "front" (default for the 2R), "iso" (default
        for 3-D arms), "side" or "top"; ``target`` the framed point (robot coordinates);
        ``distance`` of the eye. meshcat's orbit controls turn about the world origin,
        so the robot, grid and axes are shifted to put ``target`` there (:func:`.camera.place`).
        """
        planar = is_planar(self.robot, self.q)
        preset = ("front" if planar else "iso") if preset is None else preset
        if preset not in CAMERA_PRESETS:
            raise ValueError(f"preset must be one of {sorted(CAMERA_PRESETS)}, got {preset!r}")
        centre, default = home(self.robot, self._skeleton.reach, planar)
        centre = centre if target is None else pad3(_coordinates(target, "target"))
        distance = default if distance is None else as_positive(distance, "distance")
        self.root, self.camera_position = place(self.vis, self.robot, preset, centre, distance,
                                                self._skeleton.lengths)
        self.preset, self.framing = preset, None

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
        distances = fit_distances(self.to_world(pts), self.preset, fill)
        self.set_camera(self.preset, target=centre, distance=distances[ASPECT])
        self.framing = [(aspect, meshcat_coordinates(eye_position(self.preset, d))) for aspect, d in distances.items()]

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
        recording.write("", path)                       # a bad path fails before the page is built
        return recording.write(self.html(loop=loop), path)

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
