"""Helpers that the nbgrader test cells of the lectures call (SPEC section 5).

A test cell compares the student's answer with the reference package, on the
visible inputs first and then, after ``### BEGIN HIDDEN TESTS``, on fresh random
inputs, and fails with an :class:`AssertionError` whose message says, in physical
terms, what was wrong and where::

    from tsidedu import motor as reference
    from tsidedu.grading import check_function, random_inputs, random_state

    check_function(motor_J, reference.J_formula,
                   inputs=[(2e-4, 0.5, 50)], names=("Jm", "Jl", "n"), units="kg·m²")
    ### BEGIN HIDDEN TESTS
    check_function(motor_J, reference.J_formula,
                   inputs=random_inputs(random_state(), 5, Jm=(1e-5, 1e-3), Jl=(0.1, 2.0), n=(5, 200)),
                   units="kg·m²")
    ### END HIDDEN TESTS

The API:

- :func:`random_state` -- a seeded generator (visible tests fix the seed, hidden tests draw fresh);
- :func:`random_inputs` -- argument sets drawn from ranges;
- :func:`check_function` -- student function vs reference function on argument sets;
- :func:`check_value` -- a computed value vs the expected one;
- :func:`check_tracking` -- a simulation log stays within an error bound of a reference;
- :func:`check_limits` -- a simulation log respects lower/upper limits (torque by default).

Comparisons use ``|got - expected| <= atol + rtol |expected|`` (as :func:`numpy.isclose`)
evaluated in plain Python floats, with the numpy functions this module needs bound when
it is imported, so that an answer cell redefining numpy names does not change the verdict.

Two nbgrader rules for test cells (nbgrader.utils.determine_grade): a test cell that
writes to stderr scores 0, and one whose last line evaluates to a number is given that
number as partial credit. The checks return None and silence Python warnings raised
while the functions under test run, so a correct answer that warns still gets its points.
"""
from __future__ import annotations

import copy
import math
import warnings

import numpy as np

__all__ = ["random_state", "random_inputs", "check_function", "check_value",
           "check_tracking", "check_limits"]

# Bound at import: a later ``np.asarray = ...`` in an answer cell does not reach these.
_asarray = np.asarray
_default_rng = np.random.default_rng
_ndindex = np.ndindex
_float = float
_isfinite = math.isfinite


def random_state(seed=None):
    """A :class:`numpy.random.Generator`: fixed ``seed`` for visible tests, fresh when None.

    Hidden tests call ``random_state()`` so that hard-coding the visible cases cannot pass;
    failure messages print the inputs, so a failing case can be reproduced by hand.

    >>> float(random_state(0).uniform())
    0.6369616873214543
    """
    return _default_rng(seed)


def random_inputs(rng, count, /, **ranges):
    """``count`` argument sets, each a dict ``{name: value}`` in the order of ``ranges``.

    Each range is ``(low, high)`` for a uniform float, ``(low, high, shape)`` for a
    uniform array, or a callable ``rng -> value`` for anything else.

    >>> cases = random_inputs(random_state(1), 2, Jm=(1e-4, 1e-3), n=(5, 200), q=(-1.0, 1.0, 2))
    >>> len(cases), list(cases[0]), cases[0]["q"].shape
    (2, ['Jm', 'n', 'q'], (2,))
    """
    def draw(spec):
        if callable(spec):
            return spec(rng)
        if len(spec) == 2:
            return _float(rng.uniform(spec[0], spec[1]))
        return rng.uniform(spec[0], spec[1], size=spec[2])

    return [{name: draw(spec) for name, spec in ranges.items()} for _ in range(count)]


def check_function(student_fn, reference_fn, inputs, *, names=None, rtol=1e-6, atol=1e-8,
                   units="", label="result"):
    """Assert that ``student_fn(*args)`` equals ``reference_fn(*args)`` for every argument set.

    Parameters
    ----------
    student_fn, reference_fn : callables taking the same positional arguments.
    inputs : sequence of argument sets: tuples (positional arguments, named by ``names``)
        or dicts such as :func:`random_inputs` returns (values passed positionally, in
        order; the keys name them in messages). A single value is a 1-tuple.
    names : names of the positional arguments, for the messages (default ``x1, x2, ...``).
    rtol, atol : tolerance ``|got - expected| <= atol + rtol |expected|`` per entry.
    units : unit of the result, e.g. ``"N·m"``; a tuple when the function returns a tuple.
    label : what the result is. ``"{}"`` placeholders receive the 1-based index of the
        entry (``"torque on joint {}"``, ``"M[{},{}]"``); otherwise a 0-based ``[i]`` is
        appended for arrays. A tuple when the function returns a tuple.

    Each function gets its own copy of the arguments, so an answer that modifies its
    inputs in place cannot change the expected value.

    >>> check_function(lambda m, a: m * a, lambda m, a: m * a, [(2.0, 3.0)], names=("m", "a"))
    >>> check_function(lambda q: 2 * q, lambda q: 2 * q + [0, 1], [(np.array([0.5, 0.1]),)],
    ...                names=("q",), units="N·m", label="torque on joint {}")
    Traceback (most recent call last):
    ...
    AssertionError: torque on joint 2 is 0.2 N·m, expected 1.2 N·m at q=[0.5, 0.1]
    """
    if student_fn is reference_fn:
        raise AssertionError("the answer is the reference function itself: implement it")
    for args in inputs:
        arg_names, values = _named_arguments(args, names)
        where = "at " + ", ".join(f"{k}={_fmt(v)}" for k, v in zip(arg_names, values))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            expected = reference_fn(*_copied(values))
            got = _call_student(student_fn, _copied(values), where)
        _compare(got, expected, rtol, atol, units, label, where)


def check_value(value, expected, *, rtol=1e-6, atol=1e-8, units="", label="value"):
    """Assert that ``value`` equals ``expected`` within the tolerance (entry-wise for arrays).

    ``label`` and ``units`` work as in :func:`check_function`.

    >>> check_value(0.1630, 0.163, rtol=1e-3, units="", label="overshoot")
    >>> check_value(1.9, 2.0, rtol=1e-3, units="s", label="settling time")
    Traceback (most recent call last):
    ...
    AssertionError: settling time is 1.9 s, expected 2 s (tolerance 0.002 s)
    """
    _compare(value, expected, rtol, atol, units, label, "")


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
    t, q = _asarray(log.t, dtype=_float), _asarray(log.q, dtype=_float).reshape(len(log.t), -1)
    q_ref = _reference_positions(reference, t, q.shape)
    error = abs(q - q_ref)
    for j, b, k in _worst(error, bound, t >= after):
        if not error[k, j] <= b:
            raise AssertionError(f"{_entry_label(label, (j,), q.shape[1:])} reaches "
                                 f"{_fmt(error[k, j], units)} at t={t[k]:.4g} s, "
                                 f"allowed {_fmt(b, units)}")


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
    t = _asarray(log.t, dtype=_float)
    x = _asarray(getattr(log, field), dtype=_float).reshape(len(t), -1)
    everywhere = t == t
    for bound, sign, word in ((high, 1.0, "above"), (low, -1.0, "below")):
        if bound is None:
            continue
        excess = sign * x
        for j, b, k in _worst(excess, sign * _asarray(bound, dtype=_float), everywhere):
            if not excess[k, j] <= b + tol:
                raise AssertionError(f"{_entry_label(label, (j,), x.shape[1:])} is "
                                     f"{_fmt(x[k, j], units)} at t={t[k]:.4g} s, "
                                     f"{word} the limit {_fmt(sign * b, units)}")


# --- internals ---------------------------------------------------------------------------

def _named_arguments(args, names):
    """(names, values) of one argument set given as a dict, a tuple or a single value."""
    if isinstance(args, dict):
        return list(args), list(args.values())
    values = list(args) if isinstance(args, (tuple, list)) else [args]
    if names is None:
        names = [f"x{i + 1}" for i in range(len(values))]
    if len(names) != len(values):
        raise ValueError(f"names has {len(names)} entries but an argument set has {len(values)}")
    return list(names), values


def _copied(values):
    """Independent copies of array and container arguments (other objects as they are)."""
    return [v.copy() if isinstance(v, np.ndarray) else copy.deepcopy(v) if isinstance(v, (list, dict, tuple))
            else v for v in values]


def _call_student(student_fn, values, where):
    """The student's result, or an AssertionError that says what went wrong and where."""
    name = getattr(student_fn, "__name__", "the function")
    try:
        got = student_fn(*values)
    except NotImplementedError as exc:
        raise AssertionError(f"{name} is not implemented yet (it raised NotImplementedError)") from exc
    except Exception as exc:
        raise AssertionError(f"{name} raised {type(exc).__name__}: {exc} {where}") from exc
    if got is None:
        raise AssertionError(f"{name} returned None {where}: did you forget `return`?")
    return got


def _compare(got, expected, rtol, atol, units, label, where):
    """Raise AssertionError on the first entry of ``got`` outside the tolerance of ``expected``."""
    if isinstance(expected, tuple):
        if not isinstance(got, (tuple, list, np.ndarray)) or len(got) != len(expected):
            raise AssertionError(f"expected a tuple of {len(expected)} results, got {_fmt(got)} {where}")
        for i, (g, e) in enumerate(zip(got, expected)):
            _compare(g, e, rtol, atol, _nth(units, i), _nth(label, i), where)
        return
    e = _asarray(expected, dtype=_float)
    try:
        g = _asarray(got, dtype=_float)
    except (TypeError, ValueError) as exc:
        raise AssertionError(f"{label} must be a number or an array of numbers, "
                             f"got {type(got).__name__} {where}") from exc
    if g.shape != e.shape:
        raise AssertionError(f"{_entry_label(label, None, ())} has shape {g.shape}, "
                             f"expected shape {e.shape} {where}".rstrip())
    for index, gv, ev in zip(_ndindex(e.shape), g.ravel().tolist(), e.ravel().tolist()):
        tolerance = atol + rtol * abs(ev)
        if not (_isfinite(gv) and abs(gv - ev) <= tolerance):
            tail = where or f"(tolerance {_fmt(tolerance, units)})"
            raise AssertionError(f"{_entry_label(label, index, e.shape)} is {_fmt(gv, units)}, "
                                 f"expected {_fmt(ev, units)} {tail}")


def _nth(x, i):
    return x[i] if isinstance(x, tuple) else x


def _entry_label(label, index, shape):
    """``label`` for entry ``index`` of an array of ``shape`` (1-based in ``{}``, else ``[i]``)."""
    if not shape or index is None:
        return label.replace("{}", "").replace("[,]", "").strip() if "{}" in label else label
    if "{}" in label:
        return label.format(*[i + 1 for i in index])
    return f"{label}[{', '.join(str(i) for i in index)}]"


def _fmt(x, units=""):
    """A short human form of a number or an array (4 significant digits), with its unit."""
    if isinstance(x, (int, float)) and not isinstance(x, bool):
        text = f"{x:.4g}"
    elif hasattr(x, "shape") and getattr(x, "ndim", 1) == 0:
        text = f"{_float(x):.4g}"
    elif hasattr(x, "shape") or isinstance(x, (list, tuple)):
        try:
            values = _asarray(x, dtype=_float)
        except (TypeError, ValueError):
            return repr(x)
        text = _fmt_nested(values.tolist())
    else:
        return repr(x)
    return f"{text} {units}" if units else text


def _fmt_nested(v):
    if isinstance(v, list):
        return "[" + ", ".join(_fmt_nested(u) for u in v) + "]"
    return f"{v:.4g}"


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
        raise ValueError("no logged sample to check (is `after` beyond the end of the log?)")
    for j in range(n):
        column = values[:, j].tolist()
        k = max(rows, key=lambda r: column[r] if _isfinite(column[r]) else math.inf)
        yield j, _float(bounds[j]), k
