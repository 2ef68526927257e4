"""Every preprocessor of the grading chain, and the one chain (:data:`EXECUTE_PREPROCESSORS`).

``tsidedu grade`` runs :data:`EXECUTE_PREPROCESSORS` in each job (then :data:`WORKER_STEPS`), and
``course/nbgrader_config.py`` configures exactly that chain (``c.TsideduCourse.execute_preprocessors``)
and nbgrader's autograde from it (:func:`autograde_preprocessors`, :func:`sanitize_preprocessors`): the
code's default and the configured chain are one.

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
- :class:`VerdictExecute` -- a :class:`RobustExecute` whose test cells are judged in the grader
  (:mod:`tsidedu.instructor.verdict`), with the job's lecture bundle only (fails closed without it).
- :class:`CapOutput` -- every text output cut to ``max_chars`` characters and every other
  output (images, HTML) dropped above ``max_bytes`` (nbgrader's ``LimitOutput`` counts lines).
- :class:`OverwriteKnownCells` -- nbgrader's sanitize ``OverwriteCells``, for an answer cell pasted
  from another lecture.
"""
from __future__ import annotations

import os
import time

from nbclient.exceptions import CellTimeoutError, DeadKernelError
from nbformat.v4 import new_output
from nbgrader.preprocessors import Execute, NbGraderPreprocessor, OverwriteCells
from traitlets import Dict, Float, Integer

from tsidedu.grading.channel import REFERENCE_SOCKET
from tsidedu.instructor.sandbox import SandboxedKernelManager
from tsidedu.instructor.verdict import is_test_cell, run_test_cell
from tsidedu.instructor.worked_examples import WorkedExamples

__all__ = ["RobustExecute", "VerdictExecute", "CapOutput", "OverwriteKnownCells", "NotGraded", "SubmissionTimeout",
           "EXECUTE_PREPROCESSORS", "WORKER_STEPS", "autograde_preprocessors", "sanitize_preprocessors"]

#: the one execute chain of a grading job (``course/nbgrader_config.py`` sets exactly this): test cells judged in
#: the grader (:class:`VerdictExecute`, a :class:`RobustExecute`), then the output caps
EXECUTE_PREPROCESSORS = ("tsidedu.instructor.preprocessors.VerdictExecute", "nbgrader.preprocessors.IgnorePattern",
                         "nbgrader.preprocessors.LimitOutput", "tsidedu.instructor.preprocessors.CapOutput")
#: after the chain, on the worker (``tsidedu grade``): nbgrader's metadata check (taken out of the sanitize step
#: there), the inert notebook and its page
WORKER_STEPS = ("nbgrader.preprocessors.CheckCellMetadata", "tsidedu.instructor.feedback.FeedbackPage")
#: after the chain in plain ``nbgrader autograde``: cell metadata cleared (nbgrader's kept), the scores into the
#: gradebook, late penalties, the metadata check
AUTOGRADE_STEPS = ("nbconvert.preprocessors.ClearMetadataPreprocessor", "nbgrader.preprocessors.SaveAutoGrades",
                   "nbgrader.preprocessors.AssignLatePenalties", "nbgrader.preprocessors.CheckCellMetadata")
DEAD_KERNEL = ("the kernel died while running this cell (os._exit, a crash, or memory exhaustion); "
               "the cells after it ran in a fresh kernel, without what this notebook defined before")
UNRESPONSIVE = ("the cell was still running after the time limit and ignored the interrupt (SIGINT "
                "ignored, or a loop in C): its kernel was killed with everything it started; the cells "
                "after it ran in a fresh kernel, without what this notebook defined before")
FLOODED = ("the cell flooded its output faster than the grader reads it (the output was cut, and the kernel's "
           "end-of-cell message was lost with the rest): its kernel was killed; the cells after it ran in a "
           "fresh kernel, without what this notebook defined before")


def autograde_preprocessors():
    """nbgrader's ``c.Autograde.autograde_preprocessors``: the classes of :data:`EXECUTE_PREPROCESSORS`, then
    :data:`AUTOGRADE_STEPS`."""
    import importlib

    def named(dotted):
        module, _, name = dotted.rpartition(".")
        return getattr(importlib.import_module(module), name)

    return [named(dotted) for dotted in (*EXECUTE_PREPROCESSORS, *AUTOGRADE_STEPS)]


def sanitize_preprocessors():
    """nbgrader's ``c.Autograde.sanitize_preprocessors`` with :class:`OverwriteKnownCells` for its
    ``OverwriteCells``: the sanitize step of ``tsidedu grade`` (:class:`~tsidedu.instructor.record.Recorder`)
    and of ``nbgrader autograde``."""
    from nbgrader.converters import Autograde

    return [OverwriteKnownCells if cls is OverwriteCells else cls
            for cls in Autograde.class_traits()["sanitize_preprocessors"].default()]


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


class NotGraded(RuntimeError):
    """The job lacks what grading needs to keep the lecture's references out of the kernel."""


class VerdictExecute(RobustExecute):
    """Autograde's Execute: answer cells in the kernel, test cells judged in the grader.

    It grades only with its job's lecture bundle (:mod:`tsidedu.instructor.bundle`, set by
    :func:`~tsidedu.instructor.execute.execute_submission`): ``lecture_source``, what the grader
    takes from the lecture's source (withheld names, worked-example keys, instructor values,
    grants), and ``c.SandboxedKernelManager.package``, the withheld package the kernels import,
    so the references of the lecture's exercises are not in the kernel at all. Without them --
    or with another lecture's -- it raises :class:`NotGraded` before any cell runs: the
    submission is "not graded", never graded with the references in reach.
    ``resources["review_flags"]``: the answer cells to review
    (:func:`tsidedu.instructor.review.review_flags`).
    """

    lecture_source = Dict(help="what the grader takes from the lecture's source notebook: the job's lecture "
                               "bundle (tsidedu.instructor.bundle), set per job").tag(config=True)

    def preprocess(self, nb, resources=None, km=None):
        from tsidedu.instructor.review import review_flags

        workdir = ((resources or {}).get("metadata") or {}).get("path") or os.getcwd()
        lecture = ((resources or {}).get("nbgrader") or {}).get("assignment") or os.path.basename(workdir)
        facts = self.lecture_source
        if facts.get("lecture") != lecture:
            raise NotGraded(f"no lecture bundle of {lecture!r} came with the job (it carries "
                            f"{facts.get('lecture') or 'none'}): its references would be in the kernel")
        if not self.config.get("SandboxedKernelManager", {}).get("package"):
            raise NotGraded(f"no withheld package of {lecture!r} for the kernels: its references would be there")
        names = set(facts["withheld"])
        self._worked, self._worked_names = None, (names, {tuple(k) for k in facts["worked"]}) if names else None
        try:
            nb, resources = super().preprocess(nb, resources, km)
        finally:
            if self._worked is not None:
                self._worked.close()
        resources["review_flags"] = review_flags(nb, lecture)
        return nb, resources

    def create_kernel_manager(self):
        km = super().create_kernel_manager()
        if getattr(self, "_worked_names", None) is not None and hasattr(km, "socket_folder"):
            self._worked = WorkedExamples(km.socket_folder, *self._worked_names)
            if self._worked.path is not None:
                km.kernel_env = {REFERENCE_SOCKET: self._worked.path}
        return km

    def preprocess_cell(self, cell, resources, index):
        self.within_limit()
        if not is_test_cell(cell):
            worked = getattr(self, "_worked", None)
            if worked is None or cell.get("metadata", {}).get("nbgrader", {}).get("solution"):
                return super().preprocess_cell(cell, resources, index)
            with worked.open(cell, self.timeout if self.timeout and self.timeout > 0 else 3600):
                return super().preprocess_cell(cell, resources, index)
        workdir = (self.resources.get("metadata") or {}).get("path") or os.getcwd()
        facts = self.lecture_source
        grade_id = cell.metadata.get("nbgrader", {}).get("grade_id", "")
        cell.outputs = run_test_cell(cell.source, self.km.get_connection_info(session=False),
                                     timeout=self.timeout or 120, restart=self._after_timeout,
                                     workdir=getattr(self.km, "socket_folder", workdir),
                                     grant=facts["granted"].get(grade_id, ()), assignments=facts["values"],
                                     lecture=facts["lecture"])
        return cell, self.resources

    def _after_timeout(self, peer):
        """A test that timed out leaves the kernel inside the student's code: interrupt it.

        The notebook's state survives for the next cells, as after an answer cell's timeout;
        a kernel that ignores the interrupt is killed and restarted.
        """
        from jupyter_core.utils import run_sync

        run_sync(self.km.interrupt_kernel)()
        if not peer.settle(10.0):
            self.log.warning("a test cell timed out and the kernel ignored the interrupt: restarting it")
            self._restart()


class OverwriteKnownCells(OverwriteCells):
    """nbgrader's OverwriteCells (sanitize), for an answer cell pasted from another lecture.

    nbgrader drops the ``grade_id`` of a cell the gradebook does not know but keeps its
    ``solution`` flag, and then fails the whole notebook ("KeyError: 'grade_id'"). Here such a
    cell becomes an ordinary code cell: it still runs, it is graded by nothing.
    """

    def preprocess_cell(self, cell, resources, index):
        cell, resources = super().preprocess_cell(cell, resources, index)
        meta = cell.get("metadata", {})
        if "nbgrader" in meta and "grade_id" not in meta["nbgrader"]:
            self.log.warning("a cell pasted from elsewhere (unknown grade id) is kept as an ordinary cell")
            del meta["nbgrader"]
        return cell, resources
