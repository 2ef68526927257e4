"""The gradebook side of a grading run: one long-lived session records each result as it comes back.

nbgrader's ``autograde`` record step opens the gradebook afresh a dozen times per notebook
(each preprocessor, each bookkeeping step) and re-validates every cell's metadata; a run of
thousands of submissions spent most of its parent's time there. :class:`Recorder` keeps one
:class:`nbgrader.api.Gradebook` open for the run and records with nbgrader's own code on it:

- :meth:`Recorder.sanitize` -- ``autograde``'s sanitize step: the submission's files and the
  lecture's own over them into ``autograded/``, the student and the submission (its timestamp)
  entered, the notebook through the course's sanitize preprocessors (test cells restored from the
  gradebook, kernelspec reset, outputs cleared), those that read the gradebook on this session;
- :meth:`Recorder.record` -- ``SaveAutoGrades`` (each graded cell's auto score, the "No response."
  comments) and ``AssignLatePenalties``' penalty by the course's plugin, as ``nbgrader autograde``
  records them;
- :meth:`Recorder.seconds_late` -- how late a sanitized submission is (for the page the worker renders);
- :meth:`Recorder.remove` -- a submission that is not graded taken out (no average counts it as 0).

The metadata check (``CheckCellMetadata``) and making the notebook inert run on the worker, at
the end of the job (:class:`~tsidedu.instructor.feedback.FeedbackPage`); the notebook is checked
against the nbformat schema once, after the sanitize preprocessors (nbformat checks it as it reads and
writes, nbconvert after each preprocessor), and the lectures' own rows of the gradebook are read once.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import warnings
from pathlib import Path
from types import SimpleNamespace

import nbformat
from nbgrader.preprocessors import (
    AssignLatePenalties,
    CheckCellMetadata,
    NbGraderPreprocessor,
    OverwriteCells,
    OverwriteKernelspec,
    SaveAutoGrades,
)

from .preprocessors import sanitize_preprocessors

__all__ = ["Recorder", "unchecked_notebook"]

NOTEBOOK_CELLS = ("source_cells", "grade_cells", "solution_cells", "task_cells")   # what OverwriteCells reads


class _SaveAutoGrades(SaveAutoGrades):
    """nbgrader's ``SaveAutoGrades`` on the run's session (its own ``preprocess`` opens a new gradebook), its
    commit after each cell's score and comment a flush: :meth:`Recorder.record` commits the notebook's once."""

    def __init__(self, gradebook, **kwargs):
        super().__init__(**kwargs)
        self.shared = gradebook

    def preprocess(self, nb, resources):
        ids = resources["nbgrader"]
        self.notebook_id, self.assignment_id, self.student_id = ids["notebook"], ids["assignment"], ids["student"]
        self.gradebook = SimpleNamespace(find_grade=self.shared.find_grade, find_comment=self.shared.find_comment,
                                         db=SimpleNamespace(commit=self.shared.db.flush))
        return NbGraderPreprocessor.preprocess(self, nb, resources)


class _LectureRows:
    """The gradebook's rows of the lectures themselves -- notebooks, source and graded cells -- as plain
    snapshots, each read once per run: nbgrader's ``OverwriteCells`` asks for every cell's rows anew for each
    submission, and they are the same for every student (``tsidedu grade`` changes none of them)."""

    def __init__(self, gradebook):
        self.gradebook, self.rows = gradebook, {}

    def find_notebook(self, notebook, assignment):
        return self._row("find_notebook", notebook, assignment)

    def find_source_cell(self, name, notebook, assignment):
        return self._row("find_source_cell", name, notebook, assignment)

    def find_graded_cell(self, name, notebook, assignment):
        return self._row("find_graded_cell", name, notebook, assignment)

    def _row(self, find, *key):
        """The snapshot of the gradebook's ``find(*key)``, read the first time (``MissingEntry`` again for a
        row that is not there)."""
        from nbgrader.api import MissingEntry

        entry = (find, *key)
        if entry not in self.rows:
            try:
                row = getattr(self.gradebook, find)(*key)
                self.rows[entry] = _plain(row, *(NOTEBOOK_CELLS if find == "find_notebook" else ()))
            except MissingEntry:
                self.rows[entry] = None
        if self.rows[entry] is None:
            raise MissingEntry()
        return self.rows[entry]


def _plain(row, *relations):
    """A gradebook row's loaded columns, and the rows of its ``relations``, as plain attributes (no session)."""
    from sqlalchemy import inspect

    columns = {c.key: getattr(row, c.key) for c in inspect(type(row)).column_attrs if not c.deferred}
    return SimpleNamespace(**columns, **{r: [_plain(x) for x in getattr(row, r)] for r in relations})


class _OnSession:
    """Mixin: nbgrader's ``OverwriteCells`` / ``OverwriteKernelspec`` reading the lectures' rows of the run's
    session (their own ``preprocess`` opens a new gradebook per notebook)."""

    def __init__(self, gradebook, **kwargs):
        super().__init__(**kwargs)
        self.shared = gradebook

    def preprocess(self, nb, resources):
        ids = resources["nbgrader"]
        if isinstance(self, OverwriteKernelspec):
            kernelspec = self.shared.find_notebook(ids["notebook"], ids["assignment"]).kernelspec
            if kernelspec:
                nb.metadata["kernelspec"] = json.loads(kernelspec)
            return nb, resources
        self.notebook_id, self.assignment_id, self.gradebook = ids["notebook"], ids["assignment"], self.shared
        nb, resources = NbGraderPreprocessor.preprocess(self, nb, resources)
        if self.add_missing_cells:
            nb, resources = self.add_missing_grade_cells(nb, resources)
            nb, resources = self.add_missing_task_cells(nb, resources)
        return nb, resources


def unchecked_notebook(text):
    """``nbformat.reads(text, as_version=4)`` without its schema check (which only logs a failure)."""
    return nbformat.convert(nbformat.reader.reads(text), 4)


class Recorder:
    """One :class:`nbgrader.api.Gradebook` session of the working course ``w`` for a whole run (a context)."""

    def __init__(self, w):
        self.w = w

    def __enter__(self):
        from nbgrader.api import Gradebook

        self.gb = Gradebook(self.w.config.CourseDirectory.db_url, self.w.config.CourseDirectory.course_id)
        self.steps = self._sanitize_steps(_LectureRows(self.gb))
        return self

    def __exit__(self, *exc):
        self.gb.close()

    def sanitize(self, assignment, student):
        """``autograde``'s sanitize step for one submission (see the module); the sanitized notebook's path.

        Raises what nbgrader or nbformat raise on a notebook that cannot be read or sanitized.
        """
        from nbgrader.coursedir import CourseDirectory
        from nbgrader.utils import find_all_files

        w, gb = self.w, self.gb
        coursedir = CourseDirectory(config=w.config)
        source, dest = w.submitted / student / assignment, w.autograded / student / assignment
        if dest.exists():
            shutil.rmtree(dest)
        dest.mkdir(parents=True)
        lecture = w.source / assignment
        keep = {str(lecture / x) for x in w.config.Autograde.get("exclude_overwriting", {}).get(assignment, [])}
        for folder, files in ((source, find_all_files(str(source), coursedir.ignore + ["*.ipynb"])),
                              (lecture, set(find_all_files(str(lecture), coursedir.ignore + ["*.ipynb"])) - keep)):
            for name in files:
                target = dest / os.path.relpath(name, folder)
                target.parent.mkdir(parents=True, exist_ok=True)
                with contextlib.suppress(FileNotFoundError):
                    target.unlink()
                shutil.copy(name, target)
        gb.db.expire_all()
        gb.update_or_create_student(student)
        timestamp = coursedir.get_existing_timestamp(str(source))
        gb.update_or_create_submission(assignment, student, **({"timestamp": timestamp} if timestamp else {}))
        notebook = source / f"{assignment}.ipynb"
        if not notebook.is_file():
            raise ValueError(f"the submission has no {notebook.name} (expected the lecture's notebook)")
        nb = unchecked_notebook(notebook.read_text(encoding="utf-8"))        # checked below
        resources = {"nbgrader": {"notebook": assignment, "assignment": assignment, "student": student,
                                  "db_url": coursedir.db_url}}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for step in self.steps:
                nb, resources = step(nb, resources)
        nbformat.validate(nb)
        path = dest / notebook.name
        path.write_text(nbformat.v4.writes(nb), encoding="utf-8")      # nbformat.writes without its second check
        return path

    def _sanitize_steps(self, rows):
        """The course's sanitize preprocessors (``Autograde.sanitize_preprocessors``) but ``CheckCellMetadata``,
        those reading the gradebook on the lectures' ``rows``."""
        steps = []
        for cls in self.w.config.Autograde.get("sanitize_preprocessors", sanitize_preprocessors()):
            if cls is CheckCellMetadata:
                continue
            if issubclass(cls, (OverwriteCells, OverwriteKernelspec)):
                steps.append(type(cls.__name__, (_OnSession, cls), {})(rows, config=self.w.config))
            else:
                steps.append(cls(config=self.w.config))
        return steps

    def finish(self, assignment, student):
        """nbgrader's file permissions on the submission's ``autograded/`` folder (``BaseConverter.permissions``)."""
        from nbgrader.converters import Autograde
        from nbgrader.coursedir import CourseDirectory

        if not hasattr(self, "mode"):
            coursedir = CourseDirectory(config=self.w.config)
            self.mode = int(str(Autograde(coursedir=coursedir, config=self.w.config).permissions), 8)
        for folder, _, files in os.walk(self.w.autograded / student / assignment):
            for name in files:
                os.chmod(Path(folder) / name, self.mode)

    def seconds_late(self, assignment, student):
        """nbgrader's ``total_seconds_late`` of a submission the sanitize step entered (0 when on time)."""
        self.gb.db.expire_all()                  # the sanitize step wrote through its own session
        return float(self.gb.find_submission(assignment, student).total_seconds_late or 0.0)

    def record(self, nb, assignment, student):
        """Record the scores of the executed notebook ``nb`` of (``assignment``, ``student``), late penalty
        included, as ``nbgrader autograde``'s record step does, in one transaction (none of it on an error)."""
        from sqlalchemy.exc import SAWarning

        self.gb.db.expire_all()
        resources = {"nbgrader": {"notebook": assignment, "assignment": assignment, "student": student}}
        with warnings.catch_warnings():       # nbgrader's gradebook session warns of its own autoflush
            warnings.simplefilter("ignore", category=SAWarning)
            try:
                _SaveAutoGrades(self.gb, config=self.w.config).preprocess(nb, resources)
                self._late_penalty(assignment, student)
            except Exception:
                self.gb.db.rollback()
                raise

    def _late_penalty(self, assignment, student):
        """``AssignLatePenalties.preprocess``'s bookkeeping on this session."""
        late = AssignLatePenalties(config=self.w.config)
        late.init_plugin()
        submission = self.gb.find_submission(assignment, student)
        notebook = self.gb.find_submission_notebook(assignment, assignment, student)
        notebook.late_submission_penalty = None
        if submission.total_seconds_late > 0:
            penalty = late.plugin_inst.late_submission_penalty(student, notebook.score, submission.total_seconds_late)
            if penalty is not None:
                notebook.late_submission_penalty = late._check_late_penalty(notebook, penalty)
        self.gb.db.commit()

    def remove(self, assignment, student):
        """Take the submission out of the gradebook, if it is there."""
        from nbgrader.api import MissingEntry

        self.gb.db.expire_all()
        with contextlib.suppress(MissingEntry):
            self.gb.remove_submission(assignment, student)
