"""tsidedu command line: lecture demos, and the instructor's release, validate, grade, similarity, report,
export, samples and student edition.

Also ``python -m tsidedu ...``; ``tsidedu COMMAND --help`` lists each command's arguments,
choices and defaults. Demos live in :mod:`tsidedu.demos`, the instructor commands in
:mod:`tsidedu.instructor` (not part of the student edition).
"""
from __future__ import annotations

import argparse
import os
import sys

DESCRIPTION = ("tsidedu: lecture demos, and the instructor's release, validate, grade, similarity, report, export, "
               "samples and student edition.")
EPILOG = """examples:
  tsidedu demo ur5-circle
  tsidedu release 01_dc_motor
  tsidedu validate 01_dc_motor 04_computed_torque
  tsidedu validate --draws 20 --seed 0 07_qp_limits
  tsidedu grade 01_dc_motor --student alice --student bob
  tsidedu similarity 01_dc_motor
  tsidedu report
  tsidedu export --format canvas --map lms_ids.csv
  tsidedu student --out build"""


def _demo(args):
    from . import demos

    return demos.run(args.name, out=args.out)


def _lectures():
    """Lecture names of the course in the current folder (the choices of release/validate/grade)."""
    try:
        from .instructor.course import load

        return load("course").assignments
    except (ImportError, ValueError):
        return []


def _instructor(action):
    def run(args):
        try:
            from .instructor import course, grade, samples
        except ImportError:
            sys.exit(f"tsidedu {action}: the instructor commands are not part of the student edition")
        try:
            if action == "grade":
                return grade.grade(args.course, args.lectures, args.student, workers=args.workers,
                                   scheduler=args.scheduler, unsafe_no_sandbox=args.unsafe_no_sandbox,
                                   force=args.force)
            if action == "samples":
                for path in samples.make_samples(args.course):
                    print(course.rel(path))
                return 0
            if action == "validate" and args.seed is not None and not args.draws:
                raise ValueError("--seed goes with --draws N (a plain validate draws once, fresh)")
            if action == "validate" and args.draws:
                from .instructor import draws

                return draws.validate_draws(args.course, args.lectures, args.draws, seed=args.seed)
            if action == "similarity":
                from .instructor import similarity

                return similarity.similarity(args.course, args.lectures, top=args.top)
            if action == "report":
                from .instructor import item_report

                return item_report.report(args.course, args.lectures)
            if action == "export":
                from .instructor import lms

                return lms.export(args.course, args.format, mapping=args.map, out=args.out, key=args.key)
            if action == "validate":
                from .instructor.validate import validate

                return validate(args.course, args.lectures)
            return course.release(args.course, args.lectures)
        except ValueError as error:       # a wrong course folder, student id, --workers without jobs.py
            sys.exit(f"tsidedu {action}: error: {error}")
    return run


def _student(args):
    try:
        from .instructor import edition
    except ImportError:
        sys.exit("tsidedu student: the instructor commands are not part of the student edition")
    return edition.main(args.out)


class _Lectures(argparse.Action):
    """Lecture names, checked against the course's (an unknown one is an argparse error)."""

    def __call__(self, parser, namespace, values, option_string=None):
        known = _lectures()
        wrong = [v for v in values if known and v not in known]
        if wrong:
            parser.error(f"unknown lecture {wrong[0]!r} (choose from {', '.join(known)})")
        setattr(namespace, self.dest, values)


def build_parser():
    """The argument parser: demo, release, validate, grade, similarity, report, export, samples, student."""
    from .demos import DEMOS

    fmt = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(prog="tsidedu", description=DESCRIPTION, epilog=EPILOG,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser("demo", help="run a lecture demo (headless-safe)", formatter_class=fmt,
                          description="Simulate a demo, show it in meshcat, write OUT/NAME.html and OUT/NAME.png.")
    demo.add_argument("name", nargs="?", default="2r-computed-torque", choices=sorted(DEMOS),
                      help="the demo (default: 2r-computed-torque): "
                           + "; ".join(f"{d.name}: {d.summary.rstrip('.')}" for d in DEMOS.values()).replace("%", "%%"))
    demo.add_argument("--out", default="build", help="folder for the PNG/HTML outputs (default: build)")
    demo.set_defaults(func=_demo)
    lectures = ", ".join(_lectures()) or "every solutions/NN_name"
    for action, text in [("release", "generate lectures/NN_name from solutions/NN_name with nbgrader"),
                         ("validate", "solutions pass every graded test, the release fails every one"),
                         ("grade", "autograde course/submitted in the sandbox: feedback, grades.csv, score table"),
                         ("similarity", "compare answer cells across the class and with the package's source: "
                                        "ranked table, similarity.html next to grades.csv"),
                         ("report", "per exercise: mean, full/partial/zero, discrimination, frequent failures; "
                                    "report.html next to grades.csv")]:
        p = sub.add_parser(action, help=text, description=text, formatter_class=fmt)
        p.add_argument("lectures", nargs="*", metavar="LECTURE", action=_Lectures,
                       help=f"lectures to {action} (default: all): {lectures}")
        p.add_argument("--course", default="course", help="nbgrader course root (default: course)")
        p.set_defaults(func=_instructor(action))
    validate = sub.choices["validate"]
    validate.add_argument("--draws", type=_positive, default=0, metavar="N",
                          help="run each solution's test cells N times in one kernel with fresh hidden draws; "
                               "report failures and the worst margin per test cell (default: one plain run)")
    validate.add_argument("--seed", type=_seed, default=None, metavar="S",
                          help="with --draws: seed every unseeded numpy default_rng in the kernel from (S, cell, "
                               "run, call), so the run is reproducible, as in CI (default: fresh draws)")
    sub.choices["similarity"].add_argument("--top", type=_positive, default=20, metavar="N",
                                           help="rows of the ranked table per lecture besides the flagged pairs "
                                                "(default: 20)")
    export = sub.add_parser("export", help="the gradebook as the CSV an LMS imports (Canvas, Moodle) or plain CSV",
                            formatter_class=fmt,
                            description="Write the gradebook (course/gradebook.db) in the CSV layout of an LMS's "
                                        "grade import: one column per lecture, ungraded submissions left empty.")
    export.add_argument("--format", choices=("canvas", "moodle", "csv"), default="csv",
                        help="canvas: gradebook CSV with Points Possible; moodle: grade import keyed by --key; "
                             "csv: one row per student (default: csv)")
    export.add_argument("--map", default=None, metavar="FILE",
                        help="CSV mapping student ids to LMS identities: column student_id, then any of name, "
                             "lms_id, sis_user_id, sis_login_id, section, email, idnumber (default: the gradebook's)")
    export.add_argument("--key", choices=("email", "idnumber"), default="email",
                        help="moodle: the column Moodle matches users on (default: email)")
    export.add_argument("--out", default=None, metavar="FILE",
                        help="output file (default: COURSE/grades-FORMAT.csv, next to grades.csv)")
    export.add_argument("--course", default="course", help="nbgrader course root (default: course)")
    export.set_defaults(func=_instructor("export"))
    grade = sub.choices["grade"]
    grade.add_argument("--student", action="append", default=[], metavar="ID",
                       help="grade only this student (repeatable; default: every folder of course/submitted)")
    grade.add_argument("--workers", type=_positive, default=len(os.sched_getaffinity(0)),
                       help="parallel worker processes, each submission in its own sandbox "
                            f"(default: the {len(os.sched_getaffinity(0))} usable cores; 1: one at a time)")
    grade.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a Dask scheduler, e.g. tcp://HOST:8786 (default: this machine)")
    grade.add_argument("--force", action="store_true",
                       help="grade every submission again (default: skip those graded before whose notebook, "
                            "lecture and package are unchanged since)")
    grade.add_argument("--unsafe-no-sandbox", action="store_true",
                       help="run kernels without the bubblewrap sandbox (a trusted class only; said in the "
                            "report; default: sandboxed, and grade refuses to run without bubblewrap)")
    samples = sub.add_parser("samples", help="write the sample class into course/submitted", formatter_class=fmt,
                             description="Write course/submitted/<student>/NN_name for the sample students "
                                         "(corrupt, import_error, perfect, two_wrong, untouched).")
    samples.add_argument("--course", default="course", help="nbgrader course root (default: course)")
    samples.set_defaults(func=_instructor("samples"))
    student = sub.add_parser("student", help="write the student edition (no solutions) and its zip",
                             formatter_class=fmt,
                             description="Write OUT/tsidedu-student/ (lectures/, the package without instructor "
                                         "parts, environment.txt, README.md, Makefile) and OUT/tsidedu-student.zip.")
    student.add_argument("--out", default="build", help="folder the edition and its zip go to (default: build)")
    student.set_defaults(func=_student)
    return parser


def _positive(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _seed(text):
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer seed, got {text}")
    return value


def main(argv=None):
    """Entry point of the ``tsidedu`` console script."""
    args = build_parser().parse_args(argv)
    return args.func(args) or 0


if __name__ == "__main__":
    sys.exit(main())
