"""nbgrader's Validate with a summary first: one line per exercise, then nbgrader's details.

nbgrader's :class:`~nbgrader.validator.Validator` reports, for each failing test cell, its
source and then its error, in notebook order. :class:`SummaryValidator` starts its report with
one line per graded test cell -- pass or FAIL, the exercise's title and points, and the first
line of its error::

    0 of 13 exercises pass (0 of 28 points):
    FAIL  Exercise 1 (1 point) — reflected inertia: NotImplementedError: `reflected_inertia` is not
    implemented yet (exercise 1)
    pass  Exercise 2 (2 points) — design: the gear ratio that moves the link fastest

:func:`use_summary_validator` (called by the ``nbgrader_config.py`` of the student edition and
of the instructor's lab) makes ``nbgrader validate`` and the lab's Validate button use it: the
dialog's first block is that summary. ``python -m tsidedu.grading.validation NOTEBOOK ...``
prints the same and exits 1 while a test fails (the student edition's ``make test``).
"""
from __future__ import annotations

import sys

from nbconvert.filters import strip_ansi
from nbgrader.validator import Validator

__all__ = ["SummaryValidator", "use_summary_validator", "exercise_summary", "first_error_line", "main"]


class SummaryValidator(Validator):
    """nbgrader's Validator whose report starts with :func:`exercise_summary`.

    ``summary`` holds the lines of the last notebook validated, ``failures`` counts the
    notebooks validated so far that have a failing test.
    """

    summary = ()
    failures = 0
    _printing = False

    def _get_failed_cells(self, nb):
        failed = super()._get_failed_cells(nb)
        self.summary = exercise_summary(nb, failed, self._extract_error)
        self.failures += bool(failed)
        return failed

    def validate(self, filename):
        """nbgrader's results; for the lab's dialog the first failing cell's block starts with the summary."""
        results = super().validate(filename)
        if results.get("failed") and not self._printing:
            first = results["failed"][0]
            first["source"] = "\n".join([*self.summary, "", "The details, cell by cell:", "", first["source"]])
        return results

    def validate_and_print(self, filename):
        self._printing = True
        try:
            super().validate_and_print(filename)
        finally:
            self._printing = False

    def _print_num_failed(self, num_failed):
        if num_failed:
            self.stream.write("".join(f"{line}\n" for line in self.summary) + "\n")
        super()._print_num_failed(num_failed)


def use_summary_validator():
    """Make ``nbgrader validate`` and the lab's Validate button build a :class:`SummaryValidator`.

    nbgrader 0.9 has no setting that selects the validator class: both create the class they
    imported by name, at each run, so the name is rebound in their modules. Called from an
    ``nbgrader_config.py``, which both read before they validate.
    """
    from nbgrader.apps import validateapp
    from nbgrader.server_extensions.validate_assignment import handlers

    validateapp.Validator = handlers.Validator = SummaryValidator


def exercise_summary(nb, failed, extract_error):
    """One line per graded test cell of ``nb``, after a count: ``"FAIL  <exercise>: <first error line>"``
    for the cells of ``failed``, ``"pass  <exercise>"`` for the others.

    The exercise is the last Markdown heading above the cell (its title, which names the points),
    else the cell's grade id; the points are added when the title does not say them.
    """
    rows, heading, points, passed = [], "", 0.0, 0.0
    ids = {id(cell) for cell in failed}
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            titles = [t.lstrip("#").strip() for t in cell.source.splitlines() if t.startswith("#")]
            heading = titles[-1] if titles else heading
            continue
        meta = cell.metadata.get("nbgrader", {})
        if not meta.get("grade") or meta.get("solution"):
            continue
        worth = float(meta.get("points", 0) or 0)
        name = heading or meta.get("grade_id", "a test cell")
        if "point" not in name:
            name += f" ({_points(worth)})"
        points += worth
        if id(cell) in ids:
            rows.append(f"FAIL  {name}: {first_error_line(cell, extract_error)}")
        else:
            passed += worth
            rows.append(f"pass  {name}")
    good = sum(row.startswith("pass") for row in rows)
    return [f"{good} of {len(rows)} exercises pass ({_number(passed)} of {_points(points)}):", *rows]


def _number(x):
    return f"{x:g}"


def _points(x):
    return f"{x:g} point" + ("" if x == 1 else "s")


def first_error_line(cell, extract_error):
    """``"Ename: message"`` of the cell's error output, else the first line nbgrader reports for the cell."""
    for output in cell.get("outputs", []):
        if output.output_type == "error":
            text = [strip_ansi(t) for t in "\n".join(output.traceback).splitlines()]
            if len(text) == 2 and text[1].startswith("(in "):     # the brief form of tsidedu.grading.display
                return text[0]
            said = [t for t in text if t.startswith(f"{output.ename}:")]
            return said[0] if said else f"{output.ename}: {output.evalue}".splitlines()[0]
    text = [t for t in strip_ansi(extract_error(cell)).splitlines() if t.strip()]
    return text[0] if text else "failed"


def main(argv=None):
    """``python -m tsidedu.grading.validation NOTEBOOK ...``: validate each notebook, summary first;
    exit status 1 while a test fails, 2 without a notebook."""
    from nbgrader.apps import NbGrader

    paths = sys.argv[1:] if argv is None else list(argv)
    if not paths:
        print("usage: python -m tsidedu.grading.validation NOTEBOOK.ipynb ...", file=sys.stderr)
        return 2
    app = NbGrader()                    # the configuration, read as nbgrader's Validate button does
    app.load_config_file()
    validator = SummaryValidator(config=app.config)
    for path in paths:
        print(f"{path}:")
        validator.validate_and_print(path)
    return 1 if validator.failures else 0


if __name__ == "__main__":
    sys.exit(main())
