"""quadprog's ``solve_qp``, with a reported inconsistency checked again relaxed.

quadprog (Goldfarb-Idnani dual active set) solves

    minimise 1/2 x^T G x - g^T x   subject to   C^T x = b (first meq columns),  C^T x >= b

and reports "constraints are inconsistent" also for bounds that meet only by rounding
(a velocity against a position bound on one joint, several bounds through one vertex,
equalities that repeat each other).  :func:`solve_qp` then solves the program once more
with every inequality relaxed by ``RELAX (1 + |b|)`` and every equality widened to a band
of that half-width: a program infeasible by less than that is solved to that tolerance,
one infeasible by more raises :class:`Inconsistent`.  The ID/TSID programs of
:mod:`tsidedu.qp` and the velocity-resolved QP of
:func:`tsidedu.control.task_space.diff_ik` share it (Del Prete, *Joint-Space Control*;
*MEE5114 Advanced Control for Robotics, Lecture 12*).
"""
from __future__ import annotations

import numpy as np
import quadprog

__all__ = ["RELAX", "QPInfeasible", "Inconsistent", "NotPositiveDefinite", "solve_qp"]

#: relative slack with which a reported inconsistency is checked again
RELAX = 1e-9


class QPInfeasible(ValueError):
    """The limits admit no acceleration (e.g. naive position limits against torque limits,
    Del Prete, Joint-Space Control, eq. (15))."""


class Inconsistent(Exception):
    """quadprog found no feasible point, also with the inequalities relaxed by RELAX."""


class NotPositiveDefinite(Exception):
    """quadprog found G not positive definite (the program is not strictly convex)."""


def solve_qp(G, g, C=None, b=None, meq=0, factorized=False):
    """``quadprog.solve_qp(G, g, C, b, meq, factorized)``; an inconsistency is checked again relaxed.

    Returns quadprog's ``(x, f, x_unconstrained, iterations, lambda, iact)``.  Raises
    :class:`Inconsistent` (no feasible point within the tolerance) or
    :class:`NotPositiveDefinite`, never quadprog's own ``ValueError`` about them.

    >>> C = np.array([[1.0, -1.0]])                  # x >= 1 and -x >= -0.5
    >>> solve_qp(np.eye(1), np.zeros(1), C, np.array([1.0, -0.5]))
    Traceback (most recent call last):
    ...
    tsidedu._quadprog.Inconsistent
    """
    try:
        return quadprog.solve_qp(G, g, C, b, meq, factorized)
    except ValueError as exc:
        if "positive definite" in str(exc):
            raise NotPositiveDefinite from None
        if "inconsistent" not in str(exc):       # a dtype the fast path let through: it falls back
            raise
    C2 = np.hstack([C[:, :meq], -C[:, :meq], C[:, meq:]])
    b2 = np.concatenate([b[:meq], -b[:meq], b[meq:]])
    b2 -= RELAX * (1.0 + np.abs(b2))
    try:
        x, f, xu, iters, lam2, iact2 = quadprog.solve_qp(G, g, C2, b2, 0, factorized)
    except ValueError:
        raise Inconsistent from None
    lam = np.concatenate([lam2[:meq] - lam2[meq: 2 * meq], lam2[2 * meq:]])   # back to the columns of C
    iact = np.unique(np.where(iact2 > meq, iact2 - meq, iact2))                # a band is its equality
    return x, f, xu, iters, lam, iact
