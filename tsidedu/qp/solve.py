"""The ID and TSID programs solved by quadprog: :func:`id_qp`, :func:`tsid_qp` and their solvers.

ID (Del Prete, *Joint-Space Control*, eqs. (7)-(15)):   min ||a - a_des||^2       G = I, g = a_des
TSID (MEE5114 Lecture 12, eq. (8), "SID" form):        min w_t ||J a + J'v - xdd||^2 + w_p ||a - a_post||^2
                                                        G = w_t J^T J + w_p I,  g = w_t J^T (xdd - J'v) + w_p a_post

both subject to the limits of :class:`tsidedu.qp.program.Program`.  A solver keeps G, g,
C and b, refills them per call and hands them to quadprog's routine through a
:class:`tsidedu._quadprog.Workspace` (no per-call copies); the controllers of
:mod:`tsidedu.qp.controllers` reuse one, :func:`id_qp`/:func:`tsid_qp` build one per call.
Every call takes the fast path first (no checks); a shape, type or NaN problem makes it
fail and the checked path name the argument.
"""
from __future__ import annotations

import weakref
from math import isfinite

import numpy as np

from .._checks import as_inertia, as_matrix, as_positive, as_vector
from .._quadprog import RELAX, Inconsistent, NotPositiveDefinite, QPInfeasible, Workspace, solve_qp
from .limits import limits
from .program import Program
from .result import IDQPResult

__all__ = ["NotFinite", "FALLBACK", "Solver", "IDSolver", "TSIDSolver", "id_qp", "tsid_qp"]


class NotFinite(Exception):
    """The fast path met a non-finite number; the checked path names the argument."""


#: what the unchecked fast path may raise on bad input; the checked path then names the argument
FALLBACK = (TypeError, ValueError, AttributeError, IndexError, NotFinite)


def _nobody():
    return None


class Solver:
    """Per-call machinery of the ID and TSID programs: the limits' :class:`Program`, G, quadprog.

    ``keep``: results are kept by a caller while the arrays are refilled (a controller), so
    the latest result copies them before the next call overwrites them.
    ``factorized``: G is passed as its own inverse Cholesky factor (the identity of ID).
    """

    factorized = False

    def __init__(self, n, bounds, k_tau, dt, raise_on_infeasible, keep):
        self.n, self._n1, self._nn = n, (n,), (n, n)
        self.program = Program(limits(n, bounds, k_tau, dt))
        self.raise_on_infeasible = bool(raise_on_infeasible)
        self._keep = keep
        self._last = _nobody              # weak reference to the latest result
        self.G = np.eye(n)
        prog = self.program
        self._qp_args = (prog.qp_C, prog.qp_b, prog.meq, self.factorized)    # quadprog's arguments after G, g
        self._workspace = Workspace(n, prog.qp_C, prog.qp_b, prog.meq, self.factorized)
        self._b_finite = prog.b if prog.needs_v else None                   # b holds v, q: checked finite too

    def _release(self, v, q):
        """Check v, q shapes; the previous result gets its own copies before G, g, C, b and the
        workspace's multipliers and active set are overwritten."""
        prog = self.program
        if (prog.needs_v and v.shape != self._n1) or (prog.needs_q and q.shape != self._n1):
            raise ValueError("shape")
        prev = self._last()
        if prev is not None:
            prev._freeze()

    def _result(self, M, h, v, q, G, g, offset=None):
        """C, b for the state, then the :class:`IDQPResult` of the program; cost = 2 f + offset.

        tau = M x + h; raises :class:`NotFinite` if a NaN in M, h, g (or v, q) reached it (the
        checked path then names the argument).
        """
        prog, ws = self.program, self._workspace
        prog.update(M, h, v, q)
        try:
            x = ws.solve(G, g).copy()
        except ValueError:
            sol = self._relaxed(G, g)
            if sol is None:
                return IDQPResult("infeasible", prog)
            x, f, iters, lam, iact = sol
        else:                                 # lam, iact: the workspace's, copied by the result if kept (_freeze)
            f, iters, lam, iact = ws.obj[0], ws.iters[0], ws.lagr, ws.iact[: ws.nact[0]]
        tau = M.dot(x)
        tau += h
        b = self._b_finite
        if not (isfinite(tau.dot(tau)) and isfinite(f) and (b is None or isfinite(b.dot(b)))):
            raise NotFinite
        res = IDQPResult("optimal", prog, tau, x, iters, iact, (G, g, prog.CT, prog.b, lam[: prog.m]), f, offset)
        if self._keep:
            self._last = weakref.ref(res)
        return res

    def _relaxed(self, G, g):
        """quadprog raised: checked again, relaxed (:func:`tsidedu._quadprog.solve_qp`), or the error named."""
        try:
            x, f, _, iters, lam, iact = solve_qp(G, g, *self._qp_args)
        except (Inconsistent, NotPositiveDefinite) as exc:
            return self._failure(exc, G, g)
        return x, f, iters[0], lam, iact

    def _failure(self, exc, G, g):
        if not (self.program.finite() and np.isfinite(G).all() and np.isfinite(g).all()):
            raise NotFinite from None
        if isinstance(exc, NotPositiveDefinite):
            raise exc
        if self.raise_on_infeasible:
            raise QPInfeasible(self.infeasible_message())
        return None

    def infeasible_message(self):
        kinds = self.program.kinds()
        hint = ("; the naive position limits (Del Prete, Joint-Space Control, eq. (15)) ask for "
                "accelerations that the other limits cannot give" if "q" in kinds else "")
        return (f"the limits on {', '.join(kinds)} admit no acceleration at this state (quadprog: "
                f"constraints are inconsistent, also relaxed by {RELAX:g}){hint}")

    def state(self, M, h, v, q):
        """Checked (M, h, v, q) with messages that name the argument."""
        n = self.n
        M = as_matrix(M, "M", (n, n))
        h = as_vector(h, "h", n)
        if self.program.needs_v and v is None:
            raise ValueError("v is required with velocity or position limits (Del Prete, Joint-Space "
                             "Control, eqs. (13), (15))")
        if self.program.needs_q and q is None:
            raise ValueError("q is required with position limits (Del Prete, Joint-Space Control, eq. (15))")
        v = None if v is None else as_vector(v, "v", n)
        q = None if q is None else as_vector(q, "q", n)
        return M, h, v, q

    def solve(self, *args):
        """Fast path first; on a shape, type or NaN problem the checked path names the argument."""
        try:
            return self.fast(*args)
        except QPInfeasible:
            raise
        except FALLBACK:
            pass
        try:
            return self.fast(*self.checked(*args))
        except NotFinite:
            raise ValueError("the program overflowed: the model terms or the bounds are too large") from None


class IDSolver(Solver):
    """min ||a - a_des||^2 s.t. limits: G = I (its own Cholesky factor), g = a_des.

    ||a - a_des||^2 = 2 f + a_des.a_des; a_des itself when it meets every limit (:mod:`tsidedu.qp`):
    quadprog's routine returns it then after one pass, cheaper than a Python test of the limits.
    """

    factorized = True

    def fast(self, M, h, a_des, v=None, q=None):
        if a_des.shape != self._n1 or h.shape != self._n1 or M.shape != self._nn:
            raise ValueError("shape")
        self._release(v, q)
        return self._result(M, h, v, q, self.G, a_des.copy())

    def stepper(self):
        """``step(M, h, a_des, v, q) -> tau``: the program without a result, a policy's step, unchecked.

        The steps of :meth:`_result` written out flat over this solver's arrays (a closure: no
        attribute look-ups per step).  The workspace's ValueError
        (a reported inconsistency, an array it cannot take) and :class:`NotFinite` go to the caller,
        whose checked path re-solves the step through :meth:`solve` (the relaxed re-check, or the
        argument named).
        """
        G, b_finite, solve, update = self.G, self._b_finite, self._workspace.solve, self.program.update

        def step(M, h, a_des, v=None, q=None):
            update(M, h, v, q)
            tau = M.dot(solve(G, a_des))
            tau += h
            if not (isfinite(tau.dot(tau)) and (b_finite is None or isfinite(b_finite.dot(b_finite)))):
                raise NotFinite
            return tau
        return step

    def checked(self, M, h, a_des, v=None, q=None):
        M, h, v, q = self.state(M, h, v, q)
        return M, h, as_vector(a_des, "a_des", self.n), v, q


class TSIDSolver(Solver):
    """min w_task ||J a + dJv - xdd||^2 + w_posture ||a - a_post||^2 s.t. limits (MEE5114 Lecture 12, TSID).

    G = w_task J^T J + w_posture I, g = w_task J^T r + w_posture a_post with r = xdd - dJv;
    the cost is 2 f + w_task r.r + w_posture a_post.a_post.
    """

    def __init__(self, n, bounds, k_tau, dt, raise_on_infeasible, keep, w_task, w_posture):
        super().__init__(n, bounds, k_tau, dt, raise_on_infeasible, keep)
        self.w_task = as_positive(w_task, "w_task")
        self.w_posture = as_positive(w_posture, "w_posture", strict=False)
        self._wI = self.w_posture * np.eye(n)
        self.g = np.zeros(n)
        self._zero = np.zeros(n)

    def solve(self, *args):
        try:
            return super().solve(*args)
        except NotPositiveDefinite:
            raise ValueError(f"w_posture must be > 0 when the task Jacobian J has rank < n={self.n} "
                             f"(the program is then not strictly convex), got w_posture="
                             f"{self.w_posture}") from None

    def fast(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        w_t, w_p, G, g = self.w_task, self.w_posture, self.G, self.g
        a_p = self._zero if a_posture is None else a_posture
        if (M.shape != self._nn or h.shape != self._n1 or J.shape[1:] != self._n1
                or a_p.shape != self._n1 or dJv.shape != J.shape[:1] or xddot_des.shape != J.shape[:1]):
            raise ValueError("shape")
        self._release(v, q)
        r = xddot_des - dJv
        np.dot(J.T, J, out=G)
        G *= w_t
        G += self._wI
        np.dot(J.T, r, out=g)
        g *= w_t
        g += w_p * a_p
        return self._result(M, h, v, q, G, g, w_t * r.dot(r) + w_p * a_p.dot(a_p))

    def checked(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        M, h, v, q = self.state(M, h, v, q)
        J = as_matrix(J, "J")
        if J.shape[1] != self.n:
            raise ValueError(f"J must have n={self.n} columns, got shape {J.shape}")
        dJv = as_vector(dJv, "dJv", J.shape[0])
        xddot_des = as_vector(xddot_des, "xddot_des", J.shape[0])
        a_posture = None if a_posture is None else as_vector(a_posture, "a_posture", self.n)
        return M, h, J, dJv, xddot_des, a_posture, v, q


def id_qp(M, h, a_des, tau_min=None, tau_max=None, *, k_tau=None, i_min=None, i_max=None,
          v=None, v_min=None, v_max=None, q=None, q_min=None, q_max=None, dt=None,
          raise_on_infeasible=False):
    """Inverse-dynamics control as a least-squares program with limits (Del Prete, Joint-Space
    Control, eqs. (7)-(15)).

    minimise ||a - a_des||^2 over (a, tau) subject to M a + h = tau (eq. (9)) and, each
    only when given: tau_min <= tau <= tau_max (eq. (10)); i_min <= k_tau tau <= i_max
    (eqs. (11)-(12), k_tau > 0 per joint); v_min <= v + dt a <= v_max (eqs. (13)-(14));
    q_min <= q + dt v + dt^2/2 a <= q_max (eq. (15), "naive" position limits).  Without
    limits the solution is computed torque, tau = M a_des + h (eq. (8)), and so it is
    whenever a_des meets every limit.  tau is eliminated, so quadprog works on a alone
    (:mod:`tsidedu.qp`).  Bounds are scalars or n-vectors, +-inf meaning none; a lower
    bound equal to its upper one pins the joint (an equality: a passive joint has
    ``tau_min = tau_max = 0``).

    Returns an :class:`~tsidedu.qp.result.IDQPResult`; an infeasible program gives
    ``status="infeasible"`` and ``tau=None``, or raises :class:`QPInfeasible` if
    ``raise_on_infeasible``.

    >>> M, h = np.diag([2.0, 1.0]), np.array([1.0, 0.0])
    >>> id_qp(M, h, a_des=[1.0, 1.0]).tau                       # eq. (8): M a_des + h
    array([3., 1.])
    >>> res = id_qp(M, h, [1.0, 1.0], tau_min=-2.0, tau_max=2.0)
    >>> res.status, np.round(res.tau, 12), np.round(res.dv, 12)  # joint 1 saturates: a1 = (2 - 1)/2
    ('optimal', array([2., 1.]), array([0.5, 1. ]))
    >>> res.active["tau_max"], bool(res.kkt_residual < 1e-12)
    (array([ True, False]), True)
    >>> id_qp(M, h, [1.0, 1.0], tau_min=[0.0, -5.0], tau_max=[0.0, 5.0]).dv   # joint 0 passive
    array([-0.5,  1. ])
    >>> id_qp(M, h, [1.0, 1.0], 1.0, 2.0, q=[0.0, 0.0], v=[1.0, 0.0], q_max=0.0, dt=1e-3).status
    'infeasible'
    """
    n = as_matrix(M, "M").shape[0]
    M = as_inertia(M, "M", n)
    bounds = dict(tau_min=tau_min, tau_max=tau_max, i_min=i_min, i_max=i_max, v_min=v_min,
                  v_max=v_max, q_min=q_min, q_max=q_max)
    return IDSolver(n, bounds, k_tau, dt, raise_on_infeasible, keep=False).solve(M, h, a_des, v, q)


def tsid_qp(M, h, J, dJv, xddot_des, a_posture=None, tau_min=None, tau_max=None, *, w_task=1.0,
            w_posture=1e-3, k_tau=None, i_min=None, i_max=None, v=None, v_min=None, v_max=None,
            q=None, q_min=None, q_max=None, dt=None, raise_on_infeasible=False):
    """Task-space inverse dynamics as a QP (MEE5114 Lecture 12, eq. (8) and its "SID" form).

    minimise  w_task ||J a + dJv - xddot_des||^2 + w_posture ||a - a_posture||^2
    subject to M a + h = tau and the limits of :func:`id_qp` (Del Prete, Joint-Space
    Control, eqs. (10)-(15); equal bounds pin a joint there too).

    The task x'' = J a + J' v (``dJv`` = J' v) tracks ``xddot_des``; the posture term
    (``a_posture`` defaults to 0, i.e. least acceleration) makes the program strictly
    convex when J has fewer rows than joints (the UR5 with a 3-D position task).  With
    a square invertible J and ``w_posture=0`` the solution is a = J^-1 (xddot_des - dJv),
    tau = M a + h, the task-space inverse dynamics of the lecture.  Same result type and
    limit arguments as :func:`id_qp`.

    >>> M, h, J = np.eye(2), np.zeros(2), np.array([[1.0, 1.0], [0.0, 1.0]])
    >>> res = tsid_qp(M, h, J, dJv=[0.0, 0.0], xddot_des=[3.0, 1.0], w_posture=0.0)
    >>> np.round(res.dv, 12)                       # J^-1 xddot_des
    array([2., 1.])
    >>> res = tsid_qp(M, h, J, [0.0, 0.0], [3.0, 1.0], tau_min=-1.5, tau_max=1.5, w_posture=0.0)
    >>> np.round(res.tau, 6), res.active["tau_max"]      # a1 capped, a2 = (1.5 + 1) / 2
    (array([1.5 , 1.25]), array([ True, False]))
    """
    n = as_matrix(M, "M").shape[0]
    M = as_inertia(M, "M", n)
    bounds = dict(tau_min=tau_min, tau_max=tau_max, i_min=i_min, i_max=i_max, v_min=v_min,
                  v_max=v_max, q_min=q_min, q_max=q_max)
    solver = TSIDSolver(n, bounds, k_tau, dt, raise_on_infeasible, False, w_task, w_posture)
    return solver.solve(M, h, J, dJv, xddot_des, a_posture, v, q)
