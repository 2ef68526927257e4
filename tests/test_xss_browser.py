"""A submission full of XSS vectors, graded, then opened in a real browser the way the instructor opens it.

One probe-lecture class (``xss`` of :mod:`adversarial.probe` and an honest student) is graded by
``tsidedu grade``; a JupyterLab with Formgrader is started on it (127.0.0.1, a free port) and
headless Chromium opens Formgrader's view of the submission, then its feedback page as the student
opens it (a file on disk). Each vector would ``fetch`` ``/api/contents/XSSMARK_<n>.txt`` (a PUT
writing a file) if it ran; no such request and no such file may appear. The control: the same
notebook as submitted, rendered the way Formgrader renders one (nbconvert's HTML), fires them.
"""
import contextlib
import io
import os
import secrets
import shutil
import socket
import sys
from pathlib import Path

import nbformat
import pytest
from _servers import serving

sys.path.insert(0, str(Path(__file__).parent))
from adversarial import probe  # noqa: E402
from adversarial import submissions as adv  # noqa: E402
from adversarial.classroom import REPO, run_grade  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.browser]

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]
if not CHROMIUM.exists():
    pytest.skip("headless browser tests need /usr/bin/chromium", allow_module_level=True)
STUDENT = "mallory"


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """The root folder of a graded class: ``mallory`` (every vector, right answers) and ``honest``."""
    from tsidedu.instructor import edition
    from tsidedu.instructor.course import load, release

    tmp = tmp_path_factory.mktemp("xss")
    root = tmp / "course"
    root.mkdir()
    shutil.copytree(REPO / "course" / "jupyter", root / "jupyter")
    (root / "nbgrader_config.py").write_text((REPO / "course" / "nbgrader_config.py").read_text()
                                             + f"\nc.TsideduCourse.assignments = ['{probe.LECTURE}']\n")
    probe.write_solution(tmp / "solutions")
    with contextlib.redirect_stdout(io.StringIO()):
        assert release(root, [probe.LECTURE]) == 0
    c = load(root)
    handout = nbformat.read(c.notebook(c.release, probe.LECTURE), as_version=4)
    adv.write(probe.xss(handout), c.notebook(c.submitted / STUDENT, probe.LECTURE))
    adv.write(probe.honest(handout), c.notebook(c.submitted / "honest", probe.LECTURE))
    package = tmp / "package" / "tsidedu"
    shutil.copytree(edition.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__"))
    rc, out = run_grade(root, package)
    assert rc == 0 and "3/3" in out, out
    return tmp


@pytest.fixture(scope="module")
def browser(graded, tmp_path_factory):
    """(base URL, Playwright page, every request URL the pages made) of a lab on the graded class."""
    from playwright.sync_api import sync_playwright

    course = graded / "course"
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(course / "jupyter"), JUPYTER_TOKEN=token,
               PATH=f"{REPO / '.venv' / 'bin'}:{os.environ['PATH']}")
    cmd = [str(REPO / ".venv" / "bin" / "jupyter"), "lab", "--ip=127.0.0.1", "--no-browser", f"--port={port}",
           f"--ServerApp.root_dir={graded}", *(["--allow-root"] if os.getuid() == 0 else [])]
    base = f"http://127.0.0.1:{port}"
    with serving(cmd, ready=f"{base}/api/status", headers={"Authorization": f"token {token}"},
                 log=graded / "lab.log", cwd=course, env=env), sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), args=ARGS,
            headless=True, viewport={"width": 1280, "height": 800})
        ctx.set_default_timeout(60_000)
        requests = []
        ctx.on("request", lambda request: requests.append(request.url))
        page = ctx.new_page()
        page.goto(f"{base}/lab?token={token}")
        yield base, page, requests
        ctx.close()


def markers(graded):
    return sorted(p.name for p in graded.rglob(f"{probe.XSS_MARK}_*"))


def fired(requests):
    return sorted({u.rsplit("/", 1)[-1] for u in requests if f"/api/contents/{probe.XSS_MARK}" in u})


def _open(page, url):
    page.goto(url)
    page.wait_for_load_state("load")
    for element in page.locator("details, a, img, div").all()[:200]:      # hover/toggle what a reader would
        with contextlib.suppress(Exception):
            element.hover(timeout=200)
    page.wait_for_timeout(2000)


def test_formgrader_and_the_feedback_page_run_nothing_of_the_students(graded, browser):
    base, page, requests = browser
    page.goto(f"{base}/formgrader/api/submitted_notebooks/{probe.LECTURE}/{probe.LECTURE}")
    import json

    ids = {row["student"]: row["id"] for row in json.loads(page.locator("body").inner_text())}
    _open(page, f"{base}/formgrader/submissions/{ids[STUDENT]}/")
    assert page.get_by_text(probe.XSS_MARK).count() > 0             # the student's text is there, as text
    # the feedback page as the student opens it: a file on their disk
    _open(page, (graded / "course" / "feedback" / STUDENT / probe.LECTURE / f"{probe.LECTURE}.html").as_uri())
    assert "hidden test: passed" in page.content(), page.content()[:1500]
    assert fired(requests) == [] and markers(graded) == []


def test_the_control_the_unsanitised_notebook_fires_its_vectors(graded, browser):
    from nbconvert import HTMLExporter

    base, page, requests = browser
    before = len(requests)
    submitted = graded / "course" / "submitted" / STUDENT / probe.LECTURE / f"{probe.LECTURE}.ipynb"
    nb = nbformat.read(submitted, as_version=4)
    nb.cells[2].outputs = [nbformat.v4.new_output("display_data", data={
        "text/html": f"<img src=x onerror=\"fetch('/api/contents/{probe.XSS_MARK}_control.txt')\">"})]
    body, _ = HTMLExporter().from_notebook_node(nb)
    (graded / "control.html").write_text(body, encoding="utf-8")
    _open(page, (graded / "control.html").as_uri())
    assert fired(requests[before:]) != []
