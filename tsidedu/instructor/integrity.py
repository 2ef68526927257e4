"""The grader checks its own files: tree digests around every submission, grades cross-checked.

- :class:`Guard` -- a snapshot (``lstat`` of every entry, via ``os.scandir``; a file's SHA-256
  only when its ``lstat`` changed) of the trees nothing else may change (the package,
  ``solutions/``, ``submitted/``) and of those the grader writes (the working gradebook,
  ``autograded/``, ``feedback/``). Around each of the grader's writes (:meth:`Guard.writing`)
  only what that write touches is compared and re-taken -- one submission's folders and the
  gradebook -- and every tree at every K-th write and at the end (:meth:`Guard.check`), so a
  write costs the same in a class of 10 or of 4,000.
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

__all__ = ["IntegrityError", "Guard", "cross_check", "EVERY"]

EVERY = 100     # writes between two comparisons of every tree


class IntegrityError(RuntimeError):
    """A file or a grade the grader relies on is not what it should be."""


class Guard:
    """Snapshots of the trees the grader relies on; :meth:`writing` around each of its writes, :meth:`check`.

    ``read_only``: ``{label: folder or file}`` nothing may change (the package, ``solutions/``,
    ``submitted/``): an entry whose ``lstat`` changed is re-read and counts as changed only when
    its content (SHA-256) or its kind did. ``written``: ``{label: folder or file}`` the grader
    itself writes (the working gradebook, ``autograded/``, ``feedback/``): their ``lstat`` after
    each of its writes is the reference. ``every``: the whole snapshot is compared at every
    ``every``-th write (and by :meth:`check`); the writes in between compare only the paths they
    name, so the cost of a write does not grow with the class. ``stat_calls`` counts the entries
    looked at.
    """

    def __init__(self, read_only, written=None, every=EVERY):
        if every < 1:
            raise ValueError(f"every must be a positive number of writes, got {every}")
        self.roots = {label: (Path(p), True) for label, p in read_only.items()}
        self.roots.update({label: (Path(p), False) for label, p in (written or {}).items()})
        self.every, self.writes, self.stat_calls = every, 0, 0
        self._digests = {}
        self._snapshot = {}                 # {folder: {name: lstat key}} of every root
        for path, _ in self.roots.values():
            self._take(path)

    def add_written(self, written):
        """Watch more trees the grader writes (``{label: folder or file}``), from their state now."""
        for label, path in written.items():
            self.roots[label] = (Path(path), False)
            self._take(Path(path))

    def check(self, when):
        """Compare every root with the snapshot; raise :class:`IntegrityError` saying ``when`` it was noticed."""
        self._compare([path for path, _ in self.roots.values()], when)

    @contextlib.contextmanager
    def writing(self, what, paths=()):
        """Around one write of the grader: ``paths`` (folders or files below the roots: what this write
        touches, e.g. one submission's folders and the gradebook) compared first -- every root at every
        ``every``-th write -- naming ``what``; their snapshot re-taken after."""
        self.writes += 1
        paths = [Path(p) for p in paths]
        self._compare(None if self.writes % self.every == 0 else paths, what)
        yield
        for path in paths:
            self._take(path)

    def _compare(self, paths, when):
        paths = [path for path, _ in self.roots.values()] if paths is None else paths
        changed = set()
        for path in paths:
            now, before = self._scan(path), self._below(path)
            for folder in set(now) | set(before):
                old, new = before.get(folder, {}), now.get(folder, {})
                for name in set(old) | set(new):
                    if old.get(name) != new.get(name) and not self._same_content(folder / name, old.get(name),
                                                                                  new.get(name)):
                        changed.add(self._label(folder / name))
        if changed:
            raise IntegrityError(f"{', '.join(sorted(changed))} changed outside the grader (noticed {when}): "
                                 "grading stopped (the outputs of this run are not kept)")

    def _same_content(self, path, old, new):
        """A read-only regular file whose ``lstat`` changed but whose bytes did not (then the new key is kept)."""
        if old is None or new is None or not self._read_only(path) or old[0] != new[0] or not stat.S_ISREG(new[0]):
            return False
        if self._digest(path, old) != self._digest(path, new):
            return False
        self._snapshot[path.parent][path.name] = new
        return True

    def _digest(self, path, key):
        if key not in self._digests:
            with open(path, "rb", opener=lambda p, flags: os.open(p, flags | os.O_NOFOLLOW)) as f:
                self._digests[key] = hashlib.sha256(f.read()).digest()
        return self._digests[key]

    def _scan(self, path):
        """``{folder: {name: lstat key}}`` of ``path`` and everything below it (no link entered, no
        ``__pycache__``); a regular file's key also names it, so its digest is cached per version."""
        self.stat_calls += 1
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            return {}
        out = {path.parent: {path.name: _key(path, st)}}
        if stat.S_ISDIR(st.st_mode):
            self._scan_folder(path, out)
        return out

    def _scan_folder(self, folder, out):
        entries = out.setdefault(folder, {})
        with os.scandir(folder) as it:
            for entry in it:
                if entry.name == "__pycache__":
                    continue
                self.stat_calls += 1
                st = entry.stat(follow_symlinks=False)
                entries[entry.name] = _key(Path(entry.path), st)
                if stat.S_ISDIR(st.st_mode):
                    self._scan_folder(Path(entry.path), out)

    def _below(self, path):
        """The snapshot of ``path`` and below, in :meth:`_scan`'s form (folders looked up, never searched)."""
        out = {}
        if path.name in self._snapshot.get(path.parent, {}):
            out[path.parent] = {path.name: self._snapshot[path.parent][path.name]}
            todo = [path]
            while todo:
                folder = todo.pop()
                if folder in self._snapshot:
                    out[folder] = dict(self._snapshot[folder])
                    todo += [folder / name for name, key in out[folder].items() if stat.S_ISDIR(key[0])]
        return out

    def _take(self, path):
        """Re-take the snapshot of ``path`` and below, and of the folders between it and its root."""
        for folder in self._below(path):
            if folder != path.parent:
                del self._snapshot[folder]
        self._snapshot.get(path.parent, {}).pop(path.name, None)
        scan = self._scan(path)
        for folder, names in scan.items():
            if folder == path.parent:
                self._snapshot.setdefault(folder, {}).update(names)
            else:
                self._snapshot[folder] = names
        root = next((r for r, _ in self.roots.values() if r == path or r in path.parents), path)
        for folder in [p for p in path.parents if p == root or root in p.parents]:
            self._snapshot.get(folder.parent, {}).pop(folder.name, None)
            with contextlib.suppress(FileNotFoundError):
                self._snapshot.setdefault(folder.parent, {})[folder.name] = _key(folder, os.lstat(folder))

    def _root(self, path):
        return next(((label, ro) for label, (root, ro) in self.roots.items() if path == root or root in path.parents),
                    (str(path), False))

    def _label(self, path):
        return self._root(path)[0]

    def _read_only(self, path):
        return self._root(path)[1]


def _key(path, st):
    """What identifies a version of an entry: kind, size, mtime, ctime, inode, a link's target (a folder:
    kind and inode; what it holds is compared entry by entry)."""
    if stat.S_ISDIR(st.st_mode):
        return (stat.S_IFDIR, st.st_ino, str(path))
    target = os.readlink(path) if stat.S_ISLNK(st.st_mode) else ""
    return (stat.S_IFMT(st.st_mode), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino, str(path), target)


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
