"""The nbgrader round trip on a temporary copy of the course: release, autograde the bundled
sample class, feedback, export, validate -- through the real nbgrader commands."""
import contextlib
import csv
import hashlib
import io
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import nbformat
import pytest

from tsidedu import course

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
# The round trip grades these lectures (the others are run by test_notebooks.py): a sample
# class of 5 students costs 4 notebook executions per lecture.
ROUND_TRIP = [a for a in ("01_dc_motor", "04_computed_torque")
              if (REPO / "solutions" / a / f"{a}.ipynb").is_file()]


def tree_hash(folder):
    h = hashlib.sha256()
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def run_quietly(fn, *args):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = fn(*args)
    return rc, out.getvalue()


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    """A copy of the course with the round-trip lectures, released and graded."""
    if not ROUND_TRIP:
        pytest.skip("none of the round-trip lectures is in solutions/ yet")
    tmp = tmp_path_factory.mktemp("roundtrip")
    root = tmp / "course"
    root.mkdir()
    shutil.copy2(REPO / "course" / "nbgrader_config.py", root)
    for a in ROUND_TRIP:
        shutil.copytree(REPO / "solutions" / a, tmp / "solutions" / a)
        for sample in sorted((REPO / "course" / "submitted").glob(f"*/{a}")):
            shutil.copytree(sample, root / "submitted" / sample.parent.name / a)
    release_rc, release_out = run_quietly(course.release, root)
    before = tree_hash(root / "submitted")
    grade_rc, grade_out = run_quietly(course.grade, root)
    print(grade_out)
    return SimpleNamespace(root=root, tmp=tmp, c=course.load(root), release_rc=release_rc,
                           release_out=release_out, grade_rc=grade_rc, grade_out=grade_out,
                           submitted_before=before)


def points(nb, cells):
    return sum(float(c.metadata.nbgrader["points"]) for c in cells)


def graded_test_cells(nb):
    return [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade")
            and not c.metadata.nbgrader.get("solution")]


def expected_scores(c, assignment):
    """Scores the sample class must get, read off the notebooks (not off tsidedu.course)."""
    solution = nbformat.read(c.notebook(c.source, assignment), as_version=4)
    full = points(solution, graded_test_cells(solution))
    perfect = nbformat.read(c.notebook(c.submitted / "perfect", assignment), as_version=4)
    wrong = nbformat.read(c.notebook(c.submitted / "two_wrong", assignment), as_version=4)
    changed = [i for i, (x, y) in enumerate(zip(perfect.cells, wrong.cells)) if x.source != y.source]
    assert len(changed) == 2 and all(wrong.cells[i].metadata.nbgrader["solution"] for i in changed)
    answers = [i for i, cell in enumerate(wrong.cells) if cell.metadata.get("nbgrader", {}).get("solution")]
    lost = 0.0
    for i in changed:                       # the tests between a changed answer and the next answer
        end = min([j for j in answers if j > i], default=len(wrong.cells))
        lost += points(wrong, [cell for cell in graded_test_cells(wrong) if i < wrong.cells.index(cell) < end])
    assert 0 < lost < full
    return {"perfect": full, "two_wrong": full - lost, "untouched": 0.0, "import_error": 0.0,
            "corrupt": 0.0}, full


def exported(root):
    with open(root / "grades.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_release_writes_every_round_trip_lecture(graded):
    assert graded.release_rc == 0
    for a in ROUND_TRIP:
        assert re.search(rf"^{a}: .*lectures/{a}/{a}.ipynb \(\d+ graded cells", graded.release_out, re.M)
        assert (graded.tmp / "lectures" / a / f"{a}.ipynb").is_file()


def test_autograde_gives_the_exact_expected_scores(graded):
    assert graded.grade_rc == 0
    rows = {(r["student_id"], r["assignment"]): r for r in exported(graded.root)}
    for a in ROUND_TRIP:
        expected, full = expected_scores(graded.c, a)
        for student, score in expected.items():
            row = rows[(student, a)]
            assert (float(row["score"]), float(row["max_score"])) == (score, full), (student, a)


def test_export_has_one_row_per_student_and_assignment(graded):
    keys = [(r["student_id"], r["assignment"]) for r in exported(graded.root)]
    assert sorted(keys) == sorted((s, a) for s in course.SAMPLE_STUDENTS for a in ROUND_TRIP)


def test_feedback_html_for_every_graded_submission(graded):
    for a in ROUND_TRIP:
        for student in course.SAMPLE_STUDENTS:
            html = graded.root / "feedback" / student / a / f"{a}.html"
            assert html.is_file() == (student != "corrupt"), (student, a)
        text = (graded.root / "feedback" / "import_error" / a / f"{a}.html").read_text()
        assert "ModuleNotFoundError" in text and "tsidedu.nonexistent" in text


def test_score_table_progress_and_reasons_are_printed(graded):
    out = graded.grade_out
    n = len(ROUND_TRIP) * len(course.SAMPLE_STUDENTS)
    assert re.search(rf"^\[{n}/{n}\] ", out, re.M)
    for a in ROUND_TRIP:
        full = expected_scores(graded.c, a)[1]
        assert re.search(rf"^perfect\s.*\b{full:g}/{full:g}\b", out, re.M)
        assert re.search(rf"^  corrupt / {a}: not graded: .*NotJSONError", out, re.M)
        assert re.search(rf"^  import_error / {a}: -{full:g} in \d+ test cell\(s\), first .*"
                         r"other cell\(s\) raised, first ModuleNotFoundError", out, re.M)
    assert re.search(r"^corrupt\s+not graded", out, re.M)


def test_grading_leaves_submitted_untouched_and_fills_the_course_root(graded):
    assert tree_hash(graded.root / "submitted") == graded.submitted_before
    assert (graded.root / "gradebook.db").is_file()
    assert sorted(p.name for p in (graded.root / "autograded").iterdir()) == \
        sorted(s for s in course.SAMPLE_STUDENTS if s != "corrupt")


def test_the_stub_only_release_fails_every_graded_cell_under_nbgrader_validate_invert(graded):
    for a in ROUND_TRIP:
        proc = subprocess.run([sys.executable, "-m", "nbgrader", "validate", "--invert",
                               str(graded.tmp / "lectures" / a / f"{a}.ipynb")],
                              cwd=graded.root, env=course._environment(), capture_output=True, text=True)
        assert "Success! The notebook does not pass any tests." in proc.stdout, proc.stdout + proc.stderr


def test_validate_passes_solutions_and_flags_a_release_that_still_passes(graded):
    """One `validate` run: every solution passes; the release that holds its solutions is flagged."""
    leaky = ROUND_TRIP[0]
    shutil.copy2(graded.tmp / "solutions" / leaky / f"{leaky}.ipynb", graded.tmp / "lectures" / leaky)
    try:
        rc, out = run_quietly(course.validate, graded.root)
    finally:
        run_quietly(course.release, graded.root)
    assert rc == 1 and out.endswith("validate: 1 notebook(s) FAILED\n"), out
    for a in ROUND_TRIP:
        assert re.search(rf"solutions/{a}/{a}.ipynb: (\d+)/\1 graded cells pass \([\d.]+ s\) OK$", out, re.M)
        verdict = "FAILED" if a == leaky else "OK"
        assert re.search(rf"lectures/{a}/{a}.ipynb: \d+/\d+ graded cells pass \([\d.]+ s\) {verdict}$", out, re.M)
    assert "passes in the release (the stub should fail it)" in out
