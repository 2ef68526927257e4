"""Hidden-test helpers of lecture 00 (Module 7, lecture 1): random polynomials, quaternions, points and lines
inside the 2R's workspace."""
from __future__ import annotations

import numpy as np


def random_line(rng):
    """Two points 0.4 to 1.8 m from the base, at least 0.2 m apart, the line between them 0.4 m or more from it."""
    while True:
        pA, pB = (r * np.array([np.cos(a), np.sin(a)]) for r, a in rng.uniform([0.4, -np.pi], [1.8, np.pi], (2, 2)))
        s = np.clip(-pA @ (pB - pA) / ((pB - pA) @ (pB - pA)), 0.0, 1.0)
        if np.linalg.norm(pA + s * (pB - pA)) >= 0.4 and np.linalg.norm(pB - pA) > 0.2:
            return pA, pB


def random_coeffs(rng):
    """1 to 7 coefficients in [-20, 20]."""
    return rng.uniform(-20, 20, int(rng.integers(1, 8)))


def random_quaternion(rng):
    """A unit quaternion, uniform on the sphere."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_points(rng):
    """5 to 39 points in [-2.5, 2.5]^2 m."""
    return rng.uniform(-2.5, 2.5, (int(rng.integers(5, 40)), 2))
