"""Joint-space control: PD, PD + gravity, PID, computed torque, feedforward, model error
(lecture 04_computed_torque; Del Prete, *Joint-Space Control*; Module 7, the 2R simulation
study; Mathiassen, *Motion control: centralized control*).

Errors are e = q_ref - q, e' = v_ref - v, so every law contains +Kp e + Kd e'.
"""
from __future__ import annotations

import numpy as np

from .._checks import as_finite_scalar, as_gain, as_inertia, as_positive, as_robot, as_vector
from ._feedback import desired_acceleration, diagonal_gain, errors

__all__ = ["pd", "pd_gravity", "computed_torque", "feedforward", "PID", "ComputedTorqueController",
           "reference_policy", "model_uncertainty"]


def pd(q, v, q_ref, v_ref, Kp, Kd):
    """PD law tau = Kp e + Kd e' (Del Prete, Joint-Space Control, eq. 5 without gravity;
    Module 7, PD control).

    ``Kd`` may be zero (pure P control, the undamped case of the Lyapunov lecture); ``Kp`` must be
    positive definite.

    >>> pd([0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([-10.,   0.])
    """
    e, de = errors(q, v, q_ref, v_ref)
    n = e.size
    return as_gain(Kp, "Kp", n) @ e + as_gain(Kd, "Kd", n, semidefinite=True) @ de


def pd_gravity(g, q, v, q_ref, v_ref, Kp, Kd):
    """PD plus gravity compensation tau = Kp e + Kd e' + g(q) (Del Prete, Joint-Space Control,
    eq. 5; Mathiassen, Motion control: centralized control, eq. 8.51). ``g`` is the vector g(q).

    >>> pd_gravity([5.0, 1.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 100.0, 20.0)
    array([-5.,  1.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    return tau + as_vector(g, "g", tau.size)


def computed_torque(M, h, q, v, q_ref, v_ref, a_ref, Kp, Kd, variant="inner"):
    """Computed torque (inverse-dynamics control), Del Prete, Joint-Space Control, eqs. 3-4;
    Mathiassen, Motion control: centralized control, eq. 8.57::

        tau = M (a_ref + Kd e' + Kp e) + h          (variant="inner", eq. 3)
        tau = M a_ref + Kd e' + Kp e + h            (variant="outer", eq. 4)

    With the exact model, eq. 3 gives the linear closed loop e'' + Kd e' + Kp e = 0
    and eq. 4 gives e'' = -M^-1 (Kd e' + Kp e). Pass an estimated model's M and h
    (e.g. of :meth:`~tsidedu.robots.Planar2R.perturbed`) for Mathiassen's eq. 8.62.

    >>> computed_torque(np.diag([2.0, 1.0]), [1.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...                 [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], Kp=100.0, Kd=20.0)
    array([-17.,   1.])
    """
    if variant not in ("inner", "outer"):
        raise ValueError(f"variant must be 'inner' (eq. 3) or 'outer' (eq. 4), got {variant!r}")
    a_des = desired_acceleration(q, v, q_ref, v_ref, a_ref, Kp, Kd)
    n = a_des.size
    M = as_inertia(M, "M", n)
    h = as_vector(h, "h", n)
    if variant == "inner":
        return M @ a_des + h
    a_ref = as_vector(a_ref, "a_ref", n)
    return M @ a_ref + (a_des - a_ref) + h


def feedforward(M_ref, h_ref, q, v, q_ref, v_ref, a_ref, Kp, Kd):
    """Feedforward of the model evaluated on the reference, plus PD (Module 7, the 2R study)::

        tau = M(q_ref) a_ref + h(q_ref, v_ref) + Kp e + Kd e'

    The model terms depend only on the reference, so they can be computed off line.

    >>> feedforward(np.eye(2), [3.0, 0.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0],
    ...             [0.0, 0.0], [1.0, 0.0], Kp=100.0, Kd=20.0)
    array([-6.,  0.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    n = tau.size
    return as_inertia(M_ref, "M_ref", n) @ as_vector(a_ref, "a_ref", n) + as_vector(h_ref, "h_ref", n) + tau


class PID:
    """Joint PID with optional saturation and anti-windup (Del Prete, Joint-Space Control, eq. 6;
    Module 7, PID control)::

        tau = sat(Kp e + Kd e' + I + tau_ff),      I' = Ki e + Kb (tau - tau_unsat)

    The integral ``I`` is held in torque units (I = integral of Ki e dt, forward Euler,
    one step ``dt`` per call, after the output is computed), so that it replaces the
    gravity compensation of eq. 5 at steady state. ``sat`` clips to
    ``[tau_min, tau_max]`` when given (only ``tau_max``: symmetric). Anti-windup:

    * ``integral_limit``: clamp every |I_i| <= integral_limit_i (N m);
    * ``Kb`` > 0: back-calculation (Astrom & Hagglund) -- while the output saturates,
      the excess tau_unsat - tau bleeds the integral at rate Kb (1/s); needs limits.

    ``tau_ff`` (per call) adds a feedforward, e.g. Module 7's modified PID.

    >>> pid = PID(Kp=100.0, Ki=10.0, Kd=20.0, n=1)
    >>> pid([0.1], [0.0], [0.0], [0.0], dt=0.01)
    array([-10.])
    >>> pid([0.1], [0.0], [0.0], [0.0], dt=0.01)      # I = 10 * (-0.1) * 0.01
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
        e, de = errors(q, v, q_ref, v_ref, size=self.n)
        dt = as_positive(dt, "dt")
        tau = self.Kp @ e + self.Kd @ de + self.integral
        if tau_ff is not None:
            tau = tau + as_vector(tau_ff, "tau_ff", self.n)
        out = tau if self.tau_max is None else np.clip(tau, self.tau_min, self.tau_max)
        self.integral = self.integral + dt * (self.Ki @ e + self.Kb * (out - tau))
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
    """Computed torque on a robot model, the fast path (Del Prete, Joint-Space Control, eqs. 3-4;
    Mathiassen, Motion control: centralized control, eq. 8.57).

    Gains are validated once here and stored as vectors when diagonal. A call does
    a handful of numpy operations and one ``robot.rnea(q, v, a)`` (= M a + h; one
    ``pin.rnea`` for a :class:`~tsidedu.robots.PinRobot`)::

        inner: tau = rnea(q, v, a_ref + Kd e' + Kp e)        (eq. 3)
        outer: tau = rnea(q, v, a_ref) + Kd e' + Kp e        (eq. 4)

    The call does **not** check its arguments: q, v, q_ref, v_ref, a_ref must be
    float arrays of length ``robot.nv`` (use :func:`computed_torque` for checked input).
    Pass an estimated model as ``robot`` (e.g. ``robot.perturbed()``) for the
    model-error study of Module 7 and Mathiassen's eq. 8.62.

    >>> from tsidedu.robots import Planar2R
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
        self.Kp, self.Kd = diagonal_gain(Kp, "Kp", n), diagonal_gain(Kd, "Kd", n)
        self._mul_p = np.multiply if self.Kp.ndim == 1 else np.matmul
        self._mul_d = np.multiply if self.Kd.ndim == 1 else np.matmul
        self._rnea = robot.rnea
        self._inner = variant == "inner"

    def __call__(self, q, v, q_ref, v_ref, a_ref):
        fb = self._mul_p(self.Kp, q_ref - q) + self._mul_d(self.Kd, v_ref - v)
        if self._inner:
            return self._rnea(q, v, a_ref + fb)
        return self._rnea(q, v, a_ref) + fb

    def policy(self, reference):
        """Simulator policy tracking ``reference``, see :func:`reference_policy`."""
        return reference_policy(self, reference)


def reference_policy(controller, reference):
    """Turn ``controller(q, v, q_ref, v_ref, a_ref)`` and a trajectory into ``policy(t, q, v)``.

    ``reference(t) -> (q_ref, v_ref, a_ref)`` is any trajectory of :mod:`tsidedu.trajectory`
    (e.g. ``cubic(q0, qf, tf)``, or a :class:`~tsidedu.trajectory.Sampled` one); the policy is
    what :func:`tsidedu.sim.simulate` samples (Del Prete, Joint-Space Control: find tau(t) so
    that q(t) follows the reference q_ref(t)). Its task-space twin is
    :func:`tsidedu.control.task_policy`.

    >>> from tsidedu.robots import Planar2R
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


def model_uncertainty(M, h, M_hat, h_hat, y):
    """eta = (I - M^-1 M_hat) y - M^-1 (h_hat - h), Mathiassen, Motion control: centralized
    control, eqs. 8.63-8.66.

    With the estimated law tau = M_hat y + h_hat (eq. 8.62) the robot accelerates by
    q'' = y - eta (eq. 8.65), so the error e = q_ref - q obeys e'' + Kd e' + Kp e = eta (eq. 8.67).

    >>> model_uncertainty(np.eye(2), [0.0, 0.0], 1.1 * np.eye(2), [0.5, 0.0], [1.0, 2.0])
    array([-0.6, -0.2])
    """
    y = as_vector(y, "y")
    n = y.size
    M = as_inertia(M, "M", n)
    M_hat = as_inertia(M_hat, "M_hat", n)
    dh = as_vector(h_hat, "h_hat", n) - as_vector(h, "h", n)
    return y - np.linalg.solve(M, M_hat @ y + dh)
