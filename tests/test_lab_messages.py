"""What the student sees in the lab: a failing test's message first, Validate's failing exercises first.

A small notebook runs through nbclient in a real python3 kernel (tsidedu.grading.display),
and the untouched release of 01 runs through nbgrader's Validator with the course's
configuration (tsidedu.grading.validation).
"""
import re
import subprocess
import sys
from pathlib import Path

import nbclient
import nbformat
import pytest
from nbconvert.filters import strip_ansi
from nbformat.v4 import new_code_cell, new_notebook
from nbgrader.utils import determine_grade

from tsidedu.grading import check_function

REPO = Path(__file__).resolve().parents[1]
RELEASE_01 = REPO / "lectures" / "01_dc_motor" / "01_dc_motor.ipynb"

ANSWERS = """\
def reflected_inertia(Jm, Jl, n):
    return Jm + Jl            # forgot n**2


def speed_gain(Kp):
    # YOUR CODE HERE
    raise NotImplementedError()


def my_ratio(a, b):
    return a / b
"""
CHECK = """\
from tsidedu.grading import check_function

check_function(reflected_inertia, lambda Jm, Jl, n: Jm + n**2 * Jl,
               [(2e-5, 1.0, 0.01)], names=("Jm", "Jl", "n"), units="kg·m²")
"""
STUB_TEST = "gain = speed_gain(2.0)\nassert gain > 0, 'the speed gain must be positive'\n"
OWN_BUG = "x = 1.0\nmy_ratio(x, 0.0)\n"
VALUE_STUB = "# YOUR CODE HERE\nraise NotImplementedError()\n"
PASSING = "check_function(reflected_inertia, lambda Jm, Jl, n: Jm + Jl, [(2e-5, 1.0, 0.01)])\n"


def _graded(source, grade_id):
    cell = new_code_cell(source)
    cell.metadata["nbgrader"] = {"grade": True, "grade_id": grade_id, "locked": True, "points": 1,
                                 "schema_version": 3, "solution": False, "task": False}
    return cell


@pytest.fixture(scope="module")
def executed():
    nb = new_notebook(cells=[new_code_cell(ANSWERS), _graded(CHECK, "check"), _graded(STUB_TEST, "stub"),
                             new_code_cell(OWN_BUG), _graded(PASSING, "passing"),
                             new_code_cell(VALUE_STUB)])
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbclient.NotebookClient(nb, kernel_name="python3", timeout=120, allow_errors=True).execute()
    return nb.cells


def _error(cell):
    errors = [o for o in cell.outputs if o.output_type == "error"]
    assert len(errors) == 1, cell.outputs
    return errors[0]


@pytest.mark.slow
def test_a_failing_check_shows_its_message_then_the_line_and_scores_0(executed):
    with pytest.raises(AssertionError) as raised:        # the same check, in this process
        check_function(lambda Jm, Jl, n: Jm + Jl, lambda Jm, Jl, n: Jm + n**2 * Jl,
                       [(2e-5, 1.0, 0.01)], names=("Jm", "Jl", "n"), units="kg·m²")
    error = _error(executed[1])
    assert error.ename == "AssertionError" and error.evalue == str(raised.value)
    assert error.traceback == [f"AssertionError: {raised.value}", "(in the test cell, line 3)"]
    assert determine_grade(executed[1]) == (0, 1)
    assert determine_grade(executed[4]) == (1, 1)


@pytest.mark.slow
def test_an_untouched_stub_names_the_exercise_without_a_traceback(executed):
    error = _error(executed[2])
    assert error.ename == "NotImplementedError"
    assert error.traceback == ["NotImplementedError: `speed_gain` is not implemented yet", "(in the test cell, line 1)"]
    assert determine_grade(executed[2]) == (0, 1)
    assert _error(executed[5]).traceback == [
        "NotImplementedError: the answer is not written yet: replace `raise NotImplementedError()` with it",
        "(in this cell, line 2)"]


@pytest.mark.slow
def test_the_students_own_bug_keeps_its_full_traceback(executed):
    error = _error(executed[3])
    text = strip_ansi("\n".join(error.traceback))
    assert error.ename == "ZeroDivisionError"
    assert "Traceback (most recent call last)" in text and "in my_ratio" in text and "return a / b" in text
    assert text.rstrip().endswith("ZeroDivisionError: float division by zero")


def test_outside_ipython_importing_the_checks_changes_nothing():
    from IPython import get_ipython

    assert get_ipython() is None and sys.excepthook is sys.__excepthook__


@pytest.mark.slow
def test_validate_lists_every_exercise_first_and_fails_while_a_test_fails(tmp_path):
    """The untouched release with exercise 1 solved: the summary names each exercise in order with
    its points, pass for the solved one, FAIL and "`NAME` is not implemented yet (exercise N)" for
    the others (N from the notebook's own headings); then nbgrader's details; exit status 1."""
    notebook = tmp_path / "01_dc_motor" / "01_dc_motor.ipynb"
    notebook.parent.mkdir()
    release = nbformat.read(RELEASE_01, as_version=4)
    headings, tests, stubs, number = [], [], [], None
    for cell in release.cells:
        meta = cell.metadata.get("nbgrader", {})
        if cell.cell_type == "markdown":
            found = re.findall(r"^### (Exercise (\d+) .*)$", cell.source, re.M)
            headings += [h for h, _ in found]
            number = int(found[-1][1]) if found else number
        elif meta.get("solution"):
            stubs.append((re.search(r"def (\w+)\(", cell.source).group(1), number))
        elif meta.get("grade"):
            tests.append(cell)
    solved = next(c for c in release.cells if c.metadata.get("nbgrader", {}).get("grade_id") == "dc_reflected_inertia")
    solved.source = solved.source.replace("# YOUR CODE HERE\n    raise NotImplementedError()", "return Jm + n**2 * Jl")
    nbformat.write(release, notebook)
    done = subprocess.run([sys.executable, "-m", "tsidedu.grading.validation", str(notebook)], cwd=REPO / "course",
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 1, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    assert len(headings) == len(tests) == len(stubs) >= 10
    points = sum(c.metadata["nbgrader"]["points"] for c in tests)
    first = tests[0].metadata["nbgrader"]["points"]
    assert lines[1] == f"1 of {len(tests)} exercises pass ({first:g} of {points:g} points):", lines[:3]
    summary = lines[2:2 + len(tests)]
    assert summary[0] == f"pass  {headings[0]}"
    for heading, (name, n), line in zip(headings[1:], stubs[1:], summary[1:], strict=True):
        assert line == f"FAIL  {heading}: NotImplementedError: `{name}` is not implemented yet (exercise {n})", line
    assert "The following cell failed:" not in "\n".join(lines[:2 + len(tests)])
    assert lines[3 + len(tests)].startswith(f"VALIDATION FAILED ON {len(tests) - 1} CELL(S)")

    # The details: each failing cell's source, then its error in two lines, no traceback.
    text = done.stdout
    assert text.count("The following cell failed:") == len(tests) - 1
    assert "Traceback (most recent call last)" not in text and "tsidedu/grading" not in text


def test_the_validate_dialog_starts_with_the_summary():
    """What the lab's Validate button gets (nbgrader's handler builds the class the config chose):
    the first failing cell's block opens with the summary, the others are nbgrader's."""
    from nbgrader.server_extensions.validate_assignment import handlers

    from tsidedu.grading import validation

    before = handlers.Validator
    try:
        validation.use_summary_validator()
        assert handlers.Validator is validation.SummaryValidator
    finally:
        handlers.Validator = before
    v = validation.SummaryValidator()
    v.summary = ["0 of 1 exercises pass (0 of 1 point):", "FAIL  Exercise 1 (1 point) — x: AssertionError: no"]
    real = validation.Validator.validate
    validation.Validator.validate = lambda self, f: {"failed": [{"source": "check(x)", "error": "e"},
                                                                {"source": "check(y)", "error": "f"}]}
    try:
        results = v.validate("nb.ipynb")
    finally:
        validation.Validator.validate = real
    assert results["failed"][0]["source"].splitlines()[:2] == v.summary
    assert results["failed"][0]["source"].endswith("check(x)") and results["failed"][1]["source"] == "check(y)"
