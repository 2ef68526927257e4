"""How a check compares and what it says: tolerances, entry labels, numbers with units.

A comparison is ``|got - expected| <= atol + rtol |expected|`` per entry (as
:func:`numpy.isclose`), evaluated in plain Python floats. A failure is one line that says
what is wrong: the entry, its value and unit, the expected value, then the inputs.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["compare", "entry_label", "fmt", "as_tolerance", "as_finite", "as_teacher_array"]

_asarray = np.asarray
_float = float
_isfinite = math.isfinite


def as_tolerance(x, name):
    """A teacher-side tolerance: a finite float >= 0."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) \
            or not _isfinite(x) or x < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {x!r}")
    return _float(x)


def as_finite(x, name):
    """A teacher-side number (a time, a range end): a finite float."""
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)) or not _isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return _float(x)


def as_teacher_array(x, name, low=None, size=None):
    """A teacher-side value (expected result, bound): finite numbers, >= ``low``, ``size`` entries."""
    try:
        a = _asarray(x, dtype=_float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers, got {x!r}") from None
    if not np.isfinite(a).all() or (low is not None and (a < low).any()):
        raise ValueError(f"{name} must be finite{'' if low is None else f' and >= {low:g}'}, got {fmt(a)}")
    if size is not None and a.ndim > 0 and a.size != size:
        raise ValueError(f"{name} must be a scalar or have one entry per joint ({size}), got {a.size}")
    return a


def compare(got, expected, rtol, atol, units, label, where):
    """Raise AssertionError on the first entry of ``got`` outside the tolerance of ``expected``."""
    if isinstance(expected, tuple):
        if not isinstance(got, (tuple, list, np.ndarray)) or len(got) != len(expected):
            raise AssertionError(f"expected a tuple of {len(expected)} results, got {fmt(got)} {where}")
        for i, (g, e) in enumerate(zip(got, expected)):
            compare(g, e, rtol, atol, _nth(units, i), _nth(label, i), where)
        return
    e = _asarray(expected, dtype=_float)
    try:
        g = _asarray(got, dtype=_float)
    except (TypeError, ValueError) as exc:
        raise AssertionError(f"{label} must be a number or an array of numbers, "
                             f"got {type(got).__name__} {where}") from exc
    if g.shape != e.shape:
        raise AssertionError(f"{entry_label(label, None, ())} has shape {g.shape}, "
                             f"expected shape {e.shape} {where}".rstrip())
    for index, gv, ev in zip(np.ndindex(e.shape), g.ravel().tolist(), e.ravel().tolist()):
        tolerance = atol + rtol * abs(ev)
        if not (_isfinite(gv) and abs(gv - ev) <= tolerance):
            tail = where or f"(tolerance {fmt(tolerance, units)})"
            raise AssertionError(f"{entry_label(label, index, e.shape)} is {fmt(gv, units)}, "
                                 f"expected {fmt(ev, units)} {tail}")


def _nth(x, i):
    return x[i] if isinstance(x, tuple) else x


def entry_label(label, index, shape):
    """``label`` for entry ``index`` of an array of ``shape`` (1-based in ``{}``, else ``[i]``)."""
    if not shape or index is None:
        return label.replace("{}", "").replace("[,]", "").strip() if "{}" in label else label
    if "{}" in label:
        return label.format(*[i + 1 for i in index])
    return f"{label}[{', '.join(str(i) for i in index)}]"


def fmt(x, units=""):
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
