"""nbgrader configuration of the tsidedu course; this folder is the course root.

Layout, paths relative to this folder:
  ../solutions/NN_name/NN_name.ipynb   instructor sources (nbgrader "source")
  ../lectures/NN_name/NN_name.ipynb    student release (nbgrader "release", committed)
  submitted/<student>/NN_name/NN_name.ipynb   submissions (`make samples` writes a sample class; git-ignored)
  autograded/, feedback/, gradebook.db, grades.csv   grading outputs (git-ignored)

`make release|grade|validate` drive nbgrader through tsidedu.instructor with this file;
plain nbgrader commands work too when run from this folder, e.g.
`nbgrader generate_assignment 01_dc_motor --force` (the venv's bin/ must be on PATH:
nbgrader calls the `alembic` executable when it opens the gradebook) -- but not plain
`nbgrader autograde`: its execute step (VerdictExecute) grades only with the lecture bundle
`tsidedu grade` builds and ships with each job (the withheld package, what the grader takes from
the source), and without it fails closed: "no lecture bundle of ... came with the job".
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
# tsidedu.instructor releases, grades and validates exactly this list.
c.TsideduCourse.assignments = sorted(
    nb.parent.name for nb in (HERE / c.CourseDirectory.source_directory).glob("[0-9][0-9]_*/*.ipynb")
    if nb.stem == nb.parent.name)

# Execution (grade, validate): the python3 kernel of the environment, each kernel sandboxed
# (tsidedu/instructor/sandbox.py: bubblewrap, user tsidedu-grader, no network, hard limits).
# Every lecture runs top to bottom in < 60 s; a cell still busy after 120 s is interrupted and
# scores 0 (one that ignores the interrupt is killed with its kernel), the next ones run.
c.Execute.kernel_name = "python3"
c.Execute.timeout = 120
c.Execute.startup_timeout = 120
c.Execute.interrupt_on_timeout = True
c.Execute.iopub_timeout = 10           # s after an interrupt before the kernel counts as unresponsive
c.Execute.error_on_timeout = {
    "ename": "CellTimeoutError",
    "evalue": "the cell was still running after the time limit (an infinite loop?) and was interrupted",
    "traceback": ["CellTimeoutError: the cell was still running after the time limit (an infinite loop?) "
                  "and was interrupted; the cells after it ran"]}
# The kernel imports tsidedu.grading and its channel to the grader before any student code runs
# (a notebook that replaces the module afterwards still answers the grader's test cells).
c.Execute.extra_arguments = ["--HistoryManager.hist_file=:memory:",
                             "--IPKernelApp.exec_lines=import tsidedu.grading.channel"]
# Hard limits of each grading kernel (the student cannot raise them).
c.SandboxedKernelManager.memory = 4 * 1024**3          # bytes of address space (a MemoryError in the cell)
c.SandboxedKernelManager.processes = 512               # processes and threads of the grading user
c.SandboxedKernelManager.file_size = 64 * 1024**2      # bytes per file written
c.SandboxedKernelManager.cpu_seconds = 900             # CPU seconds per kernel
c.SandboxedKernelManager.tmp_size = 256 * 1024**2      # bytes of the private /tmp
c.LimitOutput.max_lines = 1000          # lines of one cell's output kept in the autograded notebook,
c.CapOutput.max_chars = 20000           # characters of one text output,
c.CapOutput.max_bytes = 2 * 1024**2     # bytes of one image or other output
c.OverwriteCells.add_missing_cells = True      # a deleted test cell is put back from the gradebook

# nbgrader's autograde chain as `tsidedu grade` runs it: the sanitize and record steps in the grading
# process, around its jobs (each with its lecture's bundle; plain `nbgrader autograde` has none: refused).
from tsidedu.instructor.preprocessors import (  # noqa: E402
    EXECUTE_PREPROCESSORS,
    autograde_preprocessors,
    sanitize_preprocessors,
)

# Test cells are judged in the grader, not in the student's kernel (tsidedu/instructor/preprocessors.py,
# verdict.py): the one execute chain of `tsidedu grade` and `tsidedu validate`, and nbgrader's autograde from it.
c.TsideduCourse.execute_preprocessors = list(EXECUTE_PREPROCESSORS)
c.Autograde.sanitize_preprocessors = sanitize_preprocessors()
c.Autograde.autograde_preprocessors = autograde_preprocessors()

# Instructor-only cells (e.g. the answers to a lecture's "What to try", tagged "instructor")
# stay in ../solutions: the release drops them before nbgrader's own preprocessors run.
from nbconvert.preprocessors import TagRemovePreprocessor  # noqa: E402
from nbgrader.converters import GenerateAssignment  # noqa: E402

c.GenerateAssignment.preprocessors = [TagRemovePreprocessor,
                                      *GenerateAssignment.class_traits()["preprocessors"].default()]
c.TagRemovePreprocessor.enabled = True
c.TagRemovePreprocessor.remove_cell_tags = {"instructor"}
