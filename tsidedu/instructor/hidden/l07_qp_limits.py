"""Judges only lecture 07's hidden tests use: cases of the naive position limit (Del Prete, *Joint-Space
Control*, eq. (15)) with the torque box (10), random ones and ones placed where an answer that ignores the
coupling of the joints through M decides wrongly."""
from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
    exercises={
        "qp_torque_arrays": ("tsidedu.qp.program.Program", "tsidedu.qp.limits.torque_rows"),
        "qp_kkt_residual": ("tsidedu.qp.IDQPResult",),
        "qp_active_bounds": ("tsidedu.qp.IDQPResult",),
        "qp_current_rows": ("tsidedu.qp.limits.current_bounds", "tsidedu.qp.limits.torque_rows"),
        "qp_velocity_rows": ("tsidedu.qp.limits.velocity_rows",),
        "qp_naive_feasible": ("tsidedu.qp.id_qp",),
        "qp_limited_move": (),
        "qp_tsid_policy": (),
    },
    kept={
        "tsidedu.qp.id_qp": "the worked examples solve, print and time the program in the kernel",
        "tsidedu.qp.IDQPResult": "what id_qp returns: the worked examples read its active set and KKT residual",
        "tsidedu.qp.program.Program": "id_qp and the controllers build the program in the kernel",
        "tsidedu.qp.limits.torque_rows": "id_qp and the controllers build the program in the kernel",
        "tsidedu.qp.limits.current_bounds": "id_qp and the controllers build the program in the kernel",
        "tsidedu.qp.limits.velocity_rows": "id_qp and the controllers build the program in the kernel",
    },
    why_none={"qp_limited_move": "a design: IDQPController is its tool",
              "qp_tsid_policy": "a design: TSIDController (and tsid_qp under it) is its tool"})


def brake_limits(M, h, q, v, q_max, tau_min, tau_max, dt):
    """(smallest dv_j the torque box allows, by an LP over tau; largest dv_j eq. (15) allows), j the limited joint."""
    j = int(np.flatnonzero(np.isfinite(q_max))[0])
    row = np.linalg.solve(M.T, np.eye(len(h))[j])                      # dv_j = row . (tau - h)
    lp = linprog(row, bounds=list(zip(tau_min, tau_max)), method="highs")
    return lp.fun - row @ h, 2.0 * (q_max[j] - q[j] - dt * v[j]) / dt**2


def boundary_margin(M, h, q, v, q_max, tau_min, tau_max, dt):
    """(smallest dv_j over the torque box) - (allowed dv_j), relative: negative when the program is feasible."""
    smallest, allowed = brake_limits(M, h, q, v, q_max, tau_min, tau_max, dt)
    return (smallest - allowed) / (1.0 + abs(allowed))


def uncoupled_brakes(M, h, tau_min, tau_max, j):
    """The smallest dv_j of two answers that ignore the coupling: the joint alone with inertia M_jj, and the
    joint's own torque through (M^-1)_jj while the others hold (tau_k = h_k)."""
    inv_jj = np.linalg.inv(M)[j, j]
    own = np.array([tau_min[j], tau_max[j]]) - h[j]
    return min(own) / M[j, j], min(inv_jj * own)


def _state(rng, robot):
    """A random state of ``robot`` with one joint moving towards its (not yet placed) upper limit."""
    n = robot.nv
    q, v = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.0, 1.0, n)
    j = int(rng.integers(n))
    v[j] = rng.uniform(0.2, 2.0)
    dt = rng.uniform(5e-4, 5e-3)
    M, h = robot.M(q), robot.h(q, v)
    lim = robot.tau_max.copy() if np.all(np.isfinite(robot.tau_max)) else np.abs(h) + rng.uniform(5.0, 100.0, n)
    return M, h, q, v, j, dt, -lim, lim


def naive_feasibility_cases(rng, robots, random_count=20, coupled_count=6):
    """``random_count`` cases with q_max - q in [-0.5, 2] steps dt v (about half feasible), then
    ``coupled_count`` whose allowed dv_j lies half-way between the true smallest dv_j and an uncoupled
    answer's (alternately the two of :func:`uncoupled_brakes`); none within 1e-6 of the boundary."""
    cases = []
    while len(cases) < random_count:
        M, h, q, v, j, dt, tau_min, tau_max = _state(rng, robots[len(cases) % len(robots)])
        q_max = np.full(len(h), np.inf)
        q_max[j] = q[j] + rng.uniform(-0.5, 2.0) * dt * v[j]
        case = (M, h, q, v, q_max, tau_min, tau_max, dt)
        if abs(boundary_margin(*case)) > 1e-6:
            cases.append(case)
    placed = 0
    while placed < coupled_count:
        M, h, q, v, j, dt, tau_min, tau_max = _state(rng, robots[placed % len(robots)])
        q_max = np.full(len(h), np.inf)
        q_max[j] = q[j] + dt * v[j]                                     # allowed dv_j = 0 here
        smallest, _ = brake_limits(M, h, q, v, q_max, tau_min, tau_max, dt)
        blind = uncoupled_brakes(M, h, tau_min, tau_max, j)[placed % 2]
        if abs(blind - smallest) < 1e-3 * (1.0 + abs(smallest)):
            continue                                                    # the coupling does not matter here
        allowed = 0.5 * (smallest + blind)
        q_max[j] += 0.5 * dt**2 * allowed                               # eq. (15): allowed dv_j = that value
        case = (M, h, q, v, q_max, tau_min, tau_max, dt)
        if abs(boundary_margin(*case)) > 1e-6:
            cases.append(case)
            placed += 1
    return cases
