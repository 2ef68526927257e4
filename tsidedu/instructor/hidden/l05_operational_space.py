"""Judges only lecture 05's hidden tests use: random Jacobians of any shape, regular or exactly singular
(MEE5114, damped least squares at a singularity)."""
from __future__ import annotations


def jacobian_case(m, n, singular):
    """A draw ``rng -> J`` of an m x n Jacobian with entries in [-1, 1], of rank m - 1 when ``singular``."""
    def draw(r):
        J = r.uniform(-1.0, 1.0, (m, n))
        if singular:
            J[-1] = r.uniform(-1.0, 1.0) * J[0]
        return J
    return draw
