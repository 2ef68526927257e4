"""The gradebook as a table: per student and lecture, the score of each test cell, or why there is none.

Read with nbgrader's own :class:`nbgrader.api.Gradebook` from ``<course>/gradebook.db`` (what
``tsidedu grade`` leaves), so the commands that come after grading (``report``, ``export``) see
exactly what Formgrader shows. A submission is *ungraded* -- shown as such, never as a zero --
when ``grades.csv`` says so in its ``status`` column ("not graded: <reason>"), or when the
gradebook holds it without any score (nbgrader recorded the submission but no cell was scored).
"""
from __future__ import annotations

import contextlib
import csv
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["Entry", "Student", "Table", "read", "table", "open_gradebook"]


@dataclass
class Student:
    id: str
    first_name: str = ""
    last_name: str = ""
    email: str = ""


@dataclass
class Entry:
    """One student's lecture: ``cells`` ``{grade_id: score}``; ``status`` "graded", "not graded: ..." or
    "not submitted"."""

    student: str
    lecture: str
    status: str
    cells: dict = field(default_factory=dict)
    penalty: float = 0.0             # nbgrader's late submission penalty

    @property
    def graded(self):
        return self.status == "graded"

    @property
    def score(self):
        """The lecture's score after the late penalty (as nbgrader's export), None when not graded."""
        return max(0.0, sum(self.cells.values()) - self.penalty) if self.graded else None


@dataclass
class Table:
    """The gradebook of a course: students, lectures (course order), each lecture's test cells and points."""

    students: list
    lectures: list
    points: dict                     # {lecture: {grade_id: max score}}, in notebook order
    entries: dict                    # {(student, lecture): Entry}

    def entry(self, student, lecture):
        return self.entries.get((student, lecture)) or Entry(student, lecture, "not submitted")

    def max_score(self, lecture):
        return sum(self.points.get(lecture, {}).values())


def read(course="course", lectures=()):
    """The :class:`Table` of ``<course>/gradebook.db`` for ``lectures`` (all that the gradebook has).

    ValueError when there is no gradebook (grade first) or a lecture is not in it.
    """
    from .course import load

    c = load(course)
    db = c.root / "gradebook.db"
    if not db.is_file():
        raise ValueError(f"no gradebook at {db}: run `tsidedu grade` first")
    with open_gradebook(f"sqlite:///{db}", c.config.CourseDirectory.get("course_id", "tsidedu")) as gb:
        return table(gb, c, lectures)


@contextlib.contextmanager
def open_gradebook(db_url, course_id="tsidedu"):
    """nbgrader's :class:`~nbgrader.api.Gradebook`, with the environment's ``bin/`` on PATH while it
    opens (it runs the ``alembic`` executable on a new database)."""
    from nbgrader.api import Gradebook

    before = os.environ.get("PATH", "")
    os.environ["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), before])
    try:
        with Gradebook(db_url, course_id) as gb:
            yield gb
    finally:
        os.environ["PATH"] = before


def table(gb, c, lectures=()):
    """The :class:`Table` of an open :class:`nbgrader.api.Gradebook` of the course ``c`` (None: no
    course folder, so no ``grades.csv`` statuses and the gradebook's order)."""
    from nbgrader.api import MissingEntry

    known = [a.name for a in gb.assignments]
    missing = [a for a in lectures or () if a not in known]
    if missing:
        raise ValueError(f"lecture(s) {', '.join(missing)} not in the gradebook; graded: "
                         f"{', '.join(known) or '(none)'}")
    course_order = c.assignments if c is not None else []
    wanted = [a for a in [*[a for a in course_order if a in known], *[a for a in known if a not in course_order]]
              if not lectures or a in lectures]
    status = _statuses(c.root / "grades.csv") if c is not None else {}
    points = {a: _points(gb, c, a) for a in wanted}
    students = [Student(s.id, s.first_name or "", s.last_name or "", s.email or "") for s in gb.students]
    students += [Student(sid) for sid in sorted({sid for sid, a in status if a in wanted} - {s.id for s in students})]
    entries = {}
    for a in wanted:
        for s in students:
            try:
                sub = gb.find_submission(a, s.id)
            except MissingEntry:
                if status.get((s.id, a), "").startswith("not graded"):    # sent, but nbgrader kept nothing
                    entries[(s.id, a)] = Entry(s.id, a, status[(s.id, a)])
                continue
            grades = [g for nb in sub.notebooks for g in nb.grades]
            scored = any(g.auto_score is not None or g.manual_score is not None for g in grades)
            why = status.get((s.id, a), "graded" if scored else "not graded: no cell was scored")
            entries[(s.id, a)] = Entry(s.id, a, why if why.startswith("not graded") else "graded",
                                       {g.name: float(g.score) for g in grades if g.name in points[a]},
                                       float(sub.late_submission_penalty or 0.0))
    return Table(sorted(students, key=lambda s: s.id), wanted, points, entries)


def _points(gb, c, assignment):
    """``{grade_id: max score}`` of an assignment's graded cells, in the release's order when there is one."""
    import nbformat

    from .course import graded_cells

    cells = {cell.name: float(cell.max_score) for nb in gb.find_assignment(assignment).notebooks
             for cell in nb.grade_cells}
    release = c.notebook(c.release, assignment) if c is not None else None
    order = [g for g, _ in graded_cells(nbformat.read(release, as_version=4))] if release and release.is_file() else []
    return {g: cells[g] for g in [*[g for g in order if g in cells], *sorted(set(cells) - set(order))]}


def _statuses(path):
    """``{(student, lecture): status}`` from ``grades.csv``'s ``status`` column, when it has one."""
    if not Path(path).is_file():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {(r["student_id"], r["assignment"]): r["status"] for r in rows if r.get("status")}
