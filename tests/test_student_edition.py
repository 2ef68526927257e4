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
                or n in ("tsidedu/course.py",) or "gradebook" in n or "submitted" in n]
    with zipfile.ZipFile(out / "tsidedu-student.zip") as z:
        assert {n.split("/", 1)[1] for n in z.namelist()} == names
    makefile = (folder / "Makefile").read_text()
    assert "\nlab:" in makefile and "\ntest:" in makefile and "nbgrader validate" in makefile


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
