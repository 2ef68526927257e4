"""Input validation shared by every public function of tsidedu.

Each helper raises :class:`ValueError` with a message that names the argument,
says what was received and what was expected.
"""
from __future__ import annotations

import numpy as np

__all__ = ["as_vector", "as_matrix", "as_array", "as_positive", "as_fraction", "as_gain", "as_finite_scalar",
           "as_bound", "as_inertia"]


def as_vector(x, name, size=None):
    """Return ``x`` as a finite 1-D float array, optionally of length ``size``.

    >>> as_vector([1, 2], "q", 2)
    array([1., 2.])
    """
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric vector, got {type(x).__name__}") from exc
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector, got an array of shape {a.shape}")
    if size is not None and a.shape[0] != size:
        raise ValueError(f"{name} must have {size} entries, got {a.shape[0]}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {a}")
    return a


def as_matrix(x, name, shape=None):
    """Return ``x`` as a finite 2-D float array, optionally of ``shape``."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric matrix, got {type(x).__name__}") from exc
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got an array of shape {a.shape}")
    if shape is not None and a.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def as_array(x, name):
    """Return ``x`` as a finite float array of any shape (inputs of vectorised functions).

    >>> as_array([[0.0], [1.0]], "t").shape
    (2, 1)
    """
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers, got {type(x).__name__}") from exc
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite, got {x!r}")
    return a


def as_robot(robot, name="robot", *, needs):
    """Return ``robot`` if it has the members ``needs`` of the robot interface
    :class:`tsidedu.robots.Robot` that the caller uses (plants such as ``MassSpring`` too).

    >>> as_robot("arm", needs=("nq",))
    Traceback (most recent call last):
    ...
    ValueError: robot must be a robot model (Planar2R, PinRobot, ...) with nq, got str
    """
    missing = [attr for attr in needs if not hasattr(robot, attr)]
    if missing:
        raise ValueError(f"{name} must be a robot model (Planar2R, PinRobot, ...) with {', '.join(needs)}, "
                         f"got {type(robot).__name__}" + (f" without {', '.join(missing)}"
                                                          if len(missing) < len(needs) else ""))
    return robot


def as_bound(x, name, n, side):
    """A lower (``side="min"``) or upper (``"max"``) bound as an n-vector; a scalar is broadcast.

    ``None`` and +-inf on its own side mean no bound; NaN, or inf of the wrong sign, is an error.

    >>> as_bound(None, "tau_max", 2, "max")
    array([inf, inf])
    >>> as_bound(-np.inf, "q_max", 2, "max")
    Traceback (most recent call last):
    ...
    ValueError: q_max must be a number or +inf (no bound), got [-inf -inf]
    """
    if x is None:
        return np.full(n, np.inf if side == "max" else -np.inf)
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or a vector of {n} numbers, got {x!r}") from exc
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a number or a vector of {n} entries, got shape {a.shape}")
    wrong = np.isnan(a) | (a == (np.inf if side == "min" else -np.inf))
    if wrong.any():
        raise ValueError(f"{name} must be a number or {'+' if side == 'max' else '-'}inf "
                         f"(no bound), got {a}")
    return a


def as_finite_scalar(x, name):
    """Return ``x`` as a finite float."""
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {x!r}") from exc
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def as_positive(x, name, strict=True):
    """Return ``x`` as a float that is > 0 (``strict``) or >= 0."""
    v = as_finite_scalar(x, name)
    if (strict and v <= 0.0) or (not strict and v < 0.0):
        bound = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be {bound}, got {v}")
    return v


def as_fraction(x, name):
    """Return ``x`` as a float strictly between 0 and 1 (a tolerance band, a threshold)."""
    v = as_finite_scalar(x, name)
    if not 0.0 < v < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {v}")
    return v


def as_gain(K, name, n, semidefinite=False):
    """Return a symmetric positive-definite (or, if ``semidefinite``, semi-definite) n x n gain matrix.

    A scalar means ``K * I``, a vector a diagonal matrix. Scalars and vectors are
    checked entrywise (cheap); full matrices for symmetry and by a Cholesky factorisation.

    >>> as_gain([1.0, 4.0], "Kp", 2)
    array([[1., 0.],
           [0., 4.]])
    """
    if isinstance(K, str):
        raise ValueError(f"{name} must be a number, vector or matrix, got a string")
    a = np.asarray(K, dtype=float)
    if a.ndim <= 1:
        d = as_vector(a, name, None if a.ndim == 0 else n)
        if (d < 0.0).any() or (not semidefinite and (d == 0.0).any()):
            kind = "positive semi-definite (>= 0)" if semidefinite else "positive definite (> 0)"
            raise ValueError(f"{name} must be {kind}, got {d}")
        return d[0] * np.eye(n) if a.ndim == 0 else np.diag(d)
    a = as_matrix(a, name, (n, n))
    if np.abs(a - a.T).max() > 1e-12 * max(1.0, np.abs(a).max()):
        raise ValueError(f"{name} must be symmetric")
    if semidefinite:
        if np.linalg.eigvalsh(a).min() < -1e-12 * max(1.0, np.abs(a).max()):
            raise ValueError(f"{name} must be positive semi-definite, got eigenvalues {np.linalg.eigvalsh(a)}")
        return a
    try:
        np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite, got eigenvalues "
                         f"{np.linalg.eigvalsh(a)}") from None
    return a


def as_inertia(M, name, n):
    """Return an n x n symmetric positive-definite matrix (a joint-space inertia M(q)).

    >>> as_inertia([[1.0, 0.0], [0.0, -1.0]], "M", 2)
    Traceback (most recent call last):
    ...
    ValueError: M must be positive definite, got eigenvalues [-1.  1.]
    """
    return as_gain(as_matrix(M, name, (n, n)), name, n)
