"""``tsidedu export``: the gradebook in the CSV layout an LMS imports (Canvas, Moodle), or plain CSV.

Each layout is an nbgrader export plugin (:class:`nbgrader.plugins.ExportPlugin`), so plain
nbgrader runs it too, from the course root::

    nbgrader export --exporter=tsidedu.instructor.lms.CanvasExportPlugin --to grades-canvas.csv \\
        --CanvasExportPlugin.map=lms_ids.csv

- **Canvas** (its gradebook CSV, as Canvas's own gradebook export writes it and its import reads
  it): header ``Student, ID, SIS User ID, SIS Login ID, Section``, then one column per lecture;
  second row ``"    Points Possible"`` (four leading spaces) with the lecture's points; one row per
  student, the name as ``Last, First``, scores with two decimals. Canvas matches a student on ID,
  SIS User ID or SIS Login ID, and a column on the ``(id)`` at the end of its title (map a lecture
  to its Canvas assignment id with a ``lecture,assignment_id`` row set in the map file), else on
  the title (a new title creates the assignment).
- **Moodle** (grade import, "CSV file"): ``First name, Last name``, the key column ``Email address``
  or ``ID number`` (``--key``; choose the same in Moodle's "Map from" / "Map to"), then one column
  per lecture (mapped to grade items on import).
- **csv**: ``student_id, last_name, first_name, email``, one column per lecture.

Ungraded and missing submissions are left empty (an LMS import leaves an empty cell unchanged),
never written as zeros. Scores are nbgrader's, after the late penalty.

The map file (``--map``): a CSV with a ``student_id`` column (the nbgrader id, the folder name in
``submitted/``) and any of ``name`` (as the LMS shows it), ``lms_id`` (Canvas ID), ``sis_user_id``,
``sis_login_id``, ``section``, ``email``, ``idnumber``, ``first_name``, ``last_name``; a row with
a ``lecture`` and an ``assignment_id`` (and no ``student_id``) gives a lecture's Canvas assignment id.
Without a map, the gradebook's names and emails are used and the student id is the SIS Login ID
and the ID number.
"""
from __future__ import annotations

import csv
from pathlib import Path

from nbgrader.plugins import ExportPlugin
from traitlets import Unicode

from .scores import table

__all__ = ["export", "read_map", "CanvasExportPlugin", "MoodleExportPlugin", "WideCsvExportPlugin",
           "CANVAS_HEADER", "POINTS_POSSIBLE", "FORMATS"]

CANVAS_HEADER = ["Student", "ID", "SIS User ID", "SIS Login ID", "Section"]
POINTS_POSSIBLE = "    Points Possible"
MAP_COLUMNS = {"student_id", "name", "lms_id", "sis_user_id", "sis_login_id", "section", "email", "idnumber",
               "first_name", "last_name", "lecture", "assignment_id"}


def read_map(path):
    """``({student_id: {column: value}}, {lecture: assignment id})`` of a map file; ValueError on a bad one."""
    if not path:
        return {}, {}
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"map file {path} does not exist; expected a CSV with a student_id column")
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        columns = set(reader.fieldnames or ())
        if "student_id" not in columns:
            raise ValueError(f"map file {path} must have a student_id column, got {sorted(columns)}")
        unknown = columns - MAP_COLUMNS
        if unknown:
            raise ValueError(f"map file {path}: unknown column(s) {sorted(unknown)}; expected any of "
                             f"{sorted(MAP_COLUMNS)}")
        students, assignments = {}, {}
        for i, row in enumerate(reader, start=2):
            row = {k: (v or "").strip() for k, v in row.items() if k}
            if row.get("student_id"):
                if row["student_id"] in students:
                    raise ValueError(f"map file {path} line {i}: student_id {row['student_id']!r} appears twice")
                students[row["student_id"]] = row
            elif row.get("lecture") and row.get("assignment_id"):
                assignments[row["lecture"]] = row["assignment_id"]
            elif any(row.values()):
                raise ValueError(f"map file {path} line {i}: expected a student_id, or a lecture and an "
                                 f"assignment_id, got {row}")
    return students, assignments


def _number(x):
    return "" if x is None else f"{x:.2f}"


class _LmsExport(ExportPlugin):
    """Shared by the layouts: the gradebook as a :class:`~tsidedu.instructor.scores.Table`, the map, the file."""

    map = Unicode("", help="CSV mapping student ids to LMS identities (see tsidedu.instructor.lms)").tag(config=True)
    default = "grades-lms.csv"

    def export(self, gradebook):
        from .course import load

        try:
            c = load(Path.cwd())
        except ValueError:             # not run from a course root: the gradebook's order, no statuses
            c = None
        self.write(table(gradebook, c, self.assignment), *read_map(self.map))

    def write(self, t, people, assignment_ids):
        students = [s for s in t.students if not self.student or s.id in self.student]
        dest = Path(self.to or self.default)
        with open(dest, "w", newline="", encoding="utf-8") as f:
            out = csv.writer(f)
            for row in self.rows(t, students, people, assignment_ids):
                out.writerow(row)
        self.unmapped = [s.id for s in students if people and s.id not in people]
        return dest

    def rows(self, t, students, people, assignment_ids):
        raise NotImplementedError


class CanvasExportPlugin(_LmsExport):
    """Canvas's gradebook CSV (the layout of its own gradebook export, which its import reads)."""

    default = "grades-canvas.csv"

    def rows(self, t, students, people, assignment_ids):
        titles = [f"{a} ({assignment_ids[a]})" if a in assignment_ids else a for a in t.lectures]
        yield CANVAS_HEADER + titles
        yield [POINTS_POSSIBLE, "", "", "", ""] + [_number(t.max_score(a)) for a in t.lectures]
        for s in students:
            p = people.get(s.id, {})
            name = p.get("name") or ", ".join(x for x in (p.get("last_name") or s.last_name,
                                                          p.get("first_name") or s.first_name) if x) or s.id
            if name.lstrip().startswith("="):  # as Canvas's export: never a spreadsheet formula
                name = f'="{name}"'
            yield ([name, p.get("lms_id", ""), p.get("sis_user_id", ""), p.get("sis_login_id") or s.id,
                    p.get("section", "")] + [_number(t.entry(s.id, a).score) for a in t.lectures])


class MoodleExportPlugin(_LmsExport):
    """Moodle's grade import CSV, keyed by email address or ID number."""

    key = Unicode("email", help="the column Moodle matches users on: email or idnumber").tag(config=True)
    default = "grades-moodle.csv"

    def rows(self, t, students, people, assignment_ids):
        if self.key not in ("email", "idnumber"):
            raise ValueError(f"key must be 'email' or 'idnumber', got {self.key!r}")
        yield ["First name", "Last name", "Email address" if self.key == "email" else "ID number"] + t.lectures
        for s in students:
            p = people.get(s.id, {})
            ident = (p.get("email") or s.email) if self.key == "email" else (p.get("idnumber") or s.id)
            if not ident:
                raise ValueError(f"student {s.id} has no email (in the gradebook or the map file): "
                                 "give one in --map, or export with --key idnumber")
            yield ([p.get("first_name") or s.first_name, p.get("last_name") or s.last_name, ident]
                   + [_number(t.entry(s.id, a).score) for a in t.lectures])


class WideCsvExportPlugin(_LmsExport):
    """One row per student, one column per lecture (nbgrader's own ``CsvExportPlugin`` is one row per
    student and lecture, with zeros for what is missing)."""

    default = "grades-wide.csv"

    def rows(self, t, students, people, assignment_ids):
        yield ["student_id", "last_name", "first_name", "email"] + t.lectures
        for s in students:
            yield [s.id, s.last_name, s.first_name, s.email] + [_number(t.entry(s.id, a).score) for a in t.lectures]


FORMATS = {"canvas": CanvasExportPlugin, "moodle": MoodleExportPlugin, "csv": WideCsvExportPlugin}


def export(course="course", fmt="csv", mapping=None, out=None, key="email", lectures=()):
    """Write the gradebook of ``course`` in the layout ``fmt``; print where and what. Returns 0."""
    from .course import counted, load, rel
    from .scores import read

    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    c = load(course)
    t = read(c.root, lectures)
    plugin = FORMATS[fmt](to=str(out or c.root / f"grades-{fmt}.csv"))
    if fmt == "moodle":
        plugin.key = key
    dest = plugin.write(t, *read_map(mapping))
    ungraded = sum(1 for e in t.entries.values() if not e.graded)
    print(f"{fmt}: {rel(dest)} ({counted(len(t.students), 'student')}, {counted(len(t.lectures), 'lecture')}: "
          f"{', '.join(t.lectures)}; {counted(ungraded, 'ungraded submission')} left empty)")
    if plugin.unmapped:
        print(f"not in the map file (exported with the gradebook's identity): {', '.join(plugin.unmapped)}")
    return 0
