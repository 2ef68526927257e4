"""The grader checks its own files: tree digests around every submission, grades cross-checked.

- :class:`Guard` -- SHA-256 digests of named folders or files (the package, ``solutions/``,
  ``submitted/``, the working gradebook, ...) compared before each of the grader's own writes
  and re-taken after it (:meth:`Guard.writing`); a file is re-read only when its size, mtime,
  ctime or inode changed.
- :func:`cross_check` -- the scores a job computed from the autograded cells, the scores of
  the autograded notebook nbgrader wrote, the gradebook's and ``grades.csv``'s must agree.

Any difference raises :class:`IntegrityError` naming the submission; the grading run stops.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
from pathlib import Path

__all__ = ["IntegrityError", "Guard", "cross_check"]


class IntegrityError(RuntimeError):
    """A file or a grade the grader relies on is not what it should be."""


class Guard:
    """Digests of ``paths`` (``{label: folder or file}``, ``__pycache__`` aside); :meth:`check` compares."""

    def __init__(self, paths):
        self.paths = {label: Path(p) for label, p in paths.items()}
        self._cache = {}
        self.before = self.digests()

    def digests(self):
        return {label: self._digest(path) for label, path in self.paths.items()}

    def check(self, when):
        """Raise :class:`IntegrityError` if anything changed since the snapshot, saying ``when`` it was seen."""
        now = self.digests()
        changed = [label for label in self.paths if now[label] != self.before[label]]
        if changed:
            raise IntegrityError(f"{', '.join(changed)} changed outside the grader (noticed {when}): "
                                 "grading stopped (the outputs of this run are not kept)")

    @contextlib.contextmanager
    def writing(self, what):
        """Around the grader's own write: :meth:`check` (naming ``what``) first, re-take the digests after."""
        self.check(what)
        yield
        self.before = self.digests()

    def _digest(self, path):
        files = sorted(p for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts) \
            if path.is_dir() else \
            [path] if path.exists() else []
        h = hashlib.sha256()
        for p in files:
            h.update(str(p.relative_to(path) if path.is_dir() else p.name).encode() + b"\0")
            h.update(self._file(p))
        return h.hexdigest()

    def _file(self, path):
        st = path.stat()
        key = (str(path), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
        if key not in self._cache:
            self._cache[key] = hashlib.sha256(path.read_bytes()).digest()
        return self._cache[key]


def cross_check(w, results):
    """Check each graded result against the autograded notebook, the gradebook and ``grades.csv``.

    ``w``: the working course (its ``autograded/``, ``gradebook.db``, ``grades.csv``);
    ``results``: the graded :class:`~tsidedu.instructor.execute.Result` s.
    """
    import nbformat
    from nbgrader.api import Gradebook

    from .execute import cell_scores

    with open(w.root / "grades.csv", newline="") as f:
        rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    with Gradebook(w.config.CourseDirectory.db_url, w.config.CourseDirectory.course_id) as gb:
        for r in results:
            name = f"{r.student} / {r.assignment}"
            recorded = cell_scores(nbformat.read(w.notebook(w.autograded / r.student, r.assignment), as_version=4))
            if recorded != r.scores:
                raise IntegrityError(f"{name}: the autograded notebook's scores {recorded} differ from the "
                                     f"executed notebook's {r.scores}")
            total = sum(s for _, s, _ in r.scores)
            submission = gb.find_submission(r.assignment, r.student)
            book = {g.name: g.score for nb in submission.notebooks for g in nb.grades if g.cell_type == "code"}
            if book != {g: s for g, s, _ in r.scores}:
                raise IntegrityError(f"{name}: the gradebook holds {book}, the autograded cells give "
                                     f"{dict((g, s) for g, s, _ in r.scores)}")
            row = rows.get((r.student, r.assignment))
            if row is None or abs(float(row["score"]) - total) > 1e-9 or abs(submission.score - total) > 1e-9:
                raise IntegrityError(f"{name}: grades.csv says {row and row['score']}, the gradebook "
                                     f"{submission.score}, the autograded cells {total:g}")
