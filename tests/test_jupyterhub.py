"""The JupyterHub way to collect a class: nbgrader's exchange on a hub with local system users.

The test builds what a department server has (docs/jupyterhub.md), on 127.0.0.1 only:
JupyterHub from PyPI with configurable-http-proxy from npm, a dummy authenticator,
local system users created for the test (one instructor, three students) and an
nbgrader exchange folder. The instructor releases a lecture; each student's single-user
server is started through the hub's REST API, and the student fetches the lecture,
fills it in and submits it through the nbgrader extension of that server (the calls
the Assignments tab makes); the instructor collects the submissions and grades them
with the same ``tsidedu grade`` as for a local class. A student's server, opened in headless
Chromium through the hub's login, runs a notebook whose 3-D view of the 2R is drawn through
jupyter-server-proxy (docs/jupyterhub.md). Users, servers and folders are removed afterwards
and no process of theirs is left.
"""

import json
import os
import pwd
import re
import secrets
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import nbformat
import pytest
import requests
from _browser import CHROMIUM, MISSING, SHOTS, blocking_page, chromium, notebook, red_pixels, run_all, shoot_until
from _servers import serving

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
LECTURE = "03_lyapunov"
COURSE_ID = "tsidedu"
TEACHER = "tsid-teacher"
STUDENTS = {"tsid-ada": "solved", "tsid-ben": "untouched", "tsid-cleo": "solved"}
PROXY = shutil.which("configurable-http-proxy")

if os.getuid() != 0 or not PROXY or not shutil.which("useradd"):
    pytest.skip("the JupyterHub round trip needs root (it creates local users) and configurable-http-proxy "
                "(npm install -g configurable-http-proxy; .ci/run installs it)", allow_module_level=True)


def _free_ports(n):
    socks = [socket.socket() for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _as(user, *cmd, cwd, env):
    """Run ``cmd`` as a local user (runuser), failing the test with its output."""
    home = pwd.getpwnam(user).pw_dir
    run = subprocess.run(["runuser", "-u", user, "--", "env", f"HOME={home}", *[f"{k}={v}" for k, v in env.items()],
                          *cmd], cwd=cwd, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"{' '.join(cmd)} as {user} failed:\n{run.stdout}\n{run.stderr}"
    return run.stdout + run.stderr


@pytest.fixture(scope="module")
def site():
    """A temporary department server: users, exchange, nbgrader config, the instructor's course."""
    root = Path(tempfile.mkdtemp(prefix="tsidedu-hub-"))
    root.chmod(0o755)
    users = [TEACHER, *STUDENTS]
    # The venv's Python lives under the installing user's home (pyenv under /root here) and the
    # venv in the checkout (a 0700 `mktemp -d` folder in a clean-clone CI run): the course's users
    # must be able to run both, as on a server where they are installed system-wide.
    python_home = Path(os.path.realpath(sys.executable)).parents[3]
    reach = {a for top in (python_home, Path(VENV_BIN).resolve()) for a in (top, *top.parents)}
    opened = sorted(p for p in reach if p != Path("/") and not p.stat().st_mode & stat.S_IXOTH)
    modes = {p: p.stat().st_mode for p in opened}
    try:
        for p in opened:
            p.chmod(modes[p] | stat.S_IXOTH)
        for user in users:
            subprocess.run(["useradd", "--create-home", "--home-dir", str(root / "home" / user),
                            "--user-group", "--shell", "/bin/bash", user], check=True, capture_output=True)
        exchange = root / "exchange"
        exchange.mkdir()
        exchange.chmod(0o777)
        etc = root / "etc" / "jupyter"
        etc.mkdir(parents=True)
        (etc / "nbgrader_config.py").write_text(
            f"c = get_config()\nc.Exchange.root = {str(exchange)!r}\nc.CourseDirectory.course_id = {COURSE_ID!r}\n")
        env = {"JUPYTER_CONFIG_PATH": str(etc), "PATH": f"{VENV_BIN}:/usr/bin:/bin"}
        tree = root / "home" / TEACHER / "tsidedu"
        for name in ("solutions", "lectures"):
            shutil.copytree(REPO / name, tree / name, ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
        shutil.copytree(REPO / "course", tree / "course", ignore=shutil.ignore_patterns(
            "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange", ".nbgrader.log"))
        subprocess.run(["chown", "-R", f"{TEACHER}:{TEACHER}", str(tree)], check=True)
        yield root, tree / "course", env
    finally:
        for user in users:
            subprocess.run(["pkill", "-KILL", "-u", user], capture_output=True)
            subprocess.run(["userdel", "--remove", user], capture_output=True)
        for p, mode in modes.items():
            p.chmod(mode)
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="module")
def hub(site):
    """JupyterHub on 127.0.0.1 with a service token allowed to start and use the users' servers."""
    root, _, env = site
    port, hub_port, proxy_port = _free_ports(3)
    token = secrets.token_hex(24)
    config = root / "jupyterhub_config.py"
    config.write_text(f"""
c = get_config()
c.JupyterHub.ip = "127.0.0.1"
c.JupyterHub.port = {port}
c.JupyterHub.hub_ip = "127.0.0.1"
c.JupyterHub.hub_port = {hub_port}
c.ConfigurableHTTPProxy.api_url = "http://127.0.0.1:{proxy_port}"
c.ConfigurableHTTPProxy.command = [{PROXY!r}]
c.JupyterHub.db_url = "sqlite:///{root / 'jupyterhub.sqlite'}"
c.JupyterHub.cookie_secret_file = "{root / 'cookie_secret'}"
c.JupyterHub.authenticator_class = "dummy"
c.Authenticator.allowed_users = {set([TEACHER, *STUDENTS])!r}
c.JupyterHub.services = [{{"name": "course-test", "api_token": {token!r}}}]
c.JupyterHub.load_roles = [{{"name": "course-test", "services": ["course-test"],
                             "scopes": ["admin:users", "admin:servers", "access:servers"]}}]
c.Spawner.cmd = ["{VENV_BIN / 'jupyterhub-singleuser'}"]
c.Spawner.args = ["--LabApp.expose_app_in_browser=True", "--LabApp.news_url=None",
                  "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]   # for the browser test
c.Spawner.environment = {env!r}
c.Spawner.start_timeout = 180
c.Spawner.http_timeout = 180
""")
    base = f"http://127.0.0.1:{port}"
    api = requests.Session()
    api.headers["Authorization"] = f"token {token}"
    log = root / "jupyterhub.log"
    with serving([str(VENV_BIN / "jupyterhub"), "-f", str(config)], ready=f"{base}/hub/api/", log=log,
                 headers=dict(api.headers), cwd=root, env=dict(os.environ, PATH=f"{VENV_BIN}:{os.environ['PATH']}"),
                 timeout=180):
        yield base, api, log


def _start_server(base, api, user, log):
    """Start ``user``'s single-user server through the hub's REST API; its URL once it is ready."""
    r = api.post(f"{base}/hub/api/users/{user}/server")
    assert r.status_code in (201, 202), r.text
    for _ in range(360):
        server = api.get(f"{base}/hub/api/users/{user}").json()["servers"].get("", {})
        if server.get("ready"):
            return f"{base}/user/{user}"
        time.sleep(0.5)
    pytest.fail(f"the server of {user} did not start:\n{log.read_text()[-3000:]}")


def _solved(fetched):
    """The fetched release with every answer cell replaced by the solution's."""
    solution = nbformat.read(REPO / "solutions" / LECTURE / f"{LECTURE}.ipynb", as_version=4)
    answers = {c.metadata["nbgrader"]["grade_id"]: c.source for c in solution.cells
               if c.metadata.get("nbgrader", {}).get("solution")}
    for cell in fetched.cells:
        grade_id = cell.metadata.get("nbgrader", {}).get("grade_id")
        if cell.metadata.get("nbgrader", {}).get("solution") and grade_id in answers:
            cell.source = answers[grade_id]
    return fetched


@pytest.fixture(scope="module")
def round_trip(site, hub):
    """Release, three students fetch and submit through their hub servers, collect, grade."""
    root, course, env = site
    base, api, log = hub
    _as(TEACHER, str(VENV_BIN / "nbgrader"), "generate_assignment", LECTURE, "--force", cwd=course, env=env)
    _as(TEACHER, str(VENV_BIN / "nbgrader"), "release_assignment", LECTURE, "--force", cwd=course, env=env)
    listed = {}
    for user, answer in STUDENTS.items():
        url = _start_server(base, api, user, log)
        listed[user] = api.get(f"{url}/assignments", params={"course_id": COURSE_ID}).json()
        r = api.post(f"{url}/assignments/fetch", json={"course_id": COURSE_ID, "assignment_id": LECTURE})
        assert r.ok, r.text
        path = f"{LECTURE}/{LECTURE}.ipynb"
        fetched = nbformat.from_dict(api.get(f"{url}/api/contents/{path}").json()["content"])
        if answer == "solved":
            r = api.put(f"{url}/api/contents/{path}",
                        json={"type": "notebook", "format": "json", "content": _solved(fetched)})
            assert r.ok, r.text
        r = api.post(f"{url}/assignments/submit", json={"course_id": COURSE_ID, "assignment_id": LECTURE})
        assert r.ok and "success" not in r.json() or r.json().get("success"), r.text
        api.delete(f"{base}/hub/api/users/{user}/server")
    _as(TEACHER, str(VENV_BIN / "nbgrader"), "collect", LECTURE, cwd=course, env=env)
    grading = subprocess.run([sys.executable, "-m", "tsidedu", "grade", LECTURE, "--course", str(course)],
                             capture_output=True, text=True, timeout=1800,
                             env=dict(os.environ, JUPYTER_CONFIG_PATH=env["JUPYTER_CONFIG_PATH"]))
    return listed, course, grading


def test_students_see_the_released_lecture_in_their_assignment_list(round_trip):
    listed, _, _ = round_trip
    for user, reply in listed.items():
        released = [a["assignment_id"] for a in reply["value"] if a["status"] == "released"]
        assert released == [LECTURE], (user, reply)


def test_the_instructor_collects_every_submission(round_trip):
    _, course, _ = round_trip
    for user in STUDENTS:
        assert (course / "submitted" / user / LECTURE / f"{LECTURE}.ipynb").is_file(), user


def test_tsidedu_grade_scores_the_collected_class(round_trip):
    _, course, grading = round_trip
    assert grading.returncode == 0, grading.stdout[-3000:] + grading.stderr[-3000:]
    rows = [line.split(",") for line in (course / "grades.csv").read_text().splitlines()]
    header, rows = rows[0], [dict(zip(rows[0], r)) for r in rows[1:]]
    scores = {r["student_id"]: (float(r["raw_score"]), float(r["max_score"])) for r in rows
              if r["assignment"] == LECTURE}
    assert set(scores) == set(STUDENTS), (header, scores)
    for user, answer in STUDENTS.items():
        got, full = scores[user]
        assert full > 0
        assert got == (full if answer == "solved" else 0.0), (user, got, full)


def test_feedback_for_every_student(round_trip):
    _, course, _ = round_trip
    for user in STUDENTS:
        assert list((course / "feedback" / user / LECTURE).glob("*.html")), user


@pytest.mark.browser
def test_a_students_hub_server_draws_the_2r_through_the_proxy(hub, tmp_path):
    """A student logs in to the hub in Chromium and runs a notebook on their own server: the
    viewer's iframe is a path under ``/user/NAME/proxy/PORT/`` of the hub's address (no other
    host), and the 2R is drawn in it (its red tip in the scene); the server is stopped after."""
    if not CHROMIUM.exists():
        pytest.skip(MISSING)
    base, api, log = hub
    user = "tsid-ada"
    url = _start_server(base, api, user, log)
    cells = ["from tsidedu import viz\nfrom tsidedu.robots import Planar2R\nv = viz.viewer(Planar2R())\n"
             "v.display([0.9, -0.7])\nv", "print('notebook' + ' done')"]
    r = api.put(f"{url}/api/contents/view.ipynb", json={"type": "notebook", "format": "json",
                                                         "content": notebook(cells)})
    assert r.ok, r.text
    try:
        with chromium(tmp_path / "profile", {"width": 1100, "height": 900}) as context:
            page = blocking_page(context, (base,))
            page.goto(f"{base}/hub/login")
            page.fill("input[name=username]", user)
            page.fill("input[name=password]", "any")                    # the dummy authenticator
            page.click("#login_submit")
            page.wait_for_url(lambda u: "/hub/login" not in u)
            run_all(page, f"{url}/lab/tree/view.ipynb")
            iframe = page.locator("iframe.tsidedu-meshcat")
            src = iframe.get_attribute("src")
            assert re.fullmatch(rf"/user/{user}/proxy/\d+/tsidedu/view/1", src), src
            page.frame_locator("iframe.tsidedu-meshcat").frame_locator("iframe").locator("canvas").wait_for()
            shot = shoot_until(iframe, SHOTS / "jupyterhub-student-2r.png", lambda p: red_pixels(p) >= 8, tries=8)
            assert red_pixels(shot) >= 8, f"the 2R's red tip is not drawn on the student's hub server (see {shot})"
            assert page.blocked == [], page.blocked[:3]
    finally:
        for session in api.get(f"{url}/api/sessions").json():
            api.delete(f"{url}/api/sessions/{session['id']}")
        api.delete(f"{base}/hub/api/users/{user}/server")


def test_no_process_of_the_course_users_is_left(round_trip, hub):
    base, api, _ = hub
    for user in STUDENTS:
        for _ in range(60):
            if not api.get(f"{base}/hub/api/users/{user}").json()["servers"]:
                break
            time.sleep(0.5)
    left = subprocess.run(["pgrep", "-u", ",".join(STUDENTS), "-a"], capture_output=True, text=True).stdout
    assert left == "", left


def test_the_hub_config_matches_the_documented_one():
    doc = (REPO / "docs" / "jupyterhub.md").read_text()
    for setting in ("c.Exchange.root", "c.CourseDirectory.course_id", "nbgrader release_assignment",
                    "nbgrader collect", "tsidedu grade"):
        assert setting in doc, setting
    assert json.dumps(COURSE_ID) in doc or COURSE_ID in doc
