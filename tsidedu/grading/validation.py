"""nbgrader's Validate with a summary first: the failing exercises, each with the first line of its error.

nbgrader's :class:`~nbgrader.validator.Validator` prints, for each failing test cell, its
source and then its error, in notebook order. :class:`SummaryValidator` prints, right
after nbgrader's "VALIDATION FAILED ON N CELL(S)", one line per failing test::

    Exercise 1 (1 point) — reflected inertia: AssertionError: reflected_inertia is not implemented yet

then nbgrader's details. Run it as ``python -m tsidedu.grading.validation NOTEBOOK ...`` in
the folder of the course's ``nbgrader_config.py`` (it reads the configuration as
``nbgrader validate`` does). ``nbgrader validate`` and the lab's Validate button build
nbgrader's own Validator by name (nbgrader 0.9: no setting selects another class), so they
show the details without the summary; with :mod:`.display` each error there is its
message and line too.
"""
from __future__ import annotations

import sys

from nbconvert.filters import strip_ansi
from nbgrader.validator import Validator


class SummaryValidator(Validator):
    """nbgrader's Validator whose printed report starts with :func:`failing_exercises`."""

    summary = ()

    def _get_failed_cells(self, nb):
        failed = super()._get_failed_cells(nb)
        self.summary = failing_exercises(nb, failed, self._extract_error)
        return failed

    def _print_num_failed(self, num_failed):
        super()._print_num_failed(num_failed)
        if num_failed:
            self.stream.write("\n\nFailing tests, the first line of each error (the details follow):\n")
            self.stream.write("".join(f"{self.indent}{line}\n" for line in self.summary))


def failing_exercises(nb, failed, extract_error):
    """One line per cell of ``failed``: ``"<exercise>: <first line of its error>"``.

    The exercise is the last Markdown heading above the cell (its title), else the cell's grade id.
    """
    lines, heading = [], ""
    ids = {id(cell) for cell in failed}
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            titles = [t.lstrip("#").strip() for t in cell.source.splitlines() if t.startswith("#")]
            heading = titles[-1] if titles else heading
        elif id(cell) in ids:
            name = heading or cell.metadata.get("nbgrader", {}).get("grade_id", "a test cell")
            lines.append(f"{name}: {first_error_line(cell, extract_error)}")
    return lines


def first_error_line(cell, extract_error):
    """``"Ename: message"`` of the cell's error output, else the first line nbgrader reports for the cell."""
    for output in cell.get("outputs", []):
        if output.output_type == "error":
            text = [strip_ansi(t) for t in "\n".join(output.traceback).splitlines()]
            said = [t for t in text if t.startswith(f"{output.ename}:")]
            return said[0] if said else f"{output.ename}: {output.evalue}".splitlines()[0]
    text = [t for t in strip_ansi(extract_error(cell)).splitlines() if t.strip()]
    return text[0] if text else "failed"


def main(argv=None):
    """``python -m tsidedu.grading.validation NOTEBOOK ...``: validate each notebook, summary first."""
    from nbgrader.apps import NbGrader

    paths = sys.argv[1:] if argv is None else list(argv)
    if not paths:
        print("usage: python -m tsidedu.grading.validation NOTEBOOK.ipynb ...", file=sys.stderr)
        return 2
    app = NbGrader()                    # the configuration, read as nbgrader's Validate button does
    app.load_config_file()
    validator = SummaryValidator(config=app.config)
    for path in paths:
        validator.validate_and_print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
