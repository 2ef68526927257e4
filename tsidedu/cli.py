"""Command line: ``tsidedu demo NAME``, ``tsidedu release``, ``tsidedu grade``, ``tsidedu validate``.

Also ``python -m tsidedu ...``. Each sub-command lives in the module named after it
holds: demos in :mod:`tsidedu.demos`, the nbgrader pipeline in :mod:`tsidedu.course`.
"""
from __future__ import annotations

import argparse
import sys


def _demo(args):
    from . import demos

    return demos.run(**vars(args))


def _course(action):
    def run(args):
        from . import course

        return getattr(course, action)(**vars(args))

    return run


def build_parser():
    """The argument parser (sub-commands demo, release, grade, validate)."""
    parser = argparse.ArgumentParser(prog="tsidedu", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="run a lecture demo (headless-safe)")
    demo.add_argument("name", nargs="?", default="2r-computed-torque")
    demo.add_argument("--out", default="build", help="folder for the PNG/HTML outputs")
    demo.set_defaults(func=_demo)
    for action, text in [("release", "generate lectures/ from solutions/ with nbgrader"),
                         ("grade", "autograde course/submitted, feedback, grades.csv"),
                         ("validate", "solutions pass, the release fails every graded test")]:
        p = sub.add_parser(action, help=text)
        p.add_argument("--course", default="course", help="nbgrader course root")
        p.set_defaults(func=_course(action))
    return parser


def main(argv=None):
    """Entry point of the ``tsidedu`` console script."""
    args = build_parser().parse_args(argv)
    func = args.__dict__.pop("func")
    args.__dict__.pop("command")
    return func(args) or 0


if __name__ == "__main__":
    sys.exit(main())
