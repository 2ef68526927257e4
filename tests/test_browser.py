"""Headless Chromium (Playwright, /usr/bin/chromium) looks at what the course shows.

(a) the live meshcat page of the 2R and of the UR5 shows the arm (pixels that differ from
    the same scene without the arm, inside the arm's projected region); a viewer's page
    that a later viewer replaced says so instead of showing the other robot;
(b) each demo's HTML recording opens from file:// with every non-file request blocked,
    needs none, carries its title and legend, its arms and tip paths fill >= 1/3 of a
    1280 x 720 frame in both dimensions, and every controller's arm moves;
(c) JupyterLab on 127.0.0.1 with a token runs a small lecture-like notebook: meshcat
    inline in its iframe, a matplotlib image whose legend is >= 10 pt as shown, no error
    output; then JupyterLab, its
    kernel and the kernel's meshcat server are stopped.

Screenshots are kept in build/screenshots/. No browser is ever downloaded.
"""
import contextlib
import json
import os
import re
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import requests
from _browser import CHROMIUM, MISSING, SHOTS, blocking_page, chromium, notebook, red_pixels, run_all, shoot_until
from PIL import Image

from tsidedu import demos, viz
from tsidedu.robots import PinRobot, Planar2R
from tsidedu.viz import Viewer
from tsidedu.viz.scene import chain

pytestmark = pytest.mark.browser

WIDTH, HEIGHT = 800, 600
if not CHROMIUM.exists():
    pytest.skip(MISSING, allow_module_level=True)


@pytest.fixture(scope="module")
def context(tmp_path_factory):
    with chromium(tmp_path_factory.mktemp("chromium-profile"), {"width": WIDTH, "height": HEIGHT}) as ctx:
        yield ctx


def _project(v, points, width=WIDTH, height=HEIGHT):
    """Pixel coordinates (x right, y down) of robot-frame ``points`` seen by the viewer's camera
    (meshcat: 75 deg vertical field of view, looking at the world origin)."""
    eye = v.camera_position
    forward = -eye / np.linalg.norm(eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    rays = v.to_world(points) - eye
    depth = rays @ forward
    f = 1.0 / np.tan(np.deg2rad(37.5))
    return np.column_stack([0.5 * width * (1 + f * height / width * (rays @ right) / depth),
                            0.5 * height * (1 - f * (rays @ up) / depth)])


def _arm_pixels(arm_png, empty_png, region):
    """(changed pixels inside the region, changed pixels outside) between two screenshots."""
    a = np.asarray(Image.open(arm_png).convert("RGB"), dtype=int)
    b = np.asarray(Image.open(empty_png).convert("RGB"), dtype=int)
    changed = np.abs(a - b).max(axis=2) > 40
    changed[:30] = False                                         # meshcat's "Open Controls" bar
    (x0, y0), (x1, y1) = region
    inside = np.zeros_like(changed)
    inside[max(0, int(y0)):int(y1) + 1, max(0, int(x0)):int(x1) + 1] = True
    return int((changed & inside).sum()), int((changed & ~inside).sum())


def _region(v, robot, qs, margin=40):
    pts = np.vstack([_project(v, chain(robot, q)) for q in qs])
    return pts.min(axis=0) - margin, pts.max(axis=0) + margin


def _shoot(page, name, check, tries=5):
    """Screenshot to ``SHOTS/name.png`` until ``check(path)`` holds (WebGL's first frames may be blank)."""
    return shoot_until(page, SHOTS / f"{name}.png", check, tries)


def _assert_arm_shown(page, name, empty, v, robot, qs, min_pixels):
    region = _region(v, robot, qs)
    shot = _shoot(page, name, lambda p: _arm_pixels(p, empty, region)[0] >= min_pixels)
    inside, outside = _arm_pixels(shot, empty, region)
    assert inside >= min_pixels, f"{name}: only {inside} arm pixels in {region} (see {shot})"
    assert outside <= 0.1 * inside, f"{name}: {outside} changed pixels outside the arm's region (see {shot})"


# ---------------------------------------------------------------- (a) the live meshcat page
@pytest.mark.parametrize("robot_name, q, min_pixels", [
    ("2r", [1.2, -0.8], 1500), ("ur5", [0.5, -1.0, 1.2, -0.5, 1.0, 0.0], 5000)], ids=["2r", "ur5"])
def test_live_meshcat_page_shows_the_arm(context, robot_name, q, min_pixels):
    robot = Planar2R() if robot_name == "2r" else PinRobot.ur5()
    try:
        v = Viewer(robot)
        v.clear()                                                # same page, camera and grid, no arm
        page = blocking_page(context, ("http://127.0.0.1",))
        page.goto(v.url)
        page.frame_locator("iframe").locator("canvas").wait_for()
        assert v.wait_for_browser(timeout=30) and v.server.clients() == 1
        empty = _shoot(page, f"meshcat-{robot_name}-empty", lambda p: True)
        v = Viewer(robot)                                         # a new view: its own page
        v.display(q)
        page.goto(v.url)
        page.frame_locator("iframe").locator("canvas").wait_for()
        _assert_arm_shown(page, f"meshcat-{robot_name}-live", empty, v, robot, [np.asarray(q)], min_pixels)
        assert page.blocked == []
        page.close()
    finally:
        viz.close_servers()


def _motion(robot, q_start, q_end, T=1.0, n=51):
    """A straight joint-space motion as a log (t, q): what ``play`` needs, without a simulation."""
    from types import SimpleNamespace

    t = np.linspace(0.0, T, n)
    return SimpleNamespace(t=t, q=np.asarray(q_start) + np.outer(t / T, np.subtract(q_end, q_start)))


def _scene(page):
    """The meshcat page inside a viewer's page (its iframe)."""
    return page.locator("iframe").element_handle().content_frame()


@pytest.mark.parametrize("robot_name, q_start, q_end, min_pixels", [
    ("2r", [1.2, -0.8], [-0.4, 1.6], 1500),
    ("ur5", [0.5, -1.0, 1.2, -0.5, 1.0, 0.0], [-0.6, -2.0, 0.3, 0.5, -1.0, 0.0], 5000)], ids=["2r", "ur5"])
def test_a_page_opened_after_a_play_shows_the_assembled_arm_at_the_first_frame(
        context, robot_name, q_start, q_end, min_pixels):
    """A viewer page opened fresh after ``play``: the arm's pixels (arm shown vs hidden, paths hidden)
    lie around the first frame's joints as pinocchio / the 2R's closed form place them, projected
    with the viewer's camera; each joint origin has arm pixels next to it; the play button is >= 32 px."""
    robot = Planar2R() if robot_name == "2r" else PinRobot.ur5()
    try:
        v = Viewer(robot)
        v.play(_motion(robot, q_start, q_end), wait=False)
        page = blocking_page(context, ("http://127.0.0.1",))
        page.goto(v.url)
        scene = _scene(page)
        scene.wait_for_function("() => window.viewer && viewer.animator.actions.length > 0", timeout=90_000)
        scene.evaluate(_VISIBLE, ["/meshcat/tsidedu/paths", False])
        scene.evaluate(_VISIBLE, ["/meshcat/tsidedu/robot", False])
        scene.evaluate(_VISIBLE, ["/meshcat/tsidedu/tip", False])
        empty = _shoot(page, f"meshcat-{robot_name}-fresh-empty", lambda p: True)
        scene.evaluate(_VISIBLE, ["/meshcat/tsidedu/robot", True])
        scene.evaluate(_VISIBLE, ["/meshcat/tsidedu/tip", True])
        _assert_arm_shown(page, f"meshcat-{robot_name}-fresh-after-play", empty, v, robot,
                          [np.asarray(q_start)], min_pixels)
        shot = SHOTS / f"meshcat-{robot_name}-fresh-after-play.png"
        arm = _changed(shot, empty)
        ys, xs = np.nonzero(arm)
        for k, (x, y) in enumerate(_project(v, chain(robot, q_start))):
            near = np.hypot(xs - x, ys - y).min() if xs.size else np.inf
            assert near <= 12, f"{robot_name}: no arm pixel near joint {k} at ({x:.0f}, {y:.0f}) (see {shot})"
        box = page.locator("#tsidedu-play").bounding_box()
        assert box is not None and min(box["width"], box["height"]) >= 32, box
        assert page.blocked == []
        page.close()
    finally:
        viz.close_servers()


def test_a_replaced_view_says_so_instead_of_showing_the_other_robot(context):
    try:
        first = Viewer(Planar2R())
        page = blocking_page(context, ("http://127.0.0.1",))
        page.goto(first.url)
        page.frame_locator("iframe").locator("canvas").wait_for()
        assert page.locator(".tsidedu-replaced").is_hidden()
        later = Viewer(PinRobot.planar2r())                       # a later cell's viewer on the same server
        notice = page.locator(".tsidedu-replaced")
        notice.wait_for(state="visible", timeout=10_000)
        text = notice.inner_text()
        page.screenshot(path=str(SHOTS / "meshcat-replaced-view.png"))
        assert "replaced" in text and "Planar2R" in text and "planar2r" in text, text
        assert page.locator("iframe").count() == 0                # the other robot is not drawn here
        fresh = blocking_page(context, ("http://127.0.0.1",))
        fresh.goto(later.url)
        fresh.frame_locator("iframe").locator("canvas").wait_for()
        fresh.wait_for_timeout(2500)                              # two looks at the owner
        assert fresh.locator(".tsidedu-replaced").is_hidden()
        assert page.blocked == [] and fresh.blocked == []
        page.close()
        fresh.close()
    finally:
        viz.close_servers()


# ---------------------------------------------------------------- (b) the HTML recordings
REC_WIDTH, REC_HEIGHT = 1280, 720                                 # a projector / a full-screen browser
#: a wait limit, not a speed check: the 11.5 MB UR5 torque-limits recording took 131 s to load at load 20
LOAD_MS = 300_000
_SEEK = ("t => { const a = viewer.animator; a.pause(); a.seek(t); a.mixer.update(0);"
         " viewer.set_dirty(); }")
_VISIBLE = "([path, on]) => viewer.handle_command({type: 'set_property', path, property: 'visible', value: on})"



def _sweep(page, result, empty, shape, name, min_pixels):
    """The pixels the recording changes from the empty scene at its start, middle and end (and the last shot)."""
    duration = float(next(iter(result.logs.values())).t[-1])
    swept = np.zeros(shape, dtype=bool)
    for k, t in enumerate((0.0, 0.5 * duration, duration)):
        page.evaluate(_SEEK, t)
        shot = _shoot(page, f"{name}-{k}", lambda p: _changed(p, empty).sum() > min_pixels)
        swept |= _changed(shot, empty)
    return swept, shot

def _changed(a_png, b_png, threshold=40):
    a = np.asarray(Image.open(a_png).convert("RGB"), dtype=int)
    b = np.asarray(Image.open(b_png).convert("RGB"), dtype=int)
    changed = np.abs(a - b).max(axis=2) > threshold
    changed[:30] = False                                          # meshcat's "Open Controls" bar
    return changed


def _bbox_share(mask):
    """(width share, height share) of the bounding box of the True pixels of ``mask``."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return 0.0, 0.0
    return (xs.max() - xs.min() + 1) / mask.shape[1], (ys.max() - ys.min() + 1) / mask.shape[0]


def _arms(result):
    """meshcat paths of each controller's arm: the first drives the robot (and its tip), the others ghosts."""
    return [["/meshcat/tsidedu/robot", "/meshcat/tsidedu/tip"]] + [
        [f"/meshcat/tsidedu/ghosts/{k}"] for k in range(1, len(result.logs))]


def _open_recording(context, html, empty_html, size, empty_name):
    """A file:// page (network blocked) at ``size`` on the recording ``html``, and a screenshot of
    ``empty_html`` (the same scene without arms and paths) taken in it first."""
    page = blocking_page(context, ("file://",))
    page.set_viewport_size({"width": size[0], "height": size[1]})
    page.goto(empty_html.as_uri(), timeout=LOAD_MS)
    page.wait_for_selector("canvas", state="attached")
    empty = _shoot(page, empty_name, lambda p: True)
    page.goto(html.as_uri(), timeout=LOAD_MS)
    page.wait_for_selector("canvas", state="attached")
    return page, empty


@pytest.mark.parametrize("name", sorted(demos.DEMOS))
def test_demo_recording_frames_and_moves_every_controller(context, tmp_path, monkeypatch, name):
    """Offline from file://, the arms (with their tip paths) fill >= 1/3 of a 1280 x 720 frame in
    both dimensions, and every controller's arm moves (one arm shown at a time, two instants)."""
    monkeypatch.setenv("TSIDEDU_HEADLESS", "1")
    result = demos.demo(name, out=tmp_path)
    blank = result.viewer.replay()                              # the demo's scene and camera,
    blank.clear()                                                # without the arm
    empty_html = blank.save_html(tmp_path / "empty.html")
    page, empty = _open_recording(context, result.files["html"], empty_html, (REC_WIDTH, REC_HEIGHT),
                                  f"empty-{name}")
    assert page.title() == f"tsidedu demo {name}"
    legend = page.locator(".tsidedu-legend")
    assert legend.count() == len(result.logs) + 1
    swept, shot = _sweep(page, result, empty, (REC_HEIGHT, REC_WIDTH), f"demo-{name}", 1500)
    share = _bbox_share(swept)
    print(f"{name}: arms and paths fill {share[0]:.2f} x {share[1]:.2f} of the frame")
    assert min(share) >= 1 / 3, f"{name}: the arms fill only {share} of the frame (see {shot})"
    arms = _arms(result)
    moving = 0
    for k in range(len(arms)):
        for j, other in enumerate(arms):
            for path in other:
                page.evaluate(_VISIBLE, [path, j == k])
        page.evaluate(_VISIBLE, ["/meshcat/tsidedu/paths", False])
        shots = []
        for t in (0.0, 0.5 * float(next(iter(result.logs.values())).t[-1])):
            page.evaluate(_SEEK, t)
            page.wait_for_timeout(700)
            shots.append(SHOTS / f"demo-{name}-arm{k}-{len(shots)}.png")
            page.screenshot(path=str(shots[-1]))
        moving += int(_changed(*shots).sum() > 200)
    assert moving == len(result.logs), f"{name}: {moving} of {len(result.logs)} controllers' arms move"
    assert page.blocked == [], f"the recording asked the network for {page.blocked[:3]}"
    page.close()
    (SHOTS / f"demo-{name}-plots.png").write_bytes(result.files["png"].read_bytes())   # for docs/img


VIEWPORTS = {"laptop": (1280, 800), "projector": (1920, 1080), "phone": (390, 844)}


@pytest.fixture(scope="module")
def recording_2r(tmp_path_factory):
    """The 2R demo's recording and the same scene without arms and paths (files, and the result)."""
    out = tmp_path_factory.mktemp("recording-2r")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TSIDEDU_HEADLESS", "1")
        result = demos.demo("2r-computed-torque", out=out)
    blank = result.viewer.replay()
    blank.clear()
    return result, blank.save_html(out / "empty.html")


def _swatches(page):
    """(r, g, b) of each legend swatch, as the page computes its CSS colour."""
    return [tuple(int(x) for x in re.findall(r"\d+", c)[:3]) for c in page.locator(".tsidedu-legend .swatch")
            .evaluate_all("els => els.map(e => getComputedStyle(e).backgroundColor)")]


@pytest.mark.parametrize("viewport", sorted(VIEWPORTS))
def test_a_recording_fits_each_screen(context, recording_2r, viewport):
    """At 1280 x 800, 1920 x 1080 and 390 x 844: no horizontal scroll, the whole motion (arms and
    tip paths at three instants) inside the view, a play/pause button >= 32 px; at 1080p each tip
    path is >= 3 px wide and drawn in its legend swatch's colour."""
    from scipy import ndimage

    result, empty_html = recording_2r
    width, height = VIEWPORTS[viewport]
    page, empty = _open_recording(context, result.files["html"], empty_html, (width, height), f"empty-2r-{viewport}")
    assert page.evaluate("() => document.documentElement.scrollWidth") <= width
    box = page.locator("#tsidedu-play").bounding_box()
    assert box and min(box["width"], box["height"]) >= 32 and box["x"] >= 0 and box["y"] + box["height"] <= height
    swept, shot = _sweep(page, result, empty, (height, width), f"recording-2r-{viewport}", 500)
    ys, xs = np.nonzero(swept)
    inside = (xs.min(), ys.min(), width - 1 - xs.max(), height - 1 - ys.max())
    print(f"{viewport}: the motion spans x {xs.min()}-{xs.max()} of {width}, y {ys.min()}-{ys.max()} of {height}")
    assert min(inside) >= 2, f"{viewport}: the motion touches the border {inside} (see {shot})"
    if viewport == "projector":
        for path in ("/meshcat/tsidedu/robot", "/meshcat/tsidedu/tip", "/meshcat/tsidedu/ghosts",
                     "/meshcat/tsidedu/targets"):
            page.evaluate(_VISIBLE, [path, False])
        page.wait_for_timeout(700)
        shot = SHOTS / "recording-2r-paths-1080p.png"
        page.screenshot(path=str(shot))
        paths = _changed(shot, empty)
        core = ndimage.binary_erosion(paths, structure=ndimage.generate_binary_structure(2, 1))
        print(f"tip paths: {paths.sum()} pixels, {core.sum()} left after a 1-px erosion")
        assert core.sum() >= 0.2 * paths.sum() > 0, f"the tip paths are thinner than 3 px (see {shot})"
        names = ["actual", *(f"ghost{k}" for k in range(1, len(result.logs))), "reference"]
        for name, color in zip(names, _swatches(page), strict=True):       # one path at a time
            for other in names:
                page.evaluate(_VISIBLE, [f"/meshcat/tsidedu/paths/{other}", other == name])
            page.wait_for_timeout(500)
            shot = SHOTS / f"recording-2r-path-{name}.png"
            page.screenshot(path=str(shot))
            drawn = _changed(shot, empty)
            colours, counts = np.unique(np.asarray(Image.open(shot).convert("RGB"))[drawn], axis=0, return_counts=True)
            most = colours[counts.argmax()].astype(int)                # the tube's inside (its edges are blended)
            print(f"path {name}: {drawn.sum()} pixels, most in {most} (legend {color})")
            assert drawn.sum() > 300 and np.abs(most - color).max() <= 8, (name, most, color, str(shot))
    assert page.blocked == []
    page.close()


# ---------------------------------------------------------------- (c) JupyterLab
NOTEBOOK_CELLS = [
    "import numpy as np\nfrom tsidedu import viz\nfrom tsidedu.robots import Planar2R\n"
    "from tsidedu.response import step_response",
    "from tsidedu.sim import simulate\narm = Planar2R()\n"
    "log = simulate(arm, lambda t, q, dq: arm.g(q) + 30 * (np.array([0.9, -0.7]) - q) - 8 * dq,\n"
    "               [0.2, 0.4], [0.0, 0.0], T=1.0, dt=0.01)\n"
    "v = viz.viewer(arm)\nv.play(log, wait=False)\nprint('meshcat-pid', v.server.pid)\nv",
    "t = np.linspace(0, 10, 1001)\nfig = viz.plot_step_response(t, step_response(0.5, 1.0, t))\n"
    "print('legend-pt', min(x.get_fontsize() for x in fig.axes[0].get_legend().get_texts()))",
    "print('notebook' + ' done')",
]


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def _jupyterlab(tmp_path, sources=NOTEBOOK_CELLS, prefix=None):
    """JupyterLab on 127.0.0.1, a free port and a token, in a temporary root with the notebook of
    ``sources``; with ``prefix`` (``/user/NAME/``) it serves under that base URL and its kernels
    see ``JUPYTERHUB_SERVICE_PREFIX``, as a JupyterHub user's server does. On exit its sessions
    (kernels) are deleted and the server is stopped."""
    root = tmp_path / "course"
    root.mkdir()
    (root / "lecture.ipynb").write_text(json.dumps(notebook(sources)))
    port, token = _free_port(), secrets.token_hex(16)
    env = {k: v for k, v in os.environ.items() if k not in ("TSIDEDU_HEADLESS", "NBGRADER_EXECUTION")}
    if prefix:
        env["JUPYTERHUB_SERVICE_PREFIX"] = prefix
    for name in ("CONFIG", "DATA", "RUNTIME"):
        env[f"JUPYTER_{name}_DIR"] = str(tmp_path / name.lower())
    labconfig = tmp_path / "config" / "labconfig"                    # no "Jupyter news?" pop-up
    labconfig.mkdir(parents=True)
    (labconfig / "page_config.json").write_text(json.dumps(
        {"disabledExtensions": {"@jupyterlab/apputils-extension:announcements": True}}))
    log = open(tmp_path / "jupyterlab.log", "wb")
    lab = subprocess.Popen(
        [str(Path(sys.executable).parent / "jupyter"), "lab", "--no-browser", "--ip=127.0.0.1",
         f"--port={port}", "--port-retries=0", f"--IdentityProvider.token={token}",
         f"--ServerApp.root_dir={root}", "--LabApp.expose_app_in_browser=True", "--LabApp.news_url=None",
         "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
        + ([f"--ServerApp.base_url={prefix}"] if prefix else [])
        + (["--allow-root"] if os.geteuid() == 0 else []),                # CI containers run as root
        env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}{(prefix or '/').rstrip('/')}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                if requests.get(f"{base}/api/status", params={"token": token}, timeout=2).ok:
                    break
            except requests.ConnectionError:
                pass
            assert lab.poll() is None and time.monotonic() < deadline, (tmp_path / "jupyterlab.log").read_text()
            time.sleep(0.5)
        yield base, token
        for session in requests.get(f"{base}/api/sessions", params={"token": token}, timeout=10).json():
            requests.delete(f"{base}/api/sessions/{session['id']}", params={"token": token}, timeout=30)
    finally:
        lab.terminate()
        try:
            lab.wait(timeout=30)
        except subprocess.TimeoutExpired:
            lab.kill()
            lab.wait()
        log.close()


def _gone(pid, timeout=15.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not psutil.pid_exists(pid) or psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
            return True
        time.sleep(0.25)
    return False


def _run_all(context, base, token, size, hide_left=False):
    """A page on the lab's ``lecture.ipynb`` at ``size`` after Run All (:func:`_browser.run_all`)."""
    page = blocking_page(context, ("http://127.0.0.1",))
    page.set_viewport_size({"width": size[0], "height": size[1]})
    return run_all(page, f"{base}/lab/tree/lecture.ipynb?token={token}", hide_left)


def test_jupyterlab_runs_a_lecture_notebook_with_meshcat_and_plots(context, tmp_path):
    with _jupyterlab(tmp_path) as (base, token):
        page = _run_all(context, base, token, (1100, 1100), hide_left=True)
        iframe = page.locator("iframe.tsidedu-meshcat")
        assert iframe.get_attribute("src").startswith("http://127.0.0.1:")
        page.frame_locator("iframe.tsidedu-meshcat").frame_locator("iframe").locator("canvas").wait_for()
        image = page.locator(".jp-OutputArea-output img")
        image.wait_for()
        assert image.evaluate("img => img.naturalWidth") > 300           # the matplotlib PNG
        legend_pt = float(page.locator(".jp-OutputArea-output pre", has_text="legend-pt").inner_text().split()[-1])
        shown = _shown_pt(image, legend_pt)
        print(f"legend text: {legend_pt:g} pt in the figure, {shown:.1f} pt as the notebook shows it")
        assert shown >= 10, f"the plot's legend is {shown:.1f} pt at the size shown"
        shot = shoot_until(iframe, SHOTS / "jupyterlab-meshcat-iframe.png", lambda p: red_pixels(p) >= 8)
        page.screenshot(path=str(SHOTS / "jupyterlab-notebook.png"))
        assert red_pixels(shot) >= 8, f"the 2R's red tip is not visible in the meshcat iframe (see {shot})"
        share = _notebook_arm_share(page, iframe)
        print(f"notebook view: the 2R's motion fills {share[0]:.2f} x {share[1]:.2f} of its iframe")
        assert min(share) >= 1 / 3, f"the 2R's motion fills only {share} of the notebook view"
        errors = page.locator('[data-mime-type="application/vnd.jupyter.stderr"],'
                              ' [data-mime-type="application/vnd.jupyter.error"]')
        assert errors.count() == 0, errors.all_inner_texts()
        printed = page.locator(".jp-OutputArea-output pre", has_text="meshcat-pid").inner_text()
        pid = int(re.search(r"meshcat-pid (\d+)", printed).group(1))
        assert psutil.pid_exists(pid)
        assert page.blocked == []
        page.close()
    assert _gone(pid), f"the kernel's meshcat server (pid {pid}) outlived its kernel"


def test_behind_a_hub_the_viewer_is_a_path_under_the_labs_own_address(context, tmp_path):
    """A lab under ``/user/student/`` whose kernel sees ``JUPYTERHUB_SERVICE_PREFIX`` (a JupyterHub
    user's server): the viewer's iframe is ``/user/student/proxy/PORT/...`` (jupyter-server-proxy), not
    127.0.0.1:PORT, and the 2R renders through it (its red tip in the scene)."""
    cells = ["from tsidedu import viz\nfrom tsidedu.robots import Planar2R\nv = viz.viewer(Planar2R())\n"
             "v.display([0.9, -0.7])\nv", "print('notebook' + ' done')"]
    with _jupyterlab(tmp_path, cells, prefix="/user/student/") as (base, token):
        page = _run_all(context, base, token, (1100, 900))
        iframe = page.locator("iframe.tsidedu-meshcat")
        src = iframe.get_attribute("src")
        assert re.fullmatch(r"/user/student/proxy/\d+/tsidedu/view/1", src), src
        page.frame_locator("iframe.tsidedu-meshcat").frame_locator("iframe").locator("canvas").wait_for()
        shot = shoot_until(iframe, SHOTS / "jupyterhub-prefix-meshcat-iframe.png", lambda p: red_pixels(p) >= 8,
                           tries=8)
        assert red_pixels(shot) >= 8, f"the 2R's red tip is not shown through the proxy (see {shot})"
        assert page.blocked == []
        page.close()


def _notebook_arm_share(page, iframe, duration=1.0):
    """(width, height) share of the notebook's meshcat iframe that the played motion covers: the
    pixels that differ from the scene with its ``tsidedu`` branch (arm, tip, path) hidden, at the
    start, middle and end of the animation, in the inner meshcat page."""
    scene = iframe.element_handle().content_frame().locator("iframe").element_handle().content_frame()
    scene.evaluate(_VISIBLE, ["/meshcat/tsidedu", False])
    page.wait_for_timeout(1000)
    empty = SHOTS / "jupyterlab-meshcat-iframe-empty.png"
    iframe.screenshot(path=str(empty))
    scene.evaluate(_VISIBLE, ["/meshcat/tsidedu", True])
    swept = None
    for k, t in enumerate((0.0, 0.5 * duration, duration)):
        scene.evaluate(_SEEK, t)
        page.wait_for_timeout(700)
        shot = SHOTS / f"jupyterlab-meshcat-iframe-{k}.png"
        iframe.screenshot(path=str(shot))
        swept = _changed(shot, empty) if swept is None else swept | _changed(shot, empty)
    return _bbox_share(swept)


def _shown_pt(image, size_pt):
    """CSS points that text of ``size_pt`` in a matplotlib PNG ``image`` (a Playwright locator) is
    shown at: pt -> PNG pixels at the PNG's own dpi, then the page's scaling of the image."""
    import base64
    import io

    src = image.get_attribute("src")
    dpi = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1]))).info["dpi"][0]
    natural, shown = image.evaluate("img => [img.naturalWidth, img.getBoundingClientRect().width]")
    return size_pt * dpi / 72 * shown / natural * 0.75                   # CSS: 1 pt = 4/3 px

