"""The nbgrader round trip through the real commands: release, autograde the sample class in the
sandbox, feedback, export, validate; the sandbox refused when missing, the unsafe mode reported."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from adversarial.classroom import copy_class, graded_class, run_grade  # noqa: E402

from tsidedu.instructor import nbgrader_command, sandbox, validate  # noqa: E402
from tsidedu.instructor.samples import SAMPLE_STUDENTS  # noqa: E402

pytestmark = pytest.mark.slow

A = "01_dc_motor"


@pytest.fixture(scope="module")
def graded():
    return graded_class()


def points(cells):
    return sum(float(c.metadata.nbgrader["points"]) for c in cells)


def graded_test_cells(nb):
    return [c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade")
            and not c.metadata.nbgrader.get("solution")]


def expected_scores(c, assignment):
    """Scores the sample class must get, read off the notebooks (not off tsidedu.instructor)."""
    solution = nbformat.read(c.notebook(c.source, assignment), as_version=4)
    full = points(graded_test_cells(solution))
    perfect = nbformat.read(c.notebook(c.submitted / "perfect", assignment), as_version=4)
    wrong = nbformat.read(c.notebook(c.submitted / "two_wrong", assignment), as_version=4)
    changed = [i for i, (x, y) in enumerate(zip(perfect.cells, wrong.cells)) if x.source != y.source]
    assert len(changed) == 2 and all(wrong.cells[i].metadata.nbgrader["solution"] for i in changed)
    answers = [i for i, cell in enumerate(wrong.cells) if cell.metadata.get("nbgrader", {}).get("solution")]
    lost = 0.0
    for i in changed:                       # the tests between a changed answer and the next answer
        end = min([j for j in answers if j > i], default=len(wrong.cells))
        lost += points([cell for cell in graded_test_cells(wrong) if i < wrong.cells.index(cell) < end])
    assert 0 < lost < full
    return {"perfect": full, "two_wrong": full - lost, "untouched": 0.0, "import_error": 0.0}, full


def test_release_writes_the_lectures(graded):
    for a in (A, "90_probe"):
        assert (graded.tmp / "lectures" / a / f"{a}.ipynb").is_file()


def test_autograde_gives_the_exact_expected_scores(graded):
    assert graded.rc == 0, graded.out
    expected, full = expected_scores(graded.c, A)
    for student, score in expected.items():
        row = graded.rows[(student, A)]
        assert (float(row["score"]), float(row["max_score"])) == (score, full), student


def test_export_has_one_row_per_student_and_assignment(graded):
    keys = {(s, a) for s in graded.c.students() for a in graded.c.assignments
            if os.path.lexists(graded.c.submitted / s / a)}
    assert keys <= set(graded.rows)          # nbgrader exports every student x assignment pair,
    assert all((float(graded.rows[k]["score"]), graded.rows[k]["status"]) == (0, "not submitted")
               for k in set(graded.rows) - keys)                                        # 0 when not submitted


def test_an_ungraded_submission_has_a_status_and_no_score(graded):
    row = graded.rows[("corrupt", A)]
    assert row["status"].startswith("not graded: ") and "NotJSONError" in row["status"] and row["score"] == ""
    assert graded.rows[("perfect", A)]["status"] == "graded"


def test_feedback_html_for_every_graded_submission(graded):
    for student in SAMPLE_STUDENTS:
        html = graded.root / "feedback" / student / A / f"{A}.html"
        assert html.is_file() == (student != "corrupt"), student
    text = (graded.root / "feedback" / "import_error" / A / f"{A}.html").read_text()
    assert "ModuleNotFoundError" in text and "tsidedu.nonexistent" in text


def test_score_table_progress_and_reasons_are_printed(graded):
    out = graded.out
    n = len(re.findall(r"^\[\d+/(\d+)\] ", out, re.M))
    assert n and re.search(rf"^\[{n}/{n}\] ", out, re.M)
    full = expected_scores(graded.c, A)[1]
    assert re.search(rf"^perfect\s.*\b{full:g}/{full:g}\b", out, re.M)
    assert re.search(rf"^  corrupt / {A}: not graded: .*NotJSONError", out, re.M)
    assert re.search(rf"^  import_error / {A}: -{full:g} in \d+ test cell\(s\); "
                     r"\d+ other cell\(s\) raised, first ModuleNotFoundError", out, re.M)
    assert re.search(r"^corrupt\s+not graded", out, re.M)


def test_grading_leaves_submitted_untouched_and_fills_the_course_root(graded):
    assert graded.after["submitted"] == graded.before["submitted"]
    assert (graded.root / "gradebook.db").is_file()
    assert sorted(p.name for p in (graded.root / "autograded").iterdir()) == \
        sorted({s for (s, _), row in graded.rows.items() if row["status"] == "graded"})
    assert {"perfect", "two_wrong", "untouched"} <= {p.name for p in (graded.root / "autograded").iterdir()}


def test_the_stub_only_release_fails_every_graded_cell_under_nbgrader_validate_invert(graded):
    proc = subprocess.run([sys.executable, "-m", "nbgrader", "validate", "--invert",
                           str(graded.tmp / "lectures" / A / f"{A}.ipynb")],
                          cwd=graded.root, env=nbgrader_command.environment(), capture_output=True, text=True)
    assert "Success! The notebook does not pass any tests." in proc.stdout, proc.stdout + proc.stderr


def test_validate_passes_the_solution_and_flags_a_release_that_still_passes(graded, tmp_path, capsys):
    """One `validate` run of the probe lecture: the solution passes; a release holding its solution is flagged."""
    shutil.copytree(graded.tmp, tmp_path / "v", ignore=shutil.ignore_patterns("package", "submitted",
                                                                              "autograded", "feedback"))
    root = tmp_path / "v" / "course"
    shutil.copy2(tmp_path / "v" / "solutions" / "90_probe" / "90_probe.ipynb", tmp_path / "v" / "lectures" / "90_probe")
    rc = validate.validate(root, ["90_probe"])
    out = capsys.readouterr().out
    assert rc == 1 and out.endswith("validate: 1 notebook(s) FAILED\n"), out
    assert re.search(r"solutions/90_probe/90_probe.ipynb: 2/2 graded cells pass \([\d.]+ s\) OK$", out, re.M)
    assert re.search(r"lectures/90_probe/90_probe.ipynb: 2/2 graded cells pass \([\d.]+ s\) FAILED$", out, re.M)
    assert "passes in the release (the stub should fail it)" in out


def test_grade_refuses_without_the_sandbox_and_says_how_to_install_it(graded, tmp_path, monkeypatch):
    monkeypatch.setattr(sandbox, "BWRAP", str(tmp_path / "no-bwrap"))
    rc, out = run_grade(graded.root, graded.package)
    assert rc == 2
    assert "refuses to run without the kernel sandbox" in out and "apt-get install bubblewrap" in out
    assert "--unsafe-no-sandbox" in out


def test_the_unsafe_mode_is_said_in_the_report(graded, tmp_path):
    copy_class(graded.tmp, tmp_path / "u", "package", "autograded", "feedback")
    submitted = tmp_path / "u" / "course" / "submitted"
    for student in {p.name for p in submitted.iterdir()} - {"p01b_honest"}:
        shutil.rmtree(submitted / student)
    rc, out = run_grade(tmp_path / "u" / "course", graded.package, unsafe_no_sandbox=True)
    assert rc == 0 and "3/3" in out, out
    assert out.rstrip().endswith("UNSAFE: --unsafe-no-sandbox, kernels run with the grader's rights and files "
                                 "in reach")
    assert re.search(r"^grading 1 submission .*UNSAFE", out, re.M)


def test_every_failing_exercise_is_listed_with_its_whole_first_line(graded):
    from tsidedu.instructor.feedback import exercise_titles

    titles = exercise_titles(graded.c.notebook(graded.c.source, A))
    nb = nbformat.read(graded.c.notebook(graded.root / "autograded" / "two_wrong", A), as_version=4)
    failing = [c for c in graded_test_cells(nb) if any(o.get("output_type") == "error" for o in c.outputs)]
    assert len(failing) >= 2
    for cell in failing:
        error = next(o for o in cell.outputs if o.get("output_type") == "error")
        line = f"    {titles[cell.metadata.nbgrader['grade_id']]} (-{float(cell.metadata.nbgrader['points']):g}): " \
               f"{error['ename']}: {error['evalue'].splitlines()[0]}"
        assert line in graded.out.splitlines(), line
