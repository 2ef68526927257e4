"""A temporary course for the commands that read what grading left (similarity, report, export).

:func:`course` copies the course config and the solutions and releases of the lectures asked for;
:func:`submit` writes a student's notebook (the release with some answer cells replaced);
:func:`gradebook` fills ``gradebook.db`` with nbgrader's own :class:`nbgrader.api.Gradebook` API
(synthetic scores, no kernel), the way ``tsidedu grade`` leaves it.
"""
import shutil
import warnings
from pathlib import Path

import nbformat

from tsidedu.instructor.course import load
from tsidedu.instructor.scores import open_gradebook
from tsidedu.instructor.similarity import answers

REPO = Path(__file__).resolve().parents[1]


def course(tmp, lectures):
    """``tmp/course`` with the repo's config, ``tmp/solutions`` and ``tmp/lectures`` of ``lectures``."""
    root = Path(tmp) / "course"
    root.mkdir()
    shutil.copy2(REPO / "course" / "nbgrader_config.py", root)
    for lecture in lectures:
        for folder in ("solutions", "lectures"):
            shutil.copytree(REPO / folder / lecture, Path(tmp) / folder / lecture)
    return load(root)


def submit(c, student, lecture, replaced=None, text=None):
    """Write ``submitted/student/lecture``: the release with ``replaced`` ``{grade_id: source}`` answers
    (or ``text`` verbatim as the file); returns its path."""
    path = c.notebook(c.submitted / student, lecture)
    path.parent.mkdir(parents=True, exist_ok=True)
    if text is not None:
        path.write_text(text)
        return path
    nb = nbformat.read(c.notebook(c.release, lecture), as_version=4)
    for cell in nb.cells:
        gid = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id")
        if gid in (replaced or {}):
            cell.source = replaced[gid]
    nbformat.write(nb, path)
    return path


def solution_answers(lecture):
    """``{grade_id: source}`` of a lecture's solution answer cells."""
    return answers(nbformat.read(REPO / "solutions" / lecture / f"{lecture}.ipynb", as_version=4))


def gradebook(c, scores, max_scores, emails=None):
    """``gradebook.db`` of ``c`` with ``scores[(student, lecture)] = {test grade_id: points}``
    (a missing key: not submitted) and ``max_scores[lecture] = {test grade_id: points}``."""
    from sqlalchemy.exc import SAWarning

    db = f"sqlite:///{c.root / 'gradebook.db'}"
    with open_gradebook(db) as gb, warnings.catch_warnings():
        warnings.simplefilter("ignore", category=SAWarning)     # nbgrader's add_submission autoflushes
        for lecture, cells in max_scores.items():
            gb.update_or_create_assignment(lecture)
            gb.update_or_create_notebook(lecture, lecture)
            for gid, points in cells.items():
                gb.update_or_create_grade_cell(gid, lecture, lecture, max_score=points, cell_type="code")
                gb.update_or_create_source_cell(gid, lecture, lecture, cell_type="code", locked=True,
                                                source="", checksum=gid)
        for student in sorted({s for s, _ in scores}):
            gb.update_or_create_student(student, first_name=student.title(), last_name="Doe",
                                        email=(emails or {}).get(student))
        for (student, lecture), cells in scores.items():
            submission = gb.add_submission(lecture, student)
            for grade in submission.notebooks[0].grades:
                grade.auto_score = cells.get(grade.name, 0.0)
            gb.db.commit()
    return db
