"""A new lecture made by following CONTRIBUTING.md ("Adding a lecture") from the template works.

The template is copied as lecture ``99_template`` into a copy of the course, released with
nbgrader, and both notebooks are executed the way grading executes them: the solution
gets every point, the release none, and the release holds nothing of the solution or
of the instructor's notes. The template lives outside nbgrader's source folder, so
Formgrader does not list it as an assignment.
"""

import shutil
from pathlib import Path

import nbformat
import pytest

from tsidedu.instructor import course

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
TEMPLATE = REPO / "lecture_template" / "NN_name.ipynb"
NAME = "99_template"


@pytest.fixture(scope="module")
def new_lecture(tmp_path_factory):
    root = tmp_path_factory.mktemp("new-lecture")
    (root / "solutions" / NAME).mkdir(parents=True)
    shutil.copy(TEMPLATE, root / "solutions" / NAME / f"{NAME}.ipynb")          # CONTRIBUTING step 1
    (root / "lectures").mkdir()
    shutil.copytree(REPO / "course", root / "course", ignore=shutil.ignore_patterns(
        "submitted", "autograded", "feedback", "gradebook.db", "grades.csv", "exchange"))
    c = course.load(root / "course")
    assert c.assignments == [NAME], "nbgrader_config.py finds every solutions/NN_name/NN_name.ipynb"
    course.release(root / "course", [NAME])                                      # CONTRIBUTING step 8
    return root, c


def test_the_template_solution_gets_every_point(new_lecture):
    root, c = new_lecture
    run = course.run_notebook(root / "solutions" / NAME / f"{NAME}.ipynb", c.root)
    assert run.points >= 3 and run.score == run.points, run.grades
    assert run.errors == []


def test_the_template_release_scores_zero_and_runs_otherwise(new_lecture):
    root, c = new_lecture
    run = course.run_notebook(root / "lectures" / NAME / f"{NAME}.ipynb", c.root)
    assert run.points >= 3 and run.score == 0, run.grades
    assert all(why for *_, why in run.grades), "every failing test says why"


def test_the_template_release_holds_no_solution_and_no_instructor_notes(new_lecture):
    root, _ = new_lecture
    release = nbformat.read(root / "lectures" / NAME / f"{NAME}.ipynb", as_version=4)
    text = "\n".join(cell.source for cell in release.cells)
    assert "BEGIN SOLUTION" not in text and "BEGIN HIDDEN TESTS" not in text
    assert "Instructor answers" not in text
    assert "Kd_design = 2.0 * zeta" not in text



def test_nbgrader_lists_the_lectures_and_not_the_template():
    """nbgrader's own listing of the source folder (what Formgrader's "Manage assignments" shows)."""
    from nbgrader.apps import NbGraderAPI
    from nbgrader.coursedir import CourseDirectory
    from traitlets.config.loader import PyFileConfigLoader

    config = PyFileConfigLoader("nbgrader_config.py", path=str(REPO / "course")).load_config()
    listed = NbGraderAPI(CourseDirectory(config=config), config=config).get_source_assignments()
    lectures = {p.parent.name for p in REPO.glob("solutions/[0-9][0-9]_*/*.ipynb") if p.stem == p.parent.name}
    assert listed == lectures and len(lectures) >= 8, listed
    assert TEMPLATE.is_file() and not TEMPLATE.is_relative_to(REPO / "solutions")
