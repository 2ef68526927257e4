"""Checks of values and functions: the student's function against the reference on argument sets."""
from __future__ import annotations

import copy
import inspect
import math
import warnings

import numpy as np

from tsidedu.grading.display import not_implemented
from tsidedu.grading.messages import as_teacher_array, as_tolerance, compare, fmt

_asarray = np.asarray
_float = float


def check_function(student_fn, reference_fn, inputs, *, names=None, rtol=1e-6, atol=1e-8,
                   units="", label="result", substitute=None):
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

    substitute : ``{"helper_name": reference_helper}``: while the answer runs, the
        notebook's global ``helper_name`` (an earlier exercise the answer reuses) is the
        reference helper, so that a wrong earlier answer does not cost this one its points
        (no cascade). A failure says that the error is in the answer itself, and whether the
        notebook's own helper is wrong too; a pass with a wrong helper prints a note naming it.

    Each function gets its own copy of the arguments, so an answer that modifies its
    inputs in place cannot change the expected value. Warnings raised while the functions
    run are silenced, so a correct answer that warns keeps its points.

    >>> check_function(lambda m, a: a * m, lambda m, a: m * a, [(2.0, 3.0)], names=("m", "a"))
    >>> check_function(lambda q: 2 * q, lambda q: 2 * q + [0, 1], [(np.array([0.5, 0.1]),)],
    ...                names=("q",), units="N·m", label="torque on joint {}")
    Traceback (most recent call last):
    ...
    AssertionError: torque on joint 2 is 0.2 N·m, expected 1.2 N·m at q=[0.5, 0.1]
    """
    if not callable(reference_fn):
        raise TypeError(f"reference_fn must be callable, got {type(reference_fn).__name__}")
    if not isinstance(inputs, (list, tuple)):
        raise TypeError(f"inputs must be a list of argument sets (tuples or dicts), got {type(inputs).__name__}")
    rtol, atol = as_tolerance(rtol, "rtol"), as_tolerance(atol, "atol")
    if student_fn is reference_fn:
        raise AssertionError("the answer is the reference function itself: implement it")
    substitute = _substitutions(substitute)
    calls = {name: [] for name in substitute}
    for args in inputs:
        arg_names, values = _named_arguments(args, names)
        where = "at " + ", ".join(f"{k}={fmt(v)}" for k, v in zip(arg_names, values))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            expected = reference_fn(*_copied(values))
            with substituted(student_fn, substitute, calls):
                got = _call_student(student_fn, _copied(values), where)
        try:
            compare(got, expected, rtol, atol, units, label, where)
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
    """A reference helper that remembers the arguments it is called with.

    It takes every call the reference's own signature takes (positional, keyword, defaults);
    a call it does not take fails as the helper would, naming the helper.
    """

    def __init__(self, name, fn, calls):
        self.__name__, self.fn, self.calls = name, fn, calls
        try:
            self.__signature__ = inspect.signature(fn)
        except (TypeError, ValueError):           # a callable without a signature: any call goes through
            self.__signature__ = None

    def __call__(self, *args, **kwargs):
        if self.__signature__ is not None:
            try:
                bound = self.__signature__.bind(*args, **kwargs)
            except TypeError as exc:
                raise TypeError(f"{self.__name__}(): {exc}") from None
            bound.apply_defaults()
            named = dict(bound.arguments)
        else:
            named = {**{f"x{i + 1}": v for i, v in enumerate(args)}, **kwargs}
        if len(self.calls) < 20:
            self.calls.append((list(args), dict(kwargs), named))
        return self.fn(*args, **kwargs)


class substituted:
    """While the answer ``student_fn`` runs inside the ``with`` block, the notebook's globals named in
    ``substitute`` are the reference helpers; on leaving they are the notebook's own again.

    Grades an answer that reuses an earlier exercise without the cascade of a wrong earlier
    answer (:func:`check_function` does it with ``substitute=``; a judge that calls the answer
    itself uses this). ``student_fn``: a function defined in the notebook, or the grader's proxy of
    one; ``substitute``: ``{"helper_name": reference_helper}``; ``calls``: ``{"helper_name": list}``
    that records the arguments of each call of a helper (first 20), None to record nothing.

    >>> def double(x):
    ...     return 2 * x
    >>> def answer(x):
    ...     return double(x) + 1
    >>> with substituted(answer, {"double": lambda x: 3 * x}):
    ...     answer(1.0)
    4.0
    >>> answer(1.0)
    3.0
    >>> substituted(answer, {"double": 3})
    Traceback (most recent call last):
    ...
    ValueError: substitute must map helper names to reference callables, got {'double': 3}
    """

    def __init__(self, student_fn, substitute, calls=None):
        self.student_fn, self.substitute = student_fn, _substitutions(substitute)
        if calls is None:
            calls = {name: [] for name in self.substitute}
        if not (isinstance(calls, dict) and all(isinstance(calls.get(name), list) for name in self.substitute)):
            raise ValueError(f"calls must map each substituted helper name to a list (or be None), got {calls!r}")
        self.calls = calls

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
        for args, kwargs, named in calls[name]:
            where = "at " + ", ".join(f"{k}={fmt(v)}" for k, v in named.items())
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    compare(_call_student(own, _copied(args), where, _copied([kwargs])[0]),
                             reference(*_copied(args), **_copied([kwargs])[0]), rtol, atol, "", name, where)
            except AssertionError as exc:
                out.append(f"; your {name} is wrong: {exc}")
                break
            except NotImplementedError as exc:    # the earlier exercise is still a stub
                out.append(f"; {exc}")
                break
    return "".join(out)


def check_value(value, expected, *, rtol=1e-6, atol=1e-8, units="", label="value"):
    """Assert that ``value`` equals ``expected`` within the tolerance (entry-wise for arrays).

    ``label`` and ``units`` work as in :func:`check_function`.

    >>> check_value(0.1630, 0.163, rtol=1e-3, units="", label="overshoot")
    >>> check_value(1.9, 2.0, rtol=1e-3, units="s", label="settling time")
    Traceback (most recent call last):
    ...
    AssertionError: settling time is 1.9 s, expected 2 s (tolerance 0.002 s)
    """
    as_teacher_array(expected, "expected")
    compare(value, expected, as_tolerance(rtol, "rtol"), as_tolerance(atol, "atol"), units, label, "")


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
    margin = as_tolerance(margin, "margin")
    if not callable(holds):
        raise TypeError(f"holds must be a callable x -> bool, got {type(holds).__name__}")
    try:
        x = _float(value)
    except (TypeError, ValueError):
        raise AssertionError(f"{label} must be one number, got {value!r} {where}".rstrip()) from None
    if not (math.isfinite(x) and x > 0):
        raise AssertionError(f"{label} must be a positive finite number, got {fmt(x, units)} {where}".rstrip())
    for factor, want, word, size in ((1.0 - margin, True, below, "large"), (1.0 + margin, False, above, "small")):
        out = holds(factor * x)
        ok, detail = out if isinstance(out, tuple) else (out, "")
        if bool(ok) != want:
            raise AssertionError(f"{label} {fmt(x, units)} is too {size}: at {factor:g} x {fmt(x)} = "
                                 f"{fmt(factor * x, units)} it is not {word}{f' ({detail})' if detail else ''}"
                                 f"{f' {where}' if where else ''}")


def check_constraint_rows(C, b, points, inside, *, label="constraints C^T x >= b", units="", where="",
                          rtol=1e-9):
    """Assert that the rows ``C^T x >= b`` accept exactly the ``points`` x for which ``inside(x)``.

    ``C`` is n x m (one column per constraint, quadprog's form), ``b`` has m entries,
    ``points`` is a sequence of n-vectors and ``inside`` the true feasible set as a predicate.
    A point counts as accepted when every row holds within ``rtol`` of its scale.

    >>> box = lambda x: bool(np.all(np.abs(x) < 1.0))
    >>> C, b = np.hstack([np.eye(2), -np.eye(2)]), -np.ones(4)
    >>> check_constraint_rows(C, b, np.random.default_rng(0).uniform(-2, 2, (50, 2)), box)
    >>> check_constraint_rows(C[:, :3], b[:3], [np.array([0.0, 1.5])], box, units="rad/s²")
    Traceback (most recent call last):
    ...
    AssertionError: constraints C^T x >= b accept x = [0, 1.5] rad/s², which is outside the feasible set
    """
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
            raise AssertionError(f"{label} {verb} x = {fmt(x, units)}, which is {side} the feasible set{tail}")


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


def _call_student(student_fn, values, where, keywords=None):
    """The student's result, or an AssertionError that says what went wrong and where.

    An untouched stub (a bare ``raise NotImplementedError()``) fails as it does when a cell calls
    it: a :class:`NotImplementedError`, with the one message of :func:`.display.not_implemented`.
    """
    name = getattr(student_fn, "__name__", "the function")
    if not callable(student_fn):
        raise AssertionError(f"{name} must be a function, got {type(student_fn).__name__} {student_fn!r}")
    try:
        got = student_fn(*values, **(keywords or {}))
    except NotImplementedError as exc:
        message = f"{name} raised NotImplementedError: {exc} {where}".rstrip() if str(exc) else not_implemented(name)
        raise NotImplementedError(message) from None
    except Exception as exc:
        raise AssertionError(f"{name} raised {type(exc).__name__}: {exc} {where}") from None
    if got is None:
        raise AssertionError(f"{name} returned None {where}: did you forget `return`?")
    return got
