"""tsidedu report: per-exercise figures from a synthetic gradebook, failure messages grouped, ungraded apart."""
import csv
import statistics

import nbformat
import pytest
from instructor_course import course, gradebook

from tsidedu.cli import main
from tsidedu.instructor import item_report
from tsidedu.instructor.scores import read

L = "01_dc_motor"
POINTS = {L: {"t1": 1.0, "t2": 2.0, "t3": 2.0}}
SCORES = {("s1", L): {"t1": 1, "t2": 2, "t3": 2}, ("s2", L): {"t1": 1, "t2": 1, "t3": 0},
          ("s3", L): {"t1": 0, "t2": 0, "t3": 0}, ("s4", L): {"t1": 1, "t2": 2, "t3": 0},
          ("s5", L): {"t1": 0, "t2": 0, "t3": 0}}                     # s5: not graded (grades.csv)
MESSAGES = {"s2": "AssertionError: J is 0.01002 kg·m², expected 0.00012 kg·m² at Jm=2e-05, Jl=1, n=0.01",
            "s3": "AssertionError: J is 2 kg·m², expected 0.5 kg·m² at Jm=1e-04, Jl=3, n=0.2",
            "s4": "NameError: name 'zoh' is not defined"}


def autograded(c, student, failing):
    """An autograded notebook whose test cells in ``failing`` carry an error output."""
    nb = nbformat.v4.new_notebook()
    for gid in POINTS[L]:
        cell = nbformat.v4.new_code_cell("check()", metadata={"nbgrader": {"grade": True, "solution": False,
                                                                           "grade_id": gid, "points": 1}})
        if gid in failing:
            ename, evalue = failing[gid].split(": ", 1)
            cell.outputs = [nbformat.v4.new_output("error", ename=ename, evalue=evalue, traceback=[])]
        nb.cells.append(cell)
    path = c.notebook(c.autograded / student, L)
    path.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, path)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    c = course(tmp_path_factory.mktemp("course"), [])
    gradebook(c, SCORES, POINTS)
    autograded(c, "s2", {"t2": MESSAGES["s2"], "t3": MESSAGES["s4"]})
    autograded(c, "s3", {"t2": MESSAGES["s3"], "t1": MESSAGES["s4"]})
    autograded(c, "s4", {"t3": MESSAGES["s4"]})
    autograded(c, "s1", {"t1": "AssertionError: passed cell with an error output is not a failure"})
    with open(c.root / "grades.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["assignment", "student_id", "score", "max_score", "status"])
        w.writerow([L, "s5", "0", "5", "not graded: NotJSONError: bad file"])
        w.writerow([L, "s6", "", "5", "not graded: the kernel died"])     # in no table of the gradebook
    return c


def test_figures_match_a_hand_computation(graded):
    t = read(graded.root)
    its, counts = item_report.items(graded, t, L)
    assert counts == {"graded": 4, "ungraded": 2}           # s6: only in grades.csv, still not a zero
    graded_students = ["s1", "s2", "s3", "s4"]                  # s5 is not graded: not a zero
    by = {i.cell: i for i in its}
    for gid, points in POINTS[L].items():
        s = [SCORES[(st, L)][gid] for st in graded_students]
        rest = [sum(SCORES[(st, L)].values()) - SCORES[(st, L)][gid] for st in graded_students]
        assert by[gid].mean == pytest.approx(statistics.mean(s) / points)
        assert by[gid].share("full") == pytest.approx(sum(x == points for x in s) / 4)
        assert by[gid].share("zero") == pytest.approx(sum(x == 0 for x in s) / 4)
        assert by[gid].share("partial") == pytest.approx(sum(0 < x < points for x in s) / 4)
        assert by[gid].discrimination == pytest.approx(statistics.correlation(s, rest))


def test_failure_messages_are_grouped_with_numbers_masked(graded):
    t = read(graded.root)
    by = {i.cell: i for i in item_report.items(graded, t, L)[0]}
    assert by["t2"].messages == {"AssertionError: J is … kg·m², expected … kg·m² at Jm=…, Jl=…, n=…": 2}
    assert by["t3"].messages == {"NameError: name 'zoh' is not defined": 2}
    assert by["t1"].messages == {"NameError: name 'zoh' is not defined": 1}       # s1 scored t1: not counted


def test_the_command_prints_the_table_and_writes_the_page(graded, capsys):
    assert main(["report", "--course", str(graded.root)]) == 0
    out = capsys.readouterr().out
    assert "4 graded, 2 ungraded" in out
    row = next(line.split() for line in out.splitlines() if line.strip().startswith("t2 "))
    assert row[:3] == ["t2", "2", "0.62"]                      # (2 + 1 + 0 + 2) / 4 / 2
    assert "t2: 2 x AssertionError: J is … kg·m²" in out
    page = (graded.root / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 2 and "2 ungraded" in page
    assert "&#x27;zoh&#x27;" in page                            # messages escaped


def test_a_lecture_not_in_the_gradebook_is_a_clear_error(graded):
    with pytest.raises(ValueError, match="not in the gradebook"):
        read(graded.root, ["02_second_order"])
