"""The instructor's lab as a browser sees it: `make lab` is the course's home.

A JupyterLab server is started exactly as `make lab` starts it (in ``course/``, with
``course/jupyter`` as its Jupyter configuration), on a copy of the course tree in a
temporary folder so the repository is not touched, and headless Chromium (Playwright)
reads what an instructor sees: Formgrader's list of assignments and students, where
the gradebook is written, and that no page shows the server's token.
"""

import json
import os
import secrets
import shutil
import socket
import stat
import sys
from pathlib import Path

import pytest
from _servers import serving

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[1]
CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]
STUDENTS = ("ada", "ben", "cleo")
LAB = {}                  # who the lab runs as: lab_command's note and the server's pid
if not CHROMIUM.exists():
    pytest.skip("headless browser tests need /usr/bin/chromium (apt-get install chromium; "
                ".ci/run installs it)", allow_module_level=True)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _course_tree(root):
    """solutions/, lectures/ and course/ as the lab expects them, with three submitted students."""
    for name in ("solutions", "lectures"):
        shutil.copytree(REPO / name, root / name)
    course = root / "course"
    shutil.copytree(REPO / "course", course, ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "exchange", "grades.csv"))
    lecture = sorted(p.name for p in (root / "lectures").glob("[0-9][0-9]_*"))[0]
    for student in STUDENTS:
        target = course / "submitted" / student / lecture
        target.mkdir(parents=True)
        shutil.copy(root / "lectures" / lecture / f"{lecture}.ipynb", target)
    return course


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """(base URL, token, course folder, server log) of a lab started the way `make lab` does."""
    from tsidedu.instructor.lab import lab_command

    root = tmp_path_factory.mktemp("lab")
    course = _course_tree(root)
    # pytest's temporary folders and pyenv's Python (under /root here) are closed to other users; on an
    # instructor's machine they are not: open them (o+x) while the lab runs, as the JupyterHub test does
    python = Path(os.path.realpath(sys.executable)).parents[3]
    venv = Path(sys.prefix).resolve()            # a clean clone in a 0700 `mktemp -d` folder: its venv too
    reach = {a for top in (root, python, venv) for a in (top, *top.parents)}
    modes = {p: p.stat().st_mode for p in reach if p != Path("/") and not p.stat().st_mode & stat.S_IXOTH}
    port, token = _free_port(), secrets.token_hex(16)
    try:
        for p, mode in modes.items():
            p.chmod(mode | stat.S_IXOTH)
        cmd, env, note = lab_command(course, [f"--port={port}", f"--ServerApp.root_dir={root}"])
        env["JUPYTER_TOKEN"] = token
        log = root / "lab.log"
        base = f"http://127.0.0.1:{port}"
        with serving(cmd, ready=f"{base}/api/status", headers={"Authorization": f"token {token}"}, log=log,
                     cwd=course, env=env) as proc:
            LAB["note"], LAB["pid"] = note, proc.pid
            yield base, token, course, log
    finally:
        for p, mode in modes.items():
            p.chmod(mode)


@pytest.fixture(scope="module")
def page(lab, tmp_path_factory):
    from playwright.sync_api import sync_playwright

    base, token, _, _ = lab
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), args=ARGS,
            headless=True, viewport={"width": 1280, "height": 800})
        ctx.set_default_timeout(60_000)
        page = ctx.new_page()
        page.goto(f"{base}/lab?token={token}")       # logs in: the token becomes a cookie
        yield page
        ctx.close()


def _rows(page, url):
    """The text of each row of a Formgrader table, once its script has filled it."""
    page.goto(url)
    page.wait_for_function("document.querySelectorAll('#main-table tr[role=row] td').length > 1"
                           " && !document.body.innerText.includes('Loading, please wait')", timeout=120_000)
    return [r.split("\t") for r in page.locator("#main-table tr").all_inner_texts() if r.strip()]


def test_formgrader_lists_every_lecture_of_the_course(lab, page):
    base, *_ = lab
    names = [row[0].strip() for row in _rows(page, f"{base}/formgrader/manage_assignments")]
    lectures = sorted(p.parent.name for p in REPO.glob("solutions/[0-9][0-9]_*/*.ipynb"))
    assert sorted(names) == lectures, names   # never the template (lecture_template/, outside the source tree)


def test_formgrader_sees_the_submitted_class_and_writes_its_gradebook_in_the_course(lab, page):
    base, _, course, _ = lab
    seen = {cell.strip() for row in _rows(page, f"{base}/formgrader/manage_students") for cell in row}
    assert set(STUDENTS) <= seen, seen
    assert (course / "gradebook.db").is_file()
    assert not (course.parent / "gradebook.db").exists(), "a gradebook at the server root means the course was missed"


def test_no_page_shows_the_server_token(lab, page):
    base, token, _, log = lab
    for url in ("/formgrader/manage_assignments", "/formgrader/manage_students", "/formgrader/gradebook"):
        page.goto(f"{base}{url}")
        page.wait_for_timeout(1500)
        assert token not in page.content(), url
    assert "Unwritable directory" not in log.read_text(), "the exchange folder is missing"


@pytest.fixture(scope="module")
def student_lab(tmp_path_factory):
    """The student edition's lab, started the way its Makefile starts it; (base URL, token, edition)."""
    from tsidedu.instructor.edition import student_edition

    edition = student_edition(tmp_path_factory.mktemp("edition"))
    port, token = _free_port(), secrets.token_hex(16)
    env = dict(os.environ, JUPYTER_CONFIG_DIR=str(edition / "jupyter"), JUPYTER_TOKEN=token, PYTHONPATH=str(edition),
               PATH=f"{REPO / '.venv' / 'bin'}:{os.environ['PATH']}")
    cmd = [str(REPO / ".venv" / "bin" / "jupyter"), "lab", "--ip=127.0.0.1", "--no-browser", f"--port={port}",
           f"--ServerApp.root_dir={edition}", *(["--allow-root"] if os.getuid() == 0 else [])]
    base = f"http://127.0.0.1:{port}"
    with serving(cmd, ready=f"{base}/api/status", headers={"Authorization": f"token {token}"},
                 log=edition.parent / "lab.log", cwd=edition, env=env):
        yield base, token, edition


def test_the_student_lab_has_validate_and_no_instructor_extensions(student_lab, page):
    base, token, _ = student_lab
    page.goto(f"{base}/lab/tree/lectures/01_dc_motor/01_dc_motor.ipynb?token={token}")
    config = json.loads(page.locator("#jupyter-config-data").text_content())
    disabled = set(config.get("disabledExtensions", []))          # the server lists what page_config.json switched off
    assert {"@jupyter/nbgrader:formgrader", "@jupyter/nbgrader:create-assignment"} <= disabled
    assert "@jupyter/nbgrader:validate-assignment" not in disabled
    page.get_by_role("button", name="Validate").first.wait_for(timeout=120_000)
    assert page.get_by_text("Formgrader").count() == 0


def test_validate_in_the_student_lab_shows_each_failing_exercise_in_two_lines(student_lab, page):
    """The Validate dialog as a student reads it on the untouched 01: per failing test cell,
    nbgrader's "The following cell failed:", the cell, then our two-line error (the check's
    message, then where in the test cell) -- no traceback through the package."""
    import nbformat

    base, token, edition = student_lab
    page.goto(f"{base}/lab/tree/lectures/01_dc_motor/01_dc_motor.ipynb?token={token}")
    page.get_by_role("button", name="Validate").first.click()
    dialog = page.locator(".jp-Dialog")
    dialog.get_by_text("The following cell failed:").first.wait_for(timeout=300_000)
    (REPO / "build" / "screenshots").mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(REPO / "build" / "screenshots" / "lab-validate-untouched-01.png"))
    texts = dialog.locator(".validation-failed .jp-RenderedText pre").all_inner_texts()
    sources, errors = texts[0::2], texts[1::2]
    nb = nbformat.read(edition / "lectures" / "01_dc_motor" / "01_dc_motor.ipynb", as_version=4)
    graded = [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade")
              and not c.metadata["nbgrader"].get("solution")]
    assert len(errors) == len(sources) == len(graded), (len(errors), len(graded))
    print("first lines of the Validate dialog:", errors[0].splitlines())
    assert "is not implemented yet" in errors[0].splitlines()[0], errors[0]
    for error in errors:
        lines = error.strip().splitlines()
        assert len(lines) <= 2 and "Traceback" not in error and "grading.py" not in error, error
        assert lines[-1].startswith("(in the test cell, line "), error
    page.get_by_role("button", name="Ok").first.click()


def test_the_lab_does_not_run_as_root(lab, page):
    """As root, `make lab` starts the server as the instructor account, which owns the course outputs."""
    import pwd

    from tsidedu.instructor.lab import INSTRUCTOR_USER

    base, _, course, _ = lab
    uid = next(int(line.split()[1]) for line in open(f"/proc/{LAB['pid']}/status") if line.startswith("Uid:"))
    if os.geteuid() != 0:
        assert uid == os.geteuid(), LAB["note"]
        return
    assert (uid, LAB["note"]) == (pwd.getpwnam(INSTRUCTOR_USER).pw_uid, LAB["note"])
    assert "AS ROOT" not in LAB["note"]
    _rows(page, f"{base}/formgrader/manage_students")      # Formgrader wrote the gradebook as that user
    assert (course / "gradebook.db").stat().st_uid == uid
