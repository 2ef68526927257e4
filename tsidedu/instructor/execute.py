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

Preprocessors:

- :class:`RobustExecute` -- nbgrader's ``Execute`` with the kernels of
  :class:`~tsidedu.instructor.sandbox.SandboxedKernelManager`. A cell that kills its kernel
  (``os._exit``, a segfault, the memory limit) or that is still busy after the interrupt that
  follows the cell timeout (SIGINT ignored, a loop in C) gets an error output saying so and
  scores 0; the kernel is killed with everything it started, and the next cells run in a fresh
  kernel. Subclass it to change how cells run; the sandbox comes with the kernel manager.
  A submission still running ``submission_timeout`` seconds after its first cell started
  runs no further cell and is reported "not graded" (whatever the number of workers: the
  limit is the job's own, at most one cell's time limit late). While a cell runs, at most
  ``max_cell_output`` characters and ``max_cell_outputs`` outputs of it are kept
  (``max_notebook_output`` for the notebook): the rest is dropped as it arrives, with one
  "[output cut: …]" note, so a kernel that prints without end never grows the grader.
- :class:`CapOutput` -- every text output cut to ``max_chars`` characters and every other
  output (images, HTML) dropped above ``max_bytes`` (nbgrader's ``LimitOutput`` counts lines).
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
from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat.v4 import new_output
from nbgrader.preprocessors import Execute, NbGraderPreprocessor
from nbgrader.utils import determine_grade
from traitlets import Float, Integer
from traitlets.config import Config

from .bundle import facts, refusal
from .runner import execute_confined, over_cap, run_chain, why_not
from .sandbox import SandboxedKernelManager

__all__ = ["Job", "Result", "execute_submission", "RobustExecute", "CapOutput",
           "EXECUTE_PREPROCESSORS", "cell_scores", "package_archive"]

DEAD_KERNEL = ("the kernel died while running this cell (os._exit, a crash, or memory exhaustion); "
               "the cells after it ran in a fresh kernel, without what this notebook defined before")
UNRESPONSIVE = ("the cell was still running after the time limit and ignored the interrupt (SIGINT "
                "ignored, or a loop in C): its kernel was killed with everything it started; the cells "
                "after it ran in a fresh kernel, without what this notebook defined before")
FLOODED = ("the cell flooded its output faster than the grader reads it (the output was cut, and the kernel's "
           "end-of-cell message was lost with the rest): its kernel was killed; the cells after it ran in a "
           "fresh kernel, without what this notebook defined before")
#: the one execute chain of a grading job (``course/nbgrader_config.py`` sets exactly this): test cells judged in
#: the grader (:class:`~tsidedu.instructor.verdict.VerdictExecute`, a :class:`RobustExecute`), then the output caps
EXECUTE_PREPROCESSORS = ("tsidedu.instructor.verdict.VerdictExecute", "nbgrader.preprocessors.IgnorePattern",
                         "nbgrader.preprocessors.LimitOutput", "tsidedu.instructor.execute.CapOutput")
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


def package_archive(files):
    """Zip ``{"tsidedu/...": bytes}`` (a package a kernel imports) into bytes."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(files):
            z.writestr(name, files[name])
    return buffer.getvalue()


def _unpack_read_only(archive, folder):
    """Unpack a :func:`package_archive` into ``folder``, everything read-only; return ``folder``."""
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


class SubmissionTimeout(RuntimeError):
    """A submission ran past its wall-clock limit (:attr:`RobustExecute.submission_timeout`)."""


class RobustExecute(Execute):
    """nbgrader's Execute on sandboxed kernels, killing and restarting a kernel a cell broke."""

    submission_timeout = Float(1500.0, help="seconds of wall time per submission: past them no further cell "
                                            "runs and the submission is not graded").tag(config=True)
    max_cell_output = Integer(8 * 1024**2, help="characters of output a cell keeps while it runs; the rest is "
                                                "dropped as it arrives").tag(config=True)
    max_cell_outputs = Integer(10_000, help="outputs (messages) a cell keeps while it runs").tag(config=True)
    max_notebook_output = Integer(32 * 1024**2, help="characters of output the notebook keeps").tag(config=True)

    def __init__(self, **kwargs):
        kwargs.setdefault("kernel_manager_class", SandboxedKernelManager)
        super().__init__(**kwargs)

    def preprocess(self, nb, resources=None, km=None):
        self._started = time.monotonic()
        self._kept, self._cut = {}, set()
        return super().preprocess(nb, resources, km)

    def output(self, outs, msg, display_id, cell_index):
        """nbclient's output hook, bounded: beyond the cell's or the notebook's cap an output is dropped
        as it arrives (one "[output cut: …]" note says so), so a flood never accumulates in the grader."""
        if self.clear_before_next_output:
            self._kept[cell_index] = [0, 0]       # nbclient clears the cell's outputs before this one
        if not self._keep(outs, cell_index, _content_size(msg.get("content"))):
            return None
        return super().output(outs, msg, display_id, cell_index)

    def clear_output(self, outs, msg, cell_index):
        super().clear_output(outs, msg, cell_index)
        if not outs:
            self._kept[cell_index] = [0, 0]

    def handle_comm_msg(self, outs, msg, cell_index):
        """Widget messages count against the same caps (nbclient keeps every widget's state)."""
        if self._keep(outs, cell_index, _content_size(msg.get("content"))):
            super().handle_comm_msg(outs, msg, cell_index)

    def _keep(self, outs, cell_index, size):
        if not hasattr(self, "_kept"):           # a cell executed outside preprocess()
            self._kept, self._cut = {}, set()
        used = self._kept.setdefault(cell_index, [0, 0])
        total = sum(chars for chars, _count in self._kept.values())
        if used[0] + size <= self.max_cell_output and used[1] < self.max_cell_outputs \
                and total + size <= self.max_notebook_output:
            used[0] += size
            used[1] += 1
            return True
        if cell_index not in self._cut:
            self._cut.add(cell_index)
            outs.append(new_output("stream", name="stderr", text=(
                f"\n[output cut: the cell wrote more than {self.max_cell_output} characters or "
                f"{self.max_cell_outputs} outputs (the notebook at most {self.max_notebook_output}); "
                "the rest was not kept]\n")))
        return False

    def within_limit(self):
        """Raise :class:`SubmissionTimeout` once the submission has run past ``submission_timeout``."""
        if time.monotonic() - getattr(self, "_started", time.monotonic()) > self.submission_timeout:
            raise SubmissionTimeout(f"the submission was still running after {self.submission_timeout:g} s, "
                                    "its limit (cells that sleep or loop until their own time limit?)")

    def preprocess_cell(self, cell, resources, index):
        self.within_limit()
        try:
            return super().preprocess_cell(cell, resources, index)
        except DeadKernelError:
            self.log.warning("cell %d killed the kernel: restarting it", index)
            self._record(cell, "DeadKernelError", DEAD_KERNEL)
        except CellTimeoutError:
            flooded = index in getattr(self, "_cut", ())
            self.log.warning("cell %d %s: killing its kernel", index,
                             "flooded its output" if flooded else "ignored the interrupt")
            self._record(cell, "CellTimeoutError", FLOODED if flooded else UNRESPONSIVE)
        self._restart()
        return cell, self.resources

    @staticmethod
    def _record(cell, ename, evalue):
        cell.outputs.append(new_output("error", ename=ename, evalue=evalue, traceback=[f"{ename}: {evalue}"]))

    def _restart(self):
        """Kill the kernel (its whole sandbox) and start a fresh one with a new client."""
        from jupyter_core.utils import run_sync

        if self.kc is not None:
            self.kc.stop_channels()
        run_sync(self.km.restart_kernel)(now=True)
        run_sync(self.async_start_new_kernel_client)()


def _content_size(value, depth=0):
    """Characters of the strings in a message's content (its outputs' text, data and tracebacks)."""
    if isinstance(value, (str, bytes)):
        return len(value)
    if depth > 8:
        return 0
    if isinstance(value, dict):
        return sum(len(str(k)) + _content_size(v, depth + 1) for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return sum(_content_size(v, depth + 1) for v in value)
    return 8


class CapOutput(NbGraderPreprocessor):
    """Cut each text output to ``max_chars`` characters; drop other outputs above ``max_bytes``."""

    max_chars = Integer(20000, help="maximum characters of one text output (-1: no limit)").tag(config=True)
    max_bytes = Integer(2 * 1024**2, help="maximum size of one image/HTML output (-1: no limit)").tag(config=True)

    def preprocess_cell(self, cell, resources, index):
        if cell.cell_type != "code":
            return cell, resources
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                out["text"] = self._cut(out.get("text", ""))
            for mime, value in list(out.get("data", {}).items()):
                if not isinstance(value, str):
                    continue
                if mime.startswith("text/"):
                    out["data"][mime] = self._cut(value)
                elif self.max_bytes >= 0 and len(value) > self.max_bytes:
                    del out["data"][mime]
                    out["data"].setdefault("text/plain", f"[{mime} output of {len(value)} bytes not kept, "
                                                         f"the limit is {self.max_bytes}]")
        return cell, resources

    def _cut(self, text):
        if self.max_chars < 0 or len(text) <= self.max_chars:
            return text
        return (text[: self.max_chars] + f"\n... [output cut: {len(text) - self.max_chars} more characters "
                f"not kept, the limit is {self.max_chars}]\n")
