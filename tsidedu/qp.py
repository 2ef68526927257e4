"""Inverse dynamics with limits as a least-squares program, solved by quadprog.

Del Prete, *Joint-Space Control* (Optimization-based Robot Control, Univ. of Trento),
eqs. (7)-(15): the computed-torque law is the solution of

    minimise_{a, tau} ||a - a_des||^2   subject to   M a + h = tau                  (7), (9)

and the program takes the limits a closed-form law cannot: torque (10), motor current
i = k_tau tau (11)-(12), joint velocity after one step v + dt a (13)-(14) and the naive
joint position after one step q + dt v + dt^2/2 a (15), which, as the slide warns, asks
for accelerations that torque limits often cannot give: the program is then infeasible.
*MEE5114 Advanced Control for Robotics, Lecture 12: Robot Motion Control* adds the
task: task-space inverse dynamics (TSID, its eq. (8) and the "SID" form after it) and
velocity-resolved differential IK (its eq. (3)).

Formulation.  The torque is eliminated, tau = M a + h, so the decision variable is the
acceleration a alone (n unknowns): every bound on tau, i, v+ or q+ is a linear
constraint on a, the Hessian is the identity (ID) or w_task J^T J + w_posture I (TSID),
strictly convex as quadprog's dual active-set method (Goldfarb-Idnani) requires.
Keeping (a, tau) with the equality would double the unknowns and leave a Hessian that
is singular in tau.  quadprog solves

    minimise 1/2 x^T G x - g^T x   subject to   C^T x = b (first meq columns),  C^T x >= b

so ||a - a_des||^2 = 2 (1/2 a^T a - a_des^T a) + const gives G = I, g = a_des.  Each
finite bound is one column of C (a lower bound as is, an upper one negated).  Torque
and current bounds act on the same quantity tau_j = M_j a + h_j (row j of M): per side
the tighter of tau_min and i_min / k_tau (tau_max, i_max / k_tau) is kept.  Velocity
and position bounds are bounds on a_j (divided by dt and dt^2/2), which keeps all
columns of C of comparable size.

Equal bounds.  A lower and an upper bound that are equal (a passive joint, tau_min =
tau_max = 0; i_min = i_max; a locked joint, v_min = v_max; q_min = q_max) pin one
linear function of a.  They become one equality column, among quadprog's first ``meq``,
never two opposite inequalities: a dual active-set method that has added one of those
sees the other violated by rounding and linearly dependent on its active set, and
reports the constraints inconsistent although they are not.

Tolerance.  Bounds can still meet at one state through different limits (a velocity
against a position bound on one joint, several bounds through one vertex, more
equalities than joints that agree); a reported inconsistency is therefore checked once
more with every inequality relaxed by ``RELAX (1 + |b|)`` and every equality widened to
a band of that half-width.  A program infeasible by less than that is solved to that
tolerance; one infeasible by more is ``status="infeasible"`` (or :class:`QPInfeasible`).

The unconstrained optimum (ID).  With G = I the unconstrained minimiser is a_des.  If
a_des meets every limit, it is the solution: ||a - a_des||^2 >= 0 = ||a_des - a_des||^2
for every a, so a_des minimises the cost over all accelerations, hence over the feasible
set that contains it, and strict convexity makes the minimiser unique; the KKT
conditions below hold with every multiplier zero.  The program then returns tau =
M a_des + h (computed torque, eq. (8)) without calling quadprog (``iterations == 0``);
:class:`IDQPController` skips the test for ``SHORTCUT_EVERY`` steps after it failed.

KKT residual.  With quadprog's multipliers lambda (one per column of C) the optimality
conditions are: stationarity G x - g - C lambda = 0, primal feasibility (C^T x - b = 0
on the equality columns, >= 0 on the others), dual feasibility lambda >= 0 and
complementarity lambda_i (C^T x - b)_i = 0 on the inequality columns.
``kkt_residual`` is the largest violation of the four (infinity norms), in the units of
the program as posed (N m for torque and current columns, rad/s^2 for velocity and
position columns and for stationarity).
"""
from __future__ import annotations

import math
import weakref

import numpy as np
import quadprog

from ._checks import as_gain, as_inertia, as_matrix, as_positive, as_robot, as_vector

__all__ = ["BOUNDS", "RELAX", "SHORTCUT_EVERY", "QPInfeasible", "IDQPResult", "id_qp", "IDQPController", "tsid_qp",
           "TSIDController", "diff_ik"]

#: the bounds of Del Prete, Joint-Space Control, eqs. (10)-(15)
BOUNDS = ("tau_min", "tau_max", "i_min", "i_max", "v_min", "v_max", "q_min", "q_max")

#: relative slack with which a reported inconsistency is checked again (module docstring)
RELAX = 1e-9

_smallest = np.minimum.reduce          # the ufunc method: ndarray.min adds a Python-level wrapper

#: a controller whose a_des failed the shortcut test tries it again this many steps later
SHORTCUT_EVERY = 8


class QPInfeasible(ValueError):
    """The limits admit no acceleration (e.g. naive position limits against torque limits,
    Del Prete, Joint-Space Control, eq. (15))."""


class _NotFinite(Exception):
    """Internal: the fast path met a non-finite number; the checked path names the argument."""


class _Inconsistent(Exception):
    """Internal: quadprog found no feasible point, also with the inequalities relaxed by RELAX."""


class _NotPositiveDefinite(Exception):
    """Internal: quadprog found G not positive definite (TSID with w_posture = 0 and rank(J) < n)."""


def _quadprog(G, g, C=None, b=None, meq=0, factorized=False):
    """``quadprog.solve_qp``; a reported inconsistency is checked again with every constraint relaxed.

    The check solves the program with each inequality relaxed by ``RELAX (1 + |b|)`` and
    each equality widened to a band of that half-width (two inequalities), so that bounds
    which meet (or equalities that repeat each other) by rounding only are no longer
    degenerate.  Raises :class:`_Inconsistent` (no feasible point within the tolerance) or
    :class:`_NotPositiveDefinite`, never quadprog's own ``ValueError``.
    """
    try:
        return quadprog.solve_qp(G, g, C, b, meq, factorized)
    except ValueError as exc:
        if "positive definite" in str(exc):
            raise _NotPositiveDefinite from None
        if "inconsistent" not in str(exc):       # a dtype the fast path let through: it falls back
            raise
    C2 = np.hstack([C[:, :meq], -C[:, :meq], C[:, meq:]])
    b2 = np.concatenate([b[:meq], -b[:meq], b[meq:]])
    b2 -= RELAX * (1.0 + np.abs(b2))
    try:
        x, f, xu, iters, lam2, iact2 = quadprog.solve_qp(G, g, C2, b2, 0, factorized)
    except ValueError:
        raise _Inconsistent from None
    lam = np.concatenate([lam2[:meq] - lam2[meq: 2 * meq], lam2[2 * meq:]])   # back to the columns of C
    iact = np.unique(np.where(iact2 > meq, iact2 - meq, iact2))                # a band is its equality
    return x, f, xu, iters, lam, iact


# -- the limits ---------------------------------------------------------------------------------
def _per_joint(x, name, n):
    """A finite n-vector; a scalar is broadcast to every joint."""
    return as_vector(np.full(n, x) if np.ndim(x) == 0 else x, name, n)


def _bound(x, name, n, side):
    """A bound as an n-vector (a scalar is broadcast); +-inf means no bound, NaN is an error."""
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


def _limits(n, bounds, k_tau, dt):
    """Checked bounds dict (all eight names), k_tau vector and dt of the program."""
    lim = {name: _bound(bounds.get(name), name, n, name[-3:]) for name in BOUNDS}
    for kind in ("tau", "i", "v", "q"):
        lo, hi = lim[f"{kind}_min"], lim[f"{kind}_max"]
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            j = bad[0]
            raise ValueError(f"{kind}_min must be <= {kind}_max, got {kind}_min[{j}]={lo[j]} > "
                             f"{kind}_max[{j}]={hi[j]}")
    has = {kind: bool(np.isfinite(lim[f"{kind}_min"]).any() or np.isfinite(lim[f"{kind}_max"]).any())
           for kind in ("i", "v", "q")}
    if has["i"]:
        if k_tau is None:
            raise ValueError("k_tau (current per torque, i = k_tau tau, Del Prete, Joint-Space Control, "
                             "eq. (11)) is required with i_min/i_max")
        k_tau = _per_joint(k_tau, "k_tau", n)
        if np.any(k_tau <= 0.0):
            raise ValueError(f"k_tau must be > 0 on every joint, got {k_tau}")
    if has["v"] or has["q"]:
        if dt is None:
            raise ValueError("dt (the control period) is required with velocity or position limits")
        dt = as_positive(dt, "dt")
    return lim, k_tau, dt, has


def _torque_sides(lim, k_tau):
    """Per joint and side, the tighter of the torque and current bounds on tau_j, and its names.

    Returns ``{"min": (values, names), "max": (values, names)}``; ``names[j]`` lists the
    bounds that equal the kept value (both on a tie).
    """
    sides = {}
    for side, tighter in (("min", np.maximum), ("max", np.minimum)):
        tau = lim[f"tau_{side}"]
        cur = lim[f"i_{side}"] if k_tau is None else lim[f"i_{side}"] / k_tau    # +-inf: no bound
        value = tighter(tau, cur)
        names = [tuple(name for name, x in ((f"tau_{side}", tau[j]), (f"i_{side}", cur[j]))
                       if x == value[j]) for j in range(tau.size)]
        sides[side] = value, names
    return sides


class _Program:
    """The limits of Del Prete, Joint-Space Control, eqs. (10)-(15) as quadprog's C^T a (=, >=) b.

    Column r of C reads s_r f_r(a) >= s_r bound_r (s = +1 for a lower bound or an
    equality, -1 for an upper bound), f_r = tau_j = M_j a + h_j for a torque or current
    bound, f_r = a_j for a velocity or position bound (those divided by dt, dt^2/2).
    The columns are ordered [pinned a_j, pinned tau_j | torque inequalities, a_j
    inequalities]: the first ``meq`` are equalities, the torque columns are contiguous.
    Per step two products refill them in place: the torque rows of C^T are P M (P a
    signed selection of rows) and b = c - Z z with z = (h, v, q) stacked.
    """

    def __init__(self, n, bounds, k_tau=None, dt=None):
        lim, k_tau, dt, has = _limits(n, bounds, k_tau, dt)
        self.n, self.dt = n, dt
        self.needs_v, self.needs_q = has["v"] or has["q"], has["q"]
        sides = _torque_sides(lim, k_tau)
        (t_lo, lo_names), (t_hi, hi_names) = sides["min"], sides["max"]
        t_pin = np.isfinite(t_lo) & (t_lo == t_hi)
        rows = {"a_eq": [], "tau_eq": [], "tau": [], "a": []}     # (labels, joint, sign, value, kind)
        for j in np.flatnonzero(t_pin):
            rows["tau_eq"].append((lo_names[j] + hi_names[j], j, 1.0, t_lo[j], "tau"))
        for sign, value, names in ((1.0, t_lo, lo_names), (-1.0, t_hi, hi_names)):
            for j in np.flatnonzero(np.isfinite(value) & ~t_pin):
                rows["tau"].append((names[j], j, sign, value[j], "tau"))
        for kind in ("v", "q"):
            lo, hi = lim[f"{kind}_min"], lim[f"{kind}_max"]
            pin = np.isfinite(lo) & (lo == hi)
            for j in np.flatnonzero(pin):
                rows["a_eq"].append(((f"{kind}_min", f"{kind}_max"), j, 1.0, lo[j], kind))
            for side, sign, value in (("min", 1.0, lo), ("max", -1.0, hi)):
                for j in np.flatnonzero(np.isfinite(value) & ~pin):
                    rows["a"].append(((f"{kind}_{side}",), j, sign, value[j], kind))
        order = rows["a_eq"] + rows["tau_eq"] + rows["tau"] + rows["a"]
        self.meq = len(rows["a_eq"]) + len(rows["tau_eq"])
        self.m = m = len(order)
        self.labels = [labels for labels, *_ in order]
        self.joints = np.array([j for _, j, *_ in order], dtype=int)
        t0 = len(rows["a_eq"])
        self.k = k = len(rows["tau_eq"]) + len(rows["tau"])
        width = n * (1 + self.needs_v + self.needs_q)            # z = (h, v, q) as needed
        self.CT, self.b, self.c = np.zeros((m, n)), np.zeros(m), np.zeros(m)
        self.P, self.Z = np.zeros((k, n)), np.zeros((m, width))
        for r, (_, j, s, value, kind) in enumerate(order):
            if kind == "tau":                 # s (M_j a + h_j) >= s value
                self.P[r - t0, j], self.Z[r, j], self.c[r] = s, s, s * value
            elif kind == "v":                 # s a_j >= s (v_b - v_j) / dt              (eq. (13))
                self.CT[r, j], self.Z[r, n + j], self.c[r] = s, s / dt, s * value / dt
            else:                             # s a_j >= s (q_b - q_j - dt v_j) 2 / dt^2  (eq. (15))
                self.CT[r, j], self.Z[r, n + j], self.c[r] = s, 2.0 * s / dt, 2.0 * s * value / dt**2
                self.Z[r, 2 * n + j] = 2.0 * s / dt**2
        self._CT_tau = self.CT[t0: t0 + k]
        self._z = np.zeros(width) if self.needs_v else None
        self.C = self.CT.T                    # quadprog's C (F-ordered view), None if m = 0
        self.qp_C, self.qp_b = (self.C, self.b) if m else (None, None)
        self.lam0, self._slack = np.zeros(m), np.zeros(m)

    def update(self, M, h, v, q):
        """Fill C and b in place for the state (M, h, v, q) (unchecked: numpy raises on bad shapes)."""
        if self.k:
            np.dot(self.P, M, out=self._CT_tau)
        if self.m:
            z, n = self._z, self.n
            if z is None:
                z = h
            else:
                z[:n], z[n: 2 * n] = h, v
                if self.needs_q:
                    z[2 * n:] = q
            np.dot(self.Z, z, out=self.b)
            np.subtract(self.c, self.b, out=self.b)

    def admits(self, a):
        """True if ``a`` meets every limit as filled by :meth:`update` (exactly on the equalities)."""
        s = self._slack
        if s.size:
            np.dot(self.CT, a, out=s)
            np.subtract(s, self.b, out=s)
            return _smallest(s) >= 0.0 and not (self.meq and s[: self.meq].any())
        return True

    def finite(self):
        return bool(np.isfinite(self.b).all() and np.isfinite(self.CT).all())

    def kinds(self):
        """The kinds of limit ("tau", "i", "v", "q") with at least one finite bound."""
        return sorted({name[:-4] for labels in self.labels for name in labels})


class IDQPResult:
    """Solution of the ID / TSID program.

    ``status`` is ``"optimal"`` or ``"infeasible"``; when infeasible ``tau``, ``dv``,
    ``cost`` and ``kkt_residual`` are None (never a made-up torque).  ``dv`` is the
    acceleration, ``cost`` the objective at the solution (to rounding), ``iterations``
    quadprog's count (0 when the unconstrained optimum met every limit and quadprog was
    not called, module docstring).  ``active`` maps each name of ``BOUNDS`` ("tau_min",
    "tau_max", "i_min", ... "q_max") to a boolean array over the joints: True where that
    bound holds with equality as a constraint of the solution (in quadprog's final
    active set, or pinning the joint together with its opposite bound).
    ``kkt_residual`` is defined in the module docstring.  ``active``, ``cost`` and
    ``kkt_residual`` are computed on first access (a control loop that only needs
    ``tau`` does not pay for them).
    """

    __slots__ = ("status", "tau", "dv", "_program", "_iact", "_iters", "_qp", "_f", "_offset",
                 "_active", "_cost", "_kkt", "__weakref__")

    def __init__(self, status, program, tau=None, dv=None, iters=None, iact=None, qp=None, f=None,
                 offset=None):
        self.status, self.tau, self.dv, self._program = status, tau, dv, program
        self._iters, self._iact = iters, iact       # quadprog's counts; active columns, 1-based
        self._qp = qp                               # (G, g, C^T, b, lambda) as solved, or None
        self._f, self._offset = f, offset           # cost = 2 f + offset (f None: from G, g; offset None: g.g)
        self._active = self._cost = self._kkt = None

    def __repr__(self):
        pairs = [(name, int(j)) for name, on in self.active.items() for j in np.flatnonzero(on)]
        return (f"IDQPResult(status={self.status!r}, tau={self.tau!r}, dv={self.dv!r}, "
                f"cost={self.cost!r}, active={pairs}, kkt_residual={self.kkt_residual!r})")

    def _freeze(self):
        """Keep copies of the arrays a controller is about to overwrite (called by it)."""
        if self._qp is not None and (self._kkt is None or self._cost is None):
            self._qp = tuple(a.copy() for a in self._qp)

    @property
    def iterations(self):
        return 0 if self._iters is None else int(self._iters[0])

    @property
    def active(self):
        if self._active is None:
            prog = self._program
            act = {name: np.zeros(prog.n, dtype=bool) for name in BOUNDS}
            if self.status == "optimal":
                cols = set(range(prog.meq)) | set(() if self._iact is None else self._iact - 1)
                for r in cols:
                    for name in prog.labels[r]:
                        act[name][prog.joints[r]] = True
            self._active = act
        return self._active

    @property
    def cost(self):
        if self._cost is None and self._qp is not None:
            G, g = self._qp[:2]
            f = 0.5 * self.dv.dot(G @ self.dv) - g.dot(self.dv) if self._f is None else self._f
            self._cost = max(0.0, 2.0 * f + (g @ g if self._offset is None else self._offset))
        return self._cost

    @property
    def kkt_residual(self):
        if self._kkt is None and self._qp is not None:
            G, g, CT, b, lam = self._qp
            meq, x = self._program.meq, self.dv
            stationarity = G @ x - g - CT.T @ lam
            slack = CT @ x - b
            self._kkt = float(max(np.abs(stationarity).max(initial=0.0), np.abs(slack[:meq]).max(initial=0.0),
                                  (-slack[meq:]).max(initial=0.0), (-lam[meq:]).max(initial=0.0),
                                  np.abs(lam[meq:] * slack[meq:]).max(initial=0.0)))
        return self._kkt


def _nobody():
    return None


#: what the unchecked fast path may raise on bad input; the checked path then names the argument
_FALLBACK = (TypeError, ValueError, AttributeError, IndexError, _NotFinite)


class _Solver:
    """Per-step machinery shared by the ID and TSID programs (quadprog arrays G, C, b kept).

    ``factorized``: G is passed as its own inverse Cholesky factor (the identity of ID).
    """

    factorized = False

    def __init__(self, n, bounds, k_tau, dt, raise_on_infeasible, copy):
        self.n, self._n1, self._nn = n, (n,), (n, n)
        self.program = _Program(n, bounds, k_tau, dt)
        self.raise_on_infeasible = bool(raise_on_infeasible)
        self._copy = copy                 # a controller reuses its arrays: results copy them in time
        self._last = _nobody              # weak reference to the latest result
        self._test_in = 0                 # steps until a_des is tested against the limits (ID)
        self.G = np.eye(n)

    def _release(self, v, q):
        """Check v, q shapes; the previous result gets its own copies before G, g, C, b are overwritten."""
        prog = self.program
        if (prog.needs_v and v.shape != self._n1) or (prog.needs_q and q.shape != self._n1):
            raise ValueError("shape")
        prev = self._last()
        if prev is not None:
            prev._freeze()

    def _shortcut(self, g):
        """True if g, the unconstrained optimum, meets every limit (then it is the solution).

        Tested every step while it passes; after a failure again ``SHORTCUT_EVERY`` steps
        later, so that a phase of active limits does not pay for a test that fails.
        """
        if self._test_in:
            self._test_in -= 1
            return False
        if self.program.admits(g):
            return True
        self._test_in = SHORTCUT_EVERY - 1
        return False

    def _result(self, M, h, v, q, G, g, offset=None, unconstrained=False):
        """Update C, b; the solution (``unconstrained``: g itself if :meth:`_shortcut` says so); the result.

        cost = 2 f + offset, f the objective 1/2 x^T G x - g^T x.
        """
        prog = self.program
        prog.update(M, h, v, q)
        if unconstrained and self._shortcut(g):
            x, f, iters, lam, iact = g, None, None, prog.lam0, None
        else:
            try:
                x, f, _, iters, lam, iact = quadprog.solve_qp(G, g, prog.qp_C, prog.qp_b, prog.meq,
                                                              self.factorized)
            except ValueError:                 # checked again, relaxed, or the error named
                try:
                    x, f, _, iters, lam, iact = _quadprog(G, g, prog.qp_C, prog.qp_b, prog.meq,
                                                          self.factorized)
                except (_Inconsistent, _NotPositiveDefinite) as exc:
                    return self._failure(exc, G, g)
        tau = M.dot(x)
        tau += h
        if not (math.isfinite(tau.dot(tau)) and (f is None or math.isfinite(f))     # NaN in M, h, g
                and (not prog.needs_v or math.isfinite(prog.b.dot(prog.b)))):      # NaN in v, q
            raise _NotFinite
        res = IDQPResult("optimal", prog, tau, x, iters, iact,
                         (G, g, prog.CT, prog.b, lam if prog.m else lam[:0]), f, offset)
        if self._copy:
            self._last = weakref.ref(res)
        return res

    def _failure(self, exc, G, g):
        if not (self.program.finite() and np.isfinite(G).all() and np.isfinite(g).all()):
            raise _NotFinite from None
        if isinstance(exc, _NotPositiveDefinite):
            raise exc
        if self.raise_on_infeasible:
            raise QPInfeasible(self.infeasible_message())
        return IDQPResult("infeasible", self.program)

    def infeasible_message(self):
        kinds = self.program.kinds()
        hint = ("; the naive position limits (Del Prete, Joint-Space Control, eq. (15)) ask for "
                "accelerations that the other limits cannot give" if "q" in kinds else "")
        return (f"the limits on {', '.join(kinds)} admit no acceleration at this state (quadprog: "
                f"constraints are inconsistent, also relaxed by {RELAX:g}){hint}")

    def _state(self, M, h, v, q):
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
            return self._fast(*args)
        except QPInfeasible:
            raise
        except _FALLBACK:
            pass
        try:
            return self._fast(*self._checked(*args))
        except _NotFinite:
            raise ValueError("the program overflowed: the model terms or the bounds are too large") from None


# -- joint-space ID ----------------------------------------------------------------------------
class _IDSolver(_Solver):
    """min ||a - a_des||^2 s.t. limits: G = I (its own Cholesky factor), g = a_des.

    ||a - a_des||^2 = 2 f + a_des.a_des; a_des itself when it meets every limit (module docstring).
    """

    factorized = True

    def _fast(self, M, h, a_des, v=None, q=None):
        if a_des.shape != self._n1 or h.shape != self._n1 or M.shape != self._nn:
            raise ValueError("shape")
        self._release(v, q)
        return self._result(M, h, v, q, self.G, a_des.copy(), unconstrained=True)

    def _checked(self, M, h, a_des, v=None, q=None):
        M, h, v, q = self._state(M, h, v, q)
        return M, h, as_vector(a_des, "a_des", self.n), v, q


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
    (module docstring).  Bounds are scalars or n-vectors, +-inf meaning none; a lower
    bound equal to its upper one pins the joint (an equality: a passive joint has
    ``tau_min = tau_max = 0``).

    Returns an :class:`IDQPResult`; an infeasible program gives ``status="infeasible"``
    and ``tau=None``, or raises :class:`QPInfeasible` if ``raise_on_infeasible``.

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
    return _IDSolver(n, bounds, k_tau, dt, raise_on_infeasible, copy=False).solve(M, h, a_des, v, q)


def _reference(reference, n, dt, name="reference"):
    """r(t) -> (x, xd, xdd) from a constant set point or a callable trajectory.

    A callable with a ``duration`` (every :mod:`tsidedu.trajectory` object) is sampled
    once on the grid k dt, k dt <= duration, when ``dt`` is given: the simulator asks
    for exactly those times, so the per-step cost is a lookup (evaluating a trajectory
    costs tens of microseconds).  Other times are evaluated on the fly.
    """
    dt = None if dt is None else as_positive(dt, "dt")
    if not callable(reference):
        x = as_vector(reference, name, n)
        zero = np.zeros(n)
        return lambda t: (x, zero, zero)
    duration = getattr(reference, "duration", None)
    if dt is None or duration is None:
        return reference
    grid = np.arange(int(math.floor(duration / dt + 1e-9)) + 1) * dt
    X, XD, XDD = (np.asarray(a, dtype=float).reshape(grid.size, n) for a in reference(grid))

    def sampled(t):
        k = int(t / dt + 0.5)
        if 0 <= k < grid.size and grid[k] == t:
            return X[k], XD[k], XDD[k]
        return reference(t)
    return sampled


class _Controller:
    """What the ID and TSID controllers share: the solver, its arrays, the robot's model terms."""

    def __init__(self, robot, solver):
        self.robot, self._solver = robot, solver
        self.G, self.C, self.b = solver.G, solver.program.C, solver.program.b
        self._terms = robot.dynamics              # (q, v) -> (M, h), unchecked

    def _checked_state(self, q, v):
        q, v = as_vector(q, "q", self.robot.nq), as_vector(v, "v", self.robot.nv)
        return q, v, *self._terms(q, v)

    def _policy(self, step, record):
        """(t, q, v) -> tau from ``step(t, q, v) -> result``; ``policy.results`` if ``record``."""
        results = []

        def policy(t, q, v):
            res = step(t, q, v)
            if record:
                results.append((t, res))
            if res.tau is None:
                raise QPInfeasible(f"at t={t:.6g} s: {self._solver.infeasible_message()}")
            return res.tau
        policy.results = results
        return policy


class IDQPController(_Controller):
    """The ID program of :func:`id_qp` for one robot, built once, solved every control step.

    The limits are fixed at construction (same arguments as :func:`id_qp`); quadprog's
    arrays ``G`` (the identity), ``C`` and ``b`` are allocated once and updated in place
    each step (the linear term is a_des itself); quadprog is called once, and not at all
    when a_des meets every limit (computed torque is then the optimum, module
    docstring).  That test runs every step while it passes and, once it fails, again
    ``SHORTCUT_EVERY`` steps later (in between quadprog is called, with the same
    answer).  Results equal :func:`id_qp` on the same data.

    * ``solve(M, h, a_des, v=None, q=None)``: the program for given model terms;
    * ``__call__(q, v, a_des)``: M(q), h(q, v) from ``robot.dynamics``, then ``solve``;
    * ``policy(reference, Kp, Kd, dt=None)``: ``(t, q, v) -> tau`` for
      :func:`tsidedu.sim.simulate`, a_des = a_ref - Kd (v - v_ref) - Kp (q - q_ref)
      (Del Prete, Joint-Space Control, eq. (2)).

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> ctrl = IDQPController(arm, tau_min=-100.0, tau_max=100.0)
    >>> res = ctrl([0.0, 0.0], [0.0, 0.0], a_des=[0.0, 0.0])   # holding it needs [288, 71] N m
    >>> np.round(res.tau, 2), res.active["tau_max"]   # not the clipped [100, 71.24]: least ||a||
    (array([100.  ,  11.58]), array([ True, False]))
    """

    def __init__(self, robot, tau_min=None, tau_max=None, *, k_tau=None, i_min=None, i_max=None,
                 v_min=None, v_max=None, q_min=None, q_max=None, dt=None, raise_on_infeasible=False):
        bounds = dict(tau_min=tau_min, tau_max=tau_max, i_min=i_min, i_max=i_max, v_min=v_min,
                      v_max=v_max, q_min=q_min, q_max=q_max)
        n = as_robot(robot).nv
        super().__init__(robot, _IDSolver(n, bounds, k_tau, dt, raise_on_infeasible, copy=True))

    def solve(self, M, h, a_des, v=None, q=None):
        """Solve the program for the model terms M, h (and the state v, q if limits need it).

        Shapes, types and NaN are checked (on a failure of the fast path); M is not checked
        for symmetry or positive definiteness here (:func:`id_qp` checks it).
        """
        return self._solver.solve(M, h, a_des, v, q)

    def __call__(self, q, v, a_des):
        """The program at the state (q, v): M(q) and h(q, v) from the robot, then :meth:`solve`.

        Hot path, q and v are not checked up front: a wrong type, size or a NaN makes the fast
        path fail and the checked path name the argument, except a q longer than ``robot.nq``
        that the closed-form model can still index (the 2R reads q[0] and q[1] only).
        """
        try:
            M, h = self._terms(q, v)
            return self._solver._fast(M, h, a_des, v, q)
        except QPInfeasible:
            raise
        except _FALLBACK:
            q, v, M, h = self._checked_state(q, v)
            return self.solve(M, h, a_des, v, q)

    def policy(self, reference, Kp, Kd, dt=None, record=False):
        """Simulation policy: joint PD on ``reference`` (set point or ``t -> (q, v, a)``) through the QP.

        ``dt`` (the simulation step) lets a trajectory be sampled once (see ``_reference``);
        ``record=True`` keeps every ``(t, result)`` in ``policy.results``.  Raises
        :class:`QPInfeasible` at the first infeasible step: a simulator needs a torque.
        """
        n = self.robot.nv
        ref = _reference(reference, n, dt)
        Kp, Kd = as_gain(Kp, "Kp", n), as_gain(Kd, "Kd", n)

        def step(t, q, v):
            q_r, v_r, a_r = ref(t)
            return self(q, v, a_r - Kd.dot(v - v_r) - Kp.dot(q - q_r))
        return self._policy(step, record)


# -- task-space ID (TSID) ----------------------------------------------------------------------
class _TSIDSolver(_Solver):
    """min w_task ||J a + dJv - xdd||^2 + w_posture ||a - a_post||^2 s.t. limits (MEE5114 Lecture 12, TSID).

    G = w_task J^T J + w_posture I, g = w_task J^T r + w_posture a_post with r = xdd - dJv;
    the cost is 2 f + w_task r.r + w_posture a_post.a_post.
    """

    def __init__(self, n, bounds, k_tau, dt, raise_on_infeasible, copy, w_task, w_posture):
        super().__init__(n, bounds, k_tau, dt, raise_on_infeasible, copy)
        self.w_task = as_positive(w_task, "w_task")
        self.w_posture = as_positive(w_posture, "w_posture", strict=False)
        self._wI = self.w_posture * np.eye(n)
        self.g = np.zeros(n)
        self._zero = np.zeros(n)

    def solve(self, *args):
        try:
            return super().solve(*args)
        except _NotPositiveDefinite:
            raise ValueError(f"w_posture must be > 0 when the task Jacobian J has rank < n={self.n} "
                             f"(the program is then not strictly convex), got w_posture="
                             f"{self.w_posture}") from None

    def _fast(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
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

    def _checked(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        M, h, v, q = self._state(M, h, v, q)
        J = as_matrix(J, "J")
        if J.shape[1] != self.n:
            raise ValueError(f"J must have n={self.n} columns, got shape {J.shape}")
        dJv = as_vector(dJv, "dJv", J.shape[0])
        xddot_des = as_vector(xddot_des, "xddot_des", J.shape[0])
        a_posture = None if a_posture is None else as_vector(a_posture, "a_posture", self.n)
        return M, h, J, dJv, xddot_des, a_posture, v, q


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
    solver = _TSIDSolver(n, bounds, k_tau, dt, raise_on_infeasible, False, w_task, w_posture)
    return solver.solve(M, h, J, dJv, xddot_des, a_posture, v, q)


class TSIDController(_Controller):
    """The TSID program of :func:`tsid_qp` on the robot's tip position, built once, solved every step.

    The task is the tip position (``robot.jacobian``, ``robot.dJv``:
    2-D for the 2R, 3-D for a PinRobot).  Arrays ``G``, ``g``, ``C``, ``b`` are
    allocated once and updated in place; results equal :func:`tsid_qp`.

    * ``solve(M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None)``;
    * ``__call__(q, v, xddot_des, a_posture=None)``: model terms from the robot;
    * ``policy(reference, Kp, Kd, q_posture=None, Kp_posture=100, Kd_posture=20, dt=None)``:
      ``(t, q, v) -> tau`` with xddot_des = p''_ref - Kd (J v - p'_ref) - Kp (p - p_ref) and
      a_posture = -Kp_posture (q - q_posture) - Kd_posture v (only damping if q_posture is None).

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> ctrl = TSIDController(arm, w_posture=0.0)
    >>> q, v = np.array([0.3, 1.2]), np.zeros(2)
    >>> res = ctrl(q, v, xddot_des=[1.0, 0.0])
    >>> np.round(arm.jacobian(q) @ res.dv + arm.dJv(q, v), 9) + 0.0
    array([1., 0.])
    """

    def __init__(self, robot, tau_min=None, tau_max=None, *, w_task=1.0, w_posture=1e-3, k_tau=None,
                 i_min=None, i_max=None, v_min=None, v_max=None, q_min=None, q_max=None, dt=None,
                 raise_on_infeasible=False):
        bounds = dict(tau_min=tau_min, tau_max=tau_max, i_min=i_min, i_max=i_max, v_min=v_min,
                      v_max=v_max, q_min=q_min, q_max=q_max)
        n = as_robot(robot).nv
        super().__init__(robot, _TSIDSolver(n, bounds, k_tau, dt, raise_on_infeasible, True,
                                            w_task, w_posture))
        self.g = self._solver.g

    def solve(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        """Solve the program for given model and task terms (M not checked for definiteness: :func:`tsid_qp`)."""
        return self._solver.solve(M, h, J, dJv, xddot_des, a_posture, v, q)

    def _step(self, q, v, task, a_posture):
        """Model and task terms at (q, v) (checked), then the program; ``task(J)`` gives xddot_des."""
        q, v, M, h = self._checked_state(q, v)
        J = self.robot.jacobian(q)
        return self.solve(M, h, J, self.robot.dJv(q, v), task(J), a_posture, v, q)

    def __call__(self, q, v, xddot_des, a_posture=None):
        return self._step(q, v, lambda J: xddot_des, a_posture)

    def policy(self, reference, Kp, Kd, q_posture=None, Kp_posture=100.0, Kd_posture=20.0, dt=None,
               record=False):
        """Simulation policy tracking a tip ``reference`` (point or ``t -> (p, p', p'')``).

        ``dt`` and ``record`` as in :meth:`IDQPController.policy`; raises
        :class:`QPInfeasible` at the first infeasible step.
        """
        robot, n = self.robot, self.robot.nv
        dim = robot.jacobian(np.zeros(robot.nq)).shape[0]
        ref = _reference(reference, dim, dt)
        Kp, Kd = as_gain(Kp, "Kp", dim), as_gain(Kd, "Kd", dim)
        Kp_post, Kd_post = as_gain(Kp_posture, "Kp_posture", n), as_gain(Kd_posture, "Kd_posture", n)
        q_post = None if q_posture is None else as_vector(q_posture, "q_posture", robot.nq)

        def step(t, q, v):
            p_r, pd_r, pdd_r = ref(t)
            a_post = -Kd_post @ v if q_post is None else -Kd_post @ v - Kp_post @ (q - q_post)
            return self._step(q, v, lambda J: pdd_r - Kd @ (J @ v - pd_r) - Kp @ (robot.fk(q) - p_r),
                              a_post)
        return self._policy(step, record)


# -- velocity-resolved control -----------------------------------------------------------------
def diff_ik(J, xdot_des, method="pinv", damping=1e-2, q=None, q_min=None, q_max=None, v_max=None,
            dt=None):
    """Joint velocities u with J u ~ xdot_des: differential IK (MEE5114 Lecture 12, eq. (3)).

    * ``"pinv"``: u = J^+ xdot_des (``np.linalg.pinv``), the least-squares, least-norm answer;
    * ``"dls"``: damped least squares u = J^T (J J^T + damping^2 I)^-1 xdot_des, bounded
      (|u| <= |xdot_des| / (2 damping)) also at a singularity;
    * ``"qp"``: the lecture's eq. (3), minimise ||J u - xdot_des||^2 + damping^2 ||u||^2
      subject to -v_max <= u <= v_max and q_min <= q + dt u <= q_max (each only when given)
      with quadprog.  Without an active bound it equals ``"dls"`` (and ``"pinv"`` as
      damping -> 0).  A joint whose bounds meet (``v_max = 0``, a position limit that
      pins it) is held: its u_j is fixed and the program solved for the others.  Limits
      that no u satisfies (q already beyond a limit by more than dt v_max) raise
      :class:`QPInfeasible`.

    >>> J = np.array([[1.0, 1.0]])
    >>> diff_ik(J, [2.0])                                        # least-norm: both joints share
    array([1., 1.])
    >>> np.round(diff_ik(J, [2.0], "qp", damping=1e-6, v_max=[0.5, 10.0]), 6)
    array([0.5, 1.5])
    >>> np.round(diff_ik(J, [2.0], "qp", damping=1e-6, v_max=[0.0, 10.0]), 6) + 0.0   # joint 0 held
    array([0., 2.])
    """
    J = as_matrix(J, "J")
    m, n = J.shape
    xdot = as_vector(xdot_des, "xdot_des", m)
    if method == "pinv":
        return np.linalg.pinv(J) @ xdot
    if method not in ("dls", "qp"):
        raise ValueError(f"method must be 'pinv', 'dls' or 'qp', got {method!r}")
    lam = as_positive(damping, "damping", strict=method == "dls")
    if method == "dls":
        return J.T @ np.linalg.solve(J @ J.T + lam**2 * np.eye(m), xdot)
    lo, hi = _velocity_box(n, q, q_min, q_max, v_max, dt)
    fixed = np.isfinite(lo) & (lo == hi)            # held joints: the variable is fixed, u_j = lo_j
    u = np.where(fixed, lo, 0.0)
    free = np.flatnonzero(~fixed)
    H = J[:, free].T @ J[:, free] + lam**2 * np.eye(free.size)
    g = J[:, free].T @ (xdot - J @ u)
    lower, upper = np.flatnonzero(np.isfinite(lo[free])), np.flatnonzero(np.isfinite(hi[free]))
    eye = np.eye(free.size)
    C = np.hstack([eye[:, lower], -eye[:, upper]])            # u_j >= lo_j, -u_j >= -hi_j
    box = (C, np.concatenate([lo[free][lower], -hi[free][upper]])) if C.shape[1] else ()
    if free.size:
        try:
            u[free] = _quadprog(H, g, *box)[0]
        except _NotPositiveDefinite:
            raise ValueError(f"damping must be > 0 when J has rank < n={n} on the joints that may "
                             f"move, got damping={lam}") from None
        except _Inconsistent:
            raise QPInfeasible(f"the velocity box {lo} <= u <= {hi} admits no u (quadprog: constraints "
                               f"are inconsistent, also relaxed by {RELAX:g})") from None
    return u


def _velocity_box(n, q, q_min, q_max, v_max, dt):
    """Bounds lo <= u <= hi from |u| <= v_max and q_min <= q + dt u <= q_max (MEE5114 Lecture 12, eq. (3))."""
    v_hi = _bound(v_max, "v_max", n, "max")
    if np.any(v_hi < 0.0):
        raise ValueError(f"v_max must be >= 0, got {v_hi}")
    lo, hi = -v_hi, v_hi.copy()
    if q_min is not None or q_max is not None:
        if q is None or dt is None:
            raise ValueError("q and dt are required with q_min/q_max (q + dt u within the limits)")
        q, dt = as_vector(q, "q", n), as_positive(dt, "dt")
        q_lo, q_hi = _bound(q_min, "q_min", n, "min"), _bound(q_max, "q_max", n, "max")
        if np.any(q_lo > q_hi):
            raise ValueError(f"q_min must be <= q_max, got {q_lo} and {q_hi}")
        lo, hi = np.maximum(lo, (q_lo - q) / dt), np.minimum(hi, (q_hi - q) / dt)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        j = bad[0]
        raise QPInfeasible(f"joint {j}: q + dt u within [q_min, q_max] needs u outside |u| <= v_max "
                           f"(u in [{lo[j]:.4g}, {hi[j]:.4g}] is empty)")
    return lo, hi
