"""Validating the course: every solution notebook passes all its graded cells without an error in any
cell; every released notebook fails all of them (each run as grading runs it,
:func:`tsidedu.instructor.course.run_notebook`)."""
from __future__ import annotations

from .course import load, pick, rel, run_notebook

__all__ = ["validate"]


def validate(course="course", lectures=()):
    """Solutions pass every graded cell with no error anywhere; the release passes none.

    Prints one line per notebook (score, time) and the failures; returns 0 or 1.
    """
    c = load(course)
    problems = 0
    for a in pick(c, lectures):
        for folder, want_all in ((c.source, True), (c.release, False)):
            nb = c.notebook(folder, a)
            if not nb.is_file():
                print(f"{rel(nb)}: MISSING (run `make release`)")
                problems += 1
                continue
            problems += _report(run_notebook(nb, c.root), want_all)
    print("validate: OK" if not problems else f"validate: {problems} notebook(s) FAILED")
    return 1 if problems else 0


def _report(run, want_all):
    """Print one notebook's verdict; return 1 if it is not what it should be."""
    passed = [g for g in run.grades if g[1] == g[2]]
    budget = "" if run.seconds < 60 else " -- over the 60 s budget"
    head = f"{rel(run.path)}: {len(passed)}/{len(run.grades)} graded cells pass ({run.seconds:.1f} s{budget})"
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
