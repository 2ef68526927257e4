"""``tsidedu grade``: autograde ``submitted/`` with every kernel sandboxed, then feedback and ``grades.csv``.

On a temporary copy of the course (``submitted/`` and ``solutions/`` are only read):

1. ``nbgrader generate_assignment`` per lecture graded, when its first submission is prepared (the
   gradebook gets the assignment; the workers are already executing the previous lecture's);
2. per submission, in this process, nbgrader's ``autograde`` *sanitize* step (test cells restored
   from the gradebook, kernelspec reset, outputs cleared) makes a :class:`~tsidedu.instructor.execute.Job`;
3. :func:`~tsidedu.instructor.execute.run_jobs` executes the jobs (serial, or ``--workers`` /
   ``--scheduler`` through ``tsidedu.instructor.jobs``), drawing the jobs one at a time and handing
   each out at once;
4. as each result comes back, this process alone writes the gradebook: nbgrader's ``autograde``
   *record* step on that executed notebook (``SaveAutoGrades``, late penalties), then its
   ``generate_feedback``; around each of its own writes the :class:`Guard
   <tsidedu.instructor.integrity.Guard>` checks that the package, ``solutions/``, ``submitted/``,
   ``autograded/`` and the working gradebook changed by nothing else; at the end ``export``;
5. :func:`~tsidedu.instructor.integrity.cross_check` compares the job's scores, the autograded
   notebooks, the gradebook and ``grades.csv``; feedback pages are size-capped;
6. ``autograded/``, ``feedback/``, ``gradebook.db`` and ``grades.csv`` replace those of the course.

A submission that cannot be graded is reported with its reason and never stops the others; an
integrity failure stops the run, naming the submission. Without the sandbox the run refuses to
start unless ``unsafe_no_sandbox`` (``--unsafe-no-sandbox``), which the report then says.
"""
from __future__ import annotations

import copy
import csv
import os
import shutil
import tempfile
import warnings
from pathlib import Path

import nbformat
from tqdm import tqdm

from .course import (
    execute_preprocessors,
    execution_config,
    first_error,
    generate,
    load,
    pick,
    reason,
    rel,
    why_zero,
    working_copy,
)
from .execute import Job, is_test, run_jobs
from .integrity import Guard, IntegrityError, cross_check

__all__ = ["grade", "MAX_FEEDBACK_BYTES"]

MAX_FEEDBACK_BYTES = 12 * 1024**2
RECORD = ["nbconvert.preprocessors.ClearMetadataPreprocessor", "nbgrader.preprocessors.SaveAutoGrades",
          "nbgrader.preprocessors.AssignLatePenalties", "nbgrader.preprocessors.CheckCellMetadata"]
EXECUTED = "executed"     # the working copy's folder of executed notebooks, input of the record step


def grade(course="course", lectures=(), students=(), workers=1, scheduler=None, unsafe_no_sandbox=False):
    """Autograde the submissions of ``lectures`` (all) by ``students`` (all); print the score table.

    Returns 0; 1 when a pipeline step failed or nothing could be graded; 2 when the sandbox is
    missing (the message says how to install it) or an integrity check failed.
    """
    from .edition import PACKAGE, kernel_package
    from .sandbox import GRADER_USER, SandboxUnavailable, check

    c = load(course)
    assignments = pick(c, lectures)
    unknown = sorted(set(students or ()) - set(c.students()))
    if unknown:
        raise ValueError(f"no submissions of student(s) {', '.join(unknown)} in {c.submitted}; "
                         f"expected any of {', '.join(c.students()) or '(none)'}")
    if unsafe_no_sandbox:
        mode = "UNSAFE: --unsafe-no-sandbox, kernels run with the grader's rights and files in reach"
    else:
        try:
            check()
        except SandboxUnavailable as error:
            print(f"grade refuses to run without the kernel sandbox: {error}")
            return 2
        mode = ("sandbox: bubblewrap, " + (f"a uid per kernel in group {GRADER_USER}" if os.geteuid() == 0
                                            else "your user in a user namespace") + ", no network, hard limits")
    watched = {"the package": PACKAGE, "solutions/": c.source, "submitted/": c.submitted}
    whole_run = Guard(watched)
    with tempfile.TemporaryDirectory(prefix="tsidedu-grade-") as tmp:
        w = working_copy(c, Path(tmp).resolve())
        todo = [(s, a) for a in assignments for s in w.students()
                if (not students or s in students) and (w.submitted / s / a).is_dir()]
        print(f"grading {len(todo)} submissions ({len({s for s, _ in todo})} students, "
              f"{len({a for _, a in todo})} lectures) from {rel(c.submitted)}; {mode}")
        try:
            results, failures = _grade(w, todo, kernel_package(), not unsafe_no_sandbox, workers, scheduler,
                                       watched)
            whole_run.check("at the end of the run")
        except IntegrityError as error:
            print(f"\nINTEGRITY CHECK FAILED: {error}")
            return 2
        _copy_outputs(w, c)
    _print_table(c, results, mode)
    for why in failures:
        print(f"FAILED: {why}")
    return 1 if failures or not any(r.graded for r in results) else 0


def _grade(w, todo, package, sandbox, workers, scheduler, watched):
    """Sanitize, execute, record, give feedback, export, cross-check; return (submissions, failed steps).

    One submission at a time flows through this process -- sanitized as the workers ask for
    work, recorded and given its feedback page as its result comes back -- so the bookkeeping
    overlaps with the execution of the others. The :class:`Guard` is checked before each of
    this process's own writes and re-taken after them: a change made by anything else between
    two of them stops the run.
    """
    with _tool_path():
        reports = {(s, a): Submission(s, a) for s, a in todo}
        guard = Guard({**watched, "the gradebook": w.root / "gradebook.db", "autograded/": w.autograded})
        failures, done, generated = [], iter(range(1, len(todo) + 1)), {}

        def say(name, outcome):
            with tqdm.external_write_mode():              # above the progress bar, when there is one
                print(f"[{next(done)}/{len(todo)}] {name}: {outcome}", flush=True)

        def prepare(s, a):
            """(job, "") or (None, why not graded); a lecture enters the gradebook with its first submission."""
            if a not in generated:
                generated[a] = generate(w, a, db=True)[1]
                if generated[a]:
                    failures.append(f"generate_assignment {a}: {generated[a]}")
            if generated[a]:
                return None, f"generate_assignment {a} failed: {generated[a]}"
            return _sanitize(w, s, a, package, sandbox)

        def jobs():
            for s, a in todo:
                with guard.writing(f"before preparing {a} / {s}"):
                    job, reports[(s, a)].why = prepare(s, a)
                if job is not None:
                    yield job
                else:
                    say(f"{a} / {s}", f"NOT GRADED: {reports[(s, a)].why}")

        def on_result(job, result):
            name = f"{job.assignment} / {job.student}"
            report = reports[(job.student, job.assignment)]
            report.why, report.seconds = result.why, result.seconds
            with guard.writing(f"when the result of {name} came back"):
                if not result.why:
                    _stage(w, result)
                    failures.extend(why for why in (_record(w, job.assignment, job.student),
                                                    _feedback(w, job.assignment, job.student)) if why)
            say(name, (f"{sum(x[1] for x in result.scores):g}/{sum(x[2] for x in result.scores):g}"
                       if not result.why else f"NOT GRADED: {result.why}") + f" ({result.seconds:.1f} s)")

        results = run_jobs(jobs(), on_result, workers, scheduler, total=len(todo))
        graded = [r for r in results if not r.why]
        failures += [why for why in [_export(w)] if why]
        if not failures:
            cross_check(w, graded)
            _check_feedback(w, graded)
        for r in graded:
            _read_back(w, reports[(r.student, r.assignment)])
    return list(reports.values()), failures


class Submission:
    """One submission's report line: ``why`` it was not graded ("" if it was), score and where points went."""

    def __init__(self, student, assignment, why=""):
        self.student, self.assignment, self.why = student, assignment, why
        self.score = self.points = self.seconds = 0.0
        self.lost, self.errors = (), ()

    @property
    def graded(self):
        return not self.why


# --- nbgrader's bookkeeping, in this process ----------------------------------------------------

def _autograde(w, assignment, student, **overrides):
    """nbgrader's Autograde converter on the working course with config ``overrides``; (ok, log)."""
    from nbgrader.converters import Autograde
    from nbgrader.coursedir import CourseDirectory
    from nbgrader.utils import capture_log
    from sqlalchemy.exc import SAWarning
    from traitlets.config import Config

    config = copy.deepcopy(w.config)
    config.merge(Config(overrides))
    coursedir = CourseDirectory(config=config)
    coursedir.assignment_id, coursedir.student_id = assignment, student
    app = Autograde(coursedir=coursedir, config=config)
    app.force, app.create_student = True, True
    with warnings.catch_warnings():       # nbgrader's gradebook session warns of its own autoflush
        warnings.simplefilter("ignore", category=SAWarning)
        out = capture_log(app)
    return out["success"], out.get("log", "") + out.get("error", "")


def _sanitize(w, student, assignment, package, sandbox):
    """The sanitize step of ``nbgrader autograde``; return (job, "") or (None, why not graded)."""
    ok, log = _autograde(w, assignment, student, Autograde={"autograde_preprocessors": []})
    path = w.notebook(w.autograded / student, assignment)
    if not ok or not path.is_file():
        return None, reason(log) or "nbgrader wrote no sanitized notebook"
    folder = path.parent
    files = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and p != path}
    return Job(assignment, student, path.read_bytes(), files=files, package=package, config=execution_config(w),
               preprocessors=execute_preprocessors(w), sandbox=sandbox), ""


def _stage(w, result):
    """Put an executed notebook (and the submission's timestamp) where the record step reads it."""
    target = w.notebook(w.root / EXECUTED / result.student, result.assignment)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(result.notebook)
    stamp = w.submitted / result.student / result.assignment / "timestamp.txt"
    if stamp.is_file():
        shutil.copy2(stamp, target.parent / stamp.name)


def _record(w, assignment, student):
    """The record step of ``nbgrader autograde`` on ``executed/student/assignment``: scores into the gradebook."""
    ok, log = _autograde(w, assignment, student, CourseDirectory={"submitted_directory": EXECUTED},
                         Autograde={"sanitize_preprocessors": [], "autograde_preprocessors": RECORD})
    why = reason(log) or "nbgrader autograde failed"
    return "" if ok else f"recording the grades of {student} / {assignment}: {why}"


def _feedback(w, assignment, student):
    """``nbgrader generate_feedback`` for one autograded submission; "" or why it failed."""
    from nbgrader.apps import NbGraderAPI
    from nbgrader.coursedir import CourseDirectory

    api = NbGraderAPI(coursedir=CourseDirectory(config=w.config), config=w.config)
    out = api.generate_feedback(assignment, student_id=student, force=True)
    log = out.get("log", "") + out.get("error", "")
    return "" if out["success"] else f"generate_feedback {student} / {assignment}: {reason(log)}"


def _export(w):
    from nbgrader.api import Gradebook
    from nbgrader.plugins import CsvExportPlugin

    with Gradebook(w.config.CourseDirectory.db_url, w.config.CourseDirectory.course_id) as gb:
        CsvExportPlugin(to=str(w.root / "grades.csv")).export(gb)
    return ""


def _check_feedback(w, graded):
    """Each graded submission has its feedback page, within the size cap."""
    for r in graded:
        page = w.notebook(w.feedback / r.student, r.assignment).with_suffix(".html")
        if not page.is_file() or page.stat().st_size > MAX_FEEDBACK_BYTES:
            size = f"{page.stat().st_size / 2**20:.1f} MiB" if page.is_file() else "missing"
            raise IntegrityError(f"{r.student} / {r.assignment}: feedback page {size} "
                                 f"(cap {MAX_FEEDBACK_BYTES / 2**20:.0f} MiB)")


def _read_back(w, report):
    """Score and where points were lost, from the autograded notebook."""
    nb = nbformat.read(w.notebook(w.autograded / report.student, report.assignment), as_version=4)
    from nbgrader.utils import determine_grade

    scored = [(cell.metadata.nbgrader.get("grade_id", "?"), *determine_grade(cell), why_zero(cell))
              for cell in nb.cells if is_test(cell)]
    report.score = sum(s for _, s, _, _ in scored)
    report.points = sum(p for _, _, p, _ in scored)
    report.lost = tuple((g, p - s, why) for g, s, p, why in scored if s < p)
    report.errors = tuple(first_error(cell) for cell in nb.cells if not is_test(cell) and first_error(cell))


class _tool_path:
    """The environment's ``bin/`` on PATH while nbgrader runs here (its gradebook calls ``alembic``)."""

    def __enter__(self):
        import sys

        self.before = os.environ.get("PATH", "")
        os.environ["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), self.before])

    def __exit__(self, *exc):
        os.environ["PATH"] = self.before


# --- the working copy and the report -------------------------------------------------------------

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


def _print_table(c, results, mode):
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
    print(f"\ngrades: {rel(c.root / 'grades.csv')}; feedback: {len(html)} HTML files in "
          f"{rel(c.feedback)}/<student>/<assignment>/; autograded notebooks: {rel(c.autograded)}/")
    print(mode)


def _why_lost(r):
    """One line: why a submission was not graded, or where it lost points."""
    if not r.graded:
        return f"not graded: {r.why}"
    text = (f"-{sum(x[1] for x in r.lost):g} in {len(r.lost)} test cell(s), "
            f"first {r.lost[0][0]}: {r.lost[0][2][:120]}")
    if r.errors:
        text += f"; {len(r.errors)} other cell(s) raised, first {r.errors[0][:80]}"
    return text

