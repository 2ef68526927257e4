"""Task-space control: Jacobian transpose, task-space inverse dynamics, Khatib's
operational-space control and the task-space policy builder (lecture 05_operational_space;
Mathiassen, *Motion control: centralized control*; *MEE5114 Advanced Control for Robotics,
Lecture 12: Robot Motion Control*; Schöner, *Motor control*; Module 7, model-based Cartesian control),
and velocity-resolved differential IK (MEE5114 Lecture 12, eq. (3); lecture 07_qp_limits).

Errors are e = x_ref - x, e' = xdot_ref - xdot (Mathiassen's x~ = x_d - x).
"""
from __future__ import annotations

import inspect

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from .._checks import as_bound, as_gain, as_matrix, as_positive, as_robot, as_vector
from .._quadprog import RELAX, Inconsistent, NotPositiveDefinite, QPInfeasible, solve_qp
from ..contact import Environment
from ..trajectory import sampled
from ._feedback import TASK, desired_acceleration, errors

__all__ = ["jacobian_transpose", "task_inverse_dynamics", "task_inertia", "operational_space", "task_policy",
           "diff_ik"]


def jacobian_transpose(J, g, x, x_ref, xdot, Kp, Kd, v=None, Kd_joint=None):
    """Jacobian-transpose set-point control with gravity compensation (Mathiassen, Motion
    control: centralized control, eq. 8.110)::

        tau = g(q) + J^T (Kp (x_ref - x) - Kd xdot)  [- Kd_joint v],      xdot = J qdot

    V = 1/2 qdot^T M qdot + 1/2 e^T Kp e decreases (eq. 8.111); the rest point has
    J^T Kp (x_ref - x) = 0 (eq. 8.112), so x = x_ref where J has full row rank. For a
    redundant arm (n > m) eq. 8.110 leaves the null-space motion undamped: give the
    joint velocity ``v`` and a joint damping ``Kd_joint`` (then Vdot also has -v^T Kd_joint v).

    >>> jacobian_transpose(np.eye(2), [1.0, 2.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], 100.0, 10.0)
    array([-9.,  2.])
    """
    J = as_matrix(J, "J")
    m, n = J.shape
    g = as_vector(g, "g", n)
    e, de = errors(x, xdot, x_ref, np.zeros(m), TASK, m)          # de = -xdot
    tau = g + J.T @ (as_gain(Kp, "Kp", m) @ e + as_gain(Kd, "Kd", m) @ de)
    if Kd_joint is None:
        return tau
    if v is None:
        raise ValueError("v (the joint velocity) must be given with Kd_joint")
    return tau - as_gain(Kd_joint, "Kd_joint", n) @ as_vector(v, "v", n)


def posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, n):
    """a0 = Kp0 (q_posture - q) - Kd0 v, the null-space posture task (None without q_posture)."""
    if q_posture is None:
        return None
    if q is None or v is None:
        raise ValueError("q and v must be given with q_posture (the posture term needs the state)")
    return desired_acceleration(q, v, q_posture, np.zeros(n), np.zeros(n), Kp_posture, Kd_posture,
                                ("q", "v", "q_posture", "v_ref", "a_ref"), n, ("Kp_posture", "Kd_posture"))


def task_inverse_dynamics(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, damping=0.0,
                          q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Task-space inverse dynamics (Mathiassen, Motion control: centralized control,
    eqs. 8.113-8.114; MEE5114 Lecture 12, eq. 7)::

        xddot_des = xddot_ref + Kd (xdot_ref - xdot) + Kp (x_ref - x)
        a = J^# (xddot_des - J'v) + (I - J^# J) a0,      tau = M a + h

    so that x'' = J a + J'v = xddot_des: e'' + Kd e' + Kp e = 0 (eq. 8.115).
    ``J^#``: the Moore-Penrose pseudo-inverse (``np.linalg.pinv``; J^-1 for a square,
    regular J; for n > m the minimum-norm joint acceleration) or, with
    ``damping`` = lambda > 0, damped least squares J^T (J J^T + lambda^2 I)^-1 (robust
    near singularities, at the price of a task error). ``a0`` = Kp_posture (q_posture - q)
    - Kd_posture v is a posture task in the null space, used when ``q_posture`` is given.

    >>> task_inverse_dynamics(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
    ...                       [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([10.,  1.])
    """
    task = TaskSpace(M, h, J, dJv)
    a_x = desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, TASK, task.m)
    lam = as_positive(damping, "damping", strict=False)
    if lam == 0.0:
        J_pinv = np.linalg.pinv(task.J)
    else:
        J_pinv = np.linalg.solve(task.J @ task.J.T + lam**2 * np.eye(task.m), task.J).T
    a = J_pinv @ (a_x - task.dJv)
    a0 = posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n)
    if a0 is not None:
        a = a + a0 - J_pinv @ (task.J @ a0)
    return task.M @ a + task.h


def task_inertia(M, J):
    """Operational-space inertia Lambda = (J M^-1 J^T)^-1 (Schöner, Motor control, after
    Khatib 1987; Module 7, Cartesian equations of motion: M_X = J^-T M J^-1 for a square J).

    >>> task_inertia(np.diag([2.0, 1.0]), [[1.0, 1.0]]).round(4)
    array([[0.6667]])
    """
    m, n = as_matrix(J, "J").shape
    return TaskSpace(M, np.zeros(n), J, np.zeros(m)).khatib()[0]


class TaskSpace:
    """Validated model terms of one task; ``khatib()`` adds Lambda and J_bar = M^-1 J^T Lambda.

    The task-space dynamics Lambda x'' + mu + p = F (tau = J^T F) follow from
    x'' = J M^-1 (tau - h) + J'v: mu + p = J_bar^T h - Lambda J'v (Coriolis and gravity
    seen at the tip).
    """

    def __init__(self, M, h, J, dJv):
        self.J = as_matrix(J, "J")
        self.m, self.n = self.J.shape
        self.M = as_matrix(M, "M", (self.n, self.n))
        self.h = as_vector(h, "h", self.n)
        self.dJv = as_vector(dJv, "dJv", self.m)
        try:
            if not np.allclose(self.M, self.M.T, rtol=1e-10, atol=1e-12 * np.abs(self.M).max()):
                raise LinAlgError("not symmetric")
            self._chol = cho_factor(self.M)
        except LinAlgError:
            raise ValueError("M must be symmetric positive definite (an inertia matrix)") from None

    def khatib(self):
        """Lambda = (J M^-1 J^T)^-1 and J_bar; J must have full row rank."""
        Minv_Jt = cho_solve(self._chol, self.J.T)
        A = self.J @ Minv_Jt
        if self.m > self.n or np.linalg.cond(A) > 1e12:
            raise ValueError(f"J ({self.m} x {self.n}) must have full row rank: the arm is at (or too "
                             f"close to) a singularity or the task has more rows than joints")
        Lambda = np.linalg.inv(A)
        Lambda = 0.5 * (Lambda + Lambda.T)
        return Lambda, Minv_Jt @ Lambda

    def torque(self, a_x, F_extra=None, a0=None):
        """tau = J^T F + N^T tau0 with F = Lambda a_x + mu + p (+ F_extra), so that x'' = a_x
        (+ Lambda^-1 F_extra); mu + p = J_bar^T h - Lambda J'v, N = I - J_bar J,
        tau0 = M a0 + h (posture) or 0."""
        Lambda, J_bar = self.khatib()
        F = Lambda @ (a_x - self.dJv) + J_bar.T @ self.h          # Lambda a_x + mu + p
        if F_extra is not None:
            F = F + F_extra
        tau = self.J.T @ F
        if a0 is not None:
            tau0 = self.M @ a0 + self.h
            tau = tau + tau0 - self.J.T @ (J_bar.T @ tau0)
        return tau


def operational_space(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd,
                      q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Khatib's operational-space control (Schöner, Motor control; Module 7, model-based
    Cartesian control)::

        Lambda = (J M^-1 J^T)^-1,   J_bar = M^-1 J^T Lambda,   N = I - J_bar J
        mu + p = J_bar^T h - Lambda J'v                (task-space Coriolis + gravity)
        F = Lambda xddot_des + mu + p,   xddot_des = xddot_ref + Kd e' + Kp e
        tau = J^T F + N^T tau0

    giving x'' = xddot_des (unit-mass error dynamics, Module 7); J M^-1 N^T = 0, so
    tau0 never disturbs the task. Redundant arms (n > m): with ``q_posture``,
    tau0 = M a0 + h with a0 = Kp_posture (q_posture - q) - Kd_posture v, and then
    a = J_bar (xddot_des - J'v) + N a0 (task_inverse_dynamics with J^# = J_bar);
    without it tau0 = 0 (Khatib's formula as written: the null space is not compensated).

    >>> operational_space(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...                   [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([-10.,   1.])
    """
    task = TaskSpace(M, h, J, dJv)
    a_x = desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, TASK, task.m)
    return task.torque(a_x, a0=posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n))


def task_policy(law, robot, reference, *args, environment=None, dt=None, **kwargs):
    """Turn a task-space law and a tip trajectory into ``policy(t, q, v)``, the twin of
    :func:`~tsidedu.control.reference_policy` for :func:`task_inverse_dynamics`,
    :func:`operational_space`, :func:`~tsidedu.control.impedance` and
    :func:`~tsidedu.control.hybrid_force_position` (Module 7, model-based Cartesian control)::

        policy(t, q, v) = law(M(q), h(q, v), J(q), J'(q, v) v, fk(q), J v,
                              x_ref(t), xdot_ref(t), xddot_ref(t), *args, **kwargs)

    with the model terms of ``robot`` (the controller's model, e.g. a
    :meth:`~tsidedu.robots.Planar2R.perturbed` estimate; the simulator may integrate
    another) and ``reference(t) -> (x_ref, xdot_ref, xddot_ref)``, sampled once on the
    grid when ``dt`` (the simulation step) is given and ``reference`` has a ``duration``.
    ``environment`` (a :class:`~tsidedu.contact.SpringWall`, :class:`~tsidedu.contact.SpringDisc`)
    is the force sensor: its force on the tip at (x, xdot) is passed as the law's ``f``
    argument negated (force on the environment, ``hybrid_force_position``) or as its
    ``f_ext`` (``impedance``); pass the law's other arguments by keyword then. With
    ``q_posture`` in ``kwargs`` the law also gets q and v.

    >>> from tsidedu.robots import Planar2R
    >>> from tsidedu.trajectory import line
    >>> arm = Planar2R()
    >>> ref = line([1.2, 0.3], [1.2, 0.8], 1.0, law="quintic")      # starts at rest
    >>> policy = task_policy(task_inverse_dynamics, arm, ref, Kp=100.0, Kd=20.0)
    >>> q = arm.ik(ref(0.0)[0])
    >>> bool(np.allclose(policy(0.0, q, np.zeros(2)), arm.g(q)))     # on the reference, at rest
    True
    """
    if not callable(law):
        raise ValueError(f"law must be a task-space control law such as operational_space, got {type(law).__name__}")
    as_robot(robot, needs=("nq", "nv", "M", "h", "fk", "jacobian", "dJv"))
    if not callable(reference):
        raise ValueError(f"reference must be callable t -> (x, xdot, xddot), got {type(reference).__name__}")
    if dt is not None and getattr(reference, "duration", None) is not None:
        reference = sampled(reference, reference.duration, dt)
    sensor = None
    if environment is not None:
        if not isinstance(environment, Environment):
            raise ValueError(f"environment must be a contact environment (SpringWall, SpringDisc), "
                             f"got {type(environment).__name__}")
        params = inspect.signature(law).parameters
        sensor = "f" if "f" in params else "f_ext" if "f_ext" in params else None
        if sensor is None:
            raise ValueError(f"environment needs a law with a measured-force argument (f or f_ext); "
                             f"{getattr(law, '__name__', law)} has none")
    state = kwargs.get("q_posture") is not None

    def policy(t, q, v):
        x_ref, xdot_ref, xddot_ref = reference(t)
        J = robot.jacobian(q)
        x, xdot = robot.fk(q), J @ v
        extra = dict(q=q, v=v) if state else {}
        if sensor is not None:
            f_tip = environment.force(x[: environment.dim], xdot[: environment.dim])
            extra[sensor] = -f_tip if sensor == "f" else f_tip
        return law(robot.M(q), robot.h(q, v), J, robot.dJv(q, v), x, xdot, x_ref, xdot_ref, xddot_ref,
                   *args, **kwargs, **extra)

    return policy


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
      :class:`~tsidedu.qp.QPInfeasible`.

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
            u[free] = solve_qp(H, g, *box)[0]
        except NotPositiveDefinite:
            raise ValueError(f"damping must be > 0 when J has rank < n={n} on the joints that may "
                             f"move, got damping={lam}") from None
        except Inconsistent:
            raise QPInfeasible(f"the velocity box {lo} <= u <= {hi} admits no u (quadprog: constraints "
                               f"are inconsistent, also relaxed by {RELAX:g})") from None
    return u


def _velocity_box(n, q, q_min, q_max, v_max, dt):
    """Bounds lo <= u <= hi from |u| <= v_max and q_min <= q + dt u <= q_max (MEE5114 Lecture 12, eq. (3))."""
    v_hi = as_bound(v_max, "v_max", n, "max")
    if np.any(v_hi < 0.0):
        raise ValueError(f"v_max must be >= 0, got {v_hi}")
    lo, hi = -v_hi, v_hi.copy()
    if q_min is not None or q_max is not None:
        if q is None or dt is None:
            raise ValueError("q and dt are required with q_min/q_max (q + dt u within the limits)")
        q, dt = as_vector(q, "q", n), as_positive(dt, "dt")
        q_lo, q_hi = as_bound(q_min, "q_min", n, "min"), as_bound(q_max, "q_max", n, "max")
        if np.any(q_lo > q_hi):
            raise ValueError(f"q_min must be <= q_max, got {q_lo} and {q_hi}")
        lo, hi = np.maximum(lo, (q_lo - q) / dt), np.minimum(hi, (q_hi - q) / dt)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        j = bad[0]
        raise QPInfeasible(f"joint {j}: q + dt u within [q_min, q_max] needs u outside |u| <= v_max "
                           f"(u in [{lo[j]:.4g}, {hi[j]:.4g}] is empty)")
    return lo, hi
