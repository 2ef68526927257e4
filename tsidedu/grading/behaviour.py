"""Behaviour checks: a simulation log tracks a reference within a bound, respects limits."""
from __future__ import annotations

import math

import numpy as np

from tsidedu.grading.messages import as_finite, as_teacher_array, as_tolerance, entry_label, fmt

_asarray = np.asarray
_float = float
_isfinite = math.isfinite


def check_tracking(log, reference, bound, *, after=0.0, units="rad", label="tracking error on joint {}"):
    """Assert that ``|log.q - q_ref| <= bound`` on every joint at every logged time ``t >= after``.

    ``reference`` is a trajectory ``t -> (q, qd, qdd)`` (the objects of
    :mod:`tsidedu.trajectory`), a function ``t -> q``, or an array shaped like ``log.q``.
    ``bound`` is a scalar or one bound per joint.

    >>> from types import SimpleNamespace
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> log = SimpleNamespace(t=t, q=np.c_[t, 1.1 * t])
    >>> check_tracking(log, lambda s: np.c_[s, s], bound=0.05)
    Traceback (most recent call last):
    ...
    AssertionError: tracking error on joint 2 reaches 0.1 rad at t=1 s, allowed 0.05 rad
    """
    bound = as_teacher_array(bound, "bound", low=0.0)
    after = as_finite(after, "after")
    t, q = _student_log(log, "q")
    try:
        q_ref = _reference_positions(reference, t, q.shape)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reference must be a trajectory, a function t -> q or an array shaped like "
                         f"log.q {q.shape}: {exc}") from None
    error = abs(q - q_ref)
    for j, b, k in _worst(error, bound, t >= after):
        if not error[k, j] <= b:
            raise AssertionError(f"{entry_label(label, (j,), q.shape[1:])} reaches "
                                 f"{fmt(error[k, j], units)} at t={t[k]:.4g} s, "
                                 f"allowed {fmt(b, units)}")


def check_limits(log, low, high, *, field="tau", tol=1e-9, units="N·m", label="torque on joint {}"):
    """Assert that ``low <= log.<field> <= high`` (+/- ``tol``) on every joint at every logged time.

    ``low``/``high`` are scalars, one value per joint, or None (no bound). ``field`` picks
    another log array, e.g. ``field="v", units="rad/s", label="velocity of joint {}"``.

    >>> from types import SimpleNamespace
    >>> log = SimpleNamespace(t=np.array([0.0, 0.1]), tau=np.array([[10.0, -5.0], [12.0, -60.0]]))
    >>> check_limits(log, -50.0, [20.0, 50.0])
    Traceback (most recent call last):
    ...
    AssertionError: torque on joint 2 is -60 N·m at t=0.1 s, below the limit -50 N·m
    """
    if not isinstance(field, str) or field not in ("q", "v", "tau", "f_ext"):
        raise ValueError(f"field must name a log array: 'q', 'v', 'tau' or 'f_ext', got {field!r}")
    tol = as_tolerance(tol, "tol")
    t, x = _student_log(log, field)
    low, high = (None if b is None else as_teacher_array(b, name, size=x.shape[1])
                 for b, name in ((low, "low"), (high, "high")))
    if low is not None and high is not None and not bool((low <= high).all()):
        raise ValueError(f"low must be <= high on every joint, got low={fmt(low)}, high={fmt(high)}")
    everywhere = t == t
    for bound, sign, word in ((high, 1.0, "above"), (low, -1.0, "below")):
        if bound is None:
            continue
        excess = sign * x
        for j, b, k in _worst(excess, sign * _asarray(bound, dtype=_float), everywhere):
            if not excess[k, j] <= b + tol:
                raise AssertionError(f"{entry_label(label, (j,), x.shape[1:])} is "
                                     f"{fmt(x[k, j], units)} at t={t[k]:.4g} s, "
                                     f"{word} the limit {fmt(sign * b, units)}")


def _student_log(log, field):
    """(t, log.<field> as rows per time) of a student's log, or an AssertionError saying what is wrong."""
    try:
        t = _asarray(log.t, dtype=_float).reshape(-1)
        x = _asarray(getattr(log, field), dtype=_float)
        x = x.reshape(len(t), -1)
    except (AttributeError, TypeError, ValueError) as exc:
        raise AssertionError(f"the log must be a simulation log with arrays t and {field} of one row per "
                             f"time (as tsidedu.sim.simulate returns), got {type(log).__name__}: {exc}") from None
    return t, x


def _reference_positions(reference, t, shape):
    """Reference joint positions at the logged times, shaped like ``log.q``."""
    if callable(reference):
        out = reference(t)
        if isinstance(out, tuple):
            out = out[0]
    else:
        out = reference
    q_ref = _asarray(out, dtype=_float)
    if q_ref.shape != shape and q_ref.T.shape == shape:
        q_ref = q_ref.T
    if q_ref.shape != shape:
        q_ref = q_ref.reshape(shape)
    return q_ref


def _worst(values, bound, mask):
    """For each joint j: (j, its bound, the row k of the largest value among rows ``mask``)."""
    n = values.shape[1]
    bounds = _asarray(bound, dtype=_float) * np.ones(n)
    rows = [k for k, keep in enumerate(mask.tolist()) if keep]
    if not rows:
        raise ValueError("after must be <= the last logged time: no logged sample to check")
    for j in range(n):
        column = values[:, j].tolist()
        k = max(rows, key=lambda r: column[r] if _isfinite(column[r]) else math.inf)
        yield j, _float(bounds[j]), k
