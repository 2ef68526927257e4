"""How a failed check shows in the student's notebook: the message first, no traceback through the package.

In the lab a test cell runs in the student's IPython kernel, where a failing check would
print some fifty lines of traceback through ``tsidedu/grading/*.py`` before its message.
:func:`show_checks_briefly` (called when :mod:`tsidedu.grading` is imported inside
IPython) makes an :class:`AssertionError` or :class:`NotImplementedError` that comes out
of a check, an ``assert`` of a cell or an untouched exercise stub show as two lines, the
format of the grader's own error outputs (:mod:`tsidedu.instructor.verdict`)::

    AssertionError: torque on joint 2 is 0.2 N·m, expected 1.2 N·m at q=[0.5, 0.1]
    (in the test cell, line 9)

It is still an nbformat ``error`` output (``ename``, ``evalue``, ``traceback``), so
nbgrader scores the cell 0 as before. Any other error, or one raised inside some other
library, keeps IPython's full traceback.
"""
from __future__ import annotations

import itertools
import json
import os
import re
import traceback

BRIEF_ERRORS = (AssertionError, NotImplementedError)
GRADING_DIR = os.path.dirname(os.path.abspath(__file__))
#: an exercise heading of a lecture: "### Exercise 3 (2 points) — ..."
EXERCISE = re.compile(r"^#+\s*Exercise\s+(\d+)\b", re.M)


def show_checks_briefly():
    """Install :func:`brief_traceback` as IPython's handler of :data:`BRIEF_ERRORS`; outside IPython, nothing.

    Installs once, and never replaces a handler that the notebook set itself.
    """
    try:
        from IPython import get_ipython
    except ImportError:
        return
    shell = get_ipython()
    if shell is None or shell.custom_exceptions:
        return
    shell.set_custom_exc(BRIEF_ERRORS, brief_traceback)


def brief_traceback(shell, etype, value, tb, tb_offset=None):
    """IPython custom exception handler: show :func:`error_lines`, or IPython's own traceback.

    IPython ignores what a custom handler returns (ipython/ipython#12378), so the handler
    shows the lines itself, through the shell's ``_showtraceback`` (in ipykernel, the
    ``error`` message of the cell).
    """
    lines = error_lines(etype, value, tb)
    if lines is None:
        shell.showtraceback((etype, value, tb), tb_offset=tb_offset)
    else:
        shell._showtraceback(etype, value, lines)


def error_lines(etype, value, tb):
    """``["Ename: message", "(in the test cell, line N)"]``, or None when the error is the student's own.

    Brief when a frame of :mod:`tsidedu.grading` is in the traceback (a check failed), when
    the cell's own code raised it (an ``assert`` of the cell, a stub left in it) or when a
    stub of another cell raised :class:`NotImplementedError` (an exercise not done yet).
    The line is the last one of the cell being run: "the test cell" when the error came out
    of a check or of another cell, "this cell" when the cell's own code raised it.
    """
    frames = list(itertools.dropwhile(lambda f: _ipython_frame(f.filename), traceback.extract_tb(tb)))
    if not frames:
        return None
    cell = frames[0].filename
    checked = any(_grading_frame(f.filename) for f in frames)
    own = frames[-1].filename == cell
    stub = issubclass(etype, NotImplementedError) and os.path.dirname(frames[-1].filename) == os.path.dirname(cell)
    if not (checked or own or stub):
        return None
    message = str(value) or _not_implemented(etype, frames[-1])
    line = [f for f in frames if f.filename == cell][-1].lineno
    where = "this cell" if own and not checked else "the test cell"
    return [f"{etype.__name__}: {message}", f"(in {where}, line {line})"]


def _not_implemented(etype, frame):
    """The message of a bare ``raise NotImplementedError()``: what is not done yet."""
    if not issubclass(etype, NotImplementedError):
        return ""
    if frame.name.isidentifier():
        return not_implemented(frame.name)
    return "the answer is not written yet: replace `raise NotImplementedError()` with it"


def not_implemented(name):
    """``"`NAME` is not implemented yet (exercise N)"``: the one message of an unfinished exercise.

    N is the number of the "Exercise N" heading above the cell that defines ``name`` in the
    notebook being run (the kernel's ``JPY_SESSION_NAME`` in the lab, else the notebook of
    the kernel's folder, as nbgrader's Validate runs it); without it, the message has no N.
    """
    number = exercise_number(name)
    return f"`{name}` is not implemented yet" + (f" (exercise {number})" if number else "")


def exercise_number(name, folder="."):
    """The number N of the last "Exercise N" heading above the cell that defines ``name``, or None."""
    session = os.path.basename(os.environ.get("JPY_SESSION_NAME", ""))
    notebooks = [session] if session.endswith(".ipynb") else []
    notebooks += sorted(p for p in os.listdir(folder) if p.endswith(".ipynb") and p != session)
    definition = re.compile(rf"^\s*(def|class)\s+{re.escape(name)}\b|^\s*{re.escape(name)}\s*=", re.M)
    for notebook in notebooks:
        try:
            with open(os.path.join(folder, notebook), encoding="utf-8") as f:
                cells = json.load(f).get("cells", [])
        except (OSError, ValueError):
            continue
        number = None
        for cell in cells:
            source = "".join(cell.get("source", ""))
            if cell.get("cell_type") == "markdown":
                headings = EXERCISE.findall(source)
                number = headings[-1] if headings else number
            elif number and definition.search(source):
                return int(number)
    return None


def _grading_frame(filename):
    return os.path.dirname(os.path.abspath(filename)) == GRADING_DIR


def _ipython_frame(filename):
    """A frame of IPython's own execution loop (``run_code``), above the cell."""
    return f"{os.sep}IPython{os.sep}core{os.sep}" in filename
