"""Force control: the mass-spring force law, hybrid force/position control and impedance
control (lecture 06_hybrid_force_position; Module 7, force control and hybrid control;
Schöner, *Motor control*, impedance).

Forces: ``f_ext`` is the force the environment exerts *on the tip* (as in
:mod:`tsidedu.sim` logs and Schöner's impedance); ``f``/``f_e`` in the force and hybrid
laws is the force the tip exerts *on the environment* (Module 7), i.e. -f_ext. Errors are
e = x_ref - x, e' = xdot_ref - xdot, e_f = f_ref - f.
"""
from __future__ import annotations

import numpy as np

from .._checks import as_gain, as_matrix, as_vector
from ._feedback import TASK, desired_acceleration
from .task_space import TaskSpace, posture_acceleration

__all__ = ["force_control", "hybrid_force_position", "impedance"]


def force_control(f_e, f_ref, xdot, m, K_e, Kpf, Kdf, Kif=0.0, e_int=None):
    """Force control of a mass on a spring (Module 7, force control of a single mass)::

        f = m [K_e^-1 (Kpf e_f + Kif int e_f) - Kdf x'] + f_ref,       e_f = f_ref - f_e

    the model-based law f = alpha f' + beta with alpha = m K_e^-1, beta = f_ref (the
    measured f_e and the unknown f_dist replaced by f_ref) and f_e' = K_e x'. On the
    plant :class:`~tsidedu.plants.MassSpring` the force obeys
    f_e'' + Kdf f_e' + (Kpf + K_e/m)(f_e - f_ref) = 0; a constant disturbance leaves
    e_f = f_dist / (1 + m Kpf / K_e) unless ``Kif`` > 0 with ``e_int`` = the integral of
    e_f (PI). Vectors and matrices (m the Cartesian mass, K_e the stiffness) work the same
    way.

    >>> force_control(f_e=5.0, f_ref=10.0, xdot=0.0, m=1.0, K_e=1000.0, Kpf=100.0, Kdf=20.0)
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
    return m @ (np.linalg.solve(K_e, u) - as_gain(Kdf, "Kdf", k) @ as_vector(xdot, "xdot", k)) + f_ref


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
                          Kp, Kd, Kpf, Kdf, K_e, R=None,
                          q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Hybrid position/force control in a constraint frame {C} (Module 7, hybrid control;
    Raibert & Craig 1981).

    ``R`` has the axes of {C} as columns (world <- {C}); the selection ``S`` (0/1
    diagonal, in {C}) marks the position-controlled directions (artificial position
    constraints), S' = I - S the force-controlled ones (natural position constraints).
    Vectors are in the world frame, gains and ``S`` in {C}; (.)_C = R^T (.). With the
    task-space dynamics Lambda x'' + mu + p = F - f (f the force on the environment,
    mu + p = J_bar^T h - Lambda J'v as in :func:`~tsidedu.control.operational_space`)::

        a_C = S (xddot_ref + Kd e' + Kp e)_C + S' (K_e^-1 Kpf (f_ref - f)_C - Kdf xdot_C)
        F = Lambda R a_C + mu + p + R S' R^T f_ref,     tau = J^T F (+ N^T tau0)

    i.e. the model-based Cartesian controller in the S directions and the mass-spring
    force law of :func:`force_control` (Lambda as the mass) in the S' directions: the
    feedforward R S' R^T f_ref balances the contact force, so x'' = R a_C + Lambda^-1 (R S' R^T f_ref - f).
    ``f`` is the measured force on the environment (-f_ext of a simulation log).
    Posture arguments as in :func:`~tsidedu.control.operational_space`.

    >>> hybrid_force_position(np.eye(2), [0.0, 0.0], np.eye(2), [0.0, 0.0], [1.0, 0.0], [0.0, 0.0],
    ...                       [1.0, 0.5], [0.0, 0.0], [0.0, 0.0], f=[8.0, 0.0], f_ref=[10.0, 0.0],
    ...                       S=[0, 1], Kp=100.0, Kd=20.0, Kpf=50.0, Kdf=10.0, K_e=1000.0)
    array([10.1, 50. ])
    """
    task = TaskSpace(M, h, J, dJv)
    m = task.m
    S, R = _selection(S, m), _rotation(R, m)
    a_pos = R.T @ desired_acceleration(x, xdot, x_ref, xdot_ref, xddot_ref, Kp, Kd, TASK, m)
    e_f = R.T @ (as_vector(f_ref, "f_ref", m) - as_vector(f, "f", m))
    a_force = (np.linalg.solve(as_gain(K_e, "K_e", m), as_gain(Kpf, "Kpf", m) @ e_f)
               - as_gain(Kdf, "Kdf", m) @ (R.T @ as_vector(xdot, "xdot", m)))
    S_f = np.eye(m) - S
    a_x = R @ (S @ a_pos + S_f @ a_force)
    F_ff = R @ S_f @ R.T @ as_vector(f_ref, "f_ref", m)
    return task.torque(a_x, F_ff, posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n))


def impedance(M, h, J, dJv, x, xdot, x_ref, xdot_ref, xddot_ref, K, D, M_d=None, f_ext=None,
              q=None, v=None, q_posture=None, Kp_posture=25.0, Kd_posture=10.0):
    """Impedance control (Schöner, Motor control, after Hogan 1985): the tip deflection
    d = x - x_ref = -e behaves as M_d d'' + D d' + K d = f_ext.

    ``f_ext`` is the force of the environment on the tip. The law is Schöner's
    tau = J^T (Lambda~ x'' + eta~ - (M x'' + B x' + K x)) in the form

        M_d = None (default, no force sensor):  F = Lambda xddot_ref + mu + p + D e' + K e
            -> Lambda d'' + D d' + K d = f_ext   (the robot's own inertia kept)
        M_d given (needs the measured f_ext):  a = xddot_ref + M_d^-1 (D e' + K e + f_ext),
            F = Lambda a + mu + p - f_ext        -> M_d d'' + D d' + K d = f_ext

    (the closed loop from Lambda x'' + mu + p = F + f_ext), with Lambda, mu + p as in
    :func:`~tsidedu.control.operational_space` and tau = J^T F (+ N^T tau0, posture
    arguments as there). At rest the deflection is d = K^-1 f_ext.

    >>> impedance(np.eye(2), [0.0, 1.0], np.eye(2), [0.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...           [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], K=100.0, D=20.0)
    array([-10.,   1.])
    """
    task = TaskSpace(M, h, J, dJv)
    m = task.m
    a0 = posture_acceleration(q, v, q_posture, Kp_posture, Kd_posture, task.n)
    spring_damper = desired_acceleration(x, xdot, x_ref, xdot_ref, np.zeros(m), K, D, TASK, m, ("K", "D"))
    xddot_ref = as_vector(xddot_ref, "xddot_ref", m)
    if M_d is None:
        return task.torque(xddot_ref, spring_damper, a0)
    if f_ext is None:
        raise ValueError("f_ext (the measured force on the tip) must be given with M_d")
    f_ext = as_vector(f_ext, "f_ext", m)
    a = xddot_ref + np.linalg.solve(as_gain(M_d, "M_d", m), spring_damper + f_ext)
    return task.torque(a, -f_ext, a0)
