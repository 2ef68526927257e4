"""``tsidedu grade``: autograde ``submitted/`` with every kernel sandboxed, then feedback and ``grades.csv``.

On a temporary copy of the course (``submitted/`` and ``solutions/`` are only read):

1. ``nbgrader generate_assignment`` per lecture graded, when its first submission is prepared (the
   gradebook gets the assignment; the workers are already executing the previous lecture's), and the
   lecture's :class:`~tsidedu.instructor.bundle.LectureBundle` -- the withheld package, what the grader
   takes from ``solutions/NN_name``, the execution settings, their SHA-256 -- built once and shipped
   with each of its jobs, so that a worker needs no checkout;
2. per submission, in this process, nbgrader's ``autograde`` *sanitize* step (test cells restored
   from the gradebook, kernelspec reset, outputs cleared; :meth:`Recorder.sanitize
   <tsidedu.instructor.record.Recorder.sanitize>`, on the run's one gradebook session) makes a
   :class:`~tsidedu.instructor.execute.Job`;
3. :func:`~tsidedu.instructor.jobs.run_jobs` executes the jobs (serial, or ``--workers`` /
   ``--scheduler`` on Dask), drawing them lazily, at most two per worker out at a time; each job
   ends, on the worker, with nbgrader's metadata check and
   :class:`~tsidedu.instructor.feedback.FeedbackPage` (the notebook made inert, its feedback page
   rendered);
4. as each result comes back, this process alone writes: the notebook into ``autograded/``, the
   page into ``feedback/``, the scores into the gradebook (``SaveAutoGrades``, late penalties, on
   the same session); then it drops the result. Around each of its writes the :class:`Guard
   <tsidedu.instructor.integrity.Guard>` compares that submission's folders and the gradebook, and
   every tree (the package, ``solutions/``, ``submitted/``, ``autograded/``, ``feedback/``) every
   K writes: nothing else may have changed them; at the end ``export``;
5. :func:`~tsidedu.instructor.integrity.cross_check` compares the job's scores, the autograded
   notebooks, the gradebook and ``grades.csv``; feedback pages are size-capped;
6. ``autograded/``, ``feedback/``, ``gradebook.db``, ``grades.csv`` and the digests of what was
   graded (:mod:`~tsidedu.instructor.incremental`: the next run skips what is unchanged) replace
   those of the course; the report ends with the similarity line
   (:func:`~tsidedu.instructor.similarity.grade_line`).

Before any of it, each submission folder is checked as data
(:func:`~tsidedu.instructor.submission_files.refusal`: no link, FIFO or device file, size caps) and
copied without following anything; each executed notebook is made inert
(:func:`~tsidedu.instructor.sanitize.clean_notebook`, on the worker) before it is recorded, so what
reaches ``autograded/``, Formgrader and ``feedback/`` runs no script of the student's.

A submission that cannot be graded -- refused files, a notebook nbgrader cannot read, a job that
failed, an executed notebook or a feedback page over its cap, scores that disagree between the
autograded notebook, the gradebook and ``grades.csv`` -- is reported "not graded: <reason>", taken
out of the gradebook (so no average counts it as 0), marked so in ``grades.csv``'s ``status``
column, and never stops the others. What stops the run (exit 2, no output kept) is a change to
the grader's own trees -- the package, ``solutions/``, ``submitted/``, the working gradebook or
``autograded/`` -- by anything but the grader: then no score of the run can be trusted. Without
the sandbox the run refuses to start unless ``unsafe_no_sandbox`` (``--unsafe-no-sandbox``),
which the report then says.
"""
from __future__ import annotations

import contextlib
import csv
import logging
import os
import shutil
import tempfile
from pathlib import Path

import nbformat
from tqdm import tqdm

from . import bundle, incremental
from .course import (
    counted,
    execute_preprocessors,
    execution_config,
    first_error,
    generate,
    load,
    pick,
    rel,
    why_zero,
    working_copy,
)
from .execute import Job, is_test
from .feedback import exercise_titles
from .integrity import EVERY, Guard, IntegrityError, cross_check
from .jobs import run_jobs
from .preprocessors import WORKER_STEPS
from .record import Recorder, unchecked_notebook
from .submission_files import refusal, secret_digests

__all__ = ["grade", "MAX_FEEDBACK_BYTES", "LOG"]

MAX_FEEDBACK_BYTES = 12 * 1024**2
LOG = "grade.log"         # in the course root: what Dask, Tornado and nbgrader said during the run
LATE_SECTIONS = ("AssignLatePenalties", "LateSubmissionPlugin", "SubMarks")   # the late penalty's config
CSV_KEYS = ["assignment", "duedate", "timestamp", "student_id", "last_name", "first_name", "email", "raw_score",
            "late_submission_penalty", "score", "max_score", "status"]
QUIET = ("distributed", "tornado", "asyncio", "bokeh", "traitlets", "nbgrader", "py.warnings")


def grade(course="course", lectures=(), students=(), workers=1, scheduler=None, unsafe_no_sandbox=False,
          force=False):
    """Autograde the submissions of ``lectures`` (all) by ``students`` (all); print the score table.

    A submission graded before and unchanged since (its folder, its lecture and the package:
    :mod:`~tsidedu.instructor.incremental`) is skipped unless ``force``; the report counts them.

    Returns 0; 1 when a pipeline step failed or nothing could be graded; 2 when the sandbox is
    missing (the message says how to install it) or the grader's own trees changed.
    """
    from .edition import PACKAGE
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
    todo = [(s, a) for a in assignments for s in c.students()
            if (not students or s in students) and os.path.lexists(c.submitted / s / a)]
    secrets = secret_digests(c.source)
    refused = {(s, a): refusal(c.submitted / s / a, secrets=secrets) for s, a in todo}
    missing = [a for a in assignments if not any(a == x for _, x in todo)]
    prints = incremental.fingerprints(c, PACKAGE, [k for k in todo if not refused[k]])
    skipped = set() if force else incremental.unchanged(c, prints)
    kept = _previous_scores(c, skipped)
    todo = [k for k in todo if k not in skipped]
    guard = Guard({"the package": PACKAGE, "solutions/": c.source, "submitted/": c.submitted},
                  every=max(EVERY, len(todo) // 10))     # every tree at most 20 times a run (two writes each)
    with tempfile.TemporaryDirectory(prefix="tsidedu-grade-") as tmp, \
            _quiet_logs(c.root / LOG, parallel=workers != 1 or bool(scheduler)):
        w = working_copy(c, Path(tmp).resolve())
        if skipped:
            incremental.carry(c, w)
        print(f"grading {counted(len(todo), 'submission')} ({counted(len({s for s, _ in todo}), 'student')}, "
              f"{counted(len({a for _, a in todo}), 'lecture')}) from {rel(c.submitted)}; {mode}"
              + (f"; {len(skipped)} unchanged since graded, skipped (--force grades them again)" if skipped else ""))
        try:
            results, failures = _grade(w, todo, refused, PACKAGE, not unsafe_no_sandbox, workers,
                                       scheduler, guard, c.submitted)
            incremental.save(w, [(r.student, r.assignment) for r in results if r.graded], prints, skipped)
            guard.check("at the end of the run")
        except IntegrityError as error:
            print(f"\nINTEGRITY CHECK FAILED: {error}")
            return 2
        _copy_outputs(w, c)
    _print_table(c, results + kept, missing)
    _print_similarity(c, [a for a in assignments if a not in missing])
    if skipped:
        print(f"unchanged since graded, skipped: {counted(len(skipped), 'submission')} (their scores above are "
              "those recorded; --force grades them again)")
    print(mode)
    for why in failures:
        print(f"FAILED: {why}")
    return 1 if failures or not any(r.graded for r in results + kept) else 0


def _print_similarity(c, lectures):
    """The similarity line (:func:`tsidedu.instructor.similarity.grade_line`): flagged pairs, where the page is."""
    from .similarity import grade_line

    if lectures:
        try:
            print(grade_line(c.root, lectures))
        except Exception as error:          # a report beside the grades: it never undoes them
            print(f"similarity: not computed ({type(error).__name__}: {str(error)[:200]})")


def _previous_scores(c, skipped):
    """The report lines of the ``skipped`` submissions, their scores from the course's ``grades.csv``."""
    rows = {}
    if skipped and (c.root / "grades.csv").is_file():
        with open(c.root / "grades.csv", newline="") as f:
            rows = {(r["student_id"], r["assignment"]): r for r in csv.DictReader(f)}
    out = []
    for s, a in sorted(skipped):
        report = Submission(s, a)
        row = rows.get((s, a), {})
        report.score, report.points = float(row.get("score") or 0), float(row.get("max_score") or 0)
        out.append(report)
    return out


def _grade(w, todo, refused, package, sandbox, workers, scheduler, guard, submitted):
    """Sanitize, execute, record, export, cross-check; return (submissions, failed steps).

    ``package``: the ``tsidedu`` folder each lecture's withheld copy is made from (once per lecture,
    in its :class:`~tsidedu.instructor.bundle.LectureBundle`, shared by its jobs).

    One submission at a time flows through this process -- sanitized as the workers ask for
    work, recorded and its feedback page (rendered by the worker) written as its result comes
    back -- so the bookkeeping overlaps with the execution of the others. Around each of this
    process's own writes the :class:`Guard` compares that submission's folders (in
    ``submitted``, the working ``autograded/`` and ``feedback/``) and the gradebook, every tree
    every :data:`~tsidedu.instructor.integrity.EVERY` writes: a change made by anything else
    stops the run. A submission that fails on its own is taken out of the gradebook and its
    outputs (:func:`_ungrade`), and the run goes on.
    """
    with _tool_path(), Recorder(w) as gb:
        guard.add_written({"the gradebook": w.root / "gradebook.db", "autograded/": w.autograded,
                           "feedback/": w.feedback})
        reports = {(s, a): Submission(s, a) for s, a in todo}
        failures, done, lectures = [], iter(range(1, len(todo) + 1)), {}
        # counts every submission as its line is printed, refused ones too, whatever runs the jobs
        bar = tqdm(total=len(todo), unit="submission", desc="graded", disable=len(todo) < 2)

        def own(s, a):
            return [submitted / s / a, w.autograded / s / a, w.feedback / s / a, w.root / "gradebook.db"]

        def say(name, outcome):
            with tqdm.external_write_mode():              # above the progress bar, when there is one
                print(f"[{next(done)}/{len(todo)}] {name}: {outcome}", flush=True)
            bar.update()

        def prepare(s, a):
            """(job, "") or (None, why not graded); a lecture enters the gradebook with its first submission."""
            if refused[(s, a)]:
                return None, refused[(s, a)]
            if a not in lectures:
                lectures[a] = _Lecture(w, a, package)
                if lectures[a].failed:
                    failures.append(lectures[a].failed)
            if lectures[a].failed:
                return None, lectures[a].failed
            return _sanitize(w, gb, s, lectures[a], sandbox)

        def jobs():
            for s, a in todo:
                with guard.writing(f"before preparing {a} / {s}", own(s, a)):
                    job, reports[(s, a)].why = prepare(s, a)
                    if job is None:
                        _ungrade(w, gb, a, s)
                if job is not None:
                    yield job
                else:
                    say(f"{a} / {s}", f"NOT GRADED: {reports[(s, a)].why}")

        def on_result(job, result):
            name = f"{job.assignment} / {job.student}"
            report = reports[(job.student, job.assignment)]
            report.why, report.seconds, report.flags = result.why, result.seconds, result.flags
            with guard.writing(f"when the result of {name} came back", own(job.student, job.assignment)):
                if not result.why:
                    report.why, failed = _record(w, gb, result, report, lectures[job.assignment].titles)
                    if failed:
                        failures.append(report.why)
                if report.why:
                    _ungrade(w, gb, job.assignment, job.student)
            say(name, (f"{sum(x[1] for x in result.scores):g}/{sum(x[2] for x in result.scores):g}"
                       if not report.why else f"NOT GRADED: {report.why}") + f" ({result.seconds:.1f} s)")

        with bar:
            results = run_jobs(jobs(), on_result, workers, scheduler, total=len(todo))
        graded = [r for r in results if not reports[(r.student, r.assignment)].why]
        guard.check("before the export")
        with guard.writing("during the export", [w.root / "gradebook.db", w.autograded, w.feedback]):
            _export(w, reports)
            disagree = cross_check(w, graded)
            for (s, a), why in disagree.items():
                reports[(s, a)].why = f"integrity: {why}"
                _ungrade(w, gb, a, s)
            if disagree:
                _export(w, reports)
    return list(reports.values()), failures


class Submission:
    """One submission's report line: ``why`` it was not graded ("" if it was), score and where points went."""

    def __init__(self, student, assignment, why=""):
        self.student, self.assignment, self.why = student, assignment, why
        self.score = self.points = self.seconds = 0.0
        self.lost, self.errors, self.flags = (), (), ()

    @property
    def graded(self):
        return not self.why

    @property
    def status(self):
        """``grades.csv``'s status column: "graded" or "not graded: <reason>"."""
        return "graded" if self.graded else f"not graded: {self.why}"


# --- nbgrader's bookkeeping, in this process ----------------------------------------------------

class _Lecture:
    """A lecture of the run: entered in the gradebook with its first submission; what each of its jobs carries
    (its :class:`~tsidedu.instructor.bundle.LectureBundle`, built here once: the withheld package, what the
    grader takes from the source, the execution settings)."""

    def __init__(self, w, assignment, package):
        why = generate(w, assignment, db=True)[1]
        self.failed = f"generate_assignment {assignment} failed: {why}" if why else ""
        if self.failed:
            return
        self.titles = exercise_titles(w.notebook(w.source, assignment))
        self.page = {"notebook": assignment, "titles": self.titles,
                     "course_sources": sorted(_course_sources(w, assignment))}
        settings = {**execution_config(w), **{k: dict(w.config[k]) for k in LATE_SECTIONS if k in w.config}}
        self.preprocessors = (*execute_preprocessors(w), *WORKER_STEPS)
        try:
            self.bundle = bundle.build(assignment, w.source, settings, package)
        except (ValueError, TypeError, OSError) as error:     # a lecture the grader cannot bundle grades nothing
            self.failed = f"the lecture bundle of {assignment}: {type(error).__name__}: {error}"[:300]


def _sanitize(w, gb, student, lecture, sandbox):
    """The sanitize step of ``nbgrader autograde`` (:meth:`Recorder.sanitize`); (job, "") or (None, why not graded)."""
    assignment = lecture.page["notebook"]
    try:
        path = gb.sanitize(assignment, student)
    except Exception as error:            # nbformat, nbgrader: the submission is not graded, never lost
        return None, f"{type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''}"[:300]
    folder = path.parent
    files = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file() and p != path}
    page = {**lecture.page, "seconds_late": gb.seconds_late(assignment, student)}
    return Job(assignment, student, path.read_bytes(), files=files, bundle=lecture.bundle,
               config={"FeedbackPage": page}, preprocessors=lecture.preprocessors, sandbox=sandbox), ""


def _course_sources(w, assignment):
    """The markdown sources of the lecture's own notebook (kept as they are in a submission)."""
    nb = nbformat.read(w.notebook(w.source, assignment), as_version=4)
    return {cell.source for cell in nb.cells if cell.cell_type == "markdown"}


def _record(w, gb, result, report, titles):
    """Write the executed notebook (made inert by the worker) into ``autograded/``, its page into
    ``feedback/``, its scores into the gradebook; return (why it is not graded or "", whether a pipeline
    step failed), and fill ``report`` with where points were lost."""
    a, s = result.assignment, result.student
    if not result.feedback:
        return "the job returned no feedback page", True
    if len(result.feedback) > MAX_FEEDBACK_BYTES:
        return (f"the feedback page is {len(result.feedback) / 2**20:.1f} MiB, over the cap of "
                f"{MAX_FEEDBACK_BYTES / 2**20:.0f} MiB"), False
    nb = unchecked_notebook(result.notebook.decode("utf-8"))     # as the worker wrote it
    w.notebook(w.autograded / s, a).write_bytes(result.notebook)
    try:
        gb.record(nb, a, s)
    except Exception as error:            # the submission is reported not graded, the run goes on
        return f"recording the grades of {s} / {a}: {type(error).__name__}: {error}"[:300], True
    page = w.notebook(w.feedback / s, a).with_suffix(".html")
    page.parent.mkdir(parents=True, exist_ok=True)
    page.write_bytes(result.feedback)
    gb.finish(a, s)
    _read_back(nb, report, titles)
    return "", False


def _ungrade(w, gb, assignment, student):
    """Take a submission that is not graded out of the gradebook, ``autograded/`` and ``feedback/``."""
    gb.remove(assignment, student)
    for folder in (w.autograded, w.feedback):
        if (folder / student / assignment).is_dir():
            shutil.rmtree(folder / student / assignment)
        if (folder / student).is_dir() and not any((folder / student).iterdir()):
            (folder / student).rmdir()


def _export(w, reports):
    """``grades.csv``: nbgrader's columns and ``status``, one row per student and lecture of the gradebook.

    A submission of this run that was not graded has its reason and no score (never a 0 to
    average); a lecture a student did not submit is 0, as nbgrader exports it.
    """
    from nbgrader.api import Gradebook, MissingEntry

    with Gradebook(w.config.CourseDirectory.db_url, w.config.CourseDirectory.course_id) as gb, \
            open(w.root / "grades.csv", "w", newline="") as f:
        out = csv.DictWriter(f, CSV_KEYS)
        out.writeheader()
        students = sorted({s.id for s in gb.students} | {s for s, _ in reports})
        for assignment in gb.assignments:
            for student in students:
                row = {"assignment": assignment.name, "duedate": assignment.duedate or "", "student_id": student,
                       "max_score": assignment.max_score, "timestamp": ""}
                with contextlib.suppress(MissingEntry):
                    person = gb.find_student(student)
                    row.update(last_name=person.last_name or "", first_name=person.first_name or "",
                               email=person.email or "")
                report = reports.get((student, assignment.name))
                try:
                    submission = gb.find_submission(assignment.name, student)
                except MissingEntry:
                    row.update(raw_score=0.0, late_submission_penalty=0.0, score=0.0, status="not submitted")
                    if report is not None:
                        row.update(raw_score="", late_submission_penalty="", score="", status=report.status)
                else:
                    penalty = submission.late_submission_penalty or 0.0
                    row.update(timestamp=submission.timestamp or "", raw_score=submission.score,
                               late_submission_penalty=penalty, score=max(0.0, submission.score - penalty),
                               status=report.status if report is not None else "graded")
                out.writerow(row)
        for (student, assignment), report in sorted(reports.items()):
            if not report.graded and assignment not in {a.name for a in gb.assignments}:
                out.writerow({"assignment": assignment, "student_id": student, "status": report.status})


def _read_back(nb, report, titles):
    """Score and where points were lost, from the executed notebook."""
    from nbgrader.utils import determine_grade

    scored = [(titles.get(cell.metadata.nbgrader.get("grade_id", "?"), cell.metadata.nbgrader.get("grade_id", "?")),
               *determine_grade(cell), why_zero(cell))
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


@contextlib.contextmanager
def _quiet_logs(path, parallel=False):
    """Dask's, Tornado's and nbgrader's log lines and warnings go to ``path``, not the instructor's terminal.

    ``parallel``: Dask will be used; it is imported first, since its import installs its own handlers.
    """
    if parallel:
        import distributed  # noqa: F401
    handler = logging.FileHandler(path, mode="w", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    saved = {}
    for name in QUIET:
        logger = logging.getLogger(name)
        saved[name] = (logger.handlers[:], logger.propagate)
        logger.handlers[:] = [handler]
        logger.propagate = False
    logging.captureWarnings(True)
    try:
        yield
    finally:
        logging.captureWarnings(False)
        for name, (handlers, propagate) in saved.items():
            logging.getLogger(name).handlers[:] = handlers
            logging.getLogger(name).propagate = propagate
        handler.close()


# --- the working copy and the report -------------------------------------------------------------

def _copy_outputs(w, c):
    """Replace the course's grading outputs by those of the working copy."""
    for name in ("autograded", "feedback"):
        if getattr(c, name).exists():
            shutil.rmtree(getattr(c, name))
        if getattr(w, name).exists():
            shutil.copytree(getattr(w, name), getattr(c, name))
    for name in ("gradebook.db", "grades.csv", incremental.STATE):
        if (w.root / name).exists():
            shutil.copy2(w.root / name, c.root / name)


def _print_table(c, results, missing):
    """Scores per student and lecture ("not graded" where not), why points were lost, lectures with none."""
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
            r = by_key.get((s, a))
            text = "-" if r is None else "not graded" if not r.graded else f"{r.score:g}/{r.points:g}"
            cells.append(f"{text:>{w}}")
        print(f"{s:<{width}}  " + "  ".join(cells))
    notes = [_why_lost(r) for r in results if not r.graded or r.lost or r.flags]
    if notes:
        print("\nwhy points were lost:")
        print("\n".join(notes))
    if missing:
        print(f"\nno submissions for: {', '.join(missing)}")
    html = sorted(c.feedback.glob("*/*/*.html")) if c.feedback.exists() else []
    print(f"\ngrades: {rel(c.root / 'grades.csv')} (status column: graded / not graded: reason); feedback: "
          f"{len(html)} HTML files in {rel(c.feedback)}/<student>/<assignment>/; autograded notebooks: "
          f"{rel(c.autograded)}/; log of the grading tools: {rel(c.root / LOG)}")


def _why_lost(r):
    """The submission's lines: why it was not graded, or each failing exercise with its first message line."""
    head = f"  {r.student} / {r.assignment}: "
    if not r.graded:
        return head + f"not graded: {r.why}"
    lines = [head + f"-{sum(x[1] for x in r.lost):g} in {len(r.lost)} test cell(s)"
             + (f"; {len(r.errors)} other cell(s) raised, first {r.errors[0].splitlines()[0]}" if r.errors else "")]
    lines += [f"    {title} (-{lost:g}): {why.splitlines()[0] if why else 'scored 0'}" for title, lost, why in r.lost]
    lines += [f"    review: {flag}" for flag in r.flags]
    return "\n".join(lines)
