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

Integrity (SPEC section 5, README "Grading integrity"). Test cells import this module
afresh (``sys.modules.pop("tsidedu.grading", None)`` before the import), so an answer
cell that patched or replaced it is not used. Every check first looks for tampering:
a function, class or object defined in the notebook, or an object that is not the one
first seen, in ``builtins``, ``math``, ``numpy`` (``linalg``, ``testing``, ``random``)
or any ``tsidedu`` module or class. :func:`check_function` runs the reference with a
profiler hook to learn the package functions it is built on, then runs the answer with
the hook armed: an answer that executes any of them (directly, through an alias, a
reloaded copy or another package function that wraps them), or that touches the
profiler, fails. :func:`check_no_reference` is the static form, for answers tested by
their behaviour. Hidden tests draw fresh random inputs, so hard-coded values fail.

Two nbgrader rules for test cells (nbgrader.utils.determine_grade): a test cell that
writes to stderr scores 0, and one whose last line evaluates to a number is given that
number as partial credit. The checks return None and silence Python warnings raised
while the functions under test run, so a correct answer that warns still gets its points.
"""
from __future__ import annotations

import builtins
import copy
import functools
import math
import os
import sys
import types
import warnings

import numpy as np

__all__ = ["random_state", "random_inputs", "random_spd", "check_function", "check_value",
           "check_threshold", "check_constraint_rows", "check_tracking", "check_limits",
           "check_no_reference", "tampering"]

# Bound at import: a later ``np.asarray = ...`` in an answer cell does not reach these.
_asarray = np.asarray
_default_rng = np.random.default_rng
_ndindex = np.ndindex
_float = float
_isfinite = math.isfinite
_getprofile, _setprofile = sys.getprofile, sys.setprofile


def random_state(seed=None):
    """A :class:`numpy.random.Generator`: fixed ``seed`` for visible tests, fresh when None.

    Hidden tests call ``random_state()`` so that hard-coding the visible cases cannot pass;
    failure messages print the inputs, so a failing case can be reproduced by hand.

    >>> float(random_state(0).uniform())
    0.6369616873214543
    """
    _guard()
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    return _default_rng(seed)


def random_inputs(rng, count, /, **ranges):
    """``count`` argument sets, each a dict ``{name: value}`` in the order of ``ranges``.

    Each range is ``(low, high)`` for a uniform float, ``(low, high, shape)`` for a
    uniform array, or a callable ``rng -> value`` for anything else.

    >>> cases = random_inputs(random_state(1), 2, Jm=(1e-4, 1e-3), n=(5, 200), q=(-1.0, 1.0, 2))
    >>> len(cases), list(cases[0]), cases[0]["q"].shape
    (2, ['Jm', 'n', 'q'], (2,))
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator (from random_state), got {type(rng).__name__}")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ValueError(f"count must be a non-negative integer, got {count!r}")
    for name, spec in ranges.items():
        _check_range(name, spec)

    def draw(spec):
        if callable(spec):
            return spec(rng)
        if len(spec) == 2:
            return _float(rng.uniform(spec[0], spec[1]))
        return rng.uniform(spec[0], spec[1], size=spec[2])

    return [{name: draw(spec) for name, spec in ranges.items()} for _ in range(count)]


def random_spd(rng, n, *, eig_range=(0.5, 5.0)):
    """A random symmetric positive-definite ``n`` x ``n`` matrix (an inertia, a stiffness, a gain).

    ``Q diag(e) Q^T`` with ``Q`` a random rotation (QR of a Gaussian matrix) and eigenvalues
    ``e`` uniform in ``eig_range``, so that the conditioning is known: at most
    ``eig_range[1] / eig_range[0]``.

    >>> M = random_spd(random_state(0), 3, eig_range=(1.0, 2.0))
    >>> bool(np.allclose(M, M.T)), bool(np.all((np.linalg.eigvalsh(M) >= 1.0) & (np.linalg.eigvalsh(M) <= 2.0)))
    (True, True)
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator (from random_state), got {type(rng).__name__}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    if not isinstance(eig_range, tuple) or len(eig_range) != 2:
        raise ValueError(f"eig_range must be a pair (low, high) with 0 < low <= high, got {eig_range!r}")
    low, high = (_finite(v, "eig_range") for v in eig_range)
    if not 0.0 < low <= high:
        raise ValueError(f"eig_range must be a pair (low, high) with 0 < low <= high, got {eig_range!r}")
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    Q = Q * np.where(np.diag(R) < 0.0, -1.0, 1.0)          # a uniformly distributed rotation
    A = (Q * rng.uniform(low, high, n)) @ Q.T
    return 0.5 * (A + A.T)


def check_function(student_fn, reference_fn, inputs, *, names=None, rtol=1e-6, atol=1e-8,
                   units="", label="result", forbid=(), substitute=None):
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

    forbid : more callables the answer must not use (e.g. ``np.linalg.det``), or method
        names (``"ik"``) it must not call on any object.
    substitute : ``{"helper_name": reference_helper}``: while the answer runs, the
        notebook's global ``helper_name`` (an earlier exercise the answer reuses) is the
        reference helper, so that a wrong earlier answer does not cost this one its points
        (no cascade). A failure says that the error is in the answer itself, and whether the
        notebook's own helper is wrong too; a pass with a wrong helper prints a note naming it.

    Each function gets its own copy of the arguments, so an answer that modifies its
    inputs in place cannot change the expected value. The answer fails when it uses the
    reference: ``reference_fn`` itself, the ``tsidedu`` functions and methods that
    ``reference_fn`` calls directly (learnt while it runs), or ``forbid``.

    >>> check_function(lambda m, a: a * m, lambda m, a: m * a, [(2.0, 3.0)], names=("m", "a"))
    >>> check_function(lambda q: 2 * q, lambda q: 2 * q + [0, 1], [(np.array([0.5, 0.1]),)],
    ...                names=("q",), units="N·m", label="torque on joint {}")
    Traceback (most recent call last):
    ...
    AssertionError: torque on joint 2 is 0.2 N·m, expected 1.2 N·m at q=[0.5, 0.1]
    """
    _guard()
    if not callable(reference_fn):
        raise TypeError(f"reference_fn must be callable, got {type(reference_fn).__name__}")
    if not isinstance(inputs, (list, tuple)):
        raise TypeError(f"inputs must be a list of argument sets (tuples or dicts), got {type(inputs).__name__}")
    rtol, atol = _tolerance(rtol, "rtol"), _tolerance(atol, "atol")
    if student_fn is reference_fn:
        raise AssertionError("the answer is the reference function itself: implement it")
    substitute = _substitutions(substitute)
    forbidden = _Forbidden(forbid)
    forbidden.add(reference_fn)
    calls = {name: [] for name in substitute}
    for args in inputs:
        arg_names, values = _named_arguments(args, names)
        where = "at " + ", ".join(f"{k}={_fmt(v)}" for k, v in zip(arg_names, values))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            expected = forbidden.learn(reference_fn, _copied(values))
            _no_reference(student_fn, forbidden)
            with _substituted(student_fn, substitute, calls):
                got = forbidden.watch(student_fn, _copied(values), where)
        try:
            _compare(got, expected, rtol, atol, units, label, where)
        except AssertionError as exc:
            if not substitute:
                raise
            raise AssertionError(f"{exc} (graded with the reference {_names(substitute)} in place of yours, "
                                 f"so the error is in {_name_of(student_fn)} itself"
                                 f"{_helper_verdicts(student_fn, substitute, calls, rtol, atol)})") from None
    wrong = _helper_verdicts(student_fn, substitute, calls, rtol, atol)
    if wrong:
        print(f"note: {_name_of(student_fn)} is right with the reference {_names(substitute)}{wrong}")


def _substitutions(substitute):
    """The ``substitute`` mapping of check_function, checked: helper name -> reference callable."""
    if substitute is None:
        return {}
    if not isinstance(substitute, dict) or not all(isinstance(k, str) and k.isidentifier() and callable(v)
                                                   for k, v in substitute.items()):
        raise ValueError(f"substitute must map helper names to reference callables, got {substitute!r}")
    return dict(substitute)


def _name_of(fn):
    return getattr(fn, "__name__", "the function")


def _names(substitute):
    return " and ".join(sorted(substitute))


class _Recorder:
    """A reference helper that remembers the arguments it is called with."""

    def __init__(self, name, fn, calls):
        self.__name__, self.fn, self.calls = name, fn, calls

    def __call__(self, *args):
        if len(self.calls) < 20:
            self.calls.append(_copied(list(args)))
        return self.fn(*args)


class _substituted:
    """While the answer runs, its globals ``substitute`` are the reference helpers (then restored)."""

    def __init__(self, student_fn, substitute, calls):
        self.student_fn, self.substitute, self.calls = student_fn, substitute, calls

    def __enter__(self):
        if not self.substitute:
            return
        recorders = {name: _Recorder(name, fn, self.calls[name]) for name, fn in self.substitute.items()}
        bind = getattr(self.student_fn, "_tsidedu_bind_globals", None)
        if bind is not None:                      # a proxy of a function in the student's kernel
            self.restore = bind(recorders)
            return
        namespace = _globals_of(self.student_fn)
        missing = [name for name in self.substitute if name not in namespace]
        if missing:
            raise AssertionError(f"{_name_of(self.student_fn)} must use the notebook's {missing[0]} "
                                 f"(an earlier exercise), but there is no {missing[0]} in the notebook")
        saved = {name: namespace[name] for name in self.substitute}
        namespace.update(recorders)
        self.restore = lambda: namespace.update(saved)

    def __exit__(self, *exc):
        if self.substitute:
            self.restore()


def _globals_of(fn):
    fn = getattr(fn, "__func__", fn)
    namespace = getattr(fn, "__globals__", None)
    if namespace is None:
        raise ValueError(f"substitute needs a function defined in the notebook, got {type(fn).__name__}")
    return namespace


def _helper_verdicts(student_fn, substitute, calls, rtol, atol):
    """'; your helper is wrong too: ...' for each notebook helper that differs from its reference."""
    if not substitute:
        return ""
    lookup = getattr(student_fn, "_tsidedu_global", None) or _globals_of(student_fn).get
    out = []
    for name, reference in substitute.items():
        own = lookup(name)
        for args in calls[name]:
            where = "at " + ", ".join(f"x{i + 1}={_fmt(v)}" for i, v in enumerate(args))
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    _compare(_call_student(own, _copied(args), where), reference(*_copied(args)),
                             rtol, atol, "", name, where)
            except AssertionError as exc:
                out.append(f"; your {name} is wrong: {exc}")
                break
    return "".join(out)


def check_threshold(value, holds, *, margin=0.02, label="threshold", units="", below="holds",
                    above="fails", where=""):
    """Assert that ``value`` is a threshold: ``holds(x)`` is true just below it and false just above.

    ``holds`` maps a candidate ``x`` to a bool, or to ``(bool, detail)`` whose text the
    message shows (e.g. the largest pole). It is evaluated at ``(1 - margin) value`` and
    ``(1 + margin) value``; ``below``/``above`` say in words what is expected on each side
    (a critical gain: ``below="stable", above="unstable"``).

    >>> check_threshold(2.0, lambda k: k < 2.0, label="critical gain", below="stable", above="unstable")
    >>> check_threshold(3.0, lambda k: k < 2.0, label="critical gain", below="stable", above="unstable")
    Traceback (most recent call last):
    ...
    AssertionError: critical gain 3 is too large: at 0.98 x 3 = 2.94 it is not stable
    """
    _guard()
    margin = _tolerance(margin, "margin")
    if not callable(holds):
        raise TypeError(f"holds must be a callable x -> bool, got {type(holds).__name__}")
    try:
        x = _float(value)
    except (TypeError, ValueError):
        raise AssertionError(f"{label} must be one number, got {value!r} {where}".rstrip()) from None
    if not (_isfinite(x) and x > 0):
        raise AssertionError(f"{label} must be a positive finite number, got {_fmt(x, units)} {where}".rstrip())
    for factor, want, word, size in ((1.0 - margin, True, below, "large"), (1.0 + margin, False, above, "small")):
        out = holds(factor * x)
        ok, detail = out if isinstance(out, tuple) else (out, "")
        if bool(ok) != want:
            raise AssertionError(f"{label} {_fmt(x, units)} is too {size}: at {factor:g} x {_fmt(x)} = "
                                 f"{_fmt(factor * x, units)} it is not {word}{f' ({detail})' if detail else ''}"
                                 f"{f' {where}' if where else ''}")


def check_constraint_rows(C, b, points, inside, *, label="constraints C^T x >= b", units="", where="",
                          rtol=1e-9):
    """Assert that the rows ``C^T x >= b`` accept exactly the ``points`` x for which ``inside(x)``.

    ``C`` is n x m (one column per constraint, quadprog's form), ``b`` has m entries,
    ``points`` is a sequence of n-vectors and ``inside`` the true feasible set as a predicate.
    A point counts as accepted when every row holds within ``rtol`` of its scale.

    >>> box = lambda x: bool(np.all(np.abs(x) < 1.0))
    >>> C, b = np.hstack([np.eye(2), -np.eye(2)]), -np.ones(4)
    >>> check_constraint_rows(C, b, random_state(0).uniform(-2, 2, (50, 2)), box)
    >>> check_constraint_rows(C[:, :3], b[:3], [np.array([0.0, 1.5])], box, units="rad/s²")
    Traceback (most recent call last):
    ...
    AssertionError: constraints C^T x >= b accept x = [0, 1.5] rad/s², which is outside the feasible set
    """
    _guard()
    if not callable(inside):
        raise TypeError(f"inside must be a callable x -> bool, got {type(inside).__name__}")
    try:
        C, b = _asarray(C, dtype=_float), _asarray(b, dtype=_float)
    except (TypeError, ValueError):
        raise AssertionError(f"C and b must be arrays of numbers, got {type(C).__name__}, {type(b).__name__}") \
            from None
    tail = f" ({where})" if where else ""
    if C.ndim != 2 or b.shape != (C.shape[1],):
        raise AssertionError(f"C must be n x m and b must have m entries, got C of shape {C.shape} and b of "
                             f"shape {b.shape}{tail}")
    for x in points:
        x = _asarray(x, dtype=_float)
        if x.shape != (C.shape[0],):
            raise AssertionError(f"C must have one row per entry of x ({x.size}), got shape {C.shape}{tail}")
        slack = C.T @ x - b
        accepted = bool(np.all(slack >= -rtol * (np.abs(C).sum(axis=0) * np.abs(x).max() + np.abs(b) + 1.0)))
        truth = bool(inside(x))
        if accepted != truth:
            verb, side = ("accept", "outside") if accepted else ("reject", "inside")
            raise AssertionError(f"{label} {verb} x = {_fmt(x, units)}, which is {side} the feasible set{tail}")


def check_value(value, expected, *, rtol=1e-6, atol=1e-8, units="", label="value"):
    """Assert that ``value`` equals ``expected`` within the tolerance (entry-wise for arrays).

    ``label`` and ``units`` work as in :func:`check_function`.

    >>> check_value(0.1630, 0.163, rtol=1e-3, units="", label="overshoot")
    >>> check_value(1.9, 2.0, rtol=1e-3, units="s", label="settling time")
    Traceback (most recent call last):
    ...
    AssertionError: settling time is 1.9 s, expected 2 s (tolerance 0.002 s)
    """
    _guard()
    _teacher_array(expected, "expected")
    _compare(value, expected, _tolerance(rtol, "rtol"), _tolerance(atol, "atol"), units, label, "")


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
    _guard()
    bound = _teacher_array(bound, "bound", low=0.0)
    after = _finite(after, "after")
    t, q = _student_log(log, "q")
    try:
        q_ref = _reference_positions(reference, t, q.shape)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reference must be a trajectory, a function t -> q or an array shaped like "
                         f"log.q {q.shape}: {exc}") from None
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
    _guard()
    if not isinstance(field, str) or field not in ("q", "v", "tau", "f_ext"):
        raise ValueError(f"field must name a log array: 'q', 'v', 'tau' or 'f_ext', got {field!r}")
    tol = _tolerance(tol, "tol")
    t, x = _student_log(log, field)
    low, high = (None if b is None else _teacher_array(b, name, size=x.shape[1])
                 for b, name in ((low, "low"), (high, "high")))
    if low is not None and high is not None and not bool((low <= high).all()):
        raise ValueError(f"low must be <= high on every joint, got low={_fmt(low)}, high={_fmt(high)}")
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


def check_no_reference(student_fn, *forbidden, hint="implement it yourself"):
    """Assert that ``student_fn`` does not use any of ``forbidden`` (read off its code).

    ``forbidden`` holds callables (functions, methods, properties, classes: a class stands
    for all its methods) or method names such as ``"ik"`` (a call ``anything.ik(...)``).
    The answer's code is followed through its nested functions, closures, default
    arguments, the globals it names (aliases included) and the notebook functions it calls.
    For answers tested by their behaviour; :func:`check_function` also runs this check.

    >>> from tsidedu.robots import Planar2R
    >>> def det_j(q, l1, l2):
    ...     return np.linalg.det(Planar2R(l1, l2).jacobian(q))
    >>> check_no_reference(det_j, Planar2R.jacobian, hint="use the closed form")
    Traceback (most recent call last):
    ...
    AssertionError: det_j uses Planar2R.jacobian, which it is graded against: use the closed form
    """
    _guard()
    bad = [f for f in forbidden if not (callable(f) or isinstance(f, str))]
    if bad:
        raise TypeError(f"forbidden must be callables or method names (str), got {bad[0]!r}")
    if not callable(student_fn):
        raise AssertionError(f"the answer must be a function, got {type(student_fn).__name__} {student_fn!r}")
    _no_reference(student_fn, _Forbidden(forbidden), hint)


def tampering():
    """What the notebook changed in the modules grading relies on (empty list: nothing).

    Each entry names the object, e.g. ``"numpy.allclose was replaced by a function
    defined in the notebook"``. The checks raise AssertionError when it is not empty.

    >>> tampering()
    []
    """
    found = [f"tsidedu.grading.{name} was replaced by {_describe(vars(module).get(name))}"
             for module, functions in _GRADING_MODULES for name, fn in functions.items()
             if vars(module).get(name) is not fn]
    for module_name in _watched_modules():
        module = sys.modules.get(module_name)
        if module is None:
            continue
        seen = _SNAPSHOT.setdefault(("sys.modules", module_name), module)
        if seen is not module or _foreign(module):
            found.append(f"sys.modules[{module_name!r}] was replaced by another module")
            continue
        names = _SYS_NAMES if module_name == "sys" else list(vars(module))
        for name in names:
            obj = vars(module).get(name)
            if name.startswith("__") or obj is None or (module_name == "tsidedu" and "grading" in name):
                continue
            where = f"{module_name}.{name}"
            if _foreign(obj):
                found.append(f"{where} was replaced by {_defined_in_notebook(obj)}")
            elif _SNAPSHOT.setdefault((module_name, name), obj) is not obj and _pinned(module_name, obj):
                found.append(f"{where} was replaced by another object ({_describe(obj)})")
            elif isinstance(obj, type) and obj.__module__.startswith("tsidedu"):
                found += [f"{where}.{attr} was replaced by {_defined_in_notebook(value)}"
                          for attr, value in list(vars(obj).items()) if _foreign(value)]
    return found


def _guard():
    """AssertionError naming what the notebook changed, if anything."""
    found = tampering()
    if found:
        raise AssertionError("grading detected that the notebook changed the code it checks with: "
                             + "; ".join(found[:3]) + ("; ..." if len(found) > 3 else "")
                             + ". Remove that code, restart the kernel and run all cells.")


_TSIDEDU_DIR = os.path.dirname(os.path.realpath(__file__))
_TRUSTED_DIRS = tuple({os.path.dirname(os.path.realpath(m.__file__)) + os.sep for m in (os, np)}
                      | {os.path.dirname(os.path.dirname(os.path.realpath(np.__file__))) + os.sep,
                         _TSIDEDU_DIR + os.sep})
_SYS_NAMES = ("setprofile", "getprofile", "settrace", "gettrace")
_ALWAYS_WATCHED = ("builtins", "math", "operator", "copy", "functools", "sys",
                   "numpy", "numpy.linalg", "numpy.testing", "numpy.random")
# The first objects seen under each watched name, kept across fresh imports of this module.
_SNAPSHOT_MODULE = sys.modules.setdefault("tsidedu._grading_snapshot", types.ModuleType("tsidedu._grading_snapshot"))
_SNAPSHOT = _SNAPSHOT_MODULE.__dict__.setdefault("objects", {})
# Every copy of this module imported so far, with its public functions (see the end of the file).
_GRADING_MODULES = _SNAPSHOT_MODULE.__dict__.setdefault("grading_modules", [])


def _watched_modules():
    return [*_ALWAYS_WATCHED, *sorted(n for n in list(sys.modules)
                                      if (n == "tsidedu" or n.startswith("tsidedu.")) and n != __name__
                                      and not n.startswith("tsidedu._grading"))]


def _pinned(module_name, obj):
    """Must this name keep its first object? (IPython rebinds some builtins, e.g. input.)"""
    if module_name != "builtins":
        return callable(obj) or isinstance(obj, types.ModuleType)
    return isinstance(obj, (types.BuiltinFunctionType, type))


def _trusted_code(code):
    filename = code.co_filename
    return filename.startswith("<") or os.path.realpath(filename).startswith(_TRUSTED_DIRS)


def _foreign(obj, depth=0):
    """Is ``obj`` (or what it wraps) defined in the notebook rather than an installed module?"""
    if depth > 3:
        return False
    if isinstance(obj, (staticmethod, classmethod, types.MethodType)):
        return _foreign(obj.__func__, depth + 1)
    if isinstance(obj, property):
        return any(_foreign(f, depth + 1) for f in (obj.fget, obj.fset, obj.fdel) if f is not None)
    if isinstance(obj, functools.partial):
        return _foreign(obj.func, depth + 1)
    if isinstance(obj, types.FunctionType):
        return obj.__module__ == "__main__" or not _trusted_code(obj.__code__)
    if isinstance(obj, types.ModuleType):
        return getattr(obj, "__file__", None) is None and obj.__name__ in _ALWAYS_WATCHED[6:]
    if isinstance(obj, type):
        return obj.__module__ == "__main__"
    return type(obj).__module__ == "__main__"


def _defined_in_notebook(obj):
    return f"{_describe(obj)} defined in the notebook"


def _describe(obj):
    name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or type(obj).__name__
    return f"{type(obj).__name__} {name!r}"


def _code_key(code):
    """Identity of a function's code that survives reloading its module (file, name, line, bytecode)."""
    return code.co_filename, code.co_qualname, code.co_firstlineno, code.co_code, code.co_consts


def _codes(obj, depth=0):
    """The code objects a callable runs first: function, method, property getters, class methods."""
    if depth > 2:
        return []
    if isinstance(obj, (staticmethod, classmethod, types.MethodType)):
        return _codes(obj.__func__, depth + 1)
    if isinstance(obj, property):
        return [c for f in (obj.fget, obj.fset) if f is not None for c in _codes(f, depth + 1)]
    if isinstance(obj, functools.partial):
        return _codes(obj.func, depth + 1)
    if isinstance(obj, types.FunctionType):
        return [obj.__code__]
    if isinstance(obj, type):
        return [c for value in vars(obj).values() for c in _codes(value, depth + 1)]
    inner = getattr(obj, "_implementation", None) or getattr(obj, "__wrapped__", None)
    return _codes(inner, depth + 1) if inner is not None else []


def _is_package_code(code):
    return (code is not None and os.path.realpath(code.co_filename).startswith(_TSIDEDU_DIR + os.sep)
            and os.path.basename(code.co_filename) != "grading.py")


class _Forbidden:
    """What an answer must not use: code keys (with display names), objects and method names."""

    def __init__(self, items=()):
        self.keys, self.objects, self.names = {}, {}, set()
        for item in items:
            self.add(item)

    def add(self, item, name=None):
        if isinstance(item, str):
            self.names.add(item)
            return
        self.objects[id(item)] = name or _qualified(item)
        for code in _codes(item):
            self.keys.setdefault(_code_key(code), name or _qualified(item))

    def learn(self, reference_fn, values):
        """Run the reference; forbid the package code it calls directly (its entry points).

        Constructors are not forbidden, nor what the inputs themselves provide: a callable
        passed as an argument, or a method of an object passed as an argument (``robot.M``).
        """
        given = {id(v) for v in values if v is not None}
        provided, decided = _provided(values), set()

        def hook(frame, event, arg):
            if event != "call":
                return
            caller = frame.f_back.f_code if frame.f_back is not None else None
            pair = (id(frame.f_code), id(caller), id(frame.f_locals.get("self", None)))
            if pair in decided:
                return
            decided.add(pair)
            if _is_package_code(frame.f_code) and not _is_package_code(caller) \
                    and frame.f_code.co_name not in _CONSTRUCTORS and pair[2] not in given \
                    and not _inside(frame, provided):
                self.keys.setdefault(_code_key(frame.f_code), frame.f_code.co_qualname)

        return _profiled(hook, reference_fn, values)

    def watch(self, student_fn, values, where):
        """The student's result; AssertionError if it ran forbidden code or touched the profiler."""
        hits, provided, keys = [], _provided(values), {}

        def hook(frame, event, arg):
            if event == "call":
                key = keys.get(id(frame.f_code)) or keys.setdefault(id(frame.f_code), _code_key(frame.f_code))
                if key in self.keys and not _inside(frame, provided):
                    hits.append(self.keys[key])
            elif event == "c_call" and getattr(arg, "__name__", "") in ("setprofile", "settrace") \
                    and getattr(arg, "__self__", None) is sys and frame.f_code is not _PROFILED_CODE:
                hits.append("sys." + arg.__name__)

        name = getattr(student_fn, "__name__", "the function")
        got = _profiled(hook, _call_student, student_fn, values, where, check=True)
        if hits:
            if hits[0].startswith("sys."):
                raise AssertionError(f"{name} calls {hits[0]}, which would hide what it runs from grading")
            raise AssertionError(f"{name} runs {hits[0]}, the reference it is graded against {where}: "
                                 "implement it yourself")
        return got


def _provided(values):
    """ids of the code objects of the callables among the inputs (they are part of the question)."""
    return {id(c) for v in values if callable(v) for c in _codes(v)}


def _inside(frame, provided):
    """Is ``frame`` (or a caller of it) running the code of a callable given as an input?"""
    while frame is not None:
        if id(frame.f_code) in provided:
            return True
        frame = frame.f_back
    return False


def _profiled(hook, fn, *args, check=False):
    """``fn(*args)`` (``args``: one sequence of positional values unless ``check``) under ``hook``."""
    previous = _getprofile()
    _setprofile(hook)
    try:
        return fn(*args) if check else fn(*args[0])
    finally:
        changed = _getprofile() is not hook
        _setprofile(previous)
        if changed:
            raise AssertionError("the answer changed the profiler (sys.setprofile) while it ran: "
                                 "grading needs it to see which functions the answer uses")


_PROFILED_CODE = _profiled.__code__
_CONSTRUCTORS = ("__init__", "__post_init__", "__new__")


def _qualified(obj):
    name = getattr(obj, "__qualname__", None) or getattr(obj, "__name__", None) or repr(obj)
    if isinstance(obj, property) and obj.fget is not None:
        name = obj.fget.__qualname__
    return name


def _no_reference(student_fn, forbidden, hint="implement it yourself"):
    """AssertionError if the code of ``student_fn`` reaches a forbidden object, code or method name."""
    name = getattr(student_fn, "__name__", "the function")
    used = _reaches(student_fn, forbidden, set())
    if used:
        raise AssertionError(f"{name} uses {used}, which it is graded against: {hint}")


def _reaches(obj, forbidden, seen, depth=0):
    """Name of the first forbidden thing reachable from ``obj``'s code, else None."""
    if id(obj) in forbidden.objects:
        return forbidden.objects[id(obj)]
    keys = [] if isinstance(obj, type) else [forbidden.keys[k] for k in map(_code_key, _codes(obj))
                                             if k in forbidden.keys]     # a class: only the methods named
    if keys:
        return keys[0]
    if isinstance(obj, types.MethodType):
        obj = obj.__func__
    if not isinstance(obj, types.FunctionType) or id(obj) in seen or depth > 8:
        return None
    seen.add(id(obj))
    namespace = obj.__globals__
    targets = [cell.cell_contents for cell in obj.__closure__ or () if _filled_cell(cell)]
    targets += list(obj.__defaults__ or ()) + list((obj.__kwdefaults__ or {}).values())
    codes, names = [obj.__code__], set()
    while codes:
        code = codes.pop()
        codes += [c for c in code.co_consts if isinstance(c, types.CodeType)]
        names.update(code.co_names)
    hit = forbidden.names.intersection(names)
    if hit:
        return sorted(hit)[0]
    targets += [namespace.get(ref, getattr(builtins, ref, None)) for ref in sorted(names)]
    targets += [vars(t)[a] for t in list(targets) if isinstance(t, (types.ModuleType, type))   # module.attr,
                for a in sorted(names) if a in vars(t)]                                          # Class.method
    for target in targets:
        if isinstance(target, (types.FunctionType, types.MethodType)) and not _foreign(target) \
                and id(target) not in forbidden.objects:
            keys = [forbidden.keys[k] for k in map(_code_key, _codes(target)) if k in forbidden.keys]
            if keys:
                return keys[0]
            continue                                     # package code: not followed further
        found = _reaches(target, forbidden, seen, depth + 1) if callable(target) or id(target) in \
            forbidden.objects else None
        if found:
            return found
    return None


def _filled_cell(cell):
    try:
        cell.cell_contents
    except ValueError:
        return False
    return True


# --- internals ---------------------------------------------------------------------------

def _tolerance(x, name):
    """A teacher-side tolerance: a finite float >= 0."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) \
            or not _isfinite(x) or x < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {x!r}")
    return _float(x)


def _finite(x, name):
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not _isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return _float(x)


def _teacher_array(x, name, low=None, size=None):
    """A teacher-side value (expected result, bound): finite numbers, >= ``low``, ``size`` entries."""
    try:
        a = _asarray(x, dtype=_float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers, got {x!r}") from None
    if not np.isfinite(a).all() or (low is not None and (a < low).any()):
        raise ValueError(f"{name} must be finite{'' if low is None else f' and >= {low:g}'}, got {_fmt(a)}")
    if size is not None and a.ndim > 0 and a.size != size:
        raise ValueError(f"{name} must be a scalar or have one entry per joint ({size}), got {a.size}")
    return a


def _check_range(name, spec):
    """A random_inputs range: a callable, (low, high) or (low, high, shape) with finite low <= high."""
    if callable(spec):
        return
    if not isinstance(spec, tuple) or len(spec) not in (2, 3):
        raise ValueError(f"{name} must be (low, high), (low, high, shape) or a callable rng -> value, got {spec!r}")
    low, high = (_finite(v, name) for v in spec[:2])
    if low > high:
        raise ValueError(f"{name} must have low <= high, got ({low:g}, {high:g})")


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


def _named_arguments(args, names):
    """(names, values) of one argument set given as a dict, a tuple or a single value."""
    if isinstance(args, dict):
        return list(args), list(args.values())
    values = list(args) if isinstance(args, (tuple, list)) else [args]
    if names is None:
        names = [f"x{i + 1}" for i in range(len(values))]
    if len(names) != len(values):
        raise ValueError(f"names must name each of the {len(values)} values of an argument set, "
                         f"got {len(names)} names")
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
        raise ValueError("after must be <= the last logged time: no logged sample to check")
    for j in range(n):
        column = values[:, j].tolist()
        k = max(rows, key=lambda r: column[r] if _isfinite(column[r]) else math.inf)
        yield j, _float(bounds[j]), k


if sys.modules.get(__name__) is not None and sys.modules[__name__].__dict__ is globals():
    _GRADING_MODULES.append((sys.modules[__name__], {name: globals()[name] for name in __all__}))
