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

A program solved every control step uses a :class:`Workspace` instead: the same C routine
of quadprog (``qpgen2_``, which its ``solve_qp`` wraps) called on arrays allocated once.
``solve_qp``'s wrapper copies G, a, C and b and allocates five more arrays on every call,
about three quarters of its time on the 6-joint programs of :mod:`tsidedu.qp`; the
routine's results are the same to the bit.
"""
from __future__ import annotations

import ctypes
from importlib.metadata import version

import numpy as np
import quadprog

__all__ = ["RELAX", "QPInfeasible", "Inconsistent", "NotPositiveDefinite", "solve_qp", "Workspace"]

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


def _routine():
    """quadprog's C function ``qpgen2_`` through ctypes, or None for a quadprog whose routine we have
    not read or whose module does not export it (a Windows build may export only its Python entry).

    Its signature (quadprog/solve.QP.c) is the same from 0.1.12, the oldest version tsidedu
    admits, to 0.1.14: ``int qpgen2_(double *G, double *av, int n, double *xv, double *lagr,
    double *obj, double *C, double *bv, int q, int meq, int *iact, int *nact, int *iter,
    double *work, int factorized)``; G and av are overwritten, C and bv only read.
    """
    major, minor, patch = (version("quadprog").split(".") + ["0", "0"])[:3]
    if (major, minor) != ("0", "1") or not patch.isdigit() or not 12 <= int(patch) <= 14:
        return None
    try:
        routine = ctypes.CDLL(quadprog.__file__).qpgen2_
    except (OSError, AttributeError):
        return None
    routine.restype = ctypes.c_int          # the arguments go as ctypes objects built once (Workspace)
    return routine


_QPGEN2 = _routine()


class Workspace:
    """One program's quadprog call on arrays allocated once: C (n x m, column-major) and b are
    the caller's arrays, refilled in place between calls; m = 0 gets quadprog's own stand-in
    constraint 0 >= -1.

    :meth:`solve` returns quadprog's ``x`` and leaves the routine's other outputs in ``obj[0]``
    (f), ``lagr`` (the multipliers), ``iact[:nact[0]]`` (the active columns, 1-based) and
    ``iters``; the next call overwrites them all.  Without a quadprog routine :func:`_routine`
    knows, it calls ``quadprog.solve_qp`` (the same numbers, at the wrapper's cost).
    """

    def __init__(self, n, C, b, meq, factorized):
        if C is None or C.shape[1] == 0:
            C, b, meq = np.zeros((n, 1), order="F"), -np.ones(1), 0
        if not (C.flags.f_contiguous and C.dtype == np.float64 and b.flags.c_contiguous and b.dtype == np.float64):
            raise ValueError("Workspace needs C column-major and b contiguous, both float64")
        m, r = C.shape[1], min(n, C.shape[1])
        self.C, self.b, self.meq, self.factorized = C, b, meq, factorized
        self.G, self.a = np.zeros((n, n), order="F"), np.zeros(n)      # both overwritten by the routine
        self.x, self.lagr, self.obj = np.zeros(n), np.zeros(m), np.zeros(1)
        self.iact, self.nact, self.iters = np.zeros(m, np.intc), np.zeros(1, np.intc), np.zeros(2, np.intc)
        self._work = work = np.zeros(2 * n + 2 * m + r * (r + 5) // 2)
        self._args = tuple(ctypes.c_void_p(x.ctypes.data) if isinstance(x, np.ndarray) else ctypes.c_int(x) for x in (
            self.G, self.a, n, self.x, self.lagr, self.obj, C, b, m, meq, self.iact, self.nact, self.iters,
            work, int(bool(factorized))))

    def __reduce__(self):
        raise TypeError("a quadprog Workspace points into its own arrays: it cannot be copied or pickled "
                        "(build a new controller instead of copying one)")

    def solve(self, G, a):
        """x of min 1/2 x^T G x - a^T x s.t. C^T x (=, >=) b (G as R^-1 if ``factorized``); raises
        quadprog's ValueError ("constraints are inconsistent", "not positive definite")."""
        self.G[...] = G
        self.a[...] = a
        if _QPGEN2 is None:
            x, f, _, iters, lagr, iact = quadprog.solve_qp(self.G, self.a, self.C, self.b, self.meq, self.factorized)
            self.x[...], self.obj[0], self.iters[...], self.lagr[...] = x, f, iters, lagr
            self.iact[: iact.size], self.nact[0] = iact, iact.size
            return self.x
        result = _QPGEN2(*self._args)
        if result == 1:
            raise ValueError("constraints are inconsistent, no solution")
        if result == 2:
            raise ValueError("matrix G is not positive definite")
        return self.x
