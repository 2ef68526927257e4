"""Executing one submission: a job in, the executed notebook and its cell scores out.

The expensive step of grading -- running a student's notebook -- is :func:`execute_submission`,
a function of plain data that needs neither the course folder nor the gradebook, so that it
can run in this process, a worker process or on a Dask worker:

- :class:`Job` -- ``assignment``, ``student``, ``notebook`` (bytes of the sanitized notebook:
  nbgrader's test cells restored, kernelspec reset, outputs cleared), ``files`` (the other files
  of the submission folder, ``{relative path: bytes}``), ``bundle`` (the lecture's
  :class:`~tsidedu.instructor.bundle.LectureBundle`, one object shared by the lecture's jobs: the
  withheld package the kernels import, unpacked read-only per job, what the grader takes from the
  lecture's source, the lecture's execution settings), ``config`` (a plain dict of the job's own
  traitlets sections, e.g. ``FeedbackPage``; never one of the bundle's), ``preprocessors`` (dotted
  class names, run in order), ``sandbox`` and ``max_notebook_bytes``;
- :class:`Result` -- ``assignment``, ``student``, ``notebook`` (bytes of the executed notebook,
  outputs capped), ``scores`` (``((grade_id, score, points), ...)``, nbgrader's
  ``determine_grade``), ``seconds``, ``why`` (why it was not executed, "" when it was) and
  ``flags`` (plain strings: answer cells to review, e.g. one that uses package code computing
  its exercise's answer, :func:`tsidedu.instructor.review.review_flags`; the score stands) and
  ``feedback`` (bytes a preprocessor at the end of the chain left in ``resources["feedback"]``,
  e.g. the rendered feedback page; ``b""`` when none did).

The jobs of a grading run are executed by :func:`tsidedu.instructor.jobs.run_jobs`. The gradebook
is never touched here: the parent records the results. A job runs on what it carries alone (no
``solutions/``, nothing beside the installed package), and a job whose bundle is missing, not the
one built for its lecture or without a withheld package is not executed
(:func:`tsidedu.instructor.bundle.refusal`: "not graded", with the reason).

Its preprocessors, and the one chain a job runs, are :mod:`tsidedu.instructor.preprocessors`.
"""
from __future__ import annotations

import io
import json
import os
import stat
import tempfile
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import nbformat
from nbgrader.utils import determine_grade
from traitlets.config import Config

from .bundle import facts, refusal
from .preprocessors import EXECUTE_PREPROCESSORS
from .runner import execute_confined, over_cap, run_chain, why_not

__all__ = ["Job", "Result", "execute_submission", "cell_scores"]

MAX_NOTEBOOK_BYTES = 8 * 1024**2


@dataclass
class Job:
    """One submission to execute (plain data; see the module docstring)."""

    assignment: str
    student: str
    notebook: bytes
    files: dict = field(default_factory=dict)
    bundle: object = None
    config: dict = field(default_factory=dict)
    preprocessors: tuple = EXECUTE_PREPROCESSORS
    sandbox: bool = True
    max_notebook_bytes: int = MAX_NOTEBOOK_BYTES


@dataclass
class Result:
    """What comes back from one :class:`Job` (plain data; see the module docstring)."""

    assignment: str
    student: str
    notebook: bytes = b""
    scores: tuple = ()
    seconds: float = 0.0
    why: str = ""
    flags: tuple = ()
    feedback: bytes = b""
    peak_rss: int = 0


def execute_submission(job):
    """Execute ``job.notebook`` in a fresh working folder, each kernel sandboxed; return a :class:`Result`.

    Only the executed notebook (kernel messages, never files of the sandbox) comes back,
    refused above ``job.max_notebook_bytes``. As root with the sandbox, the chain runs in the
    unprivileged verdict process (:func:`tsidedu.instructor.runner.execute_confined`) and only
    the kernels' start and kill stay here; otherwise (an instructor's own account, or
    ``sandbox=False``) it runs in this process.
    """
    start = time.perf_counter()
    result = Result(job.assignment, job.student)
    result.why = refusal(job)
    if result.why:
        return result
    with tempfile.TemporaryDirectory(prefix="tsidedu-job-") as tmp:
        work = Path(tmp) / "work" / job.assignment
        work.mkdir(parents=True)
        for name, data in job.files.items():
            target = work / _relative(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        config = Config(json.loads(job.bundle.settings))
        config.merge(Config(job.config))
        config.SandboxedKernelManager.sandbox = job.sandbox
        package = _unpack_read_only(job.bundle.package, Path(tmp) / "package") / "tsidedu"
        config.SandboxedKernelManager.package = str(package)
        config.VerdictExecute.lecture_source = facts(job.bundle)
        if job.sandbox and os.geteuid() == 0:
            try:
                execute_confined(job, tmp, work, config, result)
                if result.notebook:
                    result.scores = cell_scores(nbformat.reads(result.notebook.decode("utf-8"), as_version=4))
            except Exception as error:   # noqa: BLE001 - the submission is reported not graded, never lost
                result.notebook, result.why = b"", why_not(error)
            result.seconds = time.perf_counter() - start
            return result
        try:
            nb = nbformat.reads(job.notebook.decode("utf-8"), as_version=4)
            nb, resources = run_chain(nb, job.preprocessors, config, work)
        except Exception as error:       # the submission is reported not graded, never lost
            result.why = why_not(error)
            result.seconds = time.perf_counter() - start
            return result
    text = (nbformat.writes(nb) + "\n").encode("utf-8")
    result.seconds = time.perf_counter() - start
    if len(text) > job.max_notebook_bytes:
        result.why = over_cap(len(text), job.max_notebook_bytes)
        return result
    result.notebook, result.scores = text, cell_scores(nb)
    result.flags = tuple(str(flag) for flag in resources.get("review_flags", ()))
    result.feedback = bytes(resources.get("feedback", b""))
    return result


def cell_scores(nb):
    """``((grade_id, score, points), ...)`` of the autograded test cells, nbgrader's ``determine_grade``."""
    return tuple((cell.metadata.nbgrader.get("grade_id", "?"), *map(float, determine_grade(cell)))
                 for cell in nb.cells if is_test(cell))


def is_test(cell):
    """An autograded test cell (graded, not an answer)."""
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return cell.cell_type == "code" and meta.get("grade", False) and not meta.get("solution", False)


def _unpack_read_only(archive, folder):
    """Unpack a bundle's package (zip bytes of ``tsidedu/...``) into ``folder``, everything read-only; return
    ``folder``."""
    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        for name in z.namelist():
            target = folder / _relative(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(z.read(name))
    for root, _dirs, files in os.walk(folder, topdown=False):
        for name in files:
            os.chmod(os.path.join(root, name), stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
        os.chmod(root, 0o555)
    return folder


def _relative(name):
    path = PurePosixPath(name)
    if path.is_absolute() or ".." in path.parts or not path.parts:
        raise ValueError(f"a job file must have a relative path inside the working folder, got {name!r}")
    return Path(*path.parts)
