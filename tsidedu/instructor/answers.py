"""Which package calls compute each exercise's answer, lecture by lecture: withheld, or flagged for review.

One :class:`Lecture` per ``solutions/NN_name`` (:data:`LECTURES`), written next to the lecture's
hidden tests as ``ANSWERS`` of :mod:`tsidedu.instructor.hidden` ``.lNN_name``, keyed by the grade id
of each answer cell:

- ``exercises`` -- the calls that compute that exercise's answer (a function, a method, a
  class whose attribute is the answer, a third-party equivalent); an exercise that maps to
  ``()`` has no package call that computes it (a design, an inverse problem, a number);
- ``kept`` -- those of them that the lecture's own worked examples and simulations need in
  the grading kernel (a class the examples build and read, a function whose arguments are
  package objects), each with why. :mod:`tsidedu.instructor.withhold` withholds every other
  call of ``exercises`` from the grading kernel (it scores nothing there, and the grader
  never computes it during that exercise's test); :mod:`tsidedu.instructor.review` flags an
  answer cell that uses a kept one, naming the call.

``tests/test_answers.py`` checks each table against the kernel's package copy
and the solution notebook; ``docs/instructor.md`` ("Which exercises are withheld") is
:func:`markdown_table` of these tables.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

__all__ = ["Lecture", "LECTURES", "exercise_calls", "kept", "tools", "withheld_calls",  # noqa: F822 (LECTURES: __getattr__)
           "third_party", "markdown_table"]


class Lecture(NamedTuple):
    """A lecture's table: ``exercises`` {answer grade id: calls}, ``kept`` {call: why}, ``why_none`` {id: why},
    ``tools`` {id: kept calls that exercise's answer is meant to build on (not flagged there)}."""

    exercises: dict
    kept: dict
    why_none: dict = {}
    tools: dict = {}


@functools.cache
def _tables():
    """``{lecture: Lecture}`` in course order, the ``ANSWERS`` of each lecture's hidden grader module, read on first
    use: those modules import their judges (python-control among them), which a grading worker, importing this
    module on its way to the package it runs, never needs."""
    from .hidden import (
        l00_trajectories,
        l01_dc_motor,
        l02_second_order,
        l03_lyapunov,
        l04_computed_torque,
        l05_operational_space,
        l06_hybrid_force_position,
        l07_qp_limits,
    )

    return {module.__name__.rsplit(".", 1)[1][1:]: Lecture(**module.ANSWERS)
            for module in (l00_trajectories, l01_dc_motor, l02_second_order, l03_lyapunov, l04_computed_torque,
                           l05_operational_space, l06_hybrid_force_position, l07_qp_limits)}


def __getattr__(name):
    """``LECTURES``, the lectures' tables (:func:`_tables`)."""
    if name == "LECTURES":
        return _tables()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _lecture(lecture):
    if lecture not in _tables():
        raise ValueError(f"no answer table for lecture {lecture!r}: expected one of {sorted(_tables())}")
    return _tables()[lecture]


def exercise_calls(lecture, grade_id):
    """The calls that compute the answer of ``lecture``'s exercise ``grade_id`` (an answer's or its test's id)."""
    exercises = _lecture(lecture).exercises
    return tuple(exercises.get(grade_id, exercises.get(grade_id.removesuffix("_test"), ())))


def kept(lecture):
    """``{call: why}`` of ``lecture``'s answer-computing calls its worked examples need in the kernel."""
    return dict(_lecture(lecture).kept) if lecture in _tables() else {}


def tools(lecture, grade_id):
    """The kept calls the answer of ``lecture``'s exercise ``grade_id`` is meant to build on."""
    return tuple(_lecture(lecture).tools.get(grade_id, ())) if lecture in _tables() else ()


def withheld_calls(lecture):
    """The ``tsidedu`` calls of ``lecture``'s table that the grading kernel lacks (every one not kept)."""
    if lecture not in _tables():
        return set()
    table = _lecture(lecture)
    return {c for calls in table.exercises.values() for c in calls
            if c.startswith("tsidedu.") and c not in table.kept}


def third_party(lecture):
    """The third-party calls of ``lecture``'s table (replaced in the kernel by a start-up overlay)."""
    if lecture not in _tables():
        return ()
    return tuple(sorted({c for calls in _lecture(lecture).exercises.values() for c in calls
                         if not c.startswith("tsidedu.")}))


def markdown_table():
    """The instructor guide's list: per lecture, each exercise withheld, flagged (and why), or computed by nothing."""
    lines = ["| lecture | exercise | in the grading kernel |", "|---|---|---|"]
    for lecture, table in _tables().items():
        for grade_id, calls in table.exercises.items():
            lines.append(f"| {lecture} | `{grade_id}` | {_case(table, grade_id, calls)} |")
    return "\n".join(lines) + "\n"


def _case(table, grade_id, calls):
    if not calls:
        return f"nothing computes it ({table.why_none.get(grade_id, 'no package call')})"
    cut = [f"`{c}`" for c in calls if c not in table.kept]
    flagged = [f"`{c}` ({table.kept[c]})" for c in calls if c in table.kept]
    parts = (["withheld: " + ", ".join(cut)] if cut else []) + (["flagged for review: " + "; ".join(flagged)]
                                                                if flagged else [])
    return "; ".join(parts)
