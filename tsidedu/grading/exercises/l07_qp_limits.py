"""Judges of lecture 07's tests (Del Prete, *Joint-Space Control*, inverse-dynamics control as a
least-squares program with torque, current, velocity and position limits, eqs. (7)-(15); TSID): the
answer's arrays and rows against :mod:`tsidedu.qp`, and closed-loop checks of a design, each taking the
answer first."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import quadprog

from tsidedu.grading.behaviour import check_limits
from tsidedu.grading.checks import check_constraint_rows, check_value
from tsidedu.grading.inputs import random_state
from tsidedu.lecture import limits_for
from tsidedu.qp import IDQPResult, id_qp
from tsidedu.sim import simulate
from tsidedu.trajectory import line, quintic

NAMES_KKT = ("G", "a", "C", "b", "x", "lam")
NAMES_NAIVE = ("M", "h", "q", "v", "q_max", "tau_min", "tau_max", "dt")


def _rows(out, n, what):
    """(C, b) of an answer, shapes checked: C is n x m, b has m entries."""
    assert isinstance(out, (tuple, list)) and len(out) == 2, f"return the pair (C, b), got {out!r}"
    C, b = (np.asarray(x, dtype=float) for x in out)
    assert C.ndim == 2 and C.shape[0] == n, f"C must have {n} rows and one column per constraint, got shape {C.shape}"
    assert b.shape == (C.shape[1],), f"b must have one entry per column of C ({C.shape[1]}), got shape {b.shape}"
    return C, b


def _solve_with(C, b, a_des, where):
    """quadprog's min 1/2 |x|^2 - a_des^T x subject to C^T x >= b."""
    try:
        return quadprog.solve_qp(np.eye(len(a_des)), a_des, C, b)[0]
    except ValueError as exc:
        raise AssertionError(f"quadprog.solve_qp(I, a_des, C, b) failed on your rows: {exc} ({where})") from None


def check_torque_arrays(qp_torque_arrays, M, h, a_des, tau_min, tau_max, seed=0):
    """The answer's (G, a, C, b) is the program min |dv - a_des|^2 with tau_min <= M dv + h <= tau_max
    (Del Prete, eqs. (7)-(10)): its cost, the set its rows accept, and quadprog's solution on them."""
    where = f"at M={np.round(M, 3).tolist()}, h={np.round(h, 3).tolist()}, a_des={np.round(a_des, 3).tolist()}, " \
            f"tau_min={np.round(tau_min, 3).tolist()}, tau_max={np.round(tau_max, 3).tolist()}"
    out = qp_torque_arrays(M.copy(), h.copy(), a_des.copy(), tau_min.copy(), tau_max.copy())
    assert isinstance(out, (tuple, list)) and len(out) == 4, f"return the tuple (G, a, C, b), got {out!r}"
    G, a, C, b = (np.asarray(x, dtype=float) for x in out)
    n = len(h)
    assert G.shape == (n, n), f"G must be {n}x{n} (one row per joint acceleration), got shape {G.shape}"
    assert a.shape == (n,), f"a must have {n} entries, got shape {a.shape}"
    C, b = _rows((C, b), n, "")
    # the cost: 1/2 x^T G x - a^T x must be s (1/2 ||x - a_des||^2) + const with s > 0, i.e. G = s I, a = s a_des
    s = G[0, 0]
    assert s > 0, f"G[0, 0] = {s:.4g}: G must be positive definite ({where})"
    check_value(G / s, np.eye(n), atol=1e-9, label="G / G[0,0] (the cost ||dv - a_des||^2 needs G = s I) at [{},{}]")
    check_value(a / s, a_des, rtol=1e-9, atol=1e-9, units="rad/s²",
                label="a / G[0,0] (the linear term of ||dv - a_des||^2 is a = s a_des) on joint {}")
    rng = random_state(seed)
    span = tau_max - tau_min
    taus = [tau for tau in rng.uniform(tau_min - 0.5 * span, tau_max + 0.5 * span, (200, n))
            if np.abs(np.minimum(tau - tau_min, tau_max - tau) / span).min() >= 1e-6]   # decidable points only
    check_constraint_rows(C, b, [np.linalg.solve(M, tau - h) for tau in taus],
                          lambda x: bool(np.all((M @ x + h > tau_min) & (M @ x + h < tau_max))),
                          label="your constraints C^T dv >= b (torque M dv + h within [tau_min, tau_max])",
                          units="rad/s²", where=where)
    try:
        x = quadprog.solve_qp(G, a, C, b)[0]
    except ValueError as exc:
        raise AssertionError(f"quadprog.solve_qp(G, a, C, b) failed on your arrays: {exc} ({where})") from None
    expected = id_qp(M, h, a_des, tau_min, tau_max).dv
    check_value(x, expected, rtol=1e-6, atol=1e-6 * (1.0 + np.abs(expected).max()), units="rad/s²",
                label="acceleration of joint {} from quadprog with your arrays")


def reference_kkt(G, a, C, b, x, lam):
    """The KKT residual tsidedu.qp reports for its results, evaluated at the candidate (x, lam)."""
    return IDQPResult("optimal", SimpleNamespace(meq=0), dv=x, qp=(G, a, C.T, b, lam)).kkt_residual


def check_active(active_torque_bounds, M, h, a_des, tau_min, tau_max):
    """The answer's (lower, upper) flags are quadprog's final active set as id_qp reports it."""
    res = id_qp(M, h, a_des, tau_min, tau_max)
    tau = M @ res.dv + h
    out = active_torque_bounds(M.copy(), h.copy(), res.dv.copy(), tau_min.copy(), tau_max.copy())
    assert isinstance(out, (tuple, list)) and len(out) == 2, f"return the pair (lower, upper), got {out!r}"
    where = f" (torque M dv + h = {np.round(tau, 4).tolist()} N·m, limits {np.round(tau_min, 4).tolist()} .. " \
            f"{np.round(tau_max, 4).tolist()} N·m)"
    for got, name, side in ((out[0], "tau_min", "lower"), (out[1], "tau_max", "upper")):
        check_value(np.asarray(got, dtype=float), res.active[name].astype(float), rtol=0.0, atol=0.0,
                    label=f"{side} bound of joint {{}} active (1) or not (0){where}")


def _current_where(M, h, Kt, n, i_min, i_max):
    return (f"at M={np.round(M, 3).tolist()}, h={np.round(h, 3).tolist()}, Kt={np.round(Kt, 4).tolist()} N·m/A, "
            f"n={np.round(n, 4).tolist()}, i_min={np.round(i_min, 3).tolist()} A, "
            f"i_max={np.round(i_max, 3).tolist()} A")


def check_current_rows(current_limit_rows, M, h, Kt, n, i_min, i_max, k_tau, seed=0):
    """The answer's rows accept exactly the accelerations whose currents k_tau (M dv + h) are within
    [i_min, i_max] (Del Prete, eqs. (11)-(12)), and quadprog on them gives id_qp's solution."""
    where = _current_where(M, h, Kt, n, i_min, i_max)
    C, b = _rows(current_limit_rows(M.copy(), h.copy(), Kt.copy(), n.copy(), i_min.copy(), i_max.copy()), len(h), "")
    rng = random_state(seed)
    span = i_max - i_min
    currents = [i for i in rng.uniform(i_min - 0.5 * span, i_max + 0.5 * span, (200, len(h)))
                if np.abs(np.minimum(i - i_min, i_max - i) / span).min() >= 1e-6]      # decidable points only
    check_constraint_rows(C, b, [np.linalg.solve(M, i / k_tau - h) for i in currents],
                          lambda x: bool(np.all((k_tau * (M @ x + h) > i_min) & (k_tau * (M @ x + h) < i_max))),
                          label="your rows C^T dv >= b (the currents M dv + h needs within [i_min, i_max])",
                          units="rad/s²", where=where)
    a_des = rng.uniform(-2.0, 2.0, len(h)) * np.abs(np.linalg.solve(M, span / k_tau))
    expected = id_qp(M, h, a_des, k_tau=k_tau, i_min=i_min, i_max=i_max).dv
    check_value(_solve_with(C, b, a_des, where), expected, rtol=1e-6, atol=1e-6 * (1.0 + np.abs(expected).max()),
                units="rad/s²", label="acceleration of joint {} with your current rows")


def check_current_rows_geared(current_limit_rows, M, h, Kt, n, i_min, i_max):
    """What holds whatever the gear does: zero joint torque needs zero current (accepted when
    i_min < 0 < i_max), and a joint torque of 10^6 N·m needs more current than any drive has."""
    where = _current_where(M, h, Kt, n, i_min, i_max)
    C, b = _rows(current_limit_rows(M.copy(), h.copy(), Kt.copy(), n.copy(), i_min.copy(), i_max.copy()), len(h), "")
    rest = np.linalg.solve(M, -h)                               # M dv + h = 0
    assert np.all(C.T @ rest >= b - 1e-9), f"your rows reject the acceleration of zero joint torque ({where})"
    for j in range(len(h)):
        for sign in (-1.0, 1.0):
            push = np.linalg.solve(M, sign * 1e6 * np.eye(len(h))[j] - h)
            assert not np.all(C.T @ push >= b - 1e-9), (
                f"your rows accept a torque of {sign * 1e6:.0e} N·m on joint {j + 1} ({where})")


def check_velocity_rows(velocity_limit_rows, v, v_min, v_max, dt, seed=0):
    """The answer's rows accept exactly the accelerations with v + dt dv within [v_min, v_max]
    (Del Prete, eqs. (13)-(14)), and quadprog on them gives id_qp's solution."""
    where = f"at v={np.round(v, 4).tolist()}, v_min={np.round(v_min, 4).tolist()}, " \
            f"v_max={np.round(v_max, 4).tolist()}, dt={dt:.4g}"
    n = len(v)
    C, b = _rows(velocity_limit_rows(v.copy(), v_min.copy(), v_max.copy(), dt), n, "")
    rng = random_state(seed)
    span = v_max - v_min
    nexts = [w for w in rng.uniform(v_min - 0.5 * span, v_max + 0.5 * span, (200, n))
             if np.abs(np.minimum(w - v_min, v_max - w) / span).min() >= 1e-6]          # decidable points only
    check_constraint_rows(C, b, [(w - v) / dt for w in nexts],
                          lambda dv: bool(np.all((v + dt * dv > v_min) & (v + dt * dv < v_max))),
                          label="your rows C^T dv >= b (next velocity v + dt dv within [v_min, v_max])",
                          units="rad/s²", where=where)
    a_des = rng.uniform(-3.0, 3.0, n) * span / dt
    expected = id_qp(np.eye(n), np.zeros(n), a_des, v=v, v_min=v_min, v_max=v_max, dt=dt).dv
    check_value(_solve_with(C, b, a_des, where), expected, rtol=1e-6, atol=1e-6 * (1.0 + np.abs(expected).max()),
                units="rad/s²", label="acceleration of joint {} with your velocity rows")


def reference_feasible(M, h, q, v, q_max, tau_min, tau_max, dt):
    """1 when id_qp with the torque box and the naive position limit (15) is feasible, else 0."""
    res = id_qp(M, h, np.zeros(len(h)), tau_min, tau_max, v=v, q=q, q_max=q_max, dt=dt)
    return float(res.status == "optimal")


def as_number(fn):
    """The answer with True/False as 1/0, so that the verdict prints a number."""
    def naive_limit_feasible(*args):
        return float(bool(fn(*args)))
    return naive_limit_feasible


def distance_to_segment(Q, q_a, q_b):
    """Distance of each row of Q from the straight segment q_a -> q_b [rad]."""
    u = q_b - q_a
    s = np.clip((Q - q_a) @ u / (u @ u), 0.0, 1.0)
    return np.linalg.norm(Q - q_a - s[:, None] * u, axis=1)


def check_move(limited_move_policy, robot, q_a, q_b, T, frac):
    """The answer's move q_a -> q_b under torque limits that the quintic of duration T exceeds: within the
    limits, within 2 mrad of the straight segment, at q_b (5 mrad) from 2 T on."""
    tau_max = limits_for(robot, quintic(q_a, q_b, T), T, frac)
    setting = (f"move {np.round(q_a, 3).tolist()} -> {np.round(q_b, 3).tolist()} rad planned in {T:.3g} s, "
               f"tau_max={np.round(tau_max, 1).tolist()} N·m, payload {robot.payload:.3g} kg")
    policy = limited_move_policy(robot, q_a.copy(), q_b.copy(), T, tau_max.copy())
    assert callable(policy), f"limited_move_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(robot, policy, q_a, np.zeros(2), 2 * T + 0.2, dt=2e-3)
    check_limits(log, -tau_max * (1 + 1e-6), tau_max * (1 + 1e-6), tol=0.0)
    off = distance_to_segment(log.q, q_a, q_b)
    k = int(np.argmax(off))
    assert off[k] <= 2e-3, (f"the joints are {1e3 * off[k]:.2f} mrad from the planned straight segment at "
                            f"t={log.t[k]:.3f} s (q={np.round(log.q[k], 4).tolist()} rad), allowed 2 mrad ({setting})")
    late = log.t >= 2 * T - 1e-9
    check_value(log.q[late][np.argmax(np.abs(log.q[late] - q_b).max(axis=1))], q_b, rtol=0.0, atol=5e-3,
                units="rad", label=f"joint {{}} from t = {2 * T:.3g} s (worst instant)")


def check_tsid(tsid_policy, robot, q_posture, offset, duration):
    """The answer's TSID policy on the UR5 along a quintic line: torques and velocities within the URDF's
    limits, tool error at most 2 mm, 0.5 mm from 0.2 s after the end of the line."""
    p0 = robot.fk(q_posture)
    path = line(p0, p0 + offset, duration, law="quintic")
    setting = (f"line {np.round(offset, 3).tolist()} m in {duration:.3g} s from q_posture="
               f"{np.round(q_posture, 3).tolist()} rad")
    policy = tsid_policy(robot, path, q_posture.copy())
    assert callable(policy), f"tsid_policy must return a function (t, q, v) -> tau, got {policy!r}"
    log = simulate(robot, policy, q_posture, np.zeros(6), duration + 0.3, dt=2e-3)
    check_limits(log, -robot.tau_max * (1 + 1e-6), robot.tau_max * (1 + 1e-6), tol=0.0)
    check_limits(log, -robot.v_max * (1 + 1e-6), robot.v_max * (1 + 1e-6), field="v", tol=0.0, units="rad/s",
                 label="velocity of joint {}")
    err = np.linalg.norm(np.array([robot.fk(q) for q in log.q]) - path(log.t)[0], axis=1)
    k = int(np.argmax(err))
    assert err[k] <= 2e-3, f"tool error {1e3 * err[k]:.2f} mm at t={log.t[k]:.3f} s, allowed 2 mm ({setting})"
    late = np.flatnonzero(log.t >= duration + 0.2 - 1e-9)
    k = late[np.argmax(err[late])]
    assert err[k] <= 5e-4, (f"tool error {1e3 * err[k]:.3f} mm at t={log.t[k]:.3f} s, allowed 0.5 mm from "
                            f"{duration + 0.2:.3g} s on ({setting})")
