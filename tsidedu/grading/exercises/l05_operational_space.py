"""Judges of lecture 05's tests (MEE5114, *Operational space control*; Mathiassen, *8. Motion control*, §8.6;
Module 7, model-based Cartesian control; Khatib's operational-space formulation after Schöner): references
built on :class:`tsidedu.robots.Planar2R` and closed-loop checks of a law or a design, each taking the
answer first."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from scipy.linalg import expm

from tsidedu.control import jacobian_transpose, task_inertia, task_inverse_dynamics, task_policy
from tsidedu.grading.behaviour import check_limits, check_tracking
from tsidedu.grading.checks import check_value
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate
from tsidedu.trajectory import cubic, line, sampled, via_points

STUDY_PATH = ([0.0, 1.0, 2.0], [[0.0, 0.55], [0.0, 1.45], [0.0, 0.55]])


def reference_J(q, l1, l2):
    """The package's 2R Jacobian with these link lengths."""
    return Planar2R(l1=l1, l2=l2).jacobian(q)


def reference_dls(J, xdot_des, damping, weights):
    """Weighted damped least squares: with u = W^-1/2 z it is the plain one of J W^-1/2 in z, solved in
    the SVD basis (each direction scaled by s / (s^2 + damping^2))."""
    root = 1.0 / np.sqrt(np.asarray(weights, dtype=float))
    U, s, Vt = np.linalg.svd(J * root, full_matrices=False)
    return root * (Vt.T @ (s / (s**2 + damping**2) * (U.T @ xdot_des)))


def check_dls_bound(damped_least_squares, J, xdot_des, damping, weights):
    """|W^1/2 u| <= |xdot_des| / (2 damping) (the largest gain of the damped inverse, MEE5114, in z = W^1/2 u)."""
    weights = np.asarray(weights, dtype=float)
    u = damped_least_squares(J, xdot_des, damping, weights.copy())
    bound = float(np.linalg.norm(xdot_des)) / (2 * damping)
    check_value(float(np.linalg.norm(np.sqrt(weights) * u)) <= bound + 1e-9, True,
                label=f"|W^1/2 u| <= |xdot_des| / (2 damping) = {bound:.4g} rad/s at J = {np.round(J, 3).tolist()}, "
                      f"weights {weights.tolist()}")


def check_setpoint(jt_setpoint_policy, payload, q0, x_target):
    """The answer's Jacobian-transpose policy (Mathiassen, eq. (8.110)) brings the tip within 1 mm of the
    target after 2 s, torques within ±800 N·m."""
    robot = Planar2R(payload=payload)
    policy = jt_setpoint_policy(robot, np.array(x_target))
    assert callable(policy), f"jt_setpoint_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(robot, policy, q0, np.zeros(2), T=2.5, dt=1e-3)
    check_limits(log, -800.0, 800.0)
    tip = SimpleNamespace(t=log.t, q=np.array([robot.fk(q) for q in log.q]))
    check_tracking(tip, np.tile(x_target, (len(log.t), 1)), 1e-3, after=2.0, units="m",
                   label=f"tip error along axis {{}} (1 = x, 2 = y) for target {np.round(x_target, 3)}, "
                         f"start q0 = {np.round(q0, 3)}, payload {payload:.2f} kg,")


def check_error_dynamics(task_space_id, payload, offset, wn, zeta, T=1.0):
    """Under the answer's law the tip error of the study's motion stays within 0.3 mm of the solution of
    e'' + Kd e' + Kp e = 0 (Mathiassen, eq. (8.115)) from the same e(0), e'(0) = 0, for T seconds."""
    robot = Planar2R(payload=payload)
    Kp, Kd = wn**2 * np.eye(2), 2.0 * zeta * wn * np.eye(2)
    ref = via_points(*STUDY_PATH, velocities=np.zeros((3, 2)))
    log = simulate(robot, task_policy(task_space_id, robot, ref, Kp, Kd, dt=1e-3),
                   robot.ik(ref(0.0)[0] + offset), np.zeros(2), T)
    e = ref(log.t)[0] - np.array([robot.fk(q) for q in log.q])
    step = expm(np.block([[np.zeros((2, 2)), np.eye(2)], [-Kp, -Kd]]) * 1e-3)   # exact over one 1 ms step
    state, predicted = np.r_[e[0], 0.0, 0.0], np.empty_like(e)
    for k in range(len(log.t)):
        predicted[k], state = state[:2], step @ state
    k = int(np.argmax(np.abs(e - predicted).max(axis=1)))
    check_value(e[k], predicted[k], rtol=0.0, atol=3e-4, units="m",
                label=f"tip error at t={log.t[k]:.3f} s (payload {payload:.2f} kg, start offset "
                      f"{np.round(1e3 * offset, 2)} mm, wn={wn:.3g} rad/s, zeta={zeta:.3g}) against "
                      f"e'' + Kd e' + Kp e = 0, component")


def check_damping(damping, y0, wn=20.0):
    """Task-space inverse dynamics with damped least squares (Kp = wn^2, Kd = 2 wn) on the line
    (1, y0) -> (2.3, y0) m that leaves the workspace: joint speeds within 10 rad/s, tip within 0.5 mm
    for t <= 1 s, within 5 mm of the nearest reachable point after 3 s."""
    assert np.ndim(damping) == 0 and np.isfinite(damping) and damping > 0, (
        f"DAMPING must be a positive number (m/rad), got {damping!r}")
    robot = Planar2R()
    ref = line([1.0, y0], [2.3, y0], 2.0)
    log = simulate(robot, task_policy(task_inverse_dynamics, robot, ref, wn**2, 2.0 * wn, damping=float(damping),
                                      dt=1e-3), robot.ik([1.0, y0]), np.zeros(2), 3.0)
    where = f"(line at y0 = {y0:.3f} m, wn = {wn:.3g} rad/s, damping {damping:g})"
    check_limits(log, -10.0, 10.0, field="v", units="rad/s", label="speed of joint {} " + where)
    tip = np.array([robot.fk(q) for q in log.q])
    early = log.t <= 1.0
    error = np.linalg.norm(tip[early] - ref(log.t[early])[0], axis=1)
    check_value(error.max(), 0.0, atol=5e-4, units="m", label="largest tip error for t <= 1 s " + where)
    end = np.array([2.3, y0])
    check_value(np.linalg.norm(tip[-1] - 2.0 * end / np.linalg.norm(end)), 0.0, atol=5e-3, units="m",
                label="distance of the tip from the nearest reachable point after 3 s " + where)


def reference_N(M, J):
    """N = I - M^-1 J^T Lambda J with the package's Lambda (Khatib's dynamically consistent projector)."""
    return np.eye(M.shape[0]) - np.linalg.solve(M, J.T) @ task_inertia(M, J) @ J


def check_posture(osc_with_posture, payload, x0, wn, drift=0.5):
    """The answer's law controls the tip height of the 2R (a cubic 0.55 -> 1.45 m in 2 s) for 2.5 s with
    q_posture the start: height within 0.5 mm, the tip's x within ``drift`` of x0, torques within ±300 N·m."""
    robot = Planar2R(payload=payload)
    ref = sampled(cubic([0.55], [1.45], 2.0), 2.5)
    q0 = robot.ik([x0, 0.55])
    Kp, Kd = np.array([[wn**2]]), np.array([[2.0 * wn]])

    def policy(t, q, v):
        y_r, yd_r, ydd_r = ref(t)
        J = robot.jacobian(q)[1:]
        return osc_with_posture(robot.M(q), robot.h(q, v), J, robot.dJv(q, v)[1:], robot.fk(q)[1:],
                                J @ v, y_r, yd_r, ydd_r, Kp, Kd, q.copy(), v.copy(), q0.copy())
    log = simulate(robot, policy, q0, np.zeros(2), 2.5)
    where = f"(payload {payload:.2f} kg, x0 = {x0:.3f} m, wn = {wn:.3g} rad/s)"
    check_limits(log, -300.0, 300.0, label="torque on joint {} " + where)
    tip = np.array([robot.fk(q) for q in log.q])
    check_value(np.abs(tip[:, 1] - ref(log.t)[0][:, 0]).max(), 0.0, atol=5e-4, units="m",
                label="largest tip-height error " + where)
    check_value(np.abs(tip[:, 0] - x0).max(), 0.0, atol=drift, units="m",
                label="largest drift of the tip's x (the null-space motion) " + where)


def U_rep(x, centre, radius, rho0, eta):
    """Khatib's repulsive potential of a ball: eta/2 (1/rho - 1/rho0)^2 within rho0 of its surface."""
    rho = np.linalg.norm(x - centre) - radius
    return 0.5 * eta * (1.0 / rho - 1.0 / rho0) ** 2 if rho <= rho0 else 0.0


def check_gradient(repulsive_force, x, centre, radius, rho0, eta):
    """The answer's force is minus the gradient of U_rep (central differences)."""
    where = f"at x={np.round(x, 4)}, centre={np.round(centre, 4)}, radius={radius:.3g}, rho0={rho0:.3g}, eta={eta:.3g}"
    F = np.asarray(repulsive_force(x.copy(), centre.copy(), radius, rho0, eta), dtype=float)
    assert F.shape == x.shape, (f"repulsive_force must return a vector like x (shape {x.shape}), "
                                f"got shape {F.shape} {where}")
    step = 1e-6 * (np.linalg.norm(x - centre) - radius)
    grad = np.array([(U_rep(x + step * u, centre, radius, rho0, eta) - U_rep(x - step * u, centre, radius, rho0, eta))
                     / (2 * step) for u in np.eye(x.size)])
    check_value(F, -grad, rtol=1e-4, atol=1e-9 * eta, units="N", label=f"F_rep {where}, component")


def check_outside(repulsive_force, x, centre, radius, rho0, eta):
    """The answer's force is zero beyond rho0."""
    F = np.asarray(repulsive_force(x.copy(), centre.copy(), radius, rho0, eta), dtype=float)
    check_value(F, np.zeros(x.size), atol=0.0, units="N",
                label=f"F_rep outside the range (rho = {np.linalg.norm(x - centre) - radius:.3g} > rho0 = {rho0:.3g}), "
                      "component")


def check_avoidance(repulsive_force, centre, radius, start, goal, rho0, eta, T=4.0):
    """Jacobian transpose + g(q) to the goal plus J^T F_rep: the tip never enters the obstacle and ends
    within 5 mm of the goal."""
    arm = Planar2R()

    def policy(t, q, v):
        J, x = arm.jacobian(q), arm.fk(q)
        return (jacobian_transpose(J, arm.g(q), x, goal, J @ v, 300.0, 150.0)
                + J.T @ np.asarray(repulsive_force(x, centre.copy(), radius, rho0, eta), dtype=float))

    log = simulate(arm, policy, arm.ik(start), np.zeros(2), T=T)
    tip = np.array([arm.fk(q) for q in log.q])
    gap = np.linalg.norm(tip - centre, axis=1) - radius
    k = int(np.argmin(gap))
    assert gap[k] > 0.0, (f"the tip entered the obstacle (depth {-gap[k] * 1e3:.1f} mm at t={log.t[k]:.3f} s) "
                          f"with centre={centre}, radius={radius}, rho0={rho0}, eta={eta}: is the force pushing away?")
    check_value(np.linalg.norm(tip[-1] - goal), 0.0, atol=5e-3, units="m",
                label=f"distance from the goal {goal} after {T:g} s")


def reference_orientation_error(R, R_ref):
    """The rotation vector of R_ref R^T (scipy's Rotation): e_o with R_ref R^T = exp([e_o]x)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R_ref, dtype=float) @ np.asarray(R, dtype=float).T).as_rotvec()


def turned(R, angle, axis):
    """R turned by ``angle`` (rad) about the world ``axis``: the reference of an orientation task."""
    from scipy.spatial.transform import Rotation

    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix() @ R
