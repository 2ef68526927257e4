"""The student edition holds the lectures and the package, and no line of any solution or hidden test."""
import json
import zipfile
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import edition

REPO = Path(__file__).resolve().parents[1]
MARKERS = (("### BEGIN SOLUTION", "### END SOLUTION"), ("### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"))


def secret_lines():
    """Non-trivial lines between the solution and hidden-test markers of every solution notebook.

    A line also written outside the markers of a solution notebook (an import repeated in a
    visible test, a worked example's ``def policy(t, q, v):``) or in the package students get
    anyway (a solution may repeat what ``tsidedu`` computes) is public, and one of fewer than 16
    characters (``return x``) is no evidence.
    """
    inside = {}
    outside = {line.strip() for name, data in edition.package_files(REPO / "tsidedu").items()
               for line in data.decode("utf-8", "replace").splitlines()}
    for path in sorted(REPO.glob("solutions/[0-9][0-9]_*/*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        for cell in nb.cells:
            end = None
            for line in cell.source.splitlines():
                text = line.strip()
                begin = [e for b, e in MARKERS if text == b]
                if begin:
                    end = begin[0]
                elif end and text == end:
                    end = None
                elif end:
                    inside.setdefault(text, path.relative_to(REPO))
                else:
                    outside.add(text)
    return {line: path for line, path in inside.items() if line not in outside and len(line) >= 16}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("edition")
    return out, edition.student_edition(out, REPO)


def contents(out):
    """``{name: text}`` of every file of the edition folder and of every member of the zip."""
    texts = {str(p.relative_to(out)): p.read_bytes().decode("utf-8", "replace") for p in out.rglob("*") if p.is_file()}
    with zipfile.ZipFile(out / "tsidedu-student.zip") as z:
        texts |= {f"zip:{name}": z.read(name).decode("utf-8", "replace") for name in z.namelist()}
    return texts


def notebook_lines(text):
    """The cell source lines of a notebook's JSON (lines as a notebook stores them), else the text's lines."""
    try:
        nb = json.loads(text)
        return {line.strip() for cell in nb.get("cells", []) for line in "".join(cell.get("source", "")).splitlines()}
    except (ValueError, AttributeError):
        return {line.strip() for line in text.splitlines()}


def test_there_are_secrets_to_look_for():
    secrets = secret_lines()
    assert len(secrets) > 100
    assert {p.parent.name for p in secrets.values()} == {p.parent.name for p in REPO.glob("solutions/[0-9]*/*.ipynb")}


def test_no_solution_or_hidden_test_line_is_anywhere_in_the_edition(built):
    out, _ = built
    secrets = secret_lines()
    leaks = [(line, str(secrets[line]), name) for name, text in contents(out).items()
             for line in notebook_lines(text) & set(secrets)]
    assert leaks == []
    # the same scan sees a leak: a solution notebook dropped into a copy of the edition
    text = (REPO / sorted(set(map(str, secrets.values())))[0]).read_text()
    assert notebook_lines(text) & set(secrets)


def test_the_edition_holds_what_students_need_and_nothing_of_the_instructor(built):
    out, folder = built
    names = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
    lectures = {str(p.relative_to(REPO)) for p in REPO.glob("lectures/[0-9]*/*.ipynb")}
    assert lectures and lectures <= names
    assert {"environment.txt", "README.md", "Makefile", "tsidedu/__init__.py", "tsidedu/grading/__init__.py"} <= names
    assert not [n for n in names if n.startswith(("solutions/", "course/", "tsidedu/instructor/", "tests/"))
                or "gradebook" in n or "submitted" in n]
    with zipfile.ZipFile(out / "tsidedu-student.zip") as z:
        assert {n.split("/", 1)[1] for n in z.namelist()} == names
    makefile = (folder / "Makefile").read_text()
    assert "\nlab:" in makefile and "\ntest:" in makefile and "-m tsidedu.grading.validation" in makefile
    assert (folder / "environment.txt").read_text() == (REPO / edition.STUDENT_LOCK).read_text()
    disabled = json.loads((folder / "jupyter" / "labconfig" / "page_config.json").read_text())["disabledExtensions"]
    assert "@jupyter/nbgrader:menu" in disabled and "@jupyter/nbgrader:validate-assignment" not in disabled
    assert "use_summary_validator()" in (folder / "nbgrader_config.py").read_text()


#: what the students' lock must not hold: the instructor's, the website's and the tests' tools
NOT_FOR_STUDENTS = ("playwright", "jupyterhub", "dask", "distributed", "pytest", "ruff", "sphinx", "copydetect",
                    "proxsuite", "daqp", "myst-nb", "jupyter-cache")


def _pins(path):
    return {line.split("==")[0].lower().replace("_", "-"): line.split("==")[1].strip()
            for line in path.read_text().splitlines() if "==" in line and not line.startswith("#")}


def test_the_student_lock_is_the_lectures_and_the_lab_pinned_as_the_course():
    student, course = _pins(REPO / edition.STUDENT_LOCK), _pins(REPO / "environment.txt")
    assert not [name for name in student if name in NOT_FOR_STUDENTS or name.startswith(NOT_FOR_STUDENTS)]
    for needed in ("jupyterlab", "nbgrader", "numpy", "scipy", "control", "matplotlib", "meshcat", "pin",
                   "quadprog", "example-robot-data", "ipywidgets", "jupyter-server-proxy"):
        assert needed in student, needed
    assert {name: v for name, v in student.items() if course.get(name) != v} == {}   # the same versions
    assert len(student) < 0.75 * len(course)


def _make_n(folder, target, user=None):
    """``make -n TARGET`` in the edition (what it would run), as root or as ``user``."""
    import subprocess

    cmd = ["make", "-n", "-C", str(folder), target]
    if user is not None:
        cmd = ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups", *cmd]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_make_lab_passes_allow_root_only_as_root_and_says_so(built, tmp_path):
    import os
    import shutil
    import tempfile

    _, folder = built
    if os.geteuid() != 0:
        pytest.skip("needs root to compare root with a normal user")
    plain = Path(tempfile.mkdtemp(prefix="edition-make-"))           # readable by an unprivileged user
    try:
        shutil.copy(folder / "Makefile", plain / "Makefile")
        (plain / "environment.txt").write_text("")
        plain.chmod(0o755)
        as_root, as_user = _make_n(plain, "lab"), _make_n(plain, "lab", user=65534)
        assert as_root.returncode == 0 and as_user.returncode == 0, (as_root.stderr, as_user.stderr)
        lab = [line for line in as_root.stdout.splitlines() if "jupyter lab" in line or "--ServerApp" in line]
        assert "--allow-root" in " ".join(lab) and "running as root" in as_root.stdout
        assert "--allow-root" not in as_user.stdout and "running as root" not in as_user.stdout
        assert "tsidedu-student.pth" in as_user.stdout           # the kernels import the edition's tsidedu
    finally:
        shutil.rmtree(plain)


@pytest.mark.slow
def test_the_package_of_the_edition_imports_without_the_instructor_parts(built, tmp_path):
    import subprocess
    import sys

    _, folder = built
    # as on a student's machine: the edition first on the path, and not this repository's editable install
    code = ("import sys; sys.path.insert(0, sys.argv[1]); "
            "sys.meta_path[:] = [f for f in sys.meta_path if getattr(f, '__name__', '') != '_EditableFinder']; "
            "import tsidedu, tsidedu.grading, tsidedu.cli; "
            "assert tsidedu.__file__.startswith(sys.argv[1]); "
            "import importlib.util as u; assert u.find_spec('tsidedu.instructor') is None; print('ok')")
    proc = subprocess.run([sys.executable, "-c", code, str(folder)], capture_output=True, text=True, cwd=tmp_path)
    assert proc.stdout.strip() == "ok", proc.stderr


def test_slim_env_keeps_the_ur5_and_removes_only_what_is_never_used(built, tmp_path):
    """slim_env.py on a stand-in of the edition's .venv: the UR5's model and the libraries stay,
    the other robots, the C++ headers and the CMake files go; nothing outside that .venv is touched."""
    import shutil
    import subprocess
    import sys

    _, folder = built
    copy = tmp_path / "edition"
    copy.mkdir()
    shutil.copy(folder / "slim_env.py", copy / "slim_env.py")
    prefix = copy / ".venv" / "lib" / "python3.11" / "site-packages" / "cmeel.prefix"
    keep = [prefix / "share/example-robot-data/robots/ur_description/urdf/ur5.urdf", prefix / "lib/libpinocchio.so",
            copy / "lectures/include/notes.txt"]
    drop = [prefix / "share/example-robot-data/robots/talos_data/meshes/a.stl", prefix / "include/boost/x.hpp",
            prefix / "share/cmake/pinocchio/config.cmake", prefix / "share/doc/readme"]
    for path in keep + drop:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("x")
    done = subprocess.run([sys.executable, str(copy / "slim_env.py")], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert [p.exists() for p in keep] == [True] * len(keep)
    assert [p.exists() for p in drop] == [False] * len(drop)
