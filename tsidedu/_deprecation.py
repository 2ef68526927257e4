"""Old names kept working: each warns once where it is used, never during a grading run.

A warning printed in a graded test cell would cost its points (nbgrader scores a cell
that writes to stderr 0), so under nbgrader (:func:`tsidedu.lecture.is_grading`) the
old names are silent; in the lecture and in the tests they raise ``DeprecationWarning``.
"""
from __future__ import annotations

import functools
import warnings

from .lecture import is_grading

__all__ = ["renamed", "warn_renamed"]


def warn_renamed(old, new, stacklevel=3):
    """Warn that ``old`` is now ``new`` (a DeprecationWarning; silent when grading)."""
    if not is_grading():
        warnings.warn(f"{old} is deprecated, use {new}", DeprecationWarning, stacklevel=stacklevel)


def renamed(function, old, new):
    """``function`` under its old name ``old``: the same call, plus the warning."""
    @functools.wraps(function)
    def alias(*args, **kwargs):
        warn_renamed(old, new)
        return function(*args, **kwargs)

    alias.__name__ = alias.__qualname__ = old.rsplit(".", 1)[-1]
    alias.__doc__ = f"Deprecated alias of :func:`{new}`."
    return alias
