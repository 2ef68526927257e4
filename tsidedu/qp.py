"""Inverse dynamics with limits as a least-squares program, solved by quadprog (seeds 000, 001).

Seed 000 eqs. (7)-(15): the computed-torque law is the solution of

    minimise_{a, tau} ||a - a_des||^2   subject to   M a + h = tau                  (7), (9)

and the program takes the limits a closed-form law cannot: torque (10), motor
current i = k_tau tau (11)-(12), joint velocity after one step v + dt a (13)-(14)
and the naive joint position after one step q + dt v + dt^2/2 a (15), which, as the
slide warns, asks for accelerations that torque limits often cannot give: the
program is then infeasible.  Seed 001 adds the task: task-space inverse dynamics
(TSID, its eq. (8) and the "SID" form after it) and velocity-resolved differential IK
(its eq. (3)).

Formulation.  The torque is eliminated, tau = M a + h, so the decision variable is the
acceleration a alone (n unknowns, no equality): every bound on tau, i, v+ or q+ is a
linear inequality in a, the Hessian is the identity (ID) or w_task J^T J + w_posture I
(TSID), strictly convex as quadprog's dual active-set method (Goldfarb-Idnani)
requires.  Keeping (a, tau) with the equality would double the unknowns and leave a
Hessian that is singular in tau, which quadprog rejects unless tau is regularised,
which would change the solution.  quadprog solves

    minimise 1/2 x^T G x - g^T x   subject to   C^T x >= b

so ||a - a_des||^2 = 2 (1/2 a^T a - a_des^T a) + const gives G = I, g = a_des.  Each
finite bound is one column of C (a lower bound as is, an upper one negated).  Torque
and current columns are rows of M (current ones divided by k_tau, i.e. in N m);
velocity and position bounds are written as bounds on a (divided by dt and dt^2/2),
which keeps all columns of C of comparable size.

KKT residual.  With quadprog's multipliers lambda (one per column of C) the optimality
conditions of the program above are: stationarity G x - g - C lambda = 0, primal
feasibility C^T x - b >= 0, dual feasibility lambda >= 0, complementarity
lambda_i (C^T x - b)_i = 0.  ``kkt_residual`` is the largest violation of the four
(infinity norms), in the units of the program as posed (N m for torque and current
rows, rad/s^2 for velocity, position rows and stationarity).
"""
from __future__ import annotations

import math
import weakref

import numpy as np
import quadprog

from ._checks import as_gain, as_inertia, as_matrix, as_positive, as_robot, as_vector

__all__ = ["BOUNDS", "QPInfeasible", "IDQPResult", "id_qp", "IDQPController", "tsid_qp",
           "TSIDController", "diff_ik"]

#: the bounds of seed 000 eqs. (10)-(15), in the order of the columns of C
BOUNDS = ("tau_min", "tau_max", "i_min", "i_max", "v_min", "v_max", "q_min", "q_max")


class QPInfeasible(ValueError):
    """The limits admit no acceleration (e.g. naive position limits vs torque limits, seed 000 eq. (15))."""


class _NotFinite(Exception):
    """Internal: the fast path met a non-finite number; the checked path names the argument."""


# -- the program -------------------------------------------------------------------------------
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
            raise ValueError("k_tau (current per torque, i = k_tau tau, seed 000 eq. (11)) is "
                             "required with i_min/i_max")
        k_tau = _per_joint(k_tau, "k_tau", n)
        if np.any(k_tau <= 0.0):
            raise ValueError(f"k_tau must be > 0 on every joint, got {k_tau}")
    if has["v"] or has["q"]:
        if dt is None:
            raise ValueError("dt (the control period) is required with velocity or position limits")
        dt = as_positive(dt, "dt")
    return lim, k_tau, dt, has


class _Program:
    """The limits of seed 000 eqs. (10)-(15) as C^T a >= b, arrays allocated once, updated in place.

    Column r of C reads s_r tau_j >= s_r bound (s = +1 for a lower, -1 for an upper bound).
    Torque and current columns (the first ``k``) hold tau = M a + h: their part of C^T is
    +-rows of M and b = s (bound - h_j) (current bounds divided by k_tau), refreshed per
    step by a copy or a negation of M per bound (cheaper than a product with a selection
    matrix).  Velocity and position columns are boxes on a_j: constant in C, and
    b = c - Pv v - Pq q with constant Pv, Pq, c.
    """

    def __init__(self, n, bounds, k_tau=None, dt=None):
        lim, k_tau, dt, has = _limits(n, bounds, k_tau, dt)
        self.n, self.dt = n, dt
        self.needs_v, self.needs_q = has["v"] or has["q"], has["q"]
        groups = []                               # (name, kind, sign, joints)
        for kind in ("tau", "i", "v", "q"):
            for side, sign in (("min", 1.0), ("max", -1.0)):
                joints = np.flatnonzero(np.isfinite(lim[f"{kind}_{side}"]))
                if joints.size:
                    groups.append((f"{kind}_{side}", kind, sign, joints))
        self.names = [name for name, _, _, J in groups for _ in J]
        self.joints = np.concatenate([J for *_, J in groups]) if groups else np.zeros(0, dtype=int)
        self.m = m = len(self.names)
        self.k = k = sum(J.size for _, kind, _, J in groups if kind in ("tau", "i"))
        self.CT, self.b, c = np.zeros((m, n)), np.zeros(m), np.zeros(m)
        Pv, Pq = np.zeros((m - k, n)), np.zeros((m - k, n))
        self._blocks, r = [], 0                   # torque/current: (C^T rows, b, c, joints, lower?)
        for name, kind, s, J in groups:
            rows = np.arange(r, r + J.size)
            bound = lim[name][J]
            if kind in ("tau", "i"):              # k (M a + h) >= i_min  <=>  M a >= i_min / k - h
                c[rows] = s * (bound if kind == "tau" else bound / k_tau[J])
                self._blocks.append((self.CT[r: r + J.size], self.b[r: r + J.size], c[r: r + J.size],
                                     None if J.size == n else J, s > 0))
            elif kind == "v":                     # s a >= s (v_b - v) / dt          (eq. (13))
                self.CT[rows, J], Pv[rows - k, J], c[rows] = s, s / dt, s * bound / dt
            else:                                 # s a >= s (q_b - q - dt v) 2/dt^2  (eq. (15))
                self.CT[rows, J], Pq[rows - k, J], Pv[rows - k, J] = s, 2.0 * s / dt**2, 2.0 * s / dt
                c[rows] = 2.0 * s * bound / dt**2
            r += J.size
        self.c = c
        self.C = self.CT.T                        # quadprog's C, with qp_C, qp_b None if m = 0
        self.qp_C, self.qp_b = (self.C, self.b) if m else (None, None)
        self._box = (self.b[k:], c[k:], Pv, Pq if self.needs_q else None, np.zeros(m - k)) \
            if m > k else None

    def update(self, M, h, v, q):
        """Fill C and b in place for the state (M, h, v, q) (unchecked: numpy raises on bad shapes)."""
        for CT, b, c, J, lower in self._blocks:
            rows, hj = (M, h) if J is None else (M[J], h[J])
            if lower:                             # M_j a >= bound - h_j
                CT[...] = rows
                np.subtract(c, hj, out=b)
            else:                                 # -M_j a >= h_j - bound
                np.negative(rows, out=CT)
                np.add(c, hj, out=b)
        if self._box is not None:
            b, c, Pv, Pq, tmp = self._box
            np.dot(Pv, v, out=b)
            if Pq is not None:
                np.dot(Pq, q, out=tmp)
                b += tmp
            np.subtract(c, b, out=b)

    def finite(self):
        return bool(np.isfinite(self.b).all() and np.isfinite(self.CT).all())

    def kinds(self):
        """The kinds of limit ("tau", "i", "v", "q") with at least one finite bound."""
        return sorted({name[:-4] for name in self.names})


class IDQPResult:
    """Solution of the ID / TSID program.

    ``status`` is ``"optimal"`` or ``"infeasible"``; when infeasible ``tau``, ``dv``,
    ``cost`` and ``kkt_residual`` are None (never a made-up torque).  ``dv`` is the
    acceleration, ``cost`` the objective at the solution (to rounding), ``iterations``
    quadprog's count.  ``active`` maps each name of ``BOUNDS`` ("tau_min", "tau_max",
    "i_min", ... "q_max") to a boolean array over the joints: True where that bound is
    in quadprog's final active set (it holds with equality).  ``kkt_residual`` is
    defined in the module docstring.  ``active``, ``cost`` and ``kkt_residual`` are
    computed on first access (a control loop that only needs ``tau`` does not pay for them).
    """

    __slots__ = ("status", "tau", "dv", "_program", "_iact", "_iters", "_qp", "_f", "_offset",
                 "_active", "_cost", "_kkt", "__weakref__")

    def __init__(self, status, program, tau=None, dv=None, iters=None, iact=None, qp=None, f=0.0,
                 offset=None):
        self.status, self.tau, self.dv, self._program = status, tau, dv, program
        self._iters, self._iact = iters, iact       # quadprog's counts; active columns, 1-based
        self._qp = qp                               # (G, g, C^T, b, lambda) as solved, or None
        self._f, self._offset = f, offset           # cost = 2 f + offset (offset None: g.g)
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
            act = {name: np.zeros(self._program.n, dtype=bool) for name in BOUNDS}
            for r in () if self._iact is None else self._iact - 1:
                act[self._program.names[r]][self._program.joints[r]] = True
            self._active = act
        return self._active

    @property
    def cost(self):
        if self._cost is None and self._qp is not None:
            g = self._qp[1]
            self._cost = max(0.0, 2.0 * self._f + (g @ g if self._offset is None else self._offset))
        return self._cost

    @property
    def kkt_residual(self):
        if self._kkt is None and self._qp is not None:
            G, g, CT, b, lam = self._qp
            x = self.dv
            stationarity = G @ x - g - CT.T @ lam
            slack = CT @ x - b
            self._kkt = float(max(np.abs(stationarity).max(initial=0.0), (-slack).max(initial=0.0),
                                  (-lam).max(initial=0.0), np.abs(lam * slack).max(initial=0.0)))
        return self._kkt


def _nobody():
    return None


class _NotPositiveDefinite(Exception):
    """Internal: quadprog found G not positive definite (TSID with w_posture = 0 and rank(J) < n)."""


#: what the unchecked fast path may raise on bad input; the checked path then names the argument
_FALLBACK = (TypeError, ValueError, AttributeError, IndexError, _NotFinite)


class _Solver:
    """Per-step machinery shared by the ID and TSID programs (quadprog arrays G, C, b kept)."""

    def __init__(self, n, bounds, k_tau, dt, raise_on_infeasible, copy):
        self.n, self._n1, self._nn = n, (n,), (n, n)
        self.program = _Program(n, bounds, k_tau, dt)
        self.raise_on_infeasible = bool(raise_on_infeasible)
        self._copy = copy                 # a controller reuses its arrays: results copy them in time
        self._last = _nobody              # weak reference to the latest result
        self.G = np.eye(n)

    def _release(self):
        """The previous result gets its own copies before G, g, C, b are overwritten."""
        prev = self._last()
        if prev is not None:
            prev._freeze()

    def _result(self, M, h, v, q, G, g, offset=None):
        """Update C, b; quadprog; the result.  cost = 2 f + offset (f: quadprog's objective)."""
        prog = self.program
        prog.update(M, h, v, q)
        try:
            x, f, _, iters, lam, iact = quadprog.solve_qp(G, g, prog.qp_C, prog.qp_b)
        except ValueError as exc:
            return self._failure(exc, G, g)
        tau = M.dot(x)
        tau += h
        if not (math.isfinite(f) and math.isfinite(tau.dot(tau))            # NaN in M, h, g
                and (not prog.needs_v or math.isfinite(prog.b.dot(prog.b)))):  # NaN in v, q
            raise _NotFinite
        res = IDQPResult("optimal", prog, tau, x, iters, iact,
                         (G, g, prog.CT, prog.b, lam if prog.m else lam[:0]), f, offset)
        if self._copy:
            self._last = weakref.ref(res)
        return res

    def _failure(self, exc, G, g):
        if not (self.program.finite() and np.isfinite(G).all() and np.isfinite(g).all()):
            raise _NotFinite from None
        if "positive definite" in str(exc):
            raise _NotPositiveDefinite from None
        if "inconsistent" not in str(exc):
            raise exc
        if self.raise_on_infeasible:
            raise QPInfeasible(self.infeasible_message())
        return IDQPResult("infeasible", self.program)

    def infeasible_message(self):
        kinds = self.program.kinds()
        hint = ("; the naive position limits (seed 000 eq. (15)) ask for accelerations that the "
                "other limits cannot give" if "q" in kinds else "")
        return (f"the limits on {', '.join(kinds)} admit no acceleration at this state (quadprog: "
                f"constraints are inconsistent){hint}")

    def _state(self, M, h, v, q):
        """Checked (M, h, v, q) with messages that name the argument."""
        n = self.n
        M = as_matrix(M, "M", (n, n))
        h = as_vector(h, "h", n)
        if self.program.needs_v and v is None:
            raise ValueError("v is required with velocity or position limits (seed 000 eqs. (13), (15))")
        if self.program.needs_q and q is None:
            raise ValueError("q is required with position limits (seed 000 eq. (15))")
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
    """min ||a - a_des||^2 s.t. limits: G = I, g = a_des, ||a - a_des||^2 = 2 f + a_des.a_des."""

    def _fast(self, M, h, a_des, v=None, q=None):
        if a_des.shape != self._n1 or h.shape != self._n1 or M.shape != self._nn:
            raise ValueError("shape")
        self._release()
        return self._result(M, h, v, q, self.G, a_des.copy())

    def _checked(self, M, h, a_des, v=None, q=None):
        M, h, v, q = self._state(M, h, v, q)
        return M, h, as_vector(a_des, "a_des", self.n), v, q


def id_qp(M, h, a_des, tau_min=None, tau_max=None, *, k_tau=None, i_min=None, i_max=None,
          v=None, v_min=None, v_max=None, q=None, q_min=None, q_max=None, dt=None,
          raise_on_infeasible=False):
    """Inverse-dynamics control as a least-squares program with limits (seed 000 eqs. (7)-(15)).

    minimise ||a - a_des||^2 over (a, tau) subject to M a + h = tau (eq. (9)) and, each
    only when given: tau_min <= tau <= tau_max (eq. (10)); i_min <= k_tau tau <= i_max
    (eqs. (11)-(12), k_tau > 0 per joint); v_min <= v + dt a <= v_max (eqs. (13)-(14));
    q_min <= q + dt v + dt^2/2 a <= q_max (eq. (15), "naive" position limits).  Without
    limits the solution is computed torque, tau = M a_des + h (eq. (8)).  tau is
    eliminated, so quadprog works on a alone (module docstring).  Bounds are scalars or
    n-vectors, +-inf meaning none.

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
    >>> id_qp(M, h, [1.0, 1.0], 1.0, 2.0, q=[0.0, 0.0], v=[1.0, 0.0], q_max=0.0, dt=1e-3).status
    'infeasible'
    """
    n = as_matrix(M, "M").shape[0]
    M = as_inertia(M, "M", n)
    bounds = dict(tau_min=tau_min, tau_max=tau_max, i_min=i_min, i_max=i_max, v_min=v_min,
                  v_max=v_max, q_min=q_min, q_max=q_max)
    return _IDSolver(n, bounds, k_tau, dt, raise_on_infeasible, copy=False).solve(M, h, a_des, v, q)


def _dynamics(robot):
    """(q, v) -> (M, h) without argument checks, for the per-step loop.

    pinocchio's CRBA (which fills the whole symmetric matrix in pinocchio >= 3) and
    non-linear effects for a :class:`~tsidedu.robots.PinRobot`, the closed form otherwise.
    """
    if hasattr(robot, "model"):
        import pinocchio as pin

        model, data = robot.model, robot.data
        return lambda q, v: (pin.crba(model, data, q), pin.nonLinearEffects(model, data, q, v))
    return lambda q, v: (robot._M(q), robot._h(q, v))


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
        self._terms = _dynamics(robot)

    def _checked_state(self, q, v):
        q, v = self.robot._q(q), self.robot._v(v)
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
    each step (the linear term is a_des itself), then quadprog is called once.  Results
    equal :func:`id_qp` on the same data.

    * ``solve(M, h, a_des, v=None, q=None)``: the program for given model terms;
    * ``__call__(q, v, a_des)``: M(q), h(q, v) from the robot, then ``solve``;
    * ``policy(reference, Kp, Kd, dt=None)``: ``(t, q, v) -> tau`` for
      :func:`tsidedu.sim.simulate`, a_des = a_ref - Kd (v - v_ref) - Kp (q - q_ref)
      (seed 000 eq. (2)).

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
    """min w_task ||J a + dJv - xdd||^2 + w_posture ||a - a_post||^2 s.t. limits (seed 001, TSID).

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
        n, w_t, w_p, G, g = self.n, self.w_task, self.w_posture, self.G, self.g
        a_p = self._zero if a_posture is None else a_posture
        if (M.shape != self._nn or h.shape != self._n1 or J.shape[1:] != self._n1
                or a_p.shape != self._n1 or dJv.shape != J.shape[:1] or xddot_des.shape != J.shape[:1]):
            raise ValueError("shape")
        self._release()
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
    """Task-space inverse dynamics as a QP (seed 001, eq. (8) and its "SID" form; limits of seed 000).

    minimise  w_task ||J a + dJv - xddot_des||^2 + w_posture ||a - a_posture||^2
    subject to M a + h = tau and the limits of :func:`id_qp` (eqs. (10)-(15) of seed 000).

    The task x'' = J a + J' v (``dJv`` = J' v) tracks ``xddot_des``; the posture term
    (``a_posture`` defaults to 0, i.e. least acceleration) makes the program strictly
    convex when J has fewer rows than joints (the UR5 with a 3-D position task).  With
    a square invertible J and ``w_posture=0`` the solution is a = J^-1 (xddot_des - dJv),
    tau = M a + h, the task-space inverse dynamics of seed 001.  Same result type and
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

    The task is the tip position (``robot.position_jacobian``, ``robot.position_dJv``:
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
        n = as_robot(robot, needs=("nq", "nv", "fk", "position_jacobian", "position_dJv")).nv
        super().__init__(robot, _TSIDSolver(n, bounds, k_tau, dt, raise_on_infeasible, True,
                                            w_task, w_posture))
        self.g = self._solver.g

    def solve(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        """Solve the program for given model and task terms (M not checked for definiteness: :func:`tsid_qp`)."""
        return self._solver.solve(M, h, J, dJv, xddot_des, a_posture, v, q)

    def _step(self, q, v, task, a_posture):
        """Model and task terms at (q, v) (checked), then the program; ``task(J)`` gives xddot_des."""
        q, v, M, h = self._checked_state(q, v)
        J = self.robot.position_jacobian(q)
        return self.solve(M, h, J, self.robot.position_dJv(q, v), task(J), a_posture, v, q)

    def __call__(self, q, v, xddot_des, a_posture=None):
        return self._step(q, v, lambda J: xddot_des, a_posture)

    def policy(self, reference, Kp, Kd, q_posture=None, Kp_posture=100.0, Kd_posture=20.0, dt=None,
               record=False):
        """Simulation policy tracking a tip ``reference`` (point or ``t -> (p, p', p'')``).

        ``dt`` and ``record`` as in :meth:`IDQPController.policy`; raises
        :class:`QPInfeasible` at the first infeasible step.
        """
        robot, n = self.robot, self.robot.nv
        dim = robot.position_jacobian(np.zeros(robot.nq)).shape[0]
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
    """Joint velocities u with J u ~ xdot_des: differential IK (seed 001 eq. (3), seed 004).

    * ``"pinv"``: u = J^+ xdot_des (``np.linalg.pinv``), the least-squares, least-norm answer;
    * ``"dls"``: damped least squares u = J^T (J J^T + damping^2 I)^-1 xdot_des, bounded
      (|u| <= |xdot_des| / (2 damping)) also at a singularity;
    * ``"qp"``: seed 001 eq. (3), minimise ||J u - xdot_des||^2 + damping^2 ||u||^2 subject to
      -v_max <= u <= v_max and q_min <= q + dt u <= q_max (each only when given) with quadprog.
      Without an active bound it equals ``"dls"`` (and ``"pinv"`` as damping -> 0).
      Limits that no u satisfies (q already beyond a limit by more than dt v_max) raise
      :class:`QPInfeasible`.

    >>> J = np.array([[1.0, 1.0]])
    >>> diff_ik(J, [2.0])                                        # least-norm: both joints share
    array([1., 1.])
    >>> np.round(diff_ik(J, [2.0], "qp", damping=1e-6, v_max=[0.5, 10.0]), 6)
    array([0.5, 1.5])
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
    lower, upper = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
    eye = np.eye(n)
    C = np.hstack([eye[:, lower], -eye[:, upper]])            # u_j >= lo_j, -u_j >= -hi_j
    box = (C, np.concatenate([lo[lower], -hi[upper]])) if C.shape[1] else ()
    try:
        return quadprog.solve_qp(J.T @ J + lam**2 * eye, J.T @ xdot, *box)[0]
    except ValueError as exc:
        if "positive definite" not in str(exc):
            raise
        raise ValueError(f"damping must be > 0 when J has rank < n={n}, got damping={lam}") from None


def _velocity_box(n, q, q_min, q_max, v_max, dt):
    """Bounds lo <= u <= hi from |u| <= v_max and q_min <= q + dt u <= q_max (seed 001 eq. (3))."""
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
