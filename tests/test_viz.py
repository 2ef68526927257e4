"""tsidedu.viz and tsidedu.demos without a browser: null viewer, scene content, plots, sliders, demos."""
import re
import time
from unittest import mock

import matplotlib.legend
import numpy as np
import psutil
import pytest
import umsgpack
from matplotlib.backends.backend_agg import FigureCanvasAgg
from PIL import Image

import tsidedu.viz.server as server_mod
from tsidedu import demos, viz
from tsidedu.cli import main
from tsidedu.contact import SpringWall
from tsidedu.response import step_response
from tsidedu.robots import PinRobot, Planar2R
from tsidedu.sim import SimLog, simulate
from tsidedu.viz import NullViewer, RecordingWindow, Viewer, recording

find_node = server_mod.meshcat_package().servers.tree.find_node
# URLs allowed in an exported page: XML namespace names inside three.js, never fetched
NAMESPACES = {"http://www.w3.org/1999/xhtml"}


def _log(robot, T=1.0, dt=1e-2, q0=None):
    q0 = np.zeros(robot.nq) if q0 is None else np.asarray(q0, dtype=float)
    return simulate(robot, lambda t, q, v: robot.g(q), q0, np.zeros(robot.nv), T, dt)


def assert_self_contained(html):
    """No script/link/img fetched from the network, only namespace names as http(s) strings."""
    assert "<script" in html and "handle_command_bytearray" in html
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", html, re.I)
    assert not re.search(r"""(import|fetch)\s*\(\s*["']https?://""", html, re.I)
    assert not re.search(r"""url\(\s*["']?https?://""", html, re.I)
    assert set(re.findall(r"https?://[^\s\"'<>)]+", html)) <= NAMESPACES


def _children():
    return {p.pid for p in psutil.Process().children(recursive=True)}


def _listening():
    return {c.laddr for c in psutil.Process().net_connections("inet") if c.status == psutil.CONN_LISTEN}


def _node(window, path):
    return find_node(window.tree, [p for p in path.split("/") if p])


def _matrix(node):
    return np.array(umsgpack.unpackb(node.transform)["matrix"]).reshape(4, 4).T


# ---------------------------------------------------------------- null viewer, headless mode
@pytest.mark.parametrize("env", [{"NBGRADER_EXECUTION": "autograde"}, {"TSIDEDU_HEADLESS": "1"}])
def test_null_viewer_starts_no_server(monkeypatch, tmp_path, env, arm2r):
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    monkeypatch.delenv("TSIDEDU_HEADLESS", raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    before_children, before_ports = _children(), _listening()
    v = viz.viewer(arm2r)
    v.display([0.1, 0.2])
    v.play(_log(arm2r))
    assert isinstance(v, NullViewer) and v.url is None
    assert [c[0] for c in v.calls] == ["display", "play"]
    assert v.calls[1][2]["wait"] is False                    # never sleeps
    assert server_mod._SERVERS == {}
    html = v.save_html(tmp_path / "rec.html").read_text()    # the recording still exports
    assert_self_contained(html)
    assert _children() == before_children and _listening() == before_ports
    assert "off" in v._repr_html_()


def test_headless_flags(monkeypatch):
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    for value, expected in [("1", True), ("true", True), ("yes", True), ("0", False), ("", False)]:
        monkeypatch.setenv("TSIDEDU_HEADLESS", value)
        assert viz.headless() is expected
    monkeypatch.setenv("NBGRADER_EXECUTION", "validate")
    assert viz.headless()


@pytest.mark.slow
@pytest.mark.parametrize("env", [{"TSIDEDU_HEADLESS": "1", "DISPLAY": ":0"}, {}])
def test_plots_never_block_without_display(env):
    """A GUI backend asked for (MPLBACKEND=TkAgg) gives way to Agg when headless or without a display."""
    import os
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "TSIDEDU_HEADLESS")}
    code = "import tsidedu.viz, matplotlib; print(matplotlib.get_backend().lower())"
    out = subprocess.run([sys.executable, "-c", code], env={**base, "MPLBACKEND": "TkAgg", **env},
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "agg"


# ---------------------------------------------------------------- scene content
def test_2r_scene_follows_closed_form_and_pinocchio(arm2r, pin2r):
    q = np.array([0.7, -1.1])
    closed = Viewer(arm2r, window=RecordingWindow())
    pinned = Viewer(pin2r, window=RecordingWindow())
    a, b = closed.poses(q), pinned.poses(q)
    assert a.keys() == b.keys()
    for path in a:
        assert np.allclose(a[path], b[path], atol=1e-12), path
    tip = a["tsidedu/tip"][:3, 3]
    assert np.allclose(tip[:2], arm2r.fk(q)) and tip[2] == 0.0
    elbow = arm2r.l1 * np.array([np.cos(q[0]), np.sin(q[0])])
    link1 = a["tsidedu/robot/link1"]                         # the forearm cylinder (its axis is y)
    assert np.allclose(link1[:2, 3], 0.5 * (elbow + arm2r.fk(q)))
    assert np.allclose(link1[:2, 1], (arm2r.fk(q) - elbow) / arm2r.l2)


def test_a_tube_rings_each_point_at_its_radius_even_where_the_tip_stands_still():
    from tsidedu.viz.scene import tube

    for points in ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]], [[0.3, 0.2, 0.0]] * 5):
        vertices, faces = tube(np.array(points), 0.01)
        centres = np.unique(np.array(points), axis=0) if len(set(map(tuple, points))) == 1 else np.array(points)
        rings = vertices.reshape(-1, 8, 3)
        assert np.isfinite(vertices).all() and faces.max() < len(vertices)
        assert np.allclose(np.linalg.norm(rings - rings.mean(axis=1, keepdims=True), axis=2), 0.01)
        assert np.allclose(rings.mean(axis=1)[: len(centres)], centres)


def test_2r_up_is_meshcat_up_and_camera_target_at_origin(arm2r):
    v = Viewer(arm2r, window=RecordingWindow())
    v.set_camera("front", target=[0.0, 1.0])
    root = _matrix(_node(v.window, "/meshcat/tsidedu"))
    assert np.allclose(root[:3, :3] @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])     # gravity -y points down
    assert np.allclose(root @ [0.0, 1.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0])   # target at the orbit centre
    assert np.allclose(_matrix(_node(v.window, "/Grid"))[:3, 3], root[:3, 3])
    with pytest.raises(ValueError, match="preset"):
        v.set_camera("diagonal")


def _in_view(v, points, aspect=4 / 3):
    """True where ``points`` (robot coordinates) are inside the camera's view frustum
    (meshcat's 75 deg vertical field of view, a 4:3 viewport)."""
    root = _matrix(_node(v.window, "/meshcat/tsidedu"))
    props = _node(v.window, "/Cameras/default/rotated/<object>").properties
    x, y, z = umsgpack.unpackb(props[-1])["value"]
    eye = np.array([x, -z, y])                                # three.js y-up -> meshcat z-up
    forward = -eye / np.linalg.norm(eye)                      # it looks at the world origin
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rays = (root[:3, :3] @ np.asarray(points).T).T + root[:3, 3] - eye
    depth = rays @ forward
    tan_half = np.tan(np.deg2rad(37.5))
    return (depth > 0) & (np.abs(rays @ up) < tan_half * depth) & (np.abs(rays @ right) < aspect * tan_half * depth)


UR5_POSES = {"zero": np.zeros(6), "upright": [0, -np.pi / 2, 0, -np.pi / 2, 0, 0],
             "ur5-circle start": [0, -1.2, 1.5, -1.9, -np.pi / 2, 0],
             "ur5-torque-limits start": [0, -0.2, 0.2, -np.pi / 2, -np.pi / 2, 0],
             "turned back": [np.pi, -0.3, 0.3, 0, 0, 0], "turned left": [np.pi / 2, -0.2, 0.0, 0, 0, 0]}


def test_camera_preset_frames_the_arm(arm2r, ur5):
    from tsidedu.viz.scene import chain

    v = Viewer(arm2r, window=RecordingWindow())
    for x in (-1.2, 0.0, 1.2):                                 # the arm above its base, elbow either side
        for y in (0.2, 1.0, 1.6):
            for elbow_up in (True, False):
                q = arm2r.ik([x, y], elbow_up=elbow_up)
                assert _in_view(v, chain(arm2r, q)).all(), (x, y)
    u = Viewer(ur5, window=RecordingWindow())
    for name, q in UR5_POSES.items():
        assert _in_view(u, chain(ur5, np.asarray(q, dtype=float))).all(), name
    assert not _in_view(u, [[0.0, 0.0, 5.0]]).any()            # and the frustum test can fail


def test_ur5_meshes_all_sent(ur5):
    v = Viewer(ur5, window=RecordingWindow())
    assert v.failed_meshes == []
    sent = {p for kind, p in v.window.commands if kind == "set_object"}
    for g in ur5.visual_model.geometryObjects:
        assert f"/meshcat/tsidedu/robot/visuals/{g.name}" in sent
    q = np.array([0.3, -1.0, 1.2, -0.5, 1.0, 0.2])
    assert np.allclose(v.poses(q)["tsidedu/tip"][:3, 3], ur5.fk(q))


def test_ur5_mesh_failure_is_reported_and_completed_by_skeleton(monkeypatch, ur5):
    from pinocchio.visualize import MeshcatVisualizer

    real = MeshcatVisualizer.loadMeshFromFile

    def broken(self, obj):
        if obj.name.startswith("forearm"):
            raise RuntimeError("unreadable mesh")
        return real(self, obj)

    monkeypatch.setattr(MeshcatVisualizer, "loadMeshFromFile", broken)
    with pytest.warns(UserWarning, match="forearm.*skeleton"):
        v = Viewer(ur5, window=RecordingWindow())
    assert v.failed_meshes == ["forearm_link_0"]
    sent = {p for kind, p in v.window.commands if kind == "set_object"}
    assert "/meshcat/tsidedu/robot/link0" in sent                # the fallback skeleton is drawn


def test_play_records_an_animation_at_real_time(monkeypatch, arm2r):
    slept = []
    monkeypatch.setattr(time, "sleep", slept.append)
    v = Viewer(arm2r, window=RecordingWindow())
    v.live = True                                              # as with a server: play waits
    log = _log(arm2r, T=2.0, q0=[0.3, 0.2])
    v.play(log, fps=25)
    anim = umsgpack.unpackb(_node(v.window, "/").animation)["animations"]
    tip = next(a for a in anim if a["path"] == "/meshcat/tsidedu/tip")["clip"]
    assert tip["fps"] == 25
    keys = tip["tracks"][0]["keys"]
    assert len(keys) == 51 and keys[-1]["time"] == 50            # 2 s at 25 frames per second
    assert np.allclose(keys[-1]["value"], np.append(arm2r.fk(log.q[-1]), 0.0))
    assert slept == [pytest.approx(2.0)]
    v.play(log, speed=2.0, fps=25)
    assert slept[-1] == pytest.approx(1.0)
    assert "/meshcat/tsidedu/paths/actual" in {p for k, p in v.window.commands if k == "set_object"}


def test_paths_frames_walls_and_bad_input(arm2r):
    v = Viewer(arm2r, window=RecordingWindow())
    v.show_path([[0.0, 0.5], [0.0, 1.5]], "reference")
    v.show_frame([1.0, 1.0])
    v.show_frame(np.eye(4), "pose")
    v.show_wall(SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=1e4))
    sent = {p for kind, p in v.window.commands if kind == "set_object"}
    assert {"/meshcat/tsidedu/paths/reference", "/meshcat/tsidedu/targets/target/axes",
            "/meshcat/tsidedu/targets/pose/axes", "/meshcat/tsidedu/env/wall"} <= sent
    wall = _matrix(_node(v.window, "/meshcat/tsidedu/env/wall"))
    assert np.allclose(wall[:3, 0], [-1.0, 0.0, 0.0])            # slab across the normal, behind the point
    assert wall[0, 3] > 1.2
    with pytest.raises(ValueError, match="points"):
        v.show_path([[0.0, 1.0]])
    with pytest.raises(ValueError, match="pose"):
        v.show_frame([1.0, 2.0, 3.0, 4.0])
    with pytest.raises(ValueError, match="q must have 2"):
        v.display([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="log"):
        v.play(SimLog(np.zeros(3), np.zeros((3, 3)), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 0))))
    with pytest.raises(ValueError, match="robot"):
        Viewer("ur5", window=RecordingWindow())
    with pytest.raises(ValueError, match="meshes"):
        Viewer(arm2r, window=RecordingWindow(), geometry="meshes")


def test_html_export_is_self_contained(tmp_path, ur5):
    v = Viewer(ur5, window=RecordingWindow())
    v.play(_log(ur5, T=0.5, q0=[0, -1.2, 1.5, -1.9, -1.57, 0]))
    html = v.save_html(tmp_path / "sub" / "ur5.html").read_text()
    assert_self_contained(html)
    kinds = [umsgpack.unpackb(c)["type"] for c in recording.page_commands(html)]
    assert kinds.count("set_object") >= ur5.visual_model.ngeoms + 1          # meshes + tip
    assert kinds[-1] == "set_animation" and kinds.count("set_animation") == 1  # the motion after the arm it moves
    assert '<meta name="viewport" content="width=device-width' in html


# ---------------------------------------------------------------- the live server
@pytest.mark.slow
def test_server_binds_localhost_only_and_is_reused_then_closed(arm2r):
    v = Viewer(arm2r)
    try:
        server = v.server
        assert v.url.startswith("http://127.0.0.1:")
        sockets = [c for c in psutil.Process(server.pid).net_connections("inet")
                   if c.status == psutil.CONN_LISTEN]
        assert len(sockets) >= 2                                # zmq + web/websocket
        assert {c.laddr.ip for c in sockets} == {"127.0.0.1"}   # stock meshcat-server: 0.0.0.0 and ::
        assert Viewer(PinRobot.planar2r()).server is server     # one server per process
        assert server.clients() == 0 and not v.wait_for_browser(timeout=0.3)
        html = v.html()
        assert_self_contained(html)
    finally:
        viz.close_servers()
    assert not server.alive() and not psutil.pid_exists(server.pid)      # stopped and reaped
    assert server_mod._SERVERS == {}


@pytest.mark.slow
def test_each_viewer_has_its_own_page_which_knows_when_it_was_replaced(arm2r):
    import requests

    try:
        first = Viewer(arm2r)
        base = first.url.rsplit("/tsidedu/", 1)[0]
        assert requests.get(f"{base}/tsidedu/owner", timeout=10).json() == {"view": 1, "shows": "Planar2R"}
        later = Viewer(PinRobot.planar2r())
        assert (first.url, later.url) == (f"{base}/tsidedu/view/1", f"{base}/tsidedu/view/2")
        assert requests.get(f"{base}/tsidedu/owner", timeout=10).json() == {"view": 2, "shows": "planar2r"}
        page = requests.get(first.url, timeout=10)
        assert page.status_code == 200 and "const view = 1, shows = \"Planar2R\";" in page.text
        assert '<iframe src="../scene"' in page.text                 # the scene (a relative path, also behind a proxy)
        assert requests.get(f"{base}/tsidedu/view/3", timeout=10).status_code == 404
        with pytest.raises(ValueError, match="label must be a non-empty name"):
            first.server.claim("")
    finally:
        viz.close_servers()


# ---------------------------------------------------------------- plots
def test_torque_plot_shades_limits(arm2r):
    log = _log(arm2r, T=0.2)
    fig = viz.plot_torques({"hold": log, "again": log}, tau_max=[250.0, np.inf])
    ax1, ax2 = fig.axes
    shaded = [p for p in ax1.patches if p.get_gid() == "torque-limit"]
    assert len(shaded) == 2 and not [p for p in ax2.patches if p.get_gid() == "torque-limit"]
    spans = sorted(p.get_y() for p in shaded)
    assert spans[1] == pytest.approx(250.0) and ax1.get_ylim()[1] > 250.0
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["hold", "again", "torque limit"]
    assert ax1.get_legend() is None and ax2.get_legend() is None  # one legend for the figure
    assert len(ax1.get_lines()) == 2 + 2                         # two logs + the two limit lines
    with pytest.raises(ValueError, match="tau_max"):
        viz.plot_torques(log, tau_max=[-1.0, 2.0])


def test_tracking_error_plots_are_the_errors(arm2r):
    log = _log(arm2r, T=0.5, q0=[0.3, 0.2])
    q_ref = np.zeros_like(log.q)
    fig = viz.plot_tracking_error(log, q_ref)
    assert len(fig.axes) == 2
    assert np.allclose(fig.axes[1].get_lines()[0].get_ydata(), -log.q[:, 1])   # e = q_ref - q
    p_ref = lambda t: (np.tile([2.0, 0.0], (len(t), 1)), None, None)    # noqa: E731
    fig = viz.plot_cartesian_error({"hold": log}, p_ref, arm2r)
    x_err = fig.axes[0].get_lines()[0].get_ydata()
    assert x_err[0] == pytest.approx(2.0 - arm2r.fk(log.q[0])[0])              # reference - actual
    assert [ax.get_ylabel() for ax in fig.axes] == ["ex", "ey"] and fig.get_suptitle().endswith("[m]")
    with pytest.raises(ValueError, match="q_ref"):
        viz.plot_tracking_error(log, np.zeros((3, 2)))


def test_plots_one_legend_readable_text_and_noise_floor(arm2r):
    """A notebook-column figure (7.5 in), text >= 10 pt, one legend; a panel of 1e-18 rad
    noise is held at the floor and says so, a real error is autoscaled."""
    from matplotlib.text import Text

    log = _log(arm2r, T=0.5, q0=[0.3, 0.2])
    q_ref = log.q.copy()
    q_ref[:, 1] += 1e-18 * np.sin(40 * log.t)                    # joint 2: numerical noise only
    q_ref[:, 0] += 0.02 * np.sin(3 * log.t)                      # joint 1: a real error
    p_ref = np.array([arm2r.fk(q) for q in log.q])
    fig = viz.plot_tracking({"a": log, "b": log}, q_ref, p_ref, arm2r, tau_max=300.0, title="t")
    assert fig.get_figwidth() == pytest.approx(7.5)
    legends = [a.get_legend() for a in fig.get_axes() if a.get_legend()] + fig.legends
    legends += [leg for sub in fig.subfigs for leg in sub.legends]
    assert len(legends) == 1 and [t.get_text() for t in legends[0].get_texts()] == ["a", "b", "torque limit"]
    sizes = {t.get_fontsize() for t in fig.findobj(Text) if t.get_text()}
    assert min(sizes) >= 10, sizes
    e1, e2 = fig.get_axes()[:2]
    assert e2.get_ylim()[1] >= 1e-6 and [t for t in e2.texts if t.get_gid() == "noise-floor"]
    assert e1.get_ylim()[1] < 0.05 and not [t for t in e1.texts if t.get_gid() == "noise-floor"]


def test_step_response_plot_annotates_control_step_info():
    import control

    t = np.linspace(0.0, 12.0, 12001)
    y = step_response(0.5, 1.0, t)
    fig = viz.plot_step_response(t, y, yfinal=1.0)
    (ax,) = fig.axes
    info = control.step_info(y, timepts=t, final_output=1.0)
    text = next(x.get_text() for x in ax.texts if x.get_gid() == "step-metrics")
    assert f"overshoot {info['Overshoot']:.1f} %" in text and "overshoot 16.3 %" in text   # e^(-pi/sqrt(3))
    assert f"settling (2 %) {info['SettlingTime']:.3g} s" in text
    assert f"rise time {info['RiseTime']:.3g} s" in text
    peak = next(line for line in ax.get_lines() if line.get_gid() == "peak")
    assert peak.get_xdata()[0] == pytest.approx(np.pi / np.sqrt(0.75), abs=2e-3)
    assert [p for p in ax.patches if p.get_gid() == "settling-band"]


# ---------------------------------------------------------------- sliders
def test_gain_sliders_resimulate_and_replay(monkeypatch, arm2r):
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    monkeypatch.delenv("TSIDEDU_HEADLESS", raising=False)
    calls = []

    def simulate_fn(wn, zeta, tau_limit):
        calls.append((wn, zeta, tau_limit))
        if zeta < 0.2:
            raise ValueError("zeta too small for this demo")
        return _log(arm2r, T=0.1)

    v = NullViewer(arm2r)
    plotted = []
    panel = viz.gain_sliders(simulate_fn, v, plot_fn=lambda log: plotted.append(log) or viz.plot_torques(log),
                             wn=(20.0, 1.0, 100.0), zeta=(1.0, 0.1, 3.0), tau_limit=(300.0, 10.0, 500.0, 10.0))
    assert calls == [(20.0, 1.0, 300.0)] and len(plotted) == 1
    panel.sliders["wn"].value = 50.0
    assert calls[-1] == (50.0, 1.0, 300.0) and len(plotted) == 2
    assert [c[0] for c in v.calls] == ["play", "play"]
    assert v.calls[-1][1][0] is panel.log
    panel.sliders["zeta"].value = 0.1
    assert isinstance(panel.error, ValueError) and "zeta too small" in panel.status.value
    assert len(v.calls) == 2                                     # nothing replayed after a failure
    assert panel.sliders["tau_limit"].step == 10.0
    assert not any(sl.continuous_update for sl in panel.sliders.values())   # re-simulate on release only
    assert [sl.description for sl in panel.sliders.values()] == ["ω_n [rad/s]", "ζ [–]", "τ max [N m]"]
    assert type(panel.widget).__name__ == "HBox" and panel.widget.layout.max_height == "780px"
    assert "application/vnd.jupyter.widget-view+json" in panel._repr_mimebundle_()
    with pytest.raises(ValueError, match="wn"):
        viz.gain_sliders(simulate_fn, wn=(200.0, 1.0, 100.0))
    labelled = viz.gain_sliders(lambda F_d, wn: _log(arm2r, T=0.1), labels={"F_d": "F_d [N]"},
                                F_d=(20.0, 5.0, 60.0), wn=(20.0, 1.0, 100.0))
    assert [sl.description for sl in labelled.sliders.values()] == ["F_d [N]", "ω_n [rad/s]"]   # given, default
    monkeypatch.setenv("NBGRADER_EXECUTION", "autograde")         # grading: no simulation up front
    graded = viz.gain_sliders(simulate_fn, wn=(20.0, 1.0, 100.0), zeta=(1.0, 0.1, 3.0),
                              tau_limit=(300.0, 10.0, 500.0))
    assert graded.log is None and len(calls) == 3
    graded.sliders["wn"].value = 30.0
    assert calls[-1] == (30.0, 1.0, 300.0) and graded.log is not None


# ---------------------------------------------------------------- the projector style
SCREEN = (1920, 1080)                   # a 1080p projector; the figure is shown whole on it


def projector_shortfalls(fig, png):
    """What keeps the saved figure ``png`` of ``fig`` from a lecture hall, shown whole on a 1080p
    screen: < 1600 px wide there, text < 24 px or lines < 2 px there (pt x dpi / 72 x the
    screen's scale), a text outside the canvas or over another text (their window extents), ink on
    the PNG's border. Empty when the figure is fit for a projector."""
    from matplotlib.text import Text

    image = np.asarray(Image.open(png).convert("L"))
    height, width = image.shape
    if (width, height) != tuple(np.round(fig.get_size_inches() * fig.dpi).astype(int)):
        return [f"the PNG ({width} x {height}) is not the figure's canvas: extents cannot be checked"]
    scale = min(1.0, SCREEN[0] / width, SCREEN[1] / height)
    px = fig.dpi / 72 * scale                                   # screen px per point
    found = [] if width * scale >= 1600 else [f"{width * scale:.0f} px wide on the screen"]
    renderer = FigureCanvasAgg(fig).get_renderer()              # also for a closed figure
    texts, draw = [], Text.draw
    with mock.patch.object(Text, "draw", lambda text, r: texts.append(text) or draw(text, r)):
        fig.draw(renderer)                                      # the texts drawn (not ticks out of view)
    texts = [t for t in texts if t.get_visible() and t.get_text().strip()]
    found += [f"text {t.get_text()!r} of {t.get_fontsize() * px:.1f} px" for t in texts
              if t.get_fontsize() * px < 24]
    boxes = [(t.get_text(), t.get_window_extent(renderer)) for t in texts]
    found += [f"text {text!r} outside the canvas" for text, box in boxes
              if box.x0 < 1 or box.y0 < 1 or box.x1 > width - 1 or box.y1 > height - 1]
    found += [f"texts {a!r} and {b!r} overlap" for i, (a, box) in enumerate(boxes)
              for b, other in boxes[i + 1:] if box.overlaps(other)]
    lines = [line for ax in fig.get_axes() for line in ax.get_lines()]
    lines += [line for legend in fig.findobj(matplotlib.legend.Legend) for line in legend.get_lines()]
    found += [f"line {line.get_label()!r} of {line.get_linewidth() * px:.1f} px" for line in lines
              if line.get_linewidth() * px < 2]
    border = np.concatenate([image[:2].ravel(), image[-2:].ravel(), image[:, :2].ravel(), image[:, -2:].ravel()])
    return found + ([] if border.min() > 200 else ["ink on the PNG's border (something cut off)"])


def test_the_projector_check_fails_for_the_notebook_style_and_a_cut_label(arm2r, tmp_path):
    log = _log(arm2r, T=0.5, q0=[0.3, 0.2])
    p_ref = np.array([arm2r.fk(q) for q in log.q])
    fig = viz.plot_tracking({"a": log}, log.q, p_ref, arm2r, tau_max=300.0, title="notebook")
    fig.savefig(tmp_path / "notebook.png", bbox_inches=None)
    found = projector_shortfalls(fig, tmp_path / "notebook.png")
    assert "750 px wide on the screen" in found and any("of 13.9 px" in f for f in found)    # 10 pt at 100 dpi
    assert any(f.startswith("line 'torque limit' of 1.2 px") for f in found)               # 0.84 pt
    with viz.use_style("projector") as style:
        fig = viz.plot_tracking({"a": log}, log.q, p_ref, arm2r, tau_max=300.0, title="projector")
    assert style is viz.plots.STYLES["projector"] and viz.plots.STYLES["notebook"].rc["font.size"] == 10
    fig.savefig(tmp_path / "projector.png")
    assert projector_shortfalls(fig, tmp_path / "projector.png") == []
    fig.text(0.995, 0.5, "cut off", fontsize=12)
    fig.savefig(tmp_path / "cut.png")
    found = projector_shortfalls(fig, tmp_path / "cut.png")
    assert "text 'cut off' outside the canvas" in found and found[-1].startswith("ink on the PNG's border")
    with pytest.raises(ValueError, match="projector"):
        viz.use_style("beamer")


# ---------------------------------------------------------------- demos
def _run_demo(monkeypatch, tmp_path, name):
    monkeypatch.setenv("TSIDEDU_HEADLESS", "1")
    result = demos.demo(name, out=tmp_path)
    assert result.url is None
    assert projector_shortfalls(result.figure, result.files["png"]) == []    # a lecture hall's PNG
    page = result.files["html"].read_text()
    assert_self_contained(page)
    assert f"<title>tsidedu demo {name}</title>" in page                # not "MeshCat"
    assert page.count("class='tsidedu-legend'") == len(result.logs) + 1  # each controller + the reference
    v = result.viewer.replay()                                          # every controller is animated:
    ghosts = {path.split("/")[4] for kind, path in v.window.commands if "/tsidedu/ghosts/" in path}
    assert len(ghosts) == len(result.logs) - 1                           # the first drives the arm
    return result


def test_demo_2r_computed_torque(monkeypatch, tmp_path, capsys):
    result = _run_demo(monkeypatch, tmp_path, "2r-computed-torque")
    ct, pd = result.numbers["computed torque"], result.numbers["PD"]
    assert ct["max_tip_error"] < 1e-3 < 1e-2 < pd["max_tip_error"]      # Module 7: PD lags, CT tracks
    err = result.numbers["computed torque, 10 % mass / 5 % CoM error"]["max_tip_error"]
    assert ct["max_tip_error"] < err < pd["max_tip_error"]
    log = result.logs["computed torque"]
    assert np.allclose(Planar2R(payload=2.5).fk(log.q[0]), [0.0, 0.55], atol=1e-9)
    assert np.allclose(Planar2R(payload=2.5).fk(log.q[1000]), [0.0, 1.45], atol=1e-3)
    out = capsys.readouterr().out
    assert "max |e_p| [mm]" in out and str(result.files["html"]) in out


@pytest.mark.slow
def test_demo_ur5_circle(monkeypatch, tmp_path):
    result = _run_demo(monkeypatch, tmp_path, "ur5-circle")
    ct, pdg = result.numbers["computed torque"], result.numbers["PD + gravity"]
    assert ct["max_tip_error"] < 1e-3 and pdg["max_tip_error"] > ct["max_tip_error"]


@pytest.mark.slow
def test_demo_ur5_torque_limits(monkeypatch, tmp_path):
    result = _run_demo(monkeypatch, tmp_path, "ur5-torque-limits")
    limits = PinRobot.ur5().tau_max
    free = result.numbers["computed torque, no limits"]["max_torque"]
    assert (free > limits + 1.0).any()                            # the move needs more than the motors give
    for label in ("ID QP, torque limits", "computed torque, clipped"):
        assert (result.numbers[label]["max_torque"] <= limits + 1e-6).all()


def test_unknown_demo_and_cli(monkeypatch, tmp_path):
    with pytest.raises(ValueError, match="2r-computed-torque"):
        demos.run("nope", out=tmp_path)
    monkeypatch.setenv("TSIDEDU_HEADLESS", "1")
    assert main(["demo", "2r-computed-torque", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "2r-computed-torque.png").exists()


@pytest.mark.parametrize("command", ["demo", "release", "validate", "grade", "samples", "student"])
def test_every_subcommand_help_lists_its_choices_and_defaults(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith(f"usage: tsidedu {command}")
    if command == "demo":                      # a demo summary holds "10 % mass": argparse must not format it
        assert all(name in text for name in demos.DEMOS) and "default: 2r-computed-torque" in text
        assert "10 % / 5 % model error" in " ".join(text.split())


def test_a_slider_cell_shows_its_viewer_once(monkeypatch, arm2r):
    """A panel embeds its viewer's live view; the viewer's own show() then says so instead of a
    second iframe of the same scene (``display(panel, view.show())`` in a lecture's slider cell)."""
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    monkeypatch.delenv("TSIDEDU_HEADLESS", raising=False)
    v = Viewer(arm2r, window=RecordingWindow())
    v.view = "http://127.0.0.1:7000/tsidedu/view/1"                 # as a viewer on a server has
    assert "<iframe" in v.show().data                                # alone: the view
    panel = viz.gain_sliders(lambda wn: _log(arm2r, T=0.1), v, wn=(20.0, 1.0, 100.0))
    frames = [c.value.count("<iframe") for c in panel.widget.children[0].children if hasattr(c, "value")
              and isinstance(c.value, str)]
    assert sum(frames) == 1 and "<iframe" not in v.show().data and "slider panel" in v.show().data
