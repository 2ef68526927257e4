"""What the viewers put in a meshcat scene: arm geometry, its poses, and a server-less window.

* :class:`RecordingWindow` -- a meshcat window that keeps the scene in this process
  (meshcat's own server logic), so a scene exports as HTML without any server.
* ``Skeleton`` -- links as cylinders between the joint origins, joints as spheres
  (the 2R, any model without meshes, and the visible fallback when a mesh fails);
* ``Meshes`` -- the visual meshes of a pinocchio model through pinocchio's
  ``MeshcatVisualizer`` (the UR5 of example-robot-data);
* ``chain(robot, q)`` -- joint origins and tip (closed form for the 2R, pinocchio otherwise).
"""
from __future__ import annotations

import warnings

import numpy as np

from ..robots import Planar2R
from .server import meshcat_package

__all__ = ["RecordingWindow", "ROOT", "COLORS", "CONTROLLER_COLORS"]

ROOT = "tsidedu"
COLORS = {"link": 0x1F77B4, "joint": 0x333333, "tip": 0xD62728, "skeleton_fallback": 0xFF8C00,
          "reference": 0x555555, "actual": 0x1F77B4, "target": 0x9467BD, "wall": 0x8C8C8C}
#: one colour per controller of a comparison, matplotlib's C0, C1, ... (the plots use the same);
#: the first drives the arm, whose links are C0 too
CONTROLLER_COLORS = (0x1F77B4, 0xFF7F0E, 0x2CA02C, 0x9467BD, 0x8C564B, 0xE377C2)


class RecordingWindow:
    """A meshcat window with no server: the scene is kept in this process.

    It runs meshcat's own server-side scene logic (``ZMQWebSocketBridge.handle_zmq``)
    on each command, so :meth:`get_scene` returns exactly the HTML that the server's
    ``static_html()`` would. ``commands`` lists ``(type, path)`` of what was sent.
    """

    web_url = None

    class _Reply:
        data = b""

        def send(self, data):
            self.data = data

    def __init__(self):
        self.tree = meshcat_package().servers.tree.SceneTree()
        self.commands = []
        self.zmq_socket = self._Reply()

    def forward_to_websockets(self, frames):
        """No browser is connected."""

    def _handle(self, frames):
        meshcat_package().servers.zmqserver.ZMQWebSocketBridge.handle_zmq(self, frames)

    def send(self, command):
        import umsgpack

        data = command.lower()
        self.commands.append((data["type"], data["path"]))
        self._handle([data["type"].encode(), data["path"].encode(), umsgpack.packb(data)])

    def get_scene(self):
        self._handle([b"get_scene"])
        return self.zmq_socket.data.decode("utf-8")


# ---------------------------------------------------------------- geometry helpers
def pad3(p):
    p = np.asarray(p, dtype=float)
    return np.concatenate([p, np.zeros(p.shape[:-1] + (3 - p.shape[-1],))], axis=-1)


def transform(R=None, p=None):
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def frame_from_axis(axis, column):
    """A rotation whose ``column`` (0 = x, 1 = y) is the unit vector ``axis``."""
    a = axis / np.linalg.norm(axis)
    helper = np.eye(3)[np.argmin(np.abs(a))]
    b = np.cross(a, helper)
    b /= np.linalg.norm(b)
    c = np.cross(a, b)
    cols = [a, b, c] if column == 0 else [c, a, b]
    return np.column_stack(cols)


def tube(points, radius, sides=8):
    """A tube of ``radius`` along the polyline ``points`` (N x 3): (vertices 8N x 3, triangles 16(N-1) x 3).

    Browsers draw WebGL lines 1 px wide whatever their width, too thin for a lecture hall: a
    path is drawn as this mesh instead. Each point gets a ring of ``sides`` vertices in the plane
    normal to the path there (the frame carried along the path, so the tube does not twist).
    """
    pts = np.asarray(points, dtype=float)
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-12]
    pts = pts[keep] if keep.sum() >= 2 else pts[[0, -1]]
    tangents = np.gradient(pts, axis=0)
    lengths = np.linalg.norm(tangents, axis=1, keepdims=True)
    tangents = np.where(lengths > 1e-12, tangents / np.maximum(lengths, 1e-12), [1.0, 0.0, 0.0])   # a still tip: a ring
    normal = frame_from_axis(tangents[0], 0)[:, 1]
    angles = 2 * np.pi * np.arange(sides) / sides
    rings = []
    for t in tangents:
        normal = normal - (normal @ t) * t
        normal = normal / np.linalg.norm(normal) if np.linalg.norm(normal) > 1e-9 else frame_from_axis(t, 0)[:, 1]
        binormal = np.cross(t, normal)
        rings.append(np.outer(np.cos(angles), normal) + np.outer(np.sin(angles), binormal))
    vertices = (pts[:, None, :] + radius * np.array(rings)).reshape(-1, 3)
    k = np.arange(len(pts) - 1)[:, None] * sides
    j = np.arange(sides)[None, :]
    a, b = k + j, k + (j + 1) % sides
    faces = np.concatenate([np.stack([a, b, a + sides], -1), np.stack([b, b + sides, a + sides], -1)], axis=1)
    return vertices, faces.reshape(-1, 3)


def up_rotation(robot):
    """Rotation from robot coordinates to meshcat's world, taking -gravity to +z.

    >>> np.round(up_rotation(Planar2R()) @ [0.0, 1.0, 0.0], 12) + 0.0   # the 2R's +y goes up
    array([0., 0., 1.])
    """
    if isinstance(robot, Planar2R):
        up = np.array([0.0, 1.0, 0.0])
    else:
        g = np.array(robot.model.gravity.linear, dtype=float)
        up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
    z = np.array([0.0, 0.0, 1.0])
    axis, c = np.cross(up, z), float(up @ z)
    if np.linalg.norm(axis) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + K + K @ K / (1.0 + c)          # Rodrigues: rotates up onto z


def chain(robot, q):
    """Joint origins and tip of the arm at ``q``, robot coordinates (k x 3): ``robot.joint_positions``."""
    return np.asarray(robot.joint_positions(q), dtype=float)


class Skeleton:
    """Links as cylinders between consecutive points of ``robot.joint_positions``, joints as
    spheres (any robot); ``node`` is where it hangs in the scene, ``opacity`` < 1 and
    ``thickness`` < 1 for a ghost arm (thinner, so it never shares a surface with the arm)."""

    def __init__(self, robot, q, color, node=f"{ROOT}/robot", opacity=1.0, thickness=1.0):
        self.robot, self.color, self.node, self.opacity = robot, color, node, opacity
        self.thickness = thickness
        points = chain(robot, q)
        self.segments = [(i - 1, i) for i in range(1, len(points))
                         if np.linalg.norm(points[i] - points[i - 1]) > 1e-9]
        self.lengths = [float(np.linalg.norm(points[b] - points[a])) for a, b in self.segments]
        self.joints = list(range(1, len(points) - 1))
        self.reach = float(sum(self.lengths))

    def load(self, vis):
        import meshcat.geometry as mg

        radius = 0.025 * self.thickness * self.reach
        ghost = {"opacity": self.opacity, "transparent": True} if self.opacity < 1 else {}
        link = mg.MeshPhongMaterial(color=self.color, **ghost)
        joint = mg.MeshPhongMaterial(color=COLORS["joint"] if not ghost else self.color, **ghost)
        for k, length in enumerate(self.lengths):
            vis[f"{self.node}/link{k}"].set_object(mg.Cylinder(length, radius), link)
        for j in self.joints:
            vis[f"{self.node}/joint{j}"].set_object(mg.Sphere(1.6 * radius), joint)

    def poses(self, q, points):
        out = {}
        for k, (a, b) in enumerate(self.segments):
            out[f"{self.node}/link{k}"] = transform(frame_from_axis(points[b] - points[a], 1),
                                                      0.5 * (points[a] + points[b]))
        for j in self.joints:
            out[f"{self.node}/joint{j}"] = transform(p=points[j])
        return out


class Meshes:
    """The robot's visual meshes through pinocchio's ``MeshcatVisualizer``."""

    def __init__(self, robot):
        from pinocchio.visualize import MeshcatVisualizer

        self.robot = robot
        self.viz = MeshcatVisualizer(robot.model, None, robot.visual_model)

    def load(self, vis):
        """Send every mesh; return the names of the geometry objects that failed to load."""
        self.viz.initViewer(viewer=vis)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.viz.loadViewerModel(rootNodeName=f"{ROOT}/robot")
        messages = [str(w.message) for w in caught]
        return [g.name for g in self.robot.visual_model.geometryObjects
                if any(g.name in m for m in messages)]

    def poses(self, q, points):
        import pinocchio as pin

        viz = self.viz
        pin.forwardKinematics(viz.model, viz.data, q)
        pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
        return {f"{ROOT}/robot/visuals/{g.name}":
                viz.visual_data.oMg[i].homogeneous @ np.diag(np.append(g.meshScale, 1.0))
                for i, g in enumerate(viz.visual_model.geometryObjects)}


def has_meshes(robot):
    """True when the robot brings visual meshes (``robot.visual_model``, None on the 2R)."""
    model = getattr(robot, "visual_model", None)
    return model is not None and model.ngeoms > 0
