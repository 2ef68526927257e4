"""Autograde that survives hostile submissions (SPEC section 5; README "Grading integrity").

nbgrader preprocessors and a kernel start-up hook that ``course/nbgrader_config.py`` installs:

- :class:`RobustExecute` -- nbgrader's ``Execute`` that, when the kernel dies in a cell
  (``os._exit``, a segfault, the memory limit), records in that cell an error saying so,
  starts a fresh kernel and goes on with the next cell: the cells before keep their points;
- :class:`CapOutput` -- every text output cut to ``max_chars`` (nbgrader's ``LimitOutput``
  counts lines, so one line of megabytes would go through);
- :func:`limit_kernel` -- run in the kernel before any cell (``IPKernelApp.exec_lines``):
  address space limited to ``TSIDEDU_KERNEL_MEMORY`` bytes (``resource.RLIMIT_AS``), so an
  allocation beyond it raises ``MemoryError`` in the student's cell instead of waking the
  machine's OOM killer; the grading module is imported before the student's code runs, so
  its snapshot of numpy, builtins and tsidedu is pristine.
"""
from __future__ import annotations

import os

from nbclient.exceptions import DeadKernelError
from nbformat.v4 import new_output
from nbgrader.preprocessors import Execute, NbGraderPreprocessor
from traitlets import Integer

DEAD_KERNEL = ("the kernel died while running this cell (os._exit, a crash, or memory exhaustion); "
               "the cells after it ran in a fresh kernel, without what this notebook defined before")
DEFAULT_MEMORY = 4 * 1024**3          # bytes of address space per kernel


class RobustExecute(Execute):
    """nbgrader's Execute, restarting the kernel after a cell that killed it."""

    def preprocess_cell(self, cell, resources, index):
        try:
            return super().preprocess_cell(cell, resources, index)
        except DeadKernelError:
            self.log.warning("cell %d killed the kernel: restarting it", index)
            cell.outputs.append(new_output("error", ename="DeadKernelError", evalue=DEAD_KERNEL,
                                           traceback=[f"DeadKernelError: {DEAD_KERNEL}"]))
            self._restart()
            return cell, self.resources

    def _restart(self):
        from jupyter_core.utils import run_sync

        if self.kc is not None:
            self.kc.stop_channels()
        run_sync(self.km.restart_kernel)(now=True)
        run_sync(self.async_start_new_kernel_client)()


class CapOutput(NbGraderPreprocessor):
    """Cut each stream/text output of a code cell to ``max_chars`` characters."""

    max_chars = Integer(20000, help="maximum characters of one text output (-1: no limit)").tag(config=True)

    def preprocess_cell(self, cell, resources, index):
        if cell.cell_type != "code" or self.max_chars < 0:
            return cell, resources
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                out["text"] = self._cut(out.get("text", ""))
            for mime, value in out.get("data", {}).items():
                if mime.startswith("text/") and isinstance(value, str):
                    out["data"][mime] = self._cut(value)
        return cell, resources

    def _cut(self, text):
        if len(text) <= self.max_chars:
            return text
        return (text[: self.max_chars] + f"\n... [output cut: {len(text) - self.max_chars} more characters "
                f"not kept, the limit is {self.max_chars}]\n")


def limit_kernel():
    """Limit this process's address space and import tsidedu.grading (run inside the kernel)."""
    import resource

    limit = int(os.environ.get("TSIDEDU_KERNEL_MEMORY", DEFAULT_MEMORY))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    import tsidedu.grading  # noqa: F401  (its snapshot is taken before any student code)
