"""Inputs of the tests: seeded generators, argument sets drawn from ranges, SPD matrices."""
from __future__ import annotations

import numpy as np

from tsidedu.grading.messages import as_finite

_float = float


def random_state(seed=None):
    """A :class:`numpy.random.Generator`: fixed ``seed`` for visible tests, fresh when None.

    Hidden tests call ``random_state()`` so that hard-coding the visible cases cannot pass;
    failure messages print the inputs, so a failing case can be reproduced by hand.

    >>> float(random_state(0).uniform())
    0.6369616873214543
    """
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be None or a non-negative integer, got {seed!r}")
    return np.random.default_rng(seed)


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
    low, high = (as_finite(v, "eig_range") for v in eig_range)
    if not 0.0 < low <= high:
        raise ValueError(f"eig_range must be a pair (low, high) with 0 < low <= high, got {eig_range!r}")
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    Q = Q * np.where(np.diag(R) < 0.0, -1.0, 1.0)          # a uniformly distributed rotation
    A = (Q * rng.uniform(low, high, n)) @ Q.T
    return 0.5 * (A + A.T)


def _check_range(name, spec):
    """A random_inputs range: a callable, (low, high) or (low, high, shape) with finite low <= high."""
    if callable(spec):
        return
    if not isinstance(spec, tuple) or len(spec) not in (2, 3):
        raise ValueError(f"{name} must be (low, high), (low, high, shape) or a callable rng -> value, got {spec!r}")
    low, high = (as_finite(v, name) for v in spec[:2])
    if low > high:
        raise ValueError(f"{name} must have low <= high, got ({low:g}, {high:g})")
