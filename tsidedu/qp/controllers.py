"""The ID and TSID programs for one robot, built once, solved every control step.

:class:`IDQPController` (Del Prete, *Joint-Space Control*, eqs. (2), (7)-(15)) and
:class:`TSIDController` (MEE5114 Lecture 12, TSID) keep quadprog's arrays ``G``, ``C``, ``b``
and update them in place each step; ``policy`` turns one into a simulator policy
``(t, q, v) -> tau`` on a reference sampled once on the simulation grid
(:func:`tsidedu.trajectory.sampled`).
"""
from __future__ import annotations

import math

import numpy as np

from .._checks import as_gain, as_positive, as_robot, as_vector
from .._quadprog import QPInfeasible
from ..control._feedback import diagonal_gain
from ..trajectory import Sampled, sampled
from .solve import FALLBACK, IDSolver, TSIDSolver

__all__ = ["IDQPController", "TSIDController"]


def _reference(reference, n, dt, name="reference"):
    """r(t) -> (x, xd, xdd): a set point held, or a trajectory sampled on the grid k dt if ``dt``.

    A trajectory with a ``duration`` (every :mod:`tsidedu.trajectory` object) is sampled up
    to its end (:func:`tsidedu.trajectory.sampled`), so that a step is a lookup.
    """
    dt = None if dt is None else as_positive(dt, "dt")
    if not callable(reference):
        x = as_vector(reference, name, n)
        zero = np.zeros(n)
        return lambda t: (x, zero, zero)
    duration = getattr(reference, "duration", None)
    if dt is None or duration is None or isinstance(reference, Sampled):
        return reference
    return sampled(reference, math.ceil(duration / dt - 1e-9) * dt, dt)


def _desired_acceleration(ref, Kp, Kd):
    """(t, q, v) -> a_des = a_ref + Kd (v_ref - v) + Kp (q_ref - q) (Del Prete, Joint-Space Control, eq. (2)).

    ``Kp``, ``Kd``: gains of :func:`~tsidedu.control._feedback.diagonal_gain` (a diagonal kept as its
    vector).  On a :class:`~tsidedu.trajectory.Sampled` reference the part that depends on t alone,
    w = a_ref + Kd v_ref + Kp q_ref, is computed once per sample, so that a step on the grid is
    w_k - Kd v - Kp q (four numpy operations instead of six); a time off the grid (before or after
    the samples) asks the reference itself.
    """
    kp, kd = (K.__mul__ if K.ndim == 1 else K.dot for K in (Kp, Kd))

    def from_reference(t, q, v):
        q_r, v_r, a_r = ref(t)
        return a_r + kd(v_r - v) + kp(q_r - q)
    if not isinstance(ref, Sampled):
        return from_reference
    Q, V, A = ref
    W = list(A + (V * Kd if Kd.ndim == 1 else V @ Kd.T) + (Q * Kp if Kp.ndim == 1 else Q @ Kp.T))
    dt, end = ref.dt, len(W) + 0.0

    def a_des(t, q, v):
        x = t / dt + 0.5
        if 0.5 <= x < end:                     # Sampled's nearest sample (a half step: the later one)
            return W[int(x)] - kd(v) - kp(q)
        return from_reference(t, q, v)
    return a_des


class _Controller:
    """What the ID and TSID controllers share: the solver, its arrays, the robot's model terms."""

    def __init__(self, robot, solver):
        self.robot, self._solver = robot, solver
        self.G, self.C, self.b = solver.G, solver.program.C, solver.program.b
        self._terms = robot.dynamics              # (q, v) -> (M, h), unchecked

    def _checked_state(self, q, v):
        q, v = as_vector(q, "q", self.robot.nq), as_vector(v, "v", self.robot.nv)
        return q, v, *self._terms(q, v)

    def _infeasible(self, t):
        return QPInfeasible(f"at t={t:.6g} s: {self._solver.infeasible_message()}")

    def _recording(self, step):
        """(t, q, v) -> tau from ``step(t, q, v) -> result``, keeping every ``(t, result)`` in ``.results``."""
        results = []

        def policy(t, q, v):
            res = step(t, q, v)
            results.append((t, res))
            if res.tau is None:
                raise self._infeasible(t)
            return res.tau
        policy.results = results
        return policy


class IDQPController(_Controller):
    """The ID program of :func:`~tsidedu.qp.solve.id_qp` for one robot, built once, solved every step.

    The limits are fixed at construction (same arguments as ``id_qp``); quadprog's arrays
    ``G`` (the identity), ``C`` and ``b`` are allocated once and updated in place each step
    (the linear term is a_des itself); quadprog's routine is called once a step (when a_des
    meets every limit it returns a_des, computed torque being then the optimum,
    :mod:`tsidedu.qp`).  Results equal ``id_qp`` on the same data.

    * ``solve(M, h, a_des, v=None, q=None)``: the program for given model terms;
    * ``__call__(q, v, a_des)``: M(q), h(q, v) from ``robot.dynamics``, then ``solve``;
    * ``policy(reference, Kp, Kd, dt=None)``: ``(t, q, v) -> tau`` for
      :func:`tsidedu.sim.simulate`, a_des = a_ref + Kd (v_ref - v) + Kp (q_ref - q)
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
        n = as_robot(robot, needs=("nq", "nv", "dynamics")).nv
        super().__init__(robot, IDSolver(n, bounds, k_tau, dt, raise_on_infeasible, keep=True))

    def solve(self, M, h, a_des, v=None, q=None):
        """Solve the program for the model terms M, h (and the state v, q if limits need it).

        Shapes, types and NaN are checked (on a failure of the fast path); M is not checked
        for symmetry or positive definiteness here (``id_qp`` checks it).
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
            return self._solver.fast(M, h, a_des, v, q)
        except QPInfeasible:
            raise
        except FALLBACK:
            q, v, M, h = self._checked_state(q, v)
            return self.solve(M, h, a_des, v, q)

    def policy(self, reference, Kp, Kd, dt=None, record=False):
        """Simulation policy: joint PD on ``reference`` (set point or ``t -> (q, v, a)``) through the QP.

        ``dt`` (the simulation step) lets a trajectory be sampled once
        (:func:`tsidedu.trajectory.sampled`); ``record=True`` keeps every ``(t, result)`` in
        ``policy.results``.  Raises :class:`QPInfeasible` at the first infeasible step: a
        simulator needs a torque.  Each step is unchecked (the gains and the reference are
        checked here); a state the fast path cannot take goes through :meth:`__call__`.
        """
        n = self.robot.nv
        desired = _desired_acceleration(_reference(reference, n, dt), diagonal_gain(Kp, "Kp", n),
                                        diagonal_gain(Kd, "Kd", n))
        if record:
            return self._recording(lambda t, q, v: self(q, v, desired(t, q, v)))
        terms, torque = self._terms, self._solver.stepper()

        def policy(t, q, v):
            a_des = desired(t, q, v)
            try:
                M, h = terms(q, v)
                return torque(M, h, a_des, v, q)
            except FALLBACK:                  # the checked path: the relaxed re-check, or the argument named
                tau = self(q, v, a_des).tau
            if tau is None:
                raise self._infeasible(t)
            return tau
        policy.results = []
        return policy


class TSIDController(_Controller):
    """The TSID program of :func:`~tsidedu.qp.solve.tsid_qp` on the robot's tip position, built once.

    The task is the tip position (``robot.jacobian``, ``robot.dJv``:
    2-D for the 2R, 3-D for a PinRobot).  Arrays ``G``, ``g``, ``C``, ``b`` are
    allocated once and updated in place; results equal ``tsid_qp``.

    * ``solve(M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None)``;
    * ``__call__(q, v, xddot_des, a_posture=None)``: model terms from the robot;
    * ``policy(reference, Kp, Kd, q_posture=None, Kp_posture=100, Kd_posture=20, dt=None)``:
      ``(t, q, v) -> tau`` with xddot_des = p''_ref + Kd (p'_ref - J v) + Kp (p_ref - p) and
      a_posture = Kp_posture (q_posture - q) - Kd_posture v (only damping if q_posture is None).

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
        n = as_robot(robot, needs=("nq", "nv", "dynamics", "fk", "jacobian", "dJv")).nv
        super().__init__(robot, TSIDSolver(n, bounds, k_tau, dt, raise_on_infeasible, True, w_task, w_posture))
        self.g = self._solver.g

    def solve(self, M, h, J, dJv, xddot_des, a_posture=None, v=None, q=None):
        """Solve the program for given model and task terms (M not checked for definiteness: ``tsid_qp``)."""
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
            a_post = -Kd_post @ v if q_post is None else Kp_post @ (q_post - q) - Kd_post @ v
            return self._step(q, v, lambda J: pdd_r + Kd @ (pd_r - J @ v) + Kp @ (p_r - robot.fk(q)), a_post)
        if record:
            return self._recording(step)

        def policy(t, q, v):
            res = step(t, q, v)
            if res.tau is None:
                raise self._infeasible(t)
            return res.tau
        policy.results = []
        return policy
