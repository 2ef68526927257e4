"""A submission folder is data: regular files and folders only, read without following anything.

Git, tar, rsync, an LMS zip and nbgrader's own ``collect`` can all bring a symbolic link, a
hard link, a FIFO or a device file into ``submitted/``. Copied or read by the grader (which runs
as root) a link to ``../../solutions/...`` hands the solution to the student's kernel and the
hidden tests to its feedback; a FIFO blocks the copy; ``/dev/zero`` never ends. So:

- :func:`refusal` -- why a submission folder cannot be graded ("" when it can): a link of
  either kind, anything that is neither a regular file nor a folder, a file name the reports
  could not show as plain text, a notebook over :data:`MAX_NOTEBOOK_BYTES`, a folder over
  :data:`MAX_FOLDER_BYTES`, a byte-for-byte copy of a solution notebook (what ``nbgrader collect``,
  which follows links, makes of a link to one). Every entry is looked at with ``lstat``
  (``os.scandir`` with ``follow_symlinks=False``); only regular files are opened, without following;
- :func:`copy_tree` -- copy a folder of such submissions, each regular file with one link read
  once (``O_NOFOLLOW``), everything else left out (:func:`refusal` says why).
"""
from __future__ import annotations

import os
import shutil
import stat
from pathlib import Path

__all__ = ["refusal", "copy_tree", "secret_digests", "MAX_NOTEBOOK_BYTES", "MAX_FOLDER_BYTES"]

MAX_NOTEBOOK_BYTES = 16 * 1024**2     # a submitted notebook (its outputs are cleared before it runs)
MAX_FOLDER_BYTES = 64 * 1024**2       # everything in one submission folder (it travels in the job)
SKIPPED = (".ipynb_checkpoints", "__pycache__")
UNSHOWABLE = set('<>"&\'`\\') | {chr(i) for i in range(32)} | {"\x7f"}


def refusal(folder, notebook_name=None, secrets=None):
    """Why the submission ``folder`` is not graded, "" if it may be.

    ``folder`` (``submitted/<student>/<assignment>``) and its parent must be real folders, not
    links. ``notebook_name`` (default ``<assignment>.ipynb``) is held to :data:`MAX_NOTEBOOK_BYTES`.
    ``secrets``: ``{sha256 hex digest: name}`` of files no submission may hold (:func:`secret_digests`:
    the solution notebooks) -- what ``nbgrader collect`` (a ``copytree`` that follows links) makes of
    a student's link to one of them.
    """
    folder = Path(folder)
    notebook_name = notebook_name or f"{folder.name}.ipynb"
    for level in (folder.parent, folder):
        why = _kind(level, os.lstat(level), f"{level.parent.name}/{level.name}")
        if why:
            return why
        if not stat.S_ISDIR(os.lstat(level).st_mode):
            return f"the submission is not a folder: {level.name}"
    total = 0
    for path, st in _entries(folder):
        name = str(path.relative_to(folder))
        why = _kind(path, st, name) or _name(name)
        if why:
            return why
        if stat.S_ISREG(st.st_mode):
            total += st.st_size
            if name == notebook_name and st.st_size > MAX_NOTEBOOK_BYTES:
                return (f"the notebook is {st.st_size / 2**20:.1f} MiB, over the cap of "
                        f"{MAX_NOTEBOOK_BYTES / 2**20:.0f} MiB")
    if secrets:
        for path, st in _entries(folder):
            if stat.S_ISREG(st.st_mode) and _sha256(path) in secrets:
                return (f"the submission contains a copy of {secrets[_sha256(path)]}: "
                        f"{path.relative_to(folder)} (a link that nbgrader collect followed?)")
    if total > MAX_FOLDER_BYTES:
        return (f"the submission folder holds {total / 2**20:.1f} MiB, over the cap of "
                f"{MAX_FOLDER_BYTES / 2**20:.0f} MiB")
    return ""


def secret_digests(solutions):
    """``{sha256: "solutions/<lecture>/<name>"}`` of the solution notebooks under ``solutions``."""
    solutions = Path(solutions)
    return {_sha256(p): f"{solutions.name}/{p.relative_to(solutions)}" for p in sorted(solutions.glob("*/*.ipynb"))}


def _sha256(path):
    import hashlib

    with open(path, "rb", opener=lambda p, flags: os.open(p, flags | os.O_NOFOLLOW | os.O_NONBLOCK)) as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def copy_tree(source, target):
    """Copy the folders and single-link regular files under ``source`` to ``target``, following nothing."""
    source, target = Path(source), Path(target)
    target.mkdir(parents=True, exist_ok=True)
    for path, st in _entries(source):
        out = target / path.relative_to(source)
        if stat.S_ISDIR(st.st_mode):
            out.mkdir(exist_ok=True)
        elif stat.S_ISREG(st.st_mode) and st.st_nlink == 1:
            with os.fdopen(os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK), "rb") as src:
                if not stat.S_ISREG(os.fstat(src.fileno()).st_mode):      # swapped since the lstat
                    continue
                with open(out, "wb") as dst:
                    shutil.copyfileobj(src, dst)
            os.utime(out, ns=(st.st_atime_ns, st.st_mtime_ns))


def _entries(folder):
    """``(path, lstat)`` of everything below ``folder``, folders first, never entering a link."""
    with os.scandir(folder) as it:
        entries = sorted(it, key=lambda e: e.name)
    for entry in entries:
        if entry.name in SKIPPED:
            continue
        st = entry.stat(follow_symlinks=False)
        yield Path(entry.path), st
        if stat.S_ISDIR(st.st_mode):
            yield from _entries(entry.path)


def _kind(path, st, name):
    """Why an entry of this kind is refused, "" for a folder or a regular file with one link."""
    mode = st.st_mode
    if stat.S_ISLNK(mode):
        return f"the submission contains a link: {name} -> {os.readlink(path)}"
    if stat.S_ISREG(mode) and st.st_nlink > 1:
        return f"the submission contains a link: {name} is a hard link ({st.st_nlink} names for one file)"
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return ""
    kind = ("a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode)
            else "a device file" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else "a special file")
    return f"the submission contains {kind}: {name} (only regular files and folders are graded)"


def _name(name):
    """Why a file name is refused: characters a report or a page would have to escape."""
    bad = sorted(set(name) & UNSHOWABLE)
    return f"the submission contains a file name with {' '.join(map(repr, bad))}: {name!r}" if bad else ""
