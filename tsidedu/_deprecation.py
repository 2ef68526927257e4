"""Old names kept working: each warns once where it is used, never during a grading run.

A warning printed in a graded test cell would cost its points (nbgrader scores a cell
that writes to stderr 0), so under nbgrader (:func:`tsidedu.lecture.is_grading`) the
old names are silent; in the lecture and in the tests they raise ``DeprecationWarning``.
"""
from __future__ import annotations

import functools
import warnings

from .lecture import is_grading

__all__ = ["renamed", "renamed_arguments", "warn_renamed"]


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


def renamed_arguments(**old_to_new):
    """Decorator: keyword arguments under an old name (``Kvf=...``) reach the new one (``Kdf``)."""
    def decorate(function):
        @functools.wraps(function)
        def accept_old(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise ValueError(f"{new} and its old name {old} must not both be given")
                    warn_renamed(f"{function.__name__}({old}=...)", f"{new}=")
                    kwargs[new] = kwargs.pop(old)
            return function(*args, **kwargs)
        return accept_old
    return decorate
