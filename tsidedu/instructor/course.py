"""The nbgrader course: its layout, the release, and running a notebook the way grading does.

The course root (``course/``) holds ``nbgrader_config.py``, which names the source
(``../solutions``), release (``../lectures``) and submission folders and the assignments.

- :func:`load` -- the :class:`Course` of a course root;
- :func:`release` -- ``nbgrader generate_assignment --force`` per lecture
  (:mod:`tsidedu.instructor.nbgrader_command`): ``lectures/NN_name/NN_name.ipynb`` with
  solutions replaced by stubs, hidden tests removed, no outputs, the python3 kernelspec;
- :func:`run_notebook` -- execute one notebook the way grading does (:func:`execute_submission
  <tsidedu.instructor.execute.execute_submission>`, sandboxed when the sandbox is available);
  :mod:`tsidedu.instructor.validate` runs every solution and release so.
"""
from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import nbformat

from . import bundle
from .execute import Job, execute_submission, is_test
from .nbgrader_command import nbgrader
from .preprocessors import EXECUTE_PREPROCESSORS
from .submission_files import copy_tree

__all__ = ["Course", "load", "release", "run_notebook", "graded_cells", "execution_config", "pick", "working_copy"]

PYTHON3_KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
EXECUTION_SECTIONS = ("Execute", "RobustExecute", "IgnorePattern", "LimitOutput", "CapOutput",
                      "SandboxedKernelManager")


@dataclass
class Course:
    """An nbgrader course as ``nbgrader_config.py`` describes it (absolute paths)."""

    root: Path
    source: Path
    release: Path
    submitted: Path
    autograded: Path
    feedback: Path
    assignments: list
    config: object

    def notebook(self, folder, assignment):
        """``folder/NN_name/NN_name.ipynb`` (folder: ``self.source``, ``self.release``, ...)."""
        return Path(folder) / assignment / f"{assignment}.ipynb"

    def students(self):
        """Student ids with a folder in ``submitted/``, sorted."""
        if not self.submitted.is_dir():
            return []
        return sorted(p.name for p in self.submitted.iterdir() if p.is_dir() or p.is_symlink())


def load(course="course"):
    """Read ``<course>/nbgrader_config.py`` into a :class:`Course`.

    >>> c = load(Path(__file__).parents[2] / "course")
    >>> c.root.name, c.source.name, c.release.name, c.submitted.name
    ('course', 'solutions', 'lectures', 'submitted')
    """
    from nbgrader.coursedir import CourseDirectory
    from traitlets.config.loader import PyFileConfigLoader

    root = Path(course).resolve()
    if not (root / "nbgrader_config.py").is_file():
        raise ValueError(f"course must be an nbgrader course root holding nbgrader_config.py, "
                         f"got {course!r} ({root}); run from the repository root or pass --course")
    config = PyFileConfigLoader("nbgrader_config.py", path=str(root)).load_config()
    coursedir = CourseDirectory(config=config)
    if "assignments" not in config.get("TsideduCourse", {}):
        raise ValueError(f"{root / 'nbgrader_config.py'} must set c.TsideduCourse.assignments")

    def path(name):
        return (root / getattr(coursedir, f"{name}_directory")).resolve()

    return Course(root, path("source"), path("release"), path("submitted"), path("autograded"),
                  path("feedback"), list(config.TsideduCourse.assignments), config)


def pick(c, lectures):
    """The assignments named in ``lectures`` (all when empty), in course order; ValueError on an unknown one."""
    unknown = [a for a in lectures or () if a not in c.assignments]
    if unknown:
        raise ValueError(f"unknown lecture(s) {', '.join(map(repr, unknown))}; expected any of "
                         f"{', '.join(c.assignments)}")
    return [a for a in c.assignments if not lectures or a in lectures]


def execution_config(c):
    """The course's execution settings as a plain dict of traitlets sections (for a :class:`Job`)."""
    return {section: dict(c.config[section]) for section in EXECUTION_SECTIONS if section in c.config}


def execute_preprocessors(c):
    """The dotted preprocessor names a job runs (``c.TsideduCourse.execute_preprocessors`` or the default)."""
    return tuple(c.config.TsideduCourse.get("execute_preprocessors", EXECUTE_PREPROCESSORS))


def working_copy(c, tmp, submissions=True):
    """Copy the config, the source folder (and ``submitted/``) under ``tmp``, same relative layout.

    ``submitted/`` is copied by :func:`~tsidedu.instructor.submission_files.copy_tree`: regular
    files and folders only, so a link, a FIFO or a device file never reaches the working copy.
    """
    root = tmp / c.root.name
    root.mkdir()
    shutil.copy2(c.root / "nbgrader_config.py", root)
    for folder in (c.source, c.submitted) if submissions else (c.source,):
        target = (root / os.path.relpath(folder, c.root)).resolve()
        if tmp not in target.parents:
            raise ValueError(f"{folder} must be inside the course root or next to it (as ../solutions)")
        if folder == c.submitted and folder.is_dir():
            copy_tree(folder, target)             # students' files: no link followed, no FIFO opened
        elif folder.is_dir():
            shutil.copytree(folder, target, ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__"))
    return load(root)


# --- release -------------------------------------------------------------------------------

def release(course="course", lectures=()):
    """Generate the student release ``lectures/NN_name/NN_name.ipynb`` of the lectures (all by default).

    ``nbgrader generate_assignment NN_name --force --no-db`` (the gradebook is untouched),
    then the python3 kernelspec. Prints one line per lecture; returns 0, or 1 on failure.
    """
    c = load(course)
    if not c.assignments:
        print(f"no assignments: no NN_name/NN_name.ipynb in {c.source}")
        return 1
    failures = 0
    for a in pick(c, lectures):
        start = time.perf_counter()
        ok, why = generate(c, a)
        if ok:
            cells = graded_cells(nbformat.read(c.notebook(c.release, a), as_version=4))
            print(f"{a}: {rel(c.notebook(c.release, a))} ({len(cells)} graded cells, "
                  f"{sum(p for _, p in cells):g} points, {time.perf_counter() - start:.1f} s)")
        else:
            failures += 1
            print(f"{a}: release FAILED: {why}")
    return 1 if failures else 0


def generate(c, assignment, db=False):
    """``nbgrader generate_assignment`` into ``c.release`` (``--no-db`` unless ``db``), normalised."""
    ok, why = nbgrader(["generate_assignment", assignment, "--force", *([] if db else ["--no-db"])], cwd=c.root)
    if ok:
        normalise(c.notebook(c.release, assignment))
    return ok, why


def normalise(path):
    """Committed-notebook form: python3 kernelspec, no outputs (rewritten only if it differs)."""
    nb = nbformat.read(path, as_version=4)
    before = nbformat.writes(nb)
    nb.metadata["kernelspec"] = dict(PYTHON3_KERNELSPEC)
    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    text = nbformat.writes(nb)
    if text != before:
        Path(path).write_text(text + "\n", encoding="utf-8")


def graded_cells(nb):
    """``[(grade_id, points)]`` of the autograded test cells of a notebook, in order."""
    return [(cell.metadata.nbgrader.get("grade_id", "?"), float(cell.metadata.nbgrader.get("points", 0)))
            for cell in nb.cells if is_test(cell)]


def counted(n, noun):
    """``n`` and ``noun``, plural unless ``n`` is 1 (the run's report lines).

    >>> counted(1, "lecture"), counted(3, "student")
    ('1 lecture', '3 students')
    """
    return f"{n} {noun}" + ("" if n == 1 else "s")


def rel(path):
    """``path`` relative to the current folder when it is below it."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


# --- executing a notebook the way grading does ----------------------------------------------

@dataclass
class NotebookRun:
    """Result of :func:`run_notebook`.

    ``grades``: per test cell ``(grade_id, score, points, why)`` (``why`` "" when it passed);
    ``errors``: ``(cell index, "Ename: value")`` of every other cell that raised.
    """

    path: Path
    seconds: float
    grades: list
    errors: list

    @property
    def score(self):
        return sum(g[1] for g in self.grades)

    @property
    def points(self):
        return sum(g[2] for g in self.grades)


def run_notebook(path, course="course", sandbox=None):
    """Execute a notebook top to bottom as grading does; return a :class:`NotebookRun`.

    The notebook's folder is copied into the job (whatever the notebook writes stays in a
    temporary folder); the job carries its lecture's bundle (:func:`tsidedu.instructor.bundle.build`
    from the course's source: the kernel imports the package with the lecture's references
    withheld, the course's execution settings). ``sandbox``: True, False, or None (sandboxed when
    :func:`tsidedu.instructor.sandbox.check` passes). Scores follow ``nbgrader.utils.determine_grade``
    (an error or stderr output: 0).
    """
    from .edition import PACKAGE

    path = Path(path)
    c = load(course)
    files = {str(p.relative_to(path.parent)): p.read_bytes() for p in path.parent.rglob("*")
             if p.is_file() and p != path and ".ipynb_checkpoints" not in p.parts}
    lecture = path.parent.name
    job = Job(lecture, "validate", path.read_bytes(), files=files,
              bundle=bundle.build(lecture, c.source, execution_config(c), PACKAGE),
              preprocessors=execute_preprocessors(c), sandbox=sandbox_available() if sandbox is None else sandbox)
    result = execute_submission(job)
    if result.why:
        raise RuntimeError(f"{path} could not be executed: {result.why}")
    nb = nbformat.reads(result.notebook.decode("utf-8"), as_version=4)
    grades = [(g, s, p, why_zero(cell)) for (g, s, p), cell in zip(result.scores,
                                                                 [cell for cell in nb.cells if is_test(cell)])]
    errors = [(i, first_error(cell)) for i, cell in enumerate(nb.cells) if not is_test(cell) and first_error(cell)]
    return NotebookRun(path, result.seconds, grades, errors)


def sandbox_available():
    """Whether the kernel sandbox runs on this machine (checked once)."""
    from .sandbox import SandboxUnavailable, check

    if not hasattr(sandbox_available, "ok"):
        try:
            check()
            sandbox_available.ok = True
        except SandboxUnavailable:
            sandbox_available.ok = False
    return sandbox_available.ok


def first_error(cell):
    """``"Ename: value"`` of the error output of a cell (a timeout or dead kernel first), else ""."""
    errors = [out for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    errors.sort(key=lambda out: out.get("ename") not in ("CellTimeoutError", "DeadKernelError"))
    return f"{errors[0].get('ename', '')}: {errors[0].get('evalue', '')}".strip() if errors else ""


def why_zero(cell):
    """Why a test cell lost its points: its error, or the stderr output nbgrader scores 0."""
    stderr = [out.get("text", "") for out in cell.get("outputs", [])
              if out.get("output_type") == "stream" and out.get("name") == "stderr"]
    return first_error(cell) or ("wrote to stderr: " + stderr[0].strip()[:200] if stderr else "")
