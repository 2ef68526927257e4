"""A regrade is incremental: a submission graded before, unchanged since, is not graded again.

``tsidedu grade`` leaves, next to ``gradebook.db``, :data:`STATE`: per graded submission the
SHA-256 of its folder in ``submitted/`` (the notebook and its files), of the lecture (its folder
in the source, ``solutions/NN_name``) and of the package the grader and the kernels import. The
next run skips a submission whose three digests are the same and whose autograded notebook and
feedback page are still there (unless ``--force``); it then starts from the course's gradebook
and outputs, so what it skips stays as it was. A submission that was not graded has no entry:
it is graded again.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
from pathlib import Path

__all__ = ["STATE", "digest", "fingerprints", "unchanged", "carry", "save"]

STATE = "gradebook.hashes.json"     # in the course root, beside gradebook.db, copied with it


def digest(path):
    """SHA-256 of a folder (relative names and bytes of its regular files; a link by its target) or a file."""
    path = Path(path)
    h = hashlib.sha256()
    entries = [path] if path.is_file() else sorted(
        Path(root) / name for root, dirs, files in os.walk(path)
        for name in [*files, *(d for d in dirs if os.path.islink(os.path.join(root, d)))]
        if "__pycache__" not in Path(root).parts)
    for p in entries:
        st = os.lstat(p)
        h.update(str(p.relative_to(path) if p != path else p.name).encode() + b"\0")
        if stat.S_ISLNK(st.st_mode):
            h.update(b"link\0" + os.readlink(p).encode(errors="surrogateescape"))
        elif stat.S_ISREG(st.st_mode):
            with open(p, "rb", opener=lambda q, flags: os.open(q, flags | os.O_NOFOLLOW)) as f:
                h.update(hashlib.sha256(f.read()).digest())
        else:
            h.update(b"special\0")
    return h.hexdigest()


def fingerprints(c, package, submissions):
    """``{(student, lecture): {"submission", "lecture", "package": digest}}`` of the course ``c``'s ``submissions``."""
    lectures = {a: digest(c.source / a) for a in {a for _, a in submissions}}
    grader = digest(package)
    return {(s, a): {"submission": digest(c.submitted / s / a), "lecture": lectures[a], "package": grader}
            for s, a in submissions}


def _previous(c):
    path = c.root / STATE
    if not path.is_file() or not (c.root / "gradebook.db").is_file():
        return {}
    try:
        entries = json.loads(path.read_text())
    except ValueError:
        return {}
    return {tuple(key.split("/", 1)): value for key, value in entries.items()}


def unchanged(c, prints):
    """The submissions of ``prints`` graded before with the same digests, their outputs still in the course."""
    previous = _previous(c)
    return {(s, a) for (s, a), now in prints.items() if previous.get((s, a)) == now
            and c.notebook(c.autograded / s, a).is_file()
            and c.notebook(c.feedback / s, a).with_suffix(".html").is_file()}


def carry(c, w):
    """Start the working course ``w`` from the course's gradebook, its state and its outputs."""
    for name in ("gradebook.db", STATE):
        shutil.copy2(c.root / name, w.root / name)
    for name in ("autograded", "feedback"):
        if getattr(c, name).is_dir():
            shutil.copytree(getattr(c, name), getattr(w, name))


def save(w, graded, prints, kept=()):
    """Write :data:`STATE` of the working course: ``graded`` (this run's) with ``prints``, ``kept`` as they were."""
    previous = _previous(w) if kept else {}
    entries = {**{k: previous[k] for k in kept if k in previous}, **{k: prints[k] for k in graded if k in prints}}
    (w.root / STATE).write_text(json.dumps({f"{s}/{a}": v for (s, a), v in sorted(entries.items())}, indent=1))
