"""Control laws as pure functions of the model terms (seeds 000, 001, 002, 003, 004).

Sign convention: tracking errors are e = q - q_ref, e' = v - v_ref (seed 000), so
every law below contains -Kp e - Kd e'. Task-space laws use e = x - x_ref the same
way (Siciliano's x~ = x_d - x of seed 004 is -e). Gains may be scalars, vectors
(diagonal) or symmetric positive-definite matrices (``as_gain``).

Forces: ``f_ext`` is the force the environment exerts *on the tip* (as in
``tsidedu.sim`` logs and seed 002's impedance); ``f``/``f_e`` in the force and
hybrid laws is the force the tip exerts *on the environment* (seed 003), i.e. -f_ext.
"""
from __future__ import annotations

import inspect

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from ._checks import (as_array, as_finite_scalar, as_gain, as_inertia, as_matrix, as_positive, as_robot,
                      as_vector)
from .qp import IDQPController, TSIDController, diff_ik, id_qp, tsid_qp  # the QP laws (seeds 000, 001)
from .plants import MassSpring
from .robots import PinRobot, Planar2R

__all__ = ["pd", "pd_gravity", "computed_torque", "feedforward", "PID",
           "ComputedTorqueController", "reference_policy", "task_policy", "perturbed_model", "model_uncertainty",
           "jacobian_transpose", "task_inverse_dynamics", "task_inertia", "operational_space",
           "MassSpring", "force_control", "hybrid_force_position", "impedance",
           "diff_ik", "id_qp", "tsid_qp", "IDQPController", "TSIDController"]

_JOINT = ("q", "v", "q_ref", "v_ref", "a_ref")
_TASK = ("x", "xdot", "x_ref", "xdot_ref", "xddot_ref")


def _errors(q, v, q_ref, v_ref, names=_JOINT, size=None):
    q = as_vector(q, names[0], size)
    n = q.size
    return (q - as_vector(q_ref, names[2], n), as_vector(v, names[1], n) - as_vector(v_ref, names[3], n))


def _desired_acceleration(y, yd, y_ref, yd_ref, ydd_ref, Kp, Kd, names=_JOINT, size=None, gains=("Kp", "Kd")):
    """a_des = ydd_ref - Kd e' - Kp e (seed 000 eq. (2); seed 004 eq. (8.114) in task space)."""
    e, de = _errors(y, yd, y_ref, yd_ref, names, size)
    n = e.size
    return as_vector(ydd_ref, names[4], n) - as_gain(Kp, gains[0], n) @ e - as_gain(Kd, gains[1], n) @ de


def _diagonal_gain(K, name, n):
    """``as_gain``, kept as its diagonal vector when the matrix is diagonal (so K e is K * e)."""
    K = as_gain(K, name, n)
    d = np.diag(K).copy()
    return d if np.array_equal(K, np.diag(d)) else K


def pd(q, v, q_ref, v_ref, Kp, Kd):
    """PD law tau = -Kp e - Kd e' (seed 000 eq. (5) without gravity; seed 003 "PD control").

    ``Kd`` may be zero (pure P control, the undamped case of the Lyapunov lecture); ``Kp`` must be
    positive definite.

    >>> pd([0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([-10.,   0.])
    """
    e, de = _errors(q, v, q_ref, v_ref)
    n = e.size
    return -as_gain(Kp, "Kp", n) @ e - as_gain(Kd, "Kd", n, semidefinite=True) @ de


def pd_gravity(g, q, v, q_ref, v_ref, Kp, Kd):
    """PD plus gravity compensation tau = -Kp e - Kd e' + g(q) (seed 000 eq. (5), seed 004 eq. (8.51)).

    >>> pd_gravity([5.0, 1.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 100.0, 20.0)
    array([-5.,  1.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    return tau + as_vector(g, "g", tau.size)


def computed_torque(M, h, q, v, q_ref, v_ref, a_ref, Kp, Kd, variant="inner"):
    """Computed torque (inverse-dynamics control), seed 000 eqs. (3)-(4), seed 004 eq. (8.57):

        tau = M (a_ref - Kd e' - Kp e) + h          (variant="inner", eq. (3))
        tau = M a_ref - Kd e' - Kp e + h            (variant="outer", eq. (4))

    With the exact model, eq. (3) gives the linear closed loop e'' + Kd e' + Kp e = 0
    and eq. (4) gives e'' = -M^-1 (Kd e' + Kp e). Pass an estimated model's M and h
    (e.g. of :func:`perturbed_model`) for seed 004's eq. (8.62).

    >>> computed_torque(np.diag([2.0, 1.0]), [1.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...                 [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], Kp=100.0, Kd=20.0)
    array([-17.,   1.])
    """
    if variant not in ("inner", "outer"):
        raise ValueError(f"variant must be 'inner' (eq. 3) or 'outer' (eq. 4), got {variant!r}")
    a_des = _desired_acceleration(q, v, q_ref, v_ref, a_ref, Kp, Kd)
    n = a_des.size
    M = as_inertia(M, "M", n)
    h = as_vector(h, "h", n)
    if variant == "inner":
        return M @ a_des + h
    a_ref = as_vector(a_ref, "a_ref", n)
    return M @ a_ref + (a_des - a_ref) + h


def feedforward(M_ref, h_ref, q, v, q_ref, v_ref, a_ref, Kp, Kd):
    """Feedforward of the model evaluated on the reference, plus PD (seed 003):

        tau = M(q_ref) a_ref + h(q_ref, v_ref) - Kp e - Kd e'

    The model terms depend only on the reference, so they can be computed off line.

    >>> feedforward(np.eye(2), [3.0, 0.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0],
    ...             [0.0, 0.0], [1.0, 0.0], Kp=100.0, Kd=20.0)
    array([-6.,  0.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    n = tau.size
    return as_inertia(M_ref, "M_ref", n) @ as_vector(a_ref, "a_ref", n) + as_vector(h_ref, "h_ref", n) + tau


class PID:
    """Joint PID with optional saturation and anti-windup (seed 000 eq. (6); seed 003 "PID control").

        tau = sat(-Kp e - Kd e' - I + tau_ff),      I' = Ki e + Kb (tau_unsat - tau)

    The integral ``I`` is held in torque units (I = integral of Ki e dt, forward Euler,
    one step ``dt`` per call, after the output is computed), so that it replaces the
    gravity compensation of eq. (5) at steady state. ``sat`` clips to
    ``[tau_min, tau_max]`` when given (only ``tau_max``: symmetric). Anti-windup:

    * ``integral_limit``: clamp every |I_i| <= integral_limit_i (N m);
    * ``Kb`` > 0: back-calculation (Astrom & Hagglund) -- while the output saturates,
      the excess tau_unsat - tau bleeds the integral at rate Kb (1/s); needs limits.

    ``tau_ff`` (per call) adds a feedforward, e.g. seed 003's modified PID.

    >>> pid = PID(Kp=100.0, Ki=10.0, Kd=20.0, n=1)
    >>> pid([0.1], [0.0], [0.0], [0.0], dt=0.01)
    array([-10.])
    >>> pid([0.1], [0.0], [0.0], [0.0], dt=0.01)      # I = 10 * 0.1 * 0.01
    array([-10.01])
    """

    def __init__(self, Kp, Ki, Kd, n=None, tau_min=None, tau_max=None, integral_limit=None, Kb=0.0):
        if n is None:
            shaped = [np.shape(K) for K in (Kp, Ki, Kd) if np.ndim(K) > 0]
            if not shaped:
                raise ValueError("n must be given when Kp, Ki and Kd are all scalars")
            n = shaped[0][0]
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n (the number of joints) must be a positive integer, got {n!r}")
        self.n = n
        self.Kp, self.Kd = as_gain(Kp, "Kp", n), as_gain(Kd, "Kd", n)
        self.Ki = as_gain(Ki, "Ki", n)
        self.tau_min, self.tau_max = _limits(tau_min, tau_max, n)
        self.integral_limit = (None if integral_limit is None
                               else _nonnegative(integral_limit, "integral_limit", n))
        self.Kb = _nonnegative(Kb, "Kb", n)
        if np.any(self.Kb > 0) and self.tau_max is None:
            raise ValueError("Kb (back-calculation) needs tau_max (and optionally tau_min)")
        self.integral = np.zeros(n)

    def reset(self):
        """Forget the integral (I = 0)."""
        self.integral = np.zeros(self.n)

    def __call__(self, q, v, q_ref, v_ref, dt, tau_ff=None):
        """Torque for the current state; then integrate over ``dt`` seconds."""
        e, de = _errors(q, v, q_ref, v_ref, size=self.n)
        dt = as_positive(dt, "dt")
        tau = -self.Kp @ e - self.Kd @ de - self.integral
        if tau_ff is not None:
            tau = tau + as_vector(tau_ff, "tau_ff", self.n)
        out = tau if self.tau_max is None else np.clip(tau, self.tau_min, self.tau_max)
        self.integral = self.integral + dt * (self.Ki @ e + self.Kb * (tau - out))
        if self.integral_limit is not None:
            self.integral = np.clip(self.integral, -self.integral_limit, self.integral_limit)
        return out

    def policy(self, reference, dt):
        """Simulator policy (t, q, v) -> tau tracking ``reference(t) -> (q_ref, v_ref, ...)``.

        ``dt`` must be the simulation step (the policy is called once per step).
        """
        if not callable(reference):
            raise ValueError(f"reference must be callable t -> (q, qd, qdd), got {type(reference).__name__}")
        dt = as_positive(dt, "dt")
        return lambda t, q, v: self(q, v, *reference(t)[:2], dt)


def _limits(tau_min, tau_max, n):
    if tau_max is None:
        if tau_min is not None:
            raise ValueError("tau_min needs tau_max")
        return None, None
    hi = as_vector(tau_max, "tau_max", n)
    lo = -hi if tau_min is None else as_vector(tau_min, "tau_min", n)
    if np.any(lo > hi):
        raise ValueError(f"tau_min must be <= tau_max, got {lo} and {hi}")
    return lo, hi


def _nonnegative(x, name, n):
    a = as_vector(np.full(n, as_finite_scalar(x, name)) if np.ndim(x) == 0 else x, name, n)
    if np.any(a < 0):
        raise ValueError(f"{name} must be >= 0, got {a}")
    return a


class ComputedTorqueController:
    """Computed torque on a robot model, the fast path (seed 000 eqs. (3)-(4), seed 004 eq. (8.57)).

    Gains are validated once here and stored as vectors when diagonal. A call does
    a handful of numpy operations and one ``robot.rnea(q, v, a)`` (= M a + h; one
    ``pin.rnea`` for a :class:`~tsidedu.robots.PinRobot`)::

        inner: tau = rnea(q, v, a_ref - Kd e' - Kp e)        (eq. (3))
        outer: tau = rnea(q, v, a_ref) - Kd e' - Kp e        (eq. (4))

    The call does **not** check its arguments: q, v, q_ref, v_ref, a_ref must be
    float arrays of length ``robot.nv`` (use :func:`computed_torque` for checked input).
    Pass an estimated model as ``robot`` (e.g. :func:`perturbed_model`) for the
    model-error study of seed 003 / seed 004 eq. (8.62).

    >>> arm = Planar2R()
    >>> ctrl = ComputedTorqueController(arm, Kp=[100.0, 100.0], Kd=20.0)
    >>> q, z = np.array([0.1, 0.0]), np.zeros(2)
    >>> bool(np.allclose(ctrl(q, z, z, z, z), arm.M(q) @ [-10.0, 0.0] + arm.g(q)))
    True
    """

    def __init__(self, robot, Kp, Kd, variant="inner"):
        if variant not in ("inner", "outer"):
            raise ValueError(f"variant must be 'inner' (eq. 3) or 'outer' (eq. 4), got {variant!r}")
        n = as_robot(robot, needs=("nv", "rnea")).nv
        self.robot, self.variant = robot, variant
        self.Kp, self.Kd = _diagonal_gain(Kp, "Kp", n), _diagonal_gain(Kd, "Kd", n)
        self._mul_p = np.multiply if self.Kp.ndim == 1 else np.matmul
        self._mul_d = np.multiply if self.Kd.ndim == 1 else np.matmul
        self._rnea = robot.rnea
        self._inner = variant == "inner"

    def __call__(self, q, v, q_ref, v_ref, a_ref):
        fb = self._mul_p(self.Kp, q - q_ref) + self._mul_d(self.Kd, v - v_ref)
        if self._inner:
            return self._rnea(q, v, a_ref - fb)
        return self._rnea(q, v, a_ref) - fb

    def policy(self, reference):
        """Simulator policy tracking ``reference``, see :func:`reference_policy`."""
        return reference_policy(self, reference)


def reference_policy(controller, reference):
    """Turn ``controller(q, v, q_ref, v_ref, a_ref)`` and a trajectory into ``policy(t, q, v)``.

    ``reference(t) -> (q_ref, qd_ref, qdd_ref)`` is any trajectory of
    :mod:`tsidedu.trajectory` (e.g. ``cubic(q0, qf, tf)``); the policy is what
    :func:`tsidedu.sim.simulate` samples (seed 000: find tau(t) so that q(t) follows q^r(t)).

    >>> arm = Planar2R()
    >>> ctrl = ComputedTorqueController(arm, Kp=100.0, Kd=20.0)
    >>> hold = lambda t: (np.array([0.3, 0.2]), np.zeros(2), np.zeros(2))
    >>> policy = reference_policy(ctrl, hold)
    >>> bool(np.allclose(policy(0.0, np.array([0.3, 0.2]), np.zeros(2)), arm.g([0.3, 0.2])))
    True
    """
    if not callable(controller):
        raise ValueError(f"controller must be callable (q, v, q_ref, v_ref, a_ref) -> tau, "
                         f"got {type(controller).__name__}")
    if not callable(reference):
        raise ValueError(f"reference must be callable t -> (q, qd, qdd), got {type(reference).__name__}")

    def policy(t, q, v):
        q_ref, v_ref, a_ref = reference(t)
        return controller(q, v, q_ref, v_ref, a_ref)

    return policy


def task_policy(law, robot, reference, *args, environment=None, dt=None, **kwargs):
    """Turn a task-space law and a tip trajectory into ``policy(t, q, v)``, the twin of
    :func:`reference_policy` for :func:`task_inverse_dynamics`, :func:`operational_space`,
    :func:`impedance` and :func:`hybrid_force_position` (Module 7, model-based Cartesian control)::

        policy(t, q, v) = law(M(q), h(q, v), J(q), J'(q, v) v, fk(q), J v,
                              x_ref(t), xdot_ref(t), xddot_ref(t), *args, **kwargs)

    with the model terms of ``robot`` (the controller's model, e.g. a
    :meth:`~tsidedu.robots.Planar2R.perturbed` estimate; the simulator may integrate
    another) and ``reference(t) -> (x_ref, xdot_ref, xddot_ref)``, sampled once on the
    grid when ``dt`` (the simulation step) is given and ``reference`` has a ``duration``.
    ``environment`` (a :class:`~tsidedu.contact.SpringWall`, :class:`~tsidedu.contact.SpringDisc`)
    is the force sensor: its force on the tip at (x, xdot) is passed as the law's ``f``
    argument negated (force on the environment, :func:`hybrid_force_position`) or as its
    ``f_ext`` (:func:`impedance`). With ``q_posture`` in ``kwargs`` the law also gets q and v.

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
        from .trajectory import sampled

        reference = sampled(reference, reference.duration, dt)
    sensor = None
    if environment is not None:
        from .contact import Environment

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


def perturbed_model(robot, mass_scale=1.1, com_scale=1.05):
    """An estimated model: link masses x ``mass_scale``, centre-of-mass distances x ``com_scale``.

    The defaults are the model error of the seed 003 2R study ("10 % error in m_i and
    5 % error in r_i"). For a :class:`Planar2R` the link masses m1, m2 and CoM
    distances r1, r2 are scaled (inertias about the CoM, lengths and payload kept);
    for a :class:`PinRobot` every body's mass and CoM lever (so also a payload merged
    into its link). The true robot is not modified.

    >>> est = perturbed_model(Planar2R())
    >>> round(est.m1, 4), round(est.r1, 5)
    (13.7016, 0.81165)
    """
    ms, cs = as_positive(mass_scale, "mass_scale"), as_positive(com_scale, "com_scale")
    if isinstance(robot, Planar2R):
        return Planar2R(robot.l1, robot.l2, robot.r1 * cs, robot.r2 * cs, robot.m1 * ms, robot.m2 * ms,
                        robot.I1, robot.I2, robot.payload, robot.gravity)
    if isinstance(robot, PinRobot):
        import pinocchio as pin

        model = robot.model.copy()
        for i, body in enumerate(model.inertias):
            model.inertias[i] = pin.Inertia(body.mass * ms, body.lever * cs, body.inertia)
        return PinRobot(model, robot.frame, robot.visual_model, robot.collision_model,
                        name=f"{robot.name} (estimate)")
    raise ValueError(f"robot must be a Planar2R or a PinRobot, got {type(robot).__name__}")


def model_uncertainty(M, h, M_hat, h_hat, y):
    """eta = (I - M^-1 M_hat) y - M^-1 (h_hat - h), seed 004 eqs. (8.63)-(8.66).

    With the estimated law tau = M_hat y + h_hat (8.62) the robot accelerates by
    q'' = y - eta (8.65), so the error obeys e'' + Kd e' + Kp e = -eta (8.67 with e = -q~).

    >>> model_uncertainty(np.eye(2), [0.0, 0.0], 1.1 * np.eye(2), [0.5, 0.0], [1.0, 2.0])
    array([-0.6, -0.2])
    """
    y = as_vector(y, "y")
    n = y.size
    M = as_inertia(M, "M", n)
    M_hat = as_inertia(M_hat, "M_hat", n)
    dh = as_vector(h_hat, "h_hat", n) - as_vector(h, "h", n)
    return y - np.linalg.solve(M, M_hat @ y + dh)


def jacobian_transpose(J, g, x, x_ref, xdot, Kp, Kd, v=None, Kd_joint=None):
    """Jacobian-transpose set-point control with gravity compensation, seed 004 eq. (8.110):

        tau = g(q) + J^T (Kp (x_ref - x) - Kd xdot)  [- Kd_joint v],      xdot = J qdot

    V = 1/2 qdot^T M qdot + 1/2 e^T Kp e decreases (8.111); the rest point has
    J^T Kp (x_ref - x) = 0 (8.112), so x = x_ref where J has full row rank. For a
    redundant arm (n > m) eq. (8.110) leaves the null-space motion undamped: give the
    joint velocity ``v`` and a joint damping ``Kd_joint`` (then Vdot also has -v^T Kd_joint v).

    >>> jacobian_transpose(np.eye(2), [1.0, 2.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], 100.0, 10.0)
    array([-9.,  2.])
    """
    J = as_matrix(J, "J")
    m, n = J.shape
    g = as_vector(g, "g", n)
    e, xdot = _errors(x, xdot, x_ref, np.zeros(m), _TASK, m)
    tau = g - J.T @ (as_gain(Kp, "Kp", m) @ e + as_gain(Kd, "Kd", m) @ xdot)
    if Kd_joint is None:
        return tau
    if v is None:
        raise ValueError("v (the joint velocity) must be given with Kd_joint")
    return tau - as_gain(Kd_joint, "Kd_joint", n) @ as_vector(v, "v", n)


def _posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, n):
    """a0 = -Kp0 (q - q_posture) - Kd0 v, the null-space posture task (None without q_posture)."""
    if q_posture is None:
        return None
    if q is None or v is None:
        raise ValueError("q and v must be given with q_posture (the posture term needs the state)")
    return _desired_acceleration(q, v, q_posture, np.zeros(n), np.zeros(n), Kp_posture, Kd_posture,
                                 ("q", "v", "q_posture", "v_ref", "a_ref"), n, ("Kp_posture", "Kd_posture"))


def task_inverse_dynamics(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, damping=0.0,
                          q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Task-space inverse dynamics, seed 004 eqs. (8.113)-(8.114) (seed 001 eq. (7)):

        xddot_des = xddot_ref - Kd (xdot - xdot_ref) - Kp (x - x_ref)
        a = J^# (xddot_des - J'v) + (I - J^# J) a0,      tau = M a + h

    so that x'' = J a + J'v = xddot_des: e'' + Kd e' + Kp e = 0 (8.115).
    ``J^#``: the Moore-Penrose pseudo-inverse (``np.linalg.pinv``; J^-1 for a square,
    regular J; for n > m the minimum-norm joint acceleration) or, with
    ``damping`` = lambda > 0, damped least squares J^T (J J^T + lambda^2 I)^-1 (robust
    near singularities, at the price of a task error). ``a0`` = -Kp_posture (q - q_posture)
    - Kd_posture v is a posture task in the null space, used when ``q_posture`` is given.

    >>> task_inverse_dynamics(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
    ...                       [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([10.,  1.])
    """
    task = _TaskSpace(M, h, J, dJv)
    a_x = _desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, _TASK, task.m)
    lam = as_positive(damping, "damping", strict=False)
    if lam == 0.0:
        J_pinv = np.linalg.pinv(task.J)
    else:
        J_pinv = np.linalg.solve(task.J @ task.J.T + lam**2 * np.eye(task.m), task.J).T
    a = J_pinv @ (a_x - task.dJv)
    a0 = _posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n)
    if a0 is not None:
        a = a + a0 - J_pinv @ (task.J @ a0)
    return task.M @ a + task.h


def task_inertia(M, J):
    """Operational-space inertia Lambda = (J M^-1 J^T)^-1 (seed 002, Khatib 1987;
    seed 003 "Cartesian equations of motion": M_X = J^-T M J^-1 for a square J).

    >>> task_inertia(np.diag([2.0, 1.0]), [[1.0, 1.0]]).round(4)
    array([[0.6667]])
    """
    m, n = as_matrix(J, "J").shape
    return _TaskSpace(M, np.zeros(n), J, np.zeros(m)).khatib()[0]


class _TaskSpace:
    """Validated model terms of one task; ``khatib()`` adds Lambda and J_bar = M^-1 J^T Lambda."""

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
        """tau = J^T F + N^T tau0 with F = Lambda (a_x - J'v) + mu + p (+ F_extra),
        mu + p = J_bar^T h - Lambda J'v, N = I - J_bar J, tau0 = M a0 + h (posture) or 0."""
        Lambda, J_bar = self.khatib()
        F = Lambda @ (a_x - self.dJv) + J_bar.T @ self.h
        if F_extra is not None:
            F = F + F_extra
        tau = self.J.T @ F
        if a0 is not None:
            tau0 = self.M @ a0 + self.h
            tau = tau + tau0 - self.J.T @ (J_bar.T @ tau0)
        return tau


def operational_space(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd,
                      q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Khatib's operational-space control (seed 002; seed 003 "model-based Cartesian control"):

        Lambda = (J M^-1 J^T)^-1,   J_bar = M^-1 J^T Lambda,   N = I - J_bar J
        mu + p = J_bar^T h - Lambda J'v                (task-space Coriolis + gravity)
        F = Lambda xddot_des + mu + p,   xddot_des = xddot_ref - Kd e' - Kp e
        tau = J^T F + N^T tau0

    giving x'' = xddot_des (unit-mass error dynamics, seed 003); J M^-1 N^T = 0, so
    tau0 never disturbs the task. Redundant arms (n > m): with ``q_posture``,
    tau0 = M a0 + h with a0 = -Kp_posture (q - q_posture) - Kd_posture v, and then
    a = J_bar (xddot_des - J'v) + N a0 (task_inverse_dynamics with J^# = J_bar);
    without it tau0 = 0 (Khatib's formula as written: the null space is not compensated).

    >>> operational_space(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...                   [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([-10.,   1.])
    """
    task = _TaskSpace(M, h, J, dJv)
    a_x = _desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, _TASK, task.m)
    return task.torque(a_x, a0=_posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n))


def force_control(f_e, f_ref, xdot, m, K_e, Kpf, Kvf, Kif=0.0, e_int=None):
    """Force control of a mass on a spring, seed 003 ("force control of a single mass"):

        f = m [K_e^-1 (Kpf e_f + Kif int e_f) - Kvf x'] + f_ref,       e_f = f_ref - f_e

    the model-based law f = alpha f' + beta with alpha = m K_e^-1, beta = f_ref (the
    measured f_e and the unknown f_dist replaced by f_ref) and f_e' = K_e x'. On the
    plant :class:`MassSpring` the force obeys f_e'' + Kvf f_e' + (Kpf + K_e/m)(f_e - f_ref) = 0
    (the slide's dropped derivative terms included as zero); a constant disturbance
    leaves e_f = f_dist / (1 + m Kpf / K_e) (the OCR lost Kpf) unless ``Kif`` > 0 with
    ``e_int`` = the integral of e_f (PI). Vectors and matrices (m the Cartesian mass, K_e
    the stiffness) work the same way.

    >>> force_control(f_e=5.0, f_ref=10.0, xdot=0.0, m=1.0, K_e=1000.0, Kpf=100.0, Kvf=20.0)
    array([10.5])
    """
    f_ref = as_vector(f_ref, "f_ref")
    k = f_ref.size
    e_f = f_ref - as_vector(f_e, "f_e", k)
    u = as_gain(Kpf, "Kpf", k) @ e_f
    if e_int is not None:
        u = u + as_gain(Kif, "Kif", k) @ as_vector(e_int, "e_int", k)
    elif np.any(np.asarray(Kif) != 0):
        raise ValueError("e_int (the integral of f_ref - f_e) must be given with Kif")
    m, K_e = as_gain(m, "m", k), as_gain(K_e, "K_e", k)
    return m @ (np.linalg.solve(K_e, u) - as_gain(Kvf, "Kvf", k) @ as_vector(xdot, "xdot", k)) + f_ref


def _selection(S, m):
    S = np.diag(as_vector(S, "S", m)) if np.ndim(S) == 1 else as_matrix(S, "S", (m, m))
    if not np.array_equal(S, np.diag(np.diag(S))) or not np.all(np.isin(np.diag(S), (0.0, 1.0))):
        raise ValueError(f"S must be a diagonal selection matrix of 0s and 1s, got {S.tolist()}")
    return S


def _rotation(R, m):
    if R is None:
        return np.eye(m)
    R = as_matrix(R, "R", (m, m))
    if not np.allclose(R.T @ R, np.eye(m), atol=1e-9) or np.linalg.det(R) < 0:
        raise ValueError("R must be a rotation matrix (R^T R = I, det R = +1): the constraint-frame axes")
    return R


def hybrid_force_position(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, f, f_ref, S,
                          Kp, Kd, Kpf, Kvf, K_e, R=None,
                          q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Hybrid position/force control in a constraint frame {C} (seed 003, Fig. 28; Raibert & Craig 1981).

    ``R`` has the axes of {C} as columns (world <- {C}); the selection ``S`` (0/1
    diagonal, in {C}) marks the position-controlled directions (artificial position
    constraints), S' = I - S the force-controlled ones (natural position constraints).
    Vectors are in the world frame, gains and ``S`` in {C}. With c = R^T (.):

        a_C = S (xddot_ref - Kd e' - Kp e)_C + S' (K_e^-1 Kpf (f_ref - f)_C - Kvf xdot_C)
        F = Lambda (R a_C - J'v) + mu + p + R S' R^T f_ref,     tau = J^T F (+ N^T tau0)

    i.e. the model-based Cartesian controller in the S directions and the mass-spring
    force law of :func:`force_control` (Lambda as the mass) in the S' directions.
    ``f`` is the measured force on the environment (-f_ext of a simulation log).
    Posture arguments as in :func:`operational_space`.

    >>> hybrid_force_position(np.eye(2), [0.0, 0.0], np.eye(2), [0.0, 0.0], [1.0, 0.0], [0.0, 0.0],
    ...                       [1.0, 0.5], [0.0, 0.0], [0.0, 0.0], f=[8.0, 0.0], f_ref=[10.0, 0.0],
    ...                       S=[0, 1], Kp=100.0, Kd=20.0, Kpf=50.0, Kvf=10.0, K_e=1000.0)
    array([10.1, 50. ])
    """
    task = _TaskSpace(M, h, J, dJv)
    m = task.m
    S, R = _selection(S, m), _rotation(R, m)
    a_pos = R.T @ _desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, _TASK, m)
    e_f = R.T @ (as_vector(f_ref, "f_ref", m) - as_vector(f, "f", m))
    a_force = (np.linalg.solve(as_gain(K_e, "K_e", m), as_gain(Kpf, "Kpf", m) @ e_f)
               - as_gain(Kvf, "Kvf", m) @ (R.T @ as_vector(xdot, "xdot", m)))
    S_f = np.eye(m) - S
    a_x = R @ (S @ a_pos + S_f @ a_force)
    F_ff = R @ S_f @ R.T @ as_vector(f_ref, "f_ref", m)
    return task.torque(a_x, F_ff, _posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n))


def impedance(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, K, D, M_d=None, f_ext=None,
              q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Impedance control (seed 002, Hogan 1985): the tip behaves as M_d e'' + D e' + K e = f_ext.

    e = x - x_ref; ``f_ext`` is the force of the environment on the tip. The law is
    seed 002's tau = J^T (Lambda~ x'' + eta~ - (M x'' + B x' + K x)) in the form

        M_d = None (default, no force sensor):  F = Lambda xddot_ref + mu + p - D e' - K e
            -> Lambda e'' + D e' + K e = f_ext   (the robot's own inertia kept)
        M_d given (needs the measured f_ext):  a = xddot_ref + M_d^-1 (f_ext - D e' - K e),
            F = Lambda a + mu + p - f_ext        -> M_d e'' + D e' + K e = f_ext

    with Lambda, mu + p as in :func:`operational_space` and tau = J^T F (+ N^T tau0,
    posture arguments as there). At rest the deflection is e = K^-1 f_ext.

    >>> impedance(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...           [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], K=100.0, D=20.0)
    array([-10.,   1.])
    """
    task = _TaskSpace(M, h, J, dJv)
    m = task.m
    a0 = _posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n)
    spring_damper = _desired_acceleration(x, xdot, x_ref, xdot_ref, np.zeros(m), K, D, _TASK, m, ("K", "D"))
    xddot_ref = as_vector(xddot_ref, "xddot_ref", m)
    if M_d is None:
        return task.torque(xddot_ref, spring_damper, a0)
    if f_ext is None:
        raise ValueError("f_ext (the measured force on the tip) must be given with M_d")
    f_ext = as_vector(f_ext, "f_ext", m)
    a = xddot_ref + np.linalg.solve(as_gain(M_d, "M_d", m), f_ext + spring_damper)
    return task.torque(a, -f_ext, a0)
