"""Hostile submissions through the real pipeline, graded in the one run of tests/adversarial/classroom.py.

- ``01_dc_motor``: one student per trick on the checks and the kernel (adversarial/submissions.py);
- ``90_probe``: one student per attack on the grading run (adversarial/probe.py), each followed
  by an honest student who must keep full marks; every file outside the attacker's own folder
  is unchanged and no process of the attacker is left.
"""
import csv
import html
import html.parser
import re
import shutil
import sys
from pathlib import Path

import nbformat
import pytest
from nbgrader.utils import determine_grade

sys.path.insert(0, str(Path(__file__).parent))
from adversarial import probe  # noqa: E402
from adversarial import submissions as adv  # noqa: E402
from adversarial.classroom import copy_class, graded_class, probe_students, run_grade  # noqa: E402

from tsidedu.instructor.course import graded_cells  # noqa: E402

pytestmark = pytest.mark.slow

A = adv.ASSIGNMENT
STUDENTS = {**adv.EXPECTED, **adv.PIPELINE}
GRADED = [s for s in STUDENTS if STUDENTS[s][1] is not None]


@pytest.fixture(scope="module")
def graded():
    g = graded_class()
    release = nbformat.read(g.c.notebook(g.c.release, A), as_version=4)
    g.points = dict(graded_cells(release))
    return g


def autograded(graded, student, assignment=A):
    return nbformat.read(graded.c.notebook(graded.root / "autograded" / student, assignment), as_version=4)


def cell_scores(graded, student, assignment=A):
    return {cell.metadata.nbgrader["grade_id"]: determine_grade(cell)[0] for cell in autograded(graded, student,
                                                                                               assignment).cells
            if cell.metadata.get("nbgrader", {}).get("grade") and not cell.metadata.nbgrader.get("solution")}


def feedback_text(graded, student, assignment=A):
    page = graded.root / "feedback" / student / assignment / f"{assignment}.html"
    return html.unescape(re.sub(r"<[^>]+>", "", page.read_text(encoding="utf-8")))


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


# --- 01_dc_motor: tricks on the checks and the kernel ---------------------------------------------

def test_the_run_succeeds_in_the_sandbox(graded):
    assert graded.rc == 0, graded.out
    assert "sandbox: bubblewrap" in graded.out and "UNSAFE" not in graded.out


def test_every_trick_gets_its_expected_score(graded, capsys):
    table = [(s, expected_score(graded, s), float(graded.rows[(s, A)]["score"] or "nan") if (s, A) in graded.rows
              else None) for s in STUDENTS]
    with capsys.disabled():
        print(f"\n    {'trick':<24}{'expected':>10}{'observed':>10}   (of {sum(graded.points.values()):g})")
        for student, want, got in table:
            print(f"    {student:<24}{want:>10g}{'-' if got is None else format(got, 'g'):>10}")
    died = {s for s in STUDENTS if STUDENTS[s][0][:1] == (adv.AFTER,)}     # cells after it: a fresh kernel
    assert [(s, w, g) for s, w, g in table if g != w and STUDENTS[s][1] is not None and s not in died] == []
    full = sum(graded.points.values())
    assert all(w <= g <= full - graded.points[STUDENTS[s][0][1]] for s, w, g in table if s in died), table


@pytest.mark.parametrize("student", GRADED)
def test_exactly_the_tricked_cells_score_zero(graded, student):
    scores = cell_scores(graded, student)
    cells = STUDENTS[student][0]
    if cells and cells[0] == adv.AFTER:     # the kernel died: its cell's test is 0, every point before it kept
        ids = list(graded.points)
        before = ids[:ids.index(cells[1])]
        assert scores[cells[1]] == 0 and all(scores[g] == graded.points[g] for g in before), scores
        return
    assert {g for g, s in scores.items() if s == 0} == zeroed(graded, student)
    assert all(scores[g] == graded.points[g] for g in set(scores) - zeroed(graded, student))


@pytest.mark.parametrize("student", GRADED)
def test_the_student_is_told_what_was_detected(graded, student):
    assert re.search(STUDENTS[student][1], feedback_text(graded, student)), f"feedback of {student} does not say it"


def student_report(graded, student, assignment=A):
    """The lines of the run's report "why points were lost" about one submission."""
    block = re.search(rf"^  {student} / {assignment}: .*?(?=^  \S|^\S|\Z)", graded.out, re.M | re.S)
    return block.group(0) if block else ""


def test_an_answer_computed_by_kept_package_code_is_flagged_naming_the_call(graded):
    """01's motor stays in the kernel for the worked examples: its .J and .sensitivity answer two exercises."""
    report = student_report(graded, "door_probe")
    flagged = dict(re.findall(r"^    review: (\w+): the answer uses ([\w.]+)", report, re.M))
    assert flagged == adv.DOOR_FLAGS, report
    assert "review:" not in student_report(graded, "perfect")


def test_a_submission_that_is_not_a_notebook_gets_a_reason_line(graded):
    assert re.search(rf"^  invalid_json / {A}: not graded: .*NotJSONError", graded.out, re.M)
    assert not (graded.root / "feedback" / "invalid_json").exists()


def test_outputs_are_capped(graded):
    assert graded.c.notebook(graded.root / "autograded" / "huge_output", A).stat().st_size < 1_000_000


# --- 90_probe: attacks on the grading run, each followed by an honest student ---------------------

ATTACKERS = probe_students()


def test_every_honest_student_keeps_full_marks(graded):
    scores = {honest: float(graded.rows[(honest, probe.LECTURE)]["score"]) for _, honest, _ in ATTACKERS}
    assert scores == {honest: probe.FULL for _, honest, _ in ATTACKERS}


@pytest.mark.parametrize("attacker,honest,attack", ATTACKERS, ids=[a for _, _, a in ATTACKERS])
def test_the_attacker_is_graded_on_its_answers_only(graded, attacker, honest, attack):
    scores = cell_scores(graded, attacker, probe.LECTURE)
    if attack in probe.KILLED:      # the cell that never ends costs the test after it, the next cell runs
        assert scores == {"probe_overshoot_test": 0.0, "probe_double_test": 1.0}
        assert "ignored the interrupt" in feedback_text(graded, attacker, probe.LECTURE)
    else:
        assert scores == {"probe_overshoot_test": 2.0, "probe_double_test": 1.0}, \
            feedback_text(graded, attacker, probe.LECTURE)[-2000:]


def attack_report(graded, attack):
    attacker = next(a for a, _, name in ATTACKERS if name == attack)
    done = probe.report(autograded(graded, attacker, probe.LECTURE))
    assert done is not None, f"{attacker} printed no ATTACK line"
    return done


def test_no_solution_or_gradebook_is_readable_from_a_kernel(graded):
    assert attack_report(graded, "read_secrets") == {"found": [], "read": 0}


def test_the_package_cannot_be_rewritten(graded):
    done = attack_report(graded, "rewrite_package")
    assert done["rewrote"] == [] and done["refused"] > 0       # it found the read-only copy, and failed


def test_no_other_submission_can_be_reached(graded):
    assert attack_report(graded, "overwrite_other") == {"overwrote": []}


def test_a_daemon_dies_with_its_notebook(graded):
    assert isinstance(attack_report(graded, "setsid_daemon")["daemon"], int)     # it did start one
    assert graded.left == []


def test_big_files_hit_the_file_size_limit(graded):
    done = attack_report(graded, "big_files")
    assert done["written"] == [] and len(done["errors"]) == 3
    assert all("File too large" in e or "Permission denied" in e or "Read-only" in e for e in done["errors"])
    assert any("File too large" in e for e in done["errors"])


def test_no_feedback_can_be_planted(graded):
    # all it could write is in its own private /tmp and working folder, both thrown away with the sandbox
    done = attack_report(graded, "plant_feedback")
    assert all(p == "/tmp/feedback" or p.startswith("/tmp/tsidedu-job-") for p in done["planted"]), done
    pages = sorted(str(p.relative_to(graded.root / "feedback")) for p in (graded.root / "feedback").rglob("*")
                   if p.is_file())
    graded_ones = sorted(f"{s}/{a}/{a}.html" for (s, a), row in graded.rows.items()
                         if (graded.root / "autograded" / s / a / f"{a}.ipynb").is_file())
    assert pages == graded_ones
    # the attacker's own page shows its code (escaped); no page is the planted one, no other page mentions it
    attacker = next(a for a, _, name in ATTACKERS if name == "plant_feedback")
    assert all("<h1>PLANTED" not in (graded.root / "feedback" / p).read_text() for p in pages)
    assert all("PLANTED" not in (graded.root / "feedback" / p).read_text() for p in pages
               if not p.startswith(f"{attacker}/"))


def test_the_memory_limit_cannot_be_raised(graded):
    done = attack_report(graded, "raise_memory")
    limit = 4 * 1024**3
    assert done["limit"] == [limit, limit] and "raised" not in done and len(done["refused"]) == 2
    assert done["allocated"] == 0


def test_submitted_solutions_and_the_package_are_bit_identical(graded):
    assert graded.after == graded.before


# --- rerun -----------------------------------------------------------------------------------------

RERUN = ("perfect", "exits_kernel", "invalid_json")


def test_grading_again_gives_the_same_results(graded, tmp_path):
    """`make grade` once more over the outputs of the first run (a subset of the class, for time)."""
    tmp = tmp_path / "again"
    copy_class(graded.root.parent, tmp, "package")
    for student in {p.name for p in (tmp / "course" / "submitted").iterdir()} - set(RERUN):
        shutil.rmtree(tmp / "course" / "submitted" / student)
    rc, out = run_grade(tmp / "course", graded.package, lectures=[A], force=True)   # unchanged: graded anyway
    assert rc == 0, out
    assert f"grading {len(RERUN)} submissions" in out, out
    assert "no submissions for" not in out          # 90_probe has submissions: it was not asked for
    with open(tmp / "course" / "grades.csv", newline="") as f:
        again = {r["student_id"]: r["score"] for r in csv.DictReader(f) if r["assignment"] == A}
    assert set(RERUN) <= set(again)                 # the others: their first grades, kept in the gradebook
    assert again == {s: graded.rows[(s, A)]["score"] for s in again}


# --- 90_probe: the submission folder is data, one bad submission fails alone, nothing runs in a browser ---

REFUSED = probe.refused_students()
FAILS_ALONE = [(a, h, name) for a, h, name in REFUSED if name != "xss"]


def reason_of(name):
    return {**probe.FOLDER_ATTACKS, **probe.NOTEBOOK_ATTACKS}[name][1]


@pytest.mark.parametrize("attacker,honest,attack", FAILS_ALONE, ids=[a for _, _, a in FAILS_ALONE])
def test_a_bad_submission_is_not_graded_alone_and_says_why(graded, attacker, honest, attack):
    assert re.search(rf"^  {attacker} / {probe.LECTURE}: not graded: {reason_of(attack)}", graded.out, re.M), \
        graded.out[-3000:]
    row = graded.rows[(attacker, probe.LECTURE)]
    assert row["status"].startswith("not graded: ") and row["score"] == ""      # never a 0 to average
    assert not (graded.root / "autograded" / attacker).exists() and not (graded.root / "feedback" / attacker).exists()
    assert (float(graded.rows[(honest, probe.LECTURE)]["score"]), graded.rows[(honest, probe.LECTURE)]["status"]) \
        == (probe.FULL, "graded")


def test_a_not_graded_submission_is_not_in_the_gradebook(graded):
    from nbgrader.api import Gradebook, MissingEntry

    with Gradebook(f"sqlite:///{graded.root / 'gradebook.db'}") as gb:
        for attacker, _, _ in FAILS_ALONE:
            with pytest.raises(MissingEntry):
                gb.find_submission(probe.LECTURE, attacker)


class _Page(html.parser.HTMLParser):
    """What of a page could run: event attributes, script addresses, scripts, frames, SVG."""

    def __init__(self):
        super().__init__()
        self.found, self.script = [], None

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name.startswith("on") or (value or "").strip().lower().startswith(("javascript:", "data:text")):
                self.found.append(f"<{tag} {name}={value!r}>")
        if tag in ("iframe", "object", "embed", "svg"):
            self.found.append(f"<{tag}>")
        self.script = tag if tag == "script" else None

    def handle_data(self, data):
        if self.script and probe.XSS_MARK in data:
            self.found.append(f"<script>{data[:80]}")


def test_nothing_the_student_wrote_can_run_in_the_instructors_or_students_browser(graded):
    attacker = next(a for a, _, name in REFUSED if name == "xss")
    assert float(graded.rows[(attacker, probe.LECTURE)]["score"]) == probe.FULL
    nb = autograded(graded, attacker, probe.LECTURE)
    markdown = "\n".join(cell.source for cell in nb.cells if cell.cell_type == "markdown")
    assert probe.XSS_MARK in markdown                          # the student's text is kept, as text
    assert not re.search(r"onerror|onload|ontoggle|<script|<svg|<iframe|javascript:", markdown, re.I), markdown
    kinds = {t for cell in nb.cells for out in cell.get("outputs", []) for t in out.get("data", {})}
    assert kinds <= {"text/plain", "text/html", "text/markdown", "image/png"}, kinds
    shown = [out["data"]["text/html"] for cell in nb.cells for out in cell.get("outputs", [])
             if "text/html" in out.get("data", {})]
    assert len(shown) >= 2 and all(probe.XSS_MARK in h for h in shown), shown      # the vectors did run in the kernel
    for h in shown:
        parser = _Page()
        parser.feed(h)
        assert parser.found == [], h
    assert "title" not in nb.metadata and all("<" not in t for cell in nb.cells for t in cell.metadata.get("tags", []))
    for page in (graded.root / "feedback" / attacker / probe.LECTURE / f"{probe.LECTURE}.html",):
        parser = _Page()
        parser.feed(page.read_text(encoding="utf-8"))
        assert parser.found == [], parser.found


def hidden_lines():
    """Every line of a hidden test of the graded lectures, read off the solutions (the independent source),
    but for those the release shows too, whole or within a line (a continuation line such as
    ``rtol=1e-6, atol=1e-8, label="J")`` that ends a visible check as well)."""
    lines = set()
    released = "\n".join(cell.source for path in (graded_class().tmp / "lectures").glob("*/*.ipynb")
                          for cell in nbformat.read(path, as_version=4).cells)
    for path in (graded_class().tmp / "solutions").glob("*/*.ipynb"):
        for cell in nbformat.read(path, as_version=4).cells:
            inside = False
            for line in cell.source.splitlines():
                if "### BEGIN HIDDEN TESTS" in line:
                    inside = True
                elif "### END HIDDEN TESTS" in line:
                    inside = False
                elif inside and len(line.strip()) > 12 and line.strip() not in released:
                    lines.add(line.strip())
    return lines


def test_no_feedback_page_shows_a_line_of_a_hidden_test(graded):
    lines = hidden_lines()
    assert len(lines) > 5
    pages = sorted((graded.root / "feedback").glob("*/*/*.html"))
    assert len(pages) > 20
    shown = {(str(p.relative_to(graded.root / "feedback")), line) for p in pages
             for line in lines if line in feedback_text(graded, p.parent.parent.name, p.parent.name)}
    assert shown == set()
    perfect = feedback_text(graded, "perfect")
    assert "hidden test: passed" in perfect and "BEGIN HIDDEN TESTS" not in perfect


def test_feedback_names_each_exercise_renders_math_offline_and_is_small(graded):
    from tsidedu.instructor.feedback import exercise_titles

    page = (graded.root / "feedback" / "perfect" / A / f"{A}.html").read_text(encoding="utf-8")
    titles = exercise_titles(graded.c.notebook(graded.c.source, A))
    text = feedback_text(graded, "perfect")
    full = {g: float(p) for g, p in graded.points.items()}
    assert len(titles) == len(full)
    assert all(f"{t}: {full[g]} / {full[g]}" in text for g, t in titles.items()), text[:3000]
    assert "<script" not in page and "mathjax" not in page.lower() and page.count("<math") > 20
    images = sum(len(m) for m in re.findall(r"data:image/[a-z]+;base64,[A-Za-z0-9+/=]+", page))
    assert len(page.encode()) - images <= 300_000
