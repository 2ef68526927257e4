"""The instructor pipeline: release, grade and validate the course with nbgrader (SPEC sections 2, 5).

The course root (``course/``) holds ``nbgrader_config.py``, which names the source
(``../solutions``), release (``../lectures``) and submission folders and the assignments.

- :func:`release` -- ``nbgrader generate_assignment --force`` for every assignment:
  ``lectures/NN_name/NN_name.ipynb`` with solutions replaced by stubs, hidden tests removed,
  no outputs, the python3 kernelspec.
- :func:`grade` -- on a temporary copy of the course (``submitted/`` is never written):
  ``generate_assignment``, ``autograde ASSIGNMENT --student S`` for each submission (one
  failure does not stop the others; its reason is reported), ``generate_feedback``,
  ``export``; then ``autograded/``, ``feedback/``, ``gradebook.db`` and ``grades.csv`` are
  copied into the course root and a score table is printed.
- :func:`validate` -- every solution notebook passes all its graded cells without an error
  in any cell; every released notebook fails all of them (nbgrader validate / ``--invert``).
- :func:`make_samples` -- regenerate the bundled sample class ``submitted/``.

nbgrader runs as ``sys.executable -m nbgrader`` (one subprocess per step, with the
environment's ``bin/`` on PATH: nbgrader's gradebook calls the ``alembic`` executable) and
``NBGRADER_EXECUTION`` set, so that viewers do nothing heavy. Notebooks are executed by
:class:`tsidedu._sandbox.RobustExecute` (nbgrader's ``Execute``, restarting a kernel that a
cell killed) with the course configuration, which also limits each kernel's memory, caps
outputs, interrupts a cell after ``Execute.timeout`` and restores deleted test cells.
"""
from __future__ import annotations

import ast
import copy
import csv
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import nbformat

__all__ = ["Course", "load", "release", "grade", "validate", "make_samples", "run_notebook",
           "graded_cells", "SAMPLE_STUDENTS"]

PYTHON3_KERNELSPEC = {"display_name": "Python 3 (ipykernel)", "language": "python", "name": "python3"}
SAMPLE_STUDENTS = ("corrupt", "import_error", "perfect", "two_wrong", "untouched")
SUBMISSION_TIMEOUT = 1800.0   # s, a whole autograde run; cells are interrupted after Execute.timeout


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
        return sorted(p.name for p in self.submitted.iterdir() if p.is_dir())


def load(course="course"):
    """Read ``<course>/nbgrader_config.py`` into a :class:`Course`.

    >>> c = load(Path(__file__).parent.parent / "course")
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


# --- nbgrader as a subprocess --------------------------------------------------------------

def _environment():
    """The environment of nbgrader subprocesses (and, through them, of the kernels)."""
    env = dict(os.environ, NBGRADER_EXECUTION="1")
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


def _nbgrader(args, cwd, timeout=SUBMISSION_TIMEOUT):
    """Run ``python -m nbgrader ARGS`` in ``cwd``; return (ok, reason) with reason "" when ok."""
    proc = subprocess.Popen([sys.executable, "-m", "nbgrader", *args], cwd=cwd, env=_environment(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)      # nbgrader's process group; its kernel exits with it
        proc.communicate()
        return False, f"nbgrader {args[0]} did not finish within {timeout:.0f} s"
    if proc.returncode == 0:
        return True, ""
    why = _reason(out + err) or f"nbgrader {args[0]} exited with status {proc.returncode}"
    short = why.split("\\n")[0][:100]           # a quoted file excerpt ends at its first newline
    return False, short if short == why else short + "..."


def _reason(log):
    """The most specific error line of an nbgrader log: the last exception, else the first ERROR."""
    lines = [line.strip() for line in log.splitlines()]
    exceptions = [line for line in lines
                  if ":" in line and line.split(":")[0].rsplit(".", 1)[-1].endswith(("Error", "Exception"))
                  and " " not in line.split(":")[0]]
    if exceptions:
        return exceptions[-1]
    errors = [line.split("ERROR]", 1)[1].strip() for line in lines if "ERROR]" in line]
    return errors[0] if errors else ""


# --- release -------------------------------------------------------------------------------

def release(course="course"):
    """Generate the student release ``lectures/NN_name/NN_name.ipynb`` of every assignment.

    ``nbgrader generate_assignment NN_name --force --no-db`` (the gradebook is untouched),
    then the python3 kernelspec. Prints one line per assignment; returns 0, or 1 on failure.
    """
    c = load(course)
    if not c.assignments:
        print(f"no assignments: no NN_name/NN_name.ipynb in {c.source}")
        return 1
    failures = 0
    for a in c.assignments:
        start = time.perf_counter()
        ok, why = _generate(c, a)
        if ok:
            cells = graded_cells(nbformat.read(c.notebook(c.release, a), as_version=4))
            print(f"{a}: {_rel(c.notebook(c.release, a))} ({len(cells)} graded cells, "
                  f"{sum(p for _, p in cells):g} points, {time.perf_counter() - start:.1f} s)")
        else:
            failures += 1
            print(f"{a}: release FAILED: {why}")
    return 1 if failures else 0


def _generate(c, assignment, db=False):
    """``nbgrader generate_assignment`` into ``c.release`` (``--no-db`` unless ``db``), normalised."""
    ok, why = _nbgrader(["generate_assignment", assignment, "--force", *([] if db else ["--no-db"])],
                        cwd=c.root)
    if ok:
        _normalise(c.notebook(c.release, assignment))
    return ok, why


def _normalise(path):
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
            for cell in nb.cells if _is_test(cell)]


def _is_test(cell):
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return cell.cell_type == "code" and meta.get("grade", False) and not meta.get("solution", False)


def _is_answer(cell):
    return cell.cell_type == "code" and cell.get("metadata", {}).get("nbgrader", {}).get("solution", False)


def _rel(path):
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


# --- executing a notebook the way nbgrader does ----------------------------------------------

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


def run_notebook(path, course="course"):
    """Execute a notebook top to bottom as autograde does (nbgrader's Execute, restarting a dead kernel).

    Runs in a temporary copy of the notebook's folder (whatever the notebook writes stays
    there), with the course's Execute settings (kernel, timeouts) and ``NBGRADER_EXECUTION``
    set. Scores follow ``nbgrader.utils.determine_grade`` (an error or stderr output: 0).
    """
    from nbgrader.utils import determine_grade, setenv

    from tsidedu._sandbox import RobustExecute

    path = Path(path)
    config = load(course).config
    with tempfile.TemporaryDirectory(prefix="tsidedu-run-") as tmp:
        work = Path(tmp) / path.parent.name
        shutil.copytree(path.parent, work)
        nb = nbformat.read(work / path.name, as_version=4)
        start = time.perf_counter()
        with setenv(NBGRADER_EXECUTION="validate", PATH=_environment()["PATH"]):
            nb, _ = RobustExecute(config=config).preprocess(nb, {"metadata": {"path": str(work)}})
        seconds = time.perf_counter() - start
    grades = [(cell.metadata.nbgrader.get("grade_id", "?"), *determine_grade(cell), _why_zero(cell))
              for cell in nb.cells if _is_test(cell)]
    errors = [(i, _first_error(cell)) for i, cell in enumerate(nb.cells)
              if not _is_test(cell) and _first_error(cell)]
    return NotebookRun(path, seconds, grades, errors)


def _first_error(cell):
    """``"Ename: value"`` of the error output of a cell (a timeout or dead kernel first), else ""."""
    errors = [out for out in cell.get("outputs", []) if out.get("output_type") == "error"]
    errors.sort(key=lambda out: out.get("ename") not in ("CellTimeoutError", "DeadKernelError"))
    return f"{errors[0].get('ename', '')}: {errors[0].get('evalue', '')}".strip() if errors else ""


def _why_zero(cell):
    """Why a test cell lost its points: its error, or the stderr output nbgrader scores 0."""
    stderr = [out.get("text", "") for out in cell.get("outputs", [])
              if out.get("output_type") == "stream" and out.get("name") == "stderr"]
    return _first_error(cell) or ("wrote to stderr: " + stderr[0].strip()[:200] if stderr else "")


# --- validate --------------------------------------------------------------------------------

def validate(course="course"):
    """Solutions pass every graded cell with no error anywhere; the release passes none.

    Prints one line per notebook (score, time) and the failures; returns 0 or 1.
    """
    c = load(course)
    problems = 0
    for a in c.assignments:
        for folder, want_all in ((c.source, True), (c.release, False)):
            nb = c.notebook(folder, a)
            if not nb.is_file():
                print(f"{_rel(nb)}: MISSING (run `make release`)")
                problems += 1
                continue
            problems += _report_validation(run_notebook(nb, c.root), want_all)
    print("validate: OK" if not problems else f"validate: {problems} notebook(s) FAILED")
    return 1 if problems else 0


def _report_validation(run, want_all):
    """Print one notebook's verdict; return 1 if it is not what it should be."""
    passed = [g for g in run.grades if g[1] == g[2]]
    budget = "" if run.seconds < 60 else " -- over the 60 s budget of SPEC section 3"
    head = f"{_rel(run.path)}: {len(passed)}/{len(run.grades)} graded cells pass ({run.seconds:.1f} s{budget})"
    if want_all:
        bad = [f"test {g[0]} scored {g[1]:g}/{g[2]:g}: {g[3]}" for g in run.grades if g[1] != g[2]]
        bad += [f"cell {i} raised {e}" for i, e in run.errors]
    else:
        bad = [f"cell {g[0]} passes in the release (the stub should fail it)" for g in passed]
    if not run.grades:
        bad.append("no graded cells")
    print(head + (" FAILED" if bad else " OK"))
    for line in bad:
        print(f"    {line}")
    return 1 if bad else 0


# --- grade -----------------------------------------------------------------------------------

@dataclass
class Submission:
    """One autograded (or not) submission: ``why`` says why it was not graded ("" if it was)."""

    student: str
    assignment: str
    why: str = ""
    score: float = 0.0
    points: float = 0.0
    lost: tuple = ()          # ((grade_id, points lost, why), ...) from the autograded notebook
    errors: tuple = ()        # errors raised by the other cells (answers, examples)
    seconds: float = 0.0

    @property
    def graded(self):
        return not self.why


def grade(course="course"):
    """Autograde ``submitted/``, write feedback HTML and ``grades.csv``, print the score table.

    Works on a temporary copy of the course, so ``submitted/`` and ``solutions/`` are only
    read; the outputs (``autograded/``, ``feedback/``, ``gradebook.db``, ``grades.csv``)
    replace those of the course root. Returns 0, or 1 when a pipeline step (not a single
    submission) failed or nothing could be graded.
    """
    c = load(course)
    with tempfile.TemporaryDirectory(prefix="tsidedu-grade-") as tmp:
        w = _working_copy(c, Path(tmp).resolve())
        todo = [(s, a) for a in w.assignments for s in w.students() if (w.submitted / s / a).is_dir()]
        print(f"grading {len(todo)} submissions ({len(w.students())} students, "
              f"{len(w.assignments)} assignments) from {_rel(c.submitted)}")
        for extra in sorted({p.relative_to(w.submitted) for p in w.submitted.glob("*/*") if p.is_dir()}
                            - {Path(s) / a for s, a in todo}):
            print(f"skipping submitted/{extra}: not an assignment of this course")
        for a in w.assignments:
            ok, why = _generate(w, a, db=True)
            if not ok:
                print(f"generate_assignment {a} FAILED: {why}")
                return 1
        results = [_autograde(w, s, a, i, len(todo)) for i, (s, a) in enumerate(todo, 1)]
        graded = sorted({r.assignment for r in results if r.graded}, key=w.assignments.index)
        steps = [_nbgrader(["generate_feedback", a, "--force"], cwd=w.root) for a in graded]
        steps.append(_nbgrader(["export", "--to", "grades.csv"], cwd=w.root))
        _copy_outputs(w, c)
    failed_steps = [why for ok, why in steps if not ok]
    _print_table(c, results)
    for why in failed_steps:
        print(f"FAILED: {why}")
    return 1 if failed_steps or not any(r.graded for r in results) else 0


def _working_copy(c, tmp, submissions=True):
    """Copy the config, the source folder (and ``submitted/``) under ``tmp``, same relative layout."""
    root = tmp / c.root.name
    root.mkdir()
    shutil.copy2(c.root / "nbgrader_config.py", root)
    for folder in (c.source, c.submitted) if submissions else (c.source,):
        target = (root / os.path.relpath(folder, c.root)).resolve()
        if tmp not in target.parents:
            raise ValueError(f"{folder} must be inside the course root or next to it (as ../solutions)")
        if folder.is_dir():
            shutil.copytree(folder, target, ignore=shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__"))
    return load(root)


def _autograde(w, student, assignment, i, n):
    """``nbgrader autograde ASSIGNMENT --student STUDENT`` with a progress line."""
    print(f"[{i}/{n}] {assignment} / {student} ...", end=" ", flush=True)
    start = time.perf_counter()
    ok, why = _nbgrader(["autograde", assignment, "--student", student, "--force"], cwd=w.root)
    result = Submission(student, assignment, why=why, seconds=time.perf_counter() - start)
    path = w.notebook(w.autograded / student, assignment)
    if ok and path.is_file():
        nb = nbformat.read(path, as_version=4)
        scored = [(cell.metadata.nbgrader.get("grade_id", "?"), *_determine_grade(cell), _why_zero(cell))
                  for cell in nb.cells if _is_test(cell)]
        result.score = sum(s for _, s, _, _ in scored)
        result.points = sum(p for _, _, p, _ in scored)
        result.lost = tuple((g, p - s, why) for g, s, p, why in scored if s < p)
        result.errors = tuple(_first_error(cell) for cell in nb.cells
                              if not _is_test(cell) and _first_error(cell))
    elif ok:
        result.why = "nbgrader wrote no autograded notebook"
    print(f"{result.score:g}/{result.points:g}" if result.graded else f"NOT GRADED: {result.why}",
          f"({result.seconds:.1f} s)", flush=True)
    return result


def _determine_grade(cell):
    from nbgrader.utils import determine_grade

    return determine_grade(cell)


def _copy_outputs(w, c):
    """Replace the course's grading outputs by those of the working copy."""
    for name in ("autograded", "feedback"):
        if getattr(c, name).exists():
            shutil.rmtree(getattr(c, name))
        if getattr(w, name).exists():
            shutil.copytree(getattr(w, name), getattr(c, name))
    for name in ("gradebook.db", "grades.csv"):
        if (w.root / name).exists():
            shutil.copy2(w.root / name, c.root / name)


def _print_table(c, results):
    """Scores from ``grades.csv`` per student and assignment, then why points were lost."""
    rows = {}
    if (c.root / "grades.csv").exists():
        with open(c.root / "grades.csv", newline="") as f:
            rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    by_key = {(r.student, r.assignment): r for r in results}
    students = sorted({r.student for r in results})
    assignments = [a for a in c.assignments if any(r.assignment == a for r in results)]
    width = max([len("student")] + [len(s) for s in students])
    cols = [max(len(a), 11) for a in assignments]
    print()
    print(f"{'student':<{width}}  " + "  ".join(f"{a:>{w}}" for a, w in zip(assignments, cols)))
    for s in students:
        cells = []
        for a, w in zip(assignments, cols):
            r, row = by_key.get((s, a)), rows.get((s, a))
            text = ("-" if r is None else "not graded" if not r.graded or row is None
                    else f"{float(row['score']):g}/{float(row['max_score']):g}")
            cells.append(f"{text:>{w}}")
        print(f"{s:<{width}}  " + "  ".join(cells))
    notes = [f"  {r.student} / {r.assignment}: {_why_lost(r)}" for r in results if not r.graded or r.lost]
    if notes:
        print("\nwhy points were lost:")
        print("\n".join(notes))
    missing = [a for a in c.assignments if a not in assignments]
    if missing:
        print(f"\nno submissions for: {', '.join(missing)}")
    html = sorted(c.feedback.glob("*/*/*.html")) if c.feedback.exists() else []
    print(f"\ngrades: {_rel(c.root / 'grades.csv')}; feedback: {len(html)} HTML files in "
          f"{_rel(c.feedback)}/<student>/<assignment>/; autograded notebooks: {_rel(c.autograded)}/")


def _why_lost(r):
    """One line: why a submission was not graded, or where it lost points."""
    if not r.graded:
        return f"not graded: {r.why}"
    text = (f"-{sum(x[1] for x in r.lost):g} in {len(r.lost)} test cell(s), "
            f"first {r.lost[0][0]}: {r.lost[0][2][:120]}")
    if r.errors:
        text += f"; {len(r.errors)} other cell(s) raised, first {r.errors[0][:80]}"
    return text


# --- the bundled sample class ------------------------------------------------------------------

def make_samples(course="course", released=None):
    """Write the sample class ``submitted/<student>/NN_name/NN_name.ipynb`` for every assignment.

    Built from the solution notebooks and their release: ``released`` is a folder holding
    ``NN_name/NN_name.ipynb`` as generated by :func:`release`; by default the release is
    generated afresh from the sources in a temporary copy (``lectures/`` is not read).

    - ``perfect``: every answer cell holds the solution code;
    - ``two_wrong``: as perfect, but the last two answer cells that are tested have a sign
      error (every ``return x`` becomes ``return -(x)``, each item of a returned tuple is
      negated; a cell without ``return`` has its last top-level assignment negated; a cell
      that cannot be parsed keeps the stub);
    - ``untouched``: the release as handed out;
    - ``import_error``: as perfect, with ``import tsidedu.nonexistent`` heading the first
      editable code cell and every answer cell;
    - ``corrupt``: the first half of the perfect notebook's JSON (a truncated upload).

    Returns the written paths.
    """
    c = load(course)
    if released is None:
        with tempfile.TemporaryDirectory(prefix="tsidedu-samples-") as tmp:
            w = _working_copy(c, Path(tmp).resolve(), submissions=False)
            for a in w.assignments:
                ok, why = _generate(w, a)
                if not ok:
                    raise RuntimeError(f"nbgrader generate_assignment {a} failed: {why}")
            return make_samples(course, released=w.release)
    written = []
    for a in c.assignments:
        solution = nbformat.read(c.notebook(c.source, a), as_version=4)
        handout = nbformat.read(c.notebook(released, a), as_version=4)
        perfect = _filled(handout, solution)
        samples = {"perfect": perfect, "two_wrong": _two_wrong(perfect, handout),
                   "untouched": handout, "import_error": _import_error(perfect)}
        texts = {s: nbformat.writes(nb) + "\n" for s, nb in samples.items()}
        texts["corrupt"] = texts["perfect"][: len(texts["perfect"]) // 2]
        for student in SAMPLE_STUDENTS:
            path = c.notebook(c.submitted / student, a)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(texts[student], encoding="utf-8")
            written.append(path)
    return written


def _filled(released, solution):
    """The release with each answer cell holding the solution (markers removed)."""
    answers = {cell.metadata.nbgrader["grade_id"]: cell.source for cell in solution.cells
               if cell.get("metadata", {}).get("nbgrader", {}).get("solution", False)}
    nb = copy.deepcopy(released)
    for cell in nb.cells:
        meta = cell.get("metadata", {}).get("nbgrader", {})
        if meta.get("solution", False):
            lines = answers[meta["grade_id"]].splitlines()
            cell.source = "\n".join(line for line in lines
                                    if line.strip() not in ("### BEGIN SOLUTION", "### END SOLUTION"))
    return nb


def _two_wrong(perfect, released):
    """``perfect`` with a sign error in the last two tested answer cells."""
    nb = copy.deepcopy(perfect)
    for i in _tested_answers(nb)[-2:]:
        nb.cells[i].source = _sign_error(nb.cells[i].source) or released.cells[i].source
    return nb


def _tested_answers(nb):
    """Indexes of the code answer cells followed by a test cell before the next answer cell."""
    answers = [i for i, cell in enumerate(nb.cells) if _is_answer(cell)]
    ends = answers[1:] + [len(nb.cells)]
    return [i for i, end in zip(answers, ends) if any(_is_test(cell) for cell in nb.cells[i + 1:end])]


class _Negate(ast.NodeTransformer):
    """``return x`` -> ``return -(x)`` (``return a, b`` -> ``return -(a), -(b)``), counting changes."""

    changed = 0

    def visit_Return(self, node):
        if isinstance(node.value, ast.Tuple):
            node.value.elts = [ast.UnaryOp(ast.USub(), e) for e in node.value.elts]
        elif node.value is not None:
            node.value = ast.UnaryOp(ast.USub(), node.value)
        self.changed += node.value is not None
        return node


def _sign_error(source):
    """``source`` with its results negated (see :func:`make_samples`), or None if impossible.

    >>> print(_sign_error("def f(x):\\n    return 2 * x"))
    def f(x):
        return -(2 * x)
    >>> print(_sign_error("def g(a):\\n    return a, 2 * a"))
    def g(a):
        return (-a, -(2 * a))
    >>> print(_sign_error("F = m * a"))
    F = -(m * a)
    """
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return None
    negate = _Negate()
    tree = negate.visit(tree)
    if not negate.changed:
        assigns = [node for node in tree.body if isinstance(node, ast.Assign)]
        if not assigns:
            return None
        assigns[-1].value = ast.UnaryOp(ast.USub(), assigns[-1].value)
    return ast.unparse(ast.fix_missing_locations(tree))


def _import_error(perfect):
    """``perfect`` whose first editable code cell and answer cells import a missing module."""
    nb = copy.deepcopy(perfect)
    editable = [i for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
                and not cell.get("metadata", {}).get("nbgrader", {}).get("locked", False)]
    for i in sorted(set(editable[:1]) | {i for i, cell in enumerate(nb.cells) if _is_answer(cell)}):
        nb.cells[i].source = "import tsidedu.nonexistent\n" + nb.cells[i].source
    return nb
