"""Fixed-step simulation of M(q) v' + h(q, v) = tau + tau_ext under any control policy.

The controller is digital: ``policy(t, q, v) -> tau`` is sampled once per step and
held over it (zero-order hold). The plant is integrated with semi-implicit
(symplectic) Euler, ``v += dt a; q += dt v``, or with classical RK4 on the held torque.
An optional contact environment (:mod:`tsidedu.contact`: a :class:`~tsidedu.contact.SpringWall` or a
:class:`~tsidedu.contact.SpringDisc`) adds the joint torque J^T f of its force on the tip.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import as_positive, as_robot, as_vector
from .contact import Environment

__all__ = ["SimLog", "SimulationDiverged", "simulate", "torque_limits"]


class SimulationDiverged(ValueError):
    """The state left the finite numbers: the closed loop is unstable or dt too large."""


@dataclass
class SimLog:
    """Simulation record: row k is the state at ``t[k]`` and the torque applied from ``t[k]`` on.

    ``f_ext`` holds the environment's force on the tip (zeros without an environment).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    f_ext: np.ndarray

    def __len__(self):
        return len(self.t)

    def every(self, k):
        """The log at every ``k``-th sample (e.g. the states a graded run evaluates V along).

        >>> log = SimLog(*(np.arange(10.0)[:, None] for _ in range(5)))
        >>> log.every(4).t.ravel()
        array([0., 4., 8.])
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"k must be a positive integer, got {k!r}")
        return SimLog(self.t[::k], self.q[::k], self.v[::k], self.tau[::k], self.f_ext[::k])


def torque_limits(robot, tau_limits):
    """Return (tau_min, tau_max) from ``tau_limits``.

    ``"robot"`` takes the robot's ``tau_max`` (symmetric), a vector ``t`` means
    -t <= tau <= t, a pair ``(tau_min, tau_max)`` is used as given.

    >>> from tsidedu.robots import Planar2R
    >>> torque_limits(Planar2R(), [100.0, 50.0])
    (array([-100.,  -50.]), array([100.,  50.]))
    """
    n = as_robot(robot, needs=("nv",)).nv
    if isinstance(tau_limits, str):
        if tau_limits != "robot":
            raise ValueError(f"tau_limits must be 'robot', a vector or a pair, got {tau_limits!r}")
        hi = np.asarray(robot.tau_max, dtype=float)
        return -hi, hi.copy()
    arr = np.asarray(tau_limits, dtype=float)
    if arr.ndim == 2 and arr.shape == (2, n):
        lo, hi = arr[0].copy(), arr[1].copy()
    else:
        hi = as_vector(tau_limits, "tau_limits", n)
        lo = -hi
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValueError("tau_limits must not contain NaN")
    if np.any(lo > hi):
        raise ValueError(f"tau_limits: tau_min must be <= tau_max, got {lo} and {hi}")
    return lo, hi


def _tip_force_torque(robot, environment, q, v):
    """Contact force of ``environment`` on the tip and its joint torque J^T f."""
    J = robot.jacobian(q)[: environment.dim]
    p = robot.fk(q)[: environment.dim]
    f = environment.force(p, J @ v)
    return f, J.T @ f


def simulate(robot, policy, q0, v0, T, dt=1e-3, method="euler", tau_limits=None,
             disturbance=None, environment=None):
    """Simulate ``robot`` under ``policy(t, q, v) -> tau`` for ``T`` seconds.

    Parameters
    ----------
    robot : Planar2R or PinRobot
    policy : callable ``(t, q, v) -> tau``, sampled every ``dt`` and held (ZOH).
    q0, v0 : initial state.
    T, dt : duration and step [s]; the log has ``round(T / dt) + 1`` rows.
    method : ``"euler"`` (semi-implicit, default) or ``"rk4"``.
    tau_limits : None (no saturation), ``"robot"``, a vector or ``(tau_min, tau_max)``:
        the commanded torque is clipped to it, the log records the clipped torque.
    disturbance : None, a constant torque vector, or ``d(t, q, v) -> tau`` added to tau.
    environment : a contact environment (:class:`~tsidedu.contact.Environment`: a
        :class:`~tsidedu.contact.SpringWall`, a :class:`~tsidedu.contact.SpringDisc`) acting on the
        tip position ``robot.fk``.

    Returns
    -------
    SimLog with arrays ``t, q, v, tau, f_ext``.

    >>> from tsidedu.robots import Planar2R
    >>> arm = Planar2R()
    >>> hold = lambda t, q, v: arm.g(q)          # gravity compensation only
    >>> log = simulate(arm, hold, [0.3, 0.2], [0.0, 0.0], T=0.5)
    >>> log.q.shape, bool(np.allclose(log.q[-1], [0.3, 0.2]))
    ((501, 2), True)
    """
    n = as_robot(robot, needs=("nq", "nv", "aba")).nv
    q = as_vector(q0, "q0", robot.nq).copy()
    v = as_vector(v0, "v0", n).copy()
    T = as_positive(T, "T")
    dt = as_positive(dt, "dt")
    if dt > T:
        raise ValueError(f"dt must be <= T, got dt={dt} and T={T}")
    if method not in ("euler", "rk4"):
        raise ValueError(f"method must be 'euler' or 'rk4', got {method!r}")
    if not callable(policy):
        raise ValueError(f"policy must be callable (t, q, v) -> tau, got {type(policy).__name__}")
    if environment is not None and not isinstance(environment, Environment):
        raise ValueError(f"environment must be None or a contact environment (SpringWall, SpringDisc: "
                         f"dim and force(p, pdot)), got {type(environment).__name__}")
    lo, hi = (None, None) if tau_limits is None else torque_limits(robot, tau_limits)
    dist = _disturbance(disturbance, n)
    steps = int(round(T / dt))
    dim = 0 if environment is None else environment.dim
    t_log = np.arange(steps + 1) * dt
    q_log, v_log = np.empty((steps + 1, robot.nq)), np.empty((steps + 1, n))
    tau_log, f_log = np.empty((steps + 1, n)), np.zeros((steps + 1, dim))

    def accel(t, q, v, tau):
        """Plant acceleration with disturbance and contact (and the contact force)."""
        u = tau if dist is None else tau + dist(t, q, v)
        if environment is None:
            return robot.aba(q, v, u), None
        f, tau_f = _tip_force_torque(robot, environment, q, v)
        return robot.aba(q, v, u + tau_f), f

    plain = dist is None and environment is None
    times = t_log.tolist()             # policies get Python floats (numpy scalars are slower)
    try:
        for k in range(steps + 1):
            t = times[k]
            # a copy: a policy may return a buffer it overwrites later (pinocchio's data.tau)
            tau = _check_tau(policy(t, q, v), n, t).copy() if k == 0 else np.array(policy(t, q, v), dtype=float)
            if lo is not None:
                tau = np.clip(tau, lo, hi)
            q_log[k], v_log[k], tau_log[k] = q, v, tau
            if k == steps:
                if environment is not None:
                    f_log[k] = _tip_force_torque(robot, environment, q, v)[0]
                break
            if method == "euler":
                a, f = (robot.aba(q, v, tau), None) if plain else accel(t, q, v, tau)
                v = v + dt * a
                q = q + dt * v
            else:
                q, v, f = _rk4_step(accel, t, q, v, tau, dt)
            if f is not None:
                f_log[k] = f
            if k % 64 == 0 and not np.isfinite(v).all():
                raise _diverged(t, dt)
    except ValueError as exc:          # a checked function (policy, robot.fk) met the diverged state
        if isinstance(exc, SimulationDiverged) or (np.isfinite(q).all() and np.isfinite(v).all()):
            raise
        raise _diverged(t, dt) from exc
    if not (np.isfinite(q_log).all() and np.isfinite(v_log).all() and np.isfinite(tau_log).all()):
        raise SimulationDiverged("simulation diverged: the log holds non-finite values "
                                 f"(unstable closed loop, or dt={dt} too large)")
    return SimLog(t_log, q_log, v_log, tau_log, f_log)


def _diverged(t, dt):
    return SimulationDiverged(f"simulation diverged at t={t:.4g} s: the state is not finite "
                              f"(unstable closed loop, or dt={dt} too large)")


def _rk4_step(accel, t, q, v, tau, dt):
    """One classical Runge-Kutta step of (q, v)' = (v, a) with the torque held."""
    a1, f = accel(t, q, v, tau)
    q2, v2 = q + 0.5 * dt * v, v + 0.5 * dt * a1
    a2, _ = accel(t + 0.5 * dt, q2, v2, tau)
    q3, v3 = q + 0.5 * dt * v2, v + 0.5 * dt * a2
    a3, _ = accel(t + 0.5 * dt, q3, v3, tau)
    q4, v4 = q + dt * v3, v + dt * a3
    a4, _ = accel(t + dt, q4, v4, tau)
    q_next = q + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v_next = v + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return q_next, v_next, f


def _check_tau(tau, n, t):
    try:
        return as_vector(tau, "policy output tau", n)
    except ValueError as exc:
        raise ValueError(f"at t={t}: {exc}") from None


def _disturbance(disturbance, n):
    """Normalise ``disturbance`` to None or a callable (t, q, v) -> torque."""
    if disturbance is None:
        return None
    if callable(disturbance):
        return disturbance
    d = as_vector(disturbance, "disturbance", n)
    return lambda t, q, v: d

