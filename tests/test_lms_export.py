"""tsidedu export: Canvas and Moodle layouts field by field, the map file, ungraded left empty, nbgrader plugin."""
import csv
import subprocess
import sys

import pytest
from instructor_course import course, gradebook

from tsidedu.cli import main
from tsidedu.instructor import lms

POINTS = {"01_dc_motor": {"t1": 1.0, "t2": 2.0}, "02_second_order": {"u1": 3.0}}
SCORES = {("ada", "01_dc_motor"): {"t1": 1.0, "t2": 1.5}, ("ada", "02_second_order"): {"u1": 3.0},
          ("bob", "01_dc_motor"): {"t1": 0.0, "t2": 2.0}}          # bob did not submit 02


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    c = course(tmp_path_factory.mktemp("course"), [])
    gradebook(c, SCORES, POINTS, emails={"ada": "ada@uni.example", "bob": "bob@uni.example"})
    return c


def rows(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_canvas_layout_field_by_field(graded, tmp_path):
    m = tmp_path / "map.csv"
    m.write_text("student_id,name,lms_id,sis_user_id,sis_login_id,section,lecture,assignment_id\n"
                 "ada,\"Lovelace, Ada\",1001,S-1,alovelace,Sec A,,\n"
                 ",,,,,,01_dc_motor,4757\n")
    assert main(["export", "--course", str(graded.root), "--format", "canvas", "--map", str(m)]) == 0
    header, points, *students = rows(graded.root / "grades-canvas.csv")
    # Canvas's gradebook export (and import): Student, ID, SIS User ID, SIS Login ID, Section, then
    # "Title (assignment id)" per assignment; second row "    Points Possible" with 4 blanks
    assert header == ["Student", "ID", "SIS User ID", "SIS Login ID", "Section", "01_dc_motor (4757)",
                      "02_second_order"]
    assert points == ["    Points Possible", "", "", "", "", "3.00", "3.00"]
    ada, bob = students
    assert ada == ["Lovelace, Ada", "1001", "S-1", "alovelace", "Sec A", "2.50", "3.00"]
    assert bob == ["Doe, Bob", "", "", "bob", "", "2.00", ""]      # not in the map; 02 not submitted: empty


def test_moodle_layout_keyed_by_email_or_id_number(graded):
    # Moodle's grade import fixture: First name,Last name,Email address,<grade items>
    assert main(["export", "--course", str(graded.root), "--format", "moodle"]) == 0
    header, ada, bob = rows(graded.root / "grades-moodle.csv")
    assert header == ["First name", "Last name", "Email address", "01_dc_motor", "02_second_order"]
    assert ada == ["Ada", "Doe", "ada@uni.example", "2.50", "3.00"] and bob[2:] == ["bob@uni.example", "2.00", ""]
    out = graded.root / "m.csv"
    assert main(["export", "--course", str(graded.root), "--format", "moodle", "--key", "idnumber",
                 "--out", str(out)]) == 0
    assert rows(out)[0][2] == "ID number" and rows(out)[1][2] == "ada"


def test_an_ungraded_submission_is_empty_not_zero(graded):
    with open(graded.root / "grades.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["assignment", "student_id", "score", "max_score", "status"])
        w.writerow(["01_dc_motor", "bob", "0", "3", "not graded: NotJSONError: bad file"])
        w.writerow(["01_dc_motor", "ada", "2.5", "3", "graded"])
    try:
        assert main(["export", "--course", str(graded.root)]) == 0
    finally:
        (graded.root / "grades.csv").unlink()                  # the other tests see every submission graded
    header, ada, bob = rows(graded.root / "grades-csv.csv")
    assert header == ["student_id", "last_name", "first_name", "email", "01_dc_motor", "02_second_order"]
    assert ada[4:] == ["2.50", "3.00"] and bob[4:] == ["", ""]


@pytest.mark.parametrize("text, match", [("id,name\nada,A\n", "student_id column"),
                                         ("student_id,colour\nada,red\n", "unknown column"),
                                         ("student_id\nada\nada\n", "appears twice")])
def test_a_bad_map_file_is_a_clear_error(tmp_path, text, match):
    m = tmp_path / "map.csv"
    m.write_text(text)
    with pytest.raises(ValueError, match=match):
        lms.read_map(m)


def test_no_gradebook_is_a_clear_error(tmp_path):
    c = course(tmp_path, [])
    with pytest.raises(ValueError, match="run `tsidedu grade` first"):
        lms.export(c.root, "canvas")


@pytest.mark.slow
def test_nbgrader_export_runs_the_plugin(graded):
    """``nbgrader export --exporter=...`` from the course root writes the same file as ``tsidedu export``."""
    assert main(["export", "--course", str(graded.root), "--format", "canvas"]) == 0
    proc = subprocess.run([sys.executable, "-m", "nbgrader", "export",
                           "--exporter=tsidedu.instructor.lms.CanvasExportPlugin", "--to", "via-nbgrader.csv"],
                          cwd=graded.root, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert rows(graded.root / "via-nbgrader.csv") == rows(graded.root / "grades-canvas.csv")
