"""The grader checks its own files: tree digests around every submission, grades cross-checked.

- :class:`Guard` -- SHA-256 digests of named folders or files (the package, ``solutions/``,
  ``submitted/``, the working gradebook, ...) compared before each of the grader's own writes
  and re-taken after it (:meth:`Guard.writing`); a file is re-read only when its size, mtime,
  ctime or inode changed.
- :func:`cross_check` -- the scores a job computed from the autograded cells, the scores of
  the autograded notebook nbgrader wrote, the gradebook's and ``grades.csv``'s must agree.

A changed tree raises :class:`IntegrityError`: these trees are the grader's own and shared by
every submission, so the grading run stops. A disagreement of scores is about one submission:
:func:`cross_check` names it and why, and the grader reports it "not graded" and goes on.
The digests never follow a link nor open anything but a regular file (a link counts by its
target's name, a FIFO or device file by its kind), so a link placed in ``submitted/`` is
neither read through nor able to block the check.
"""
from __future__ import annotations

import contextlib
import csv
import hashlib
import os
import stat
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
        h = hashlib.sha256()
        for p, st in _entries(path):
            h.update(str(p.relative_to(path) if p != path else p.name).encode() + b"\0")
            h.update(self._file(p, st))
        return h.hexdigest()

    def _file(self, path, st):
        if stat.S_ISLNK(st.st_mode):
            return b"link\0" + os.readlink(path).encode(errors="surrogateescape")
        if not stat.S_ISREG(st.st_mode):
            return b"special\0" + str(stat.S_IFMT(st.st_mode)).encode()
        key = (str(path), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
        if key not in self._cache:
            with open(path, "rb", opener=lambda p, flags: os.open(p, flags | os.O_NOFOLLOW)) as f:
                self._cache[key] = hashlib.sha256(f.read()).digest()
        return self._cache[key]


def _entries(path):
    """``(path, lstat)`` of every non-folder entry below ``path`` (or of ``path`` itself), sorted, no link entered."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return []
    if not stat.S_ISDIR(st.st_mode):
        return [(Path(path), st)]
    out = []
    for root, dirs, files in os.walk(path):            # os.walk does not enter linked folders
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for name in files + [d for d in dirs if os.path.islink(os.path.join(root, d))]:
            p = Path(root) / name
            out.append((p, os.lstat(p)))
    return sorted(out)


def cross_check(w, results):
    """Check each graded result against the autograded notebook, the gradebook and ``grades.csv``.

    ``w``: the working course (its ``autograded/``, ``gradebook.db``, ``grades.csv``);
    ``results``: the graded :class:`~tsidedu.instructor.execute.Result` s. Returns
    ``{(student, assignment): why}`` of the submissions whose scores disagree (empty: all agree).
    """
    from nbgrader.api import Gradebook

    with open(w.root / "grades.csv", newline="") as f:
        rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    disagree = {}
    with Gradebook(w.config.CourseDirectory.db_url, w.config.CourseDirectory.course_id) as gb:
        for r in results:
            why = _disagreement(w, gb, r, rows.get((r.student, r.assignment)))
            if why:
                disagree[(r.student, r.assignment)] = why
    return disagree


def _disagreement(w, gb, r, row):
    """Why one result's scores disagree with its autograded notebook, the gradebook or its row ("" if not)."""
    import nbformat
    from nbgrader.api import MissingEntry

    from .execute import cell_scores

    path = w.notebook(w.autograded / r.student, r.assignment)
    if not path.is_file():
        return "no autograded notebook"
    recorded = cell_scores(nbformat.read(path, as_version=4))
    if recorded != r.scores:
        return f"the autograded notebook's scores {recorded} differ from the executed notebook's {r.scores}"
    total = sum(s for _, s, _ in r.scores)
    try:
        submission = gb.find_submission(r.assignment, r.student)
    except MissingEntry:
        return "the gradebook has no such submission"
    book = {g.name: g.score for nb in submission.notebooks for g in nb.grades if g.cell_type == "code"}
    if book != {g: s for g, s, _ in r.scores}:
        return f"the gradebook holds {book}, the autograded cells give {dict((g, s) for g, s, _ in r.scores)}"
    score = float(row["score"]) if row is not None and row["score"] != "" else None
    if score is None or abs(score - total) > 1e-9 or abs(submission.score - total) > 1e-9:
        return (f"grades.csv says {row and row['score']}, the gradebook {submission.score}, "
                f"the autograded cells {total:g}")
    return ""
