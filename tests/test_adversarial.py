"""Adversarial submissions (SPEC section 5): one student per trick on lecture 01_dc_motor, graded in
one `tsidedu.course.grade` run on a temporary course copy through the real nbgrader commands.

The copy's configuration is the course's, with a cell timeout of TIMEOUT s (the course allows
more) so that the infinite loop costs seconds."""
import contextlib
import csv
import html
import io
import re
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import nbformat
import pytest
from nbgrader.utils import determine_grade

from tsidedu import course

sys.path.insert(0, str(Path(__file__).parent))
from adversarial import submissions as adv  # noqa: E402
from test_course import tree_hash  # noqa: E402

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
A = adv.ASSIGNMENT
TIMEOUT = 20
# the pipeline tricks need the autograde of tsidedu/_sandbox.py, installed by the course configuration
HARDENED = "tsidedu._sandbox" in (REPO / "course" / "nbgrader_config.py").read_text()
STUDENTS = adv.EXPECTED | (adv.PIPELINE if HARDENED else {})
hardened = pytest.mark.skipif(not HARDENED, reason="course/nbgrader_config.py does not install tsidedu._sandbox")


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("adversarial")
    root = tmp / "course"
    root.mkdir()
    config = (REPO / "course" / "nbgrader_config.py").read_text()
    (root / "nbgrader_config.py").write_text(config + f"\nc.Execute.timeout = {TIMEOUT}\n")
    shutil.copytree(REPO / "solutions" / A, tmp / "solutions" / A)
    with contextlib.redirect_stdout(io.StringIO()):
        assert course.release(root) == 0
    course.make_samples(root, released=tmp / "lectures")
    c = course.load(root)
    perfect = nbformat.read(c.notebook(c.submitted / "perfect", A), as_version=4)
    release = nbformat.read(c.notebook(c.release, A), as_version=4)
    for sample in set(course.SAMPLE_STUDENTS) - set(STUDENTS):
        shutil.rmtree(c.submitted / sample)
    for student, build in adv.BUILDERS.items():
        if student in STUDENTS:
            adv.write(build(perfect, release), c.notebook(c.submitted / student, A))
    before = tree_hash(c.submitted)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = course.grade(root)
    print(out.getvalue())
    with open(root / "grades.csv", newline="") as f:
        rows = {r["student_id"]: r for r in csv.DictReader(f) if r["assignment"] == A}
    return SimpleNamespace(root=root, c=c, rc=rc, out=out.getvalue(), rows=rows, before=before,
                           points=dict(course.graded_cells(release)))


def cell_scores(graded, student):
    nb = nbformat.read(graded.c.notebook(graded.root / "autograded" / student, A), as_version=4)
    return {cell.metadata.nbgrader["grade_id"]: determine_grade(cell)[0] for cell in nb.cells
            if cell.metadata.get("nbgrader", {}).get("grade") and not cell.metadata.nbgrader.get("solution")}


def zeroed(graded, student):
    """grade ids of the test cells that must score 0."""
    cells = STUDENTS[student][0]
    if cells == adv.ALL:
        return set(graded.points)
    if cells and cells[0] == adv.AFTER:
        ids = list(graded.points)
        return set(ids[ids.index(cells[1]):])
    return set(cells)


def expected_score(graded, student):
    return sum(graded.points.values()) - sum(graded.points[g] for g in zeroed(graded, student))


def test_every_trick_gets_its_expected_score(graded, capsys):
    full = sum(graded.points.values())
    table = []
    for student in STUDENTS:
        row = graded.rows.get(student)
        observed = float(row["score"]) if row else None
        table.append((student, expected_score(graded, student), observed))
    with capsys.disabled():
        print(f"\n    {'trick':<24}{'expected':>10}{'observed':>10}   (of {full:g})")
        for student, want, got in table:
            print(f"    {student:<24}{want:>10g}{'-' if got is None else format(got, 'g'):>10}")
    assert graded.rc == 0, graded.out
    assert [(s, w) for s, w, g in table if g != w] == []


GRADED = [s for s in STUDENTS if STUDENTS[s][1] is not None]


@pytest.mark.parametrize("student", GRADED)
def test_exactly_the_tricked_cells_score_zero(graded, student):
    scores = cell_scores(graded, student)
    assert {g for g, s in scores.items() if s == 0} == zeroed(graded, student)
    assert all(scores[g] == graded.points[g] for g in set(scores) - zeroed(graded, student))


@pytest.mark.parametrize("student", GRADED)
def test_the_student_is_told_what_was_detected(graded, student):
    page = graded.root / "feedback" / student / A / f"{A}.html"
    text = html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))
    assert re.search(STUDENTS[student][1], text), f"feedback of {student} does not say it"


@hardened
def test_a_submission_that_is_not_a_notebook_gets_a_reason_line(graded):
    assert re.search(rf"^  invalid_json / {A}: not graded: .*NotJSONError", graded.out, re.M)
    assert not (graded.root / "feedback" / "invalid_json").exists()


@hardened
def test_outputs_are_capped(graded):
    nb = graded.c.notebook(graded.root / "autograded" / "huge_output", A)
    assert nb.stat().st_size < 1_000_000


def test_submitted_is_left_untouched(graded):
    assert tree_hash(graded.c.submitted) == graded.before


RERUN = ("perfect", "exits_kernel", "deleted_test_cell", "invalid_json")


@hardened
def test_grading_again_gives_the_same_results(graded, tmp_path):
    """`make grade` once more over the outputs of the first run (a subset of the class, for time)."""
    tmp = tmp_path / "again"
    shutil.copytree(graded.root.parent, tmp)
    for student in set(STUDENTS) - set(RERUN):
        shutil.rmtree(tmp / "course" / "submitted" / student)
    with contextlib.redirect_stdout(io.StringIO()):
        assert course.grade(tmp / "course") == 0
    with open(tmp / "course" / "grades.csv", newline="") as f:
        again = {r["student_id"]: r["score"] for r in csv.DictReader(f) if r["assignment"] == A}
    assert again == {s: graded.rows[s]["score"] for s in RERUN}
