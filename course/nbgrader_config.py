"""nbgrader configuration of the tsidedu course; this folder is the course root.

Layout (SPEC section 2), paths relative to this folder:
  ../solutions/NN_name/NN_name.ipynb   instructor sources (nbgrader "source")
  ../lectures/NN_name/NN_name.ipynb    student release (nbgrader "release", committed)
  submitted/<student>/NN_name/NN_name.ipynb   submissions (here: the bundled sample class)
  autograded/, feedback/, gradebook.db, grades.csv   grading outputs (git-ignored)

`make release|grade|validate` drive nbgrader through tsidedu.course with this file;
plain nbgrader commands work too when run from this folder, e.g.
`nbgrader generate_assignment 01_dc_motor --force` (the venv's bin/ must be on PATH:
nbgrader calls the `alembic` executable when it opens the gradebook).
"""
from pathlib import Path

c = get_config()  # noqa: F821 (provided by traitlets when nbgrader loads this file)

HERE = Path(__file__).resolve().parent

c.CourseDirectory.root = str(HERE)
c.CourseDirectory.course_id = "tsidedu"
c.CourseDirectory.source_directory = "../solutions"
c.CourseDirectory.release_directory = "../lectures"
c.CourseDirectory.submitted_directory = "submitted"
c.CourseDirectory.autograded_directory = "autograded"
c.CourseDirectory.feedback_directory = "feedback"
c.CourseDirectory.db_url = f"sqlite:///{HERE / 'gradebook.db'}"

# The assignments: every ../solutions/NN_name/NN_name.ipynb (01_dc_motor, 04_computed_torque, ...).
# tsidedu.course releases, grades and validates exactly this list.
c.TsideduCourse.assignments = sorted(
    nb.parent.name for nb in (HERE / c.CourseDirectory.source_directory).glob("[0-9][0-9]_*/*.ipynb")
    if nb.stem == nb.parent.name)

# Execution (autograde, validate): the python3 kernel of the environment nbgrader runs in.
# Every lecture runs top to bottom in < 60 s (SPEC section 3); a cell still busy after
# 120 s is a student's infinite loop: nbgrader interrupts it, the cell scores 0, the next ones run.
c.Execute.kernel_name = "python3"
c.Execute.timeout = 120
c.Execute.startup_timeout = 120
c.Execute.interrupt_on_timeout = True
c.Execute.error_on_timeout = {
    "ename": "CellTimeoutError",
    "evalue": "the cell was still running after the time limit (an infinite loop?) and was interrupted",
    "traceback": ["CellTimeoutError: the cell was still running after the time limit (an infinite loop?) "
                  "and was interrupted; the cells after it ran"]}
# Each kernel limits its address space (a MemoryError in the cell, not the machine's OOM killer;
# TSIDEDU_KERNEL_MEMORY bytes, 4 GiB by default) and imports tsidedu.grading before any student code.
c.Execute.extra_arguments = ["--HistoryManager.hist_file=:memory:",
                             "--IPKernelApp.exec_lines=from tsidedu._sandbox import limit_kernel; limit_kernel()"]

# Autograde that survives hostile submissions (tsidedu/_sandbox.py, README "Grading integrity"):
# nbgrader's preprocessors, with RobustExecute (a cell that kills the kernel -- os._exit, a
# segfault -- scores 0 and the next cells run in a fresh kernel) and CapOutput (characters per output).
from nbconvert.preprocessors import ClearMetadataPreprocessor  # noqa: E402
from nbgrader.preprocessors import (AssignLatePenalties, CheckCellMetadata, IgnorePattern,  # noqa: E402
                                    LimitOutput, SaveAutoGrades)

from tsidedu._sandbox import CapOutput, RobustExecute  # noqa: E402

c.Autograde.autograde_preprocessors = [RobustExecute, IgnorePattern, ClearMetadataPreprocessor, LimitOutput,
                                       CapOutput, SaveAutoGrades, AssignLatePenalties, CheckCellMetadata]
c.LimitOutput.max_lines = 1000          # lines of one cell's output kept in the autograded notebook,
c.CapOutput.max_chars = 20000           # and characters of one output
c.OverwriteCells.add_missing_cells = True      # a deleted test cell is put back from the gradebook
