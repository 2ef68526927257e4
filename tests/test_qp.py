"""ID / TSID quadratic programs and differential IK (tsidedu.qp), against independent solutions.

Independent references: the robots' inverse dynamics (closed form / RNEA) for the
unbounded program; an enumerated active set (2R) and scipy's bounded-variable least
squares on the torque as unknown (a = M^-1 (tau - h) turns torque limits into a box)
for the bounded one; closed forms for boxes on a; scipy for the diff-IK QP.
"""
import itertools

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from tsidedu.qp import (BOUNDS, IDQPController, QPInfeasible, TSIDController, diff_ik, id_qp,
                        tsid_qp)
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate
from tsidedu.trajectory import line, quintic


def random_state(robot, rng, speed=1.0):
    return rng.uniform(-np.pi, np.pi, robot.nq), speed * rng.uniform(-1, 1, robot.nv)


def bvls_torque(M, h, rows, target, lo, hi):
    """min ||rows M^-1 (tau - h) - target||^2 over lo <= tau <= hi (scipy BVLS); returns tau, mask."""
    Minv = np.linalg.inv(M)
    A = rows @ Minv
    sol = lsq_linear(A, target + A @ h, bounds=(lo, hi), method="bvls", tol=1e-14)
    return sol.x, sol.active_mask


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_unbounded_id_qp_is_computed_torque(robot_name, request, rng):
    """Seed 000 eq. (8): without limits the program's torque is M a_des + h."""
    robot = request.getfixturevalue(robot_name)
    for _ in range(10):
        q, v = random_state(robot, rng)
        a_des = rng.normal(0, 20, robot.nv)
        res = id_qp(robot.M(q), robot.h(q, v), a_des)
        assert res.status == "optimal"
        np.testing.assert_allclose(res.tau, robot.inverse_dynamics(q, v, a_des), rtol=0, atol=1e-8)
        np.testing.assert_allclose(res.dv, a_des, atol=1e-10)
        assert res.cost < 1e-12 and res.kkt_residual < 1e-10
        assert not any(res.active[name].any() for name in BOUNDS)


def enumerated_active_set(M, h, a_des, lo, hi):
    """Brute force for the 2R: every set of binding torque bounds, keep the KKT point."""
    n = len(a_des)
    best = None
    for S in itertools.product((None, "min", "max"), repeat=n):
        rows = [j for j in range(n) if S[j]]
        A = M[rows]
        bound = np.array([lo[j] if S[j] == "min" else hi[j] for j in rows])
        # min ||a - a_des||^2 s.t. A a = bound - h_rows: [I A^T; A 0] [a; mu] = [a_des; r]
        K = np.block([[np.eye(n), A.T], [A, np.zeros((len(rows), len(rows)))]])
        sol = np.linalg.solve(K, np.concatenate([a_des, bound - h[rows]]))
        a, mu = sol[:n], sol[n:]
        tau = M @ a + h
        sign = np.array([1.0 if S[j] == "max" else -1.0 for j in rows])   # a - a_des = -A^T mu:
        if np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9) and np.all(sign * mu >= -1e-9):  # mu >= 0 on an upper, <= 0 on a lower bound
            assert best is None, "a strictly convex program has one KKT point"
            best = a, S
    return best


def test_torque_limits_on_2r_match_enumerated_active_set(arm2r, rng):
    checked_active = 0
    for _ in range(40):
        q, v = random_state(arm2r, rng)
        a_des = rng.normal(0, 30, 2)
        M, h = arm2r.M(q), arm2r.h(q, v)
        lo, hi = -rng.uniform(50, 300, 2), rng.uniform(50, 300, 2)
        res = id_qp(M, h, a_des, lo, hi)
        a_ref, S = enumerated_active_set(M, h, a_des, lo, hi)
        np.testing.assert_allclose(res.dv, a_ref, atol=1e-6)
        assert np.all(res.tau >= lo - 1e-9) and np.all(res.tau <= hi + 1e-9)
        assert res.kkt_residual <= 1e-8
        for j in range(2):
            assert res.active["tau_min"][j] == (S[j] == "min")
            assert res.active["tau_max"][j] == (S[j] == "max")
        checked_active += any(S)
    assert checked_active >= 10, "the limits must bind in a good share of the cases"


def test_torque_limits_on_ur5_match_bounded_least_squares(ur5, rng):
    n, binding = ur5.nv, 0
    for _ in range(20):
        q, v = random_state(ur5, rng)
        a_des = rng.normal(0, 150, n)
        M, h = ur5.M(q), ur5.h(q, v)
        res = id_qp(M, h, a_des, -ur5.tau_max, ur5.tau_max)
        tau_ref, mask = bvls_torque(M, h, np.eye(n), a_des, -ur5.tau_max, ur5.tau_max)
        np.testing.assert_allclose(res.tau, tau_ref, atol=1e-6)
        assert np.all(np.abs(res.tau) <= ur5.tau_max + 1e-9)
        assert res.kkt_residual <= 1e-8
        np.testing.assert_array_equal(res.active["tau_min"], mask == -1)
        np.testing.assert_array_equal(res.active["tau_max"], mask == 1)
        binding += (mask != 0).any()
    assert binding >= 10


def test_current_limits_bind_through_k_tau(arm2r, rng):
    """Seed 000 eqs. (11)-(12): i = k_tau tau; current limits tighter than torque limits."""
    k_tau = np.array([0.05, 0.2])                     # A per N m
    i_max = np.array([5.0, 8.0])                       # -> |tau| <= [100, 40] N m
    tau_max = np.array([150.0, 150.0])
    binding = 0
    for _ in range(20):
        q, v = random_state(arm2r, rng)
        a_des = rng.normal(0, 30, 2)
        M, h = arm2r.M(q), arm2r.h(q, v)
        res = id_qp(M, h, a_des, -tau_max, tau_max, k_tau=k_tau, i_min=-i_max, i_max=i_max)
        box = np.minimum(tau_max, i_max / k_tau)
        tau_ref, mask = bvls_torque(M, h, np.eye(2), a_des, -box, box)
        np.testing.assert_allclose(res.tau, tau_ref, atol=1e-6)
        assert np.all(np.abs(k_tau * res.tau) <= i_max + 1e-9)
        np.testing.assert_array_equal(res.active["i_max"], mask == 1)
        np.testing.assert_array_equal(res.active["i_min"], mask == -1)
        assert not res.active["tau_max"].any() and not res.active["tau_min"].any()
        assert res.kkt_residual <= 1e-8
        binding += (mask != 0).any()
    assert binding >= 5


def test_velocity_limits_bound_the_next_velocity(ur5, rng):
    """Seed 000 eqs. (13)-(14): v + dt a within [v_min, v_max]; alone they clip a to a box."""
    dt, n = 1e-3, ur5.nv
    for _ in range(10):
        q, v = random_state(ur5, rng, speed=3.0)
        v = np.clip(v, -ur5.v_max, ur5.v_max)
        a_des = rng.normal(0, 500, n)
        res = id_qp(ur5.M(q), ur5.h(q, v), a_des, v=v, v_min=-ur5.v_max, v_max=ur5.v_max, dt=dt)
        lo, hi = (-ur5.v_max - v) / dt, (ur5.v_max - v) / dt
        np.testing.assert_allclose(res.dv, np.clip(a_des, lo, hi), atol=1e-9)
        v_next = v + dt * res.dv
        assert np.all(np.abs(v_next) <= ur5.v_max + 1e-12)
        np.testing.assert_array_equal(res.active["v_max"], a_des > hi)
        np.testing.assert_array_equal(res.active["v_min"], a_des < lo)


def test_naive_position_limits_make_the_program_infeasible(arm2r):
    """Seed 000 eq. (15): at the limit and moving towards it, stopping in one step needs
    a <= -2 v / dt = -1000 rad/s^2, which 50 N m cannot give: infeasible."""
    q, v, dt = np.array([0.3, 1.0]), np.array([0.0, 0.5]), 1e-3
    M, h = arm2r.M(q), arm2r.h(q, v)
    limits = dict(q=q, v=v, q_min=[-3.0, -2.0], q_max=[3.0, 1.0], dt=dt)
    alone = id_qp(M, h, np.zeros(2), **limits)
    assert alone.status == "optimal"
    assert alone.dv[1] == pytest.approx(-2 * v[1] / dt, rel=1e-9) and alone.active["q_max"][1]
    assert abs(alone.tau[1]) > 1000.0                 # the "high accelerations" of the slide
    res = id_qp(M, h, np.zeros(2), -50.0, 50.0, **limits)
    assert res.status == "infeasible"
    assert res.tau is None and res.dv is None and res.kkt_residual is None and res.cost is None
    assert id_qp(M, h, np.zeros(2), -50.0, 50.0, q=q, v=v, dt=dt).status == "optimal"
    with pytest.raises(QPInfeasible, match="admit no acceleration") as err:
        id_qp(M, h, np.zeros(2), -50.0, 50.0, raise_on_infeasible=True, **limits)
    assert isinstance(err.value, ValueError)


def test_controller_equals_function_and_reuses_its_arrays(ur5, rng):
    limits = dict(tau_min=-ur5.tau_max, tau_max=ur5.tau_max, v_min=-ur5.v_max, v_max=ur5.v_max,
                  q_min=ur5.q_min, q_max=ur5.q_max, dt=1e-3)
    ctrl = IDQPController(ur5, **limits)
    arrays = [ctrl.G, ctrl.C, ctrl.b]
    ids, pointers = [id(a) for a in arrays], [a.__array_interface__["data"][0] for a in arrays]
    kept = []
    for _ in range(15):
        q, v = random_state(ur5, rng, speed=2.0)
        a_des = rng.normal(0, 60, ur5.nv)
        res, ref = ctrl(q, v, a_des), id_qp(ur5.M(q), ur5.h(q, v), a_des, v=v, q=q, **limits)
        np.testing.assert_allclose(res.tau, ref.tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ctrl.solve(ur5.M(q), ur5.h(q, v), a_des, v, q).tau, ref.tau,
                                   rtol=0, atol=1e-9)
        kept.append((res, ref))
    assert [id(a) for a in (ctrl.G, ctrl.C, ctrl.b)] == ids
    assert [a.__array_interface__["data"][0] for a in (ctrl.G, ctrl.C, ctrl.b)] == pointers
    # results kept across later steps still describe their own program
    assert sum(ref.active["tau_max"].any() or ref.active["tau_min"].any() for _, ref in kept) >= 5
    for res, ref in kept:
        assert res.kkt_residual == pytest.approx(ref.kkt_residual, abs=1e-9)
        assert res.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-9)
        for name in BOUNDS:
            np.testing.assert_array_equal(res.active[name], ref.active[name])


def test_qp_policy_without_limits_reproduces_computed_torque(arm2r):
    traj = quintic([0.2, -0.4], [1.0, 0.6], 1.0)
    Kp, Kd = 400.0, 40.0
    policy = IDQPController(arm2r).policy(traj, Kp, Kd, dt=1e-3)

    def computed_torque(t, q, v):
        q_r, v_r, a_r = traj(t)
        return arm2r.inverse_dynamics(q, v, a_r - Kd * (v - v_r) - Kp * (q - q_r))
    kw = dict(q0=[0.25, -0.35], v0=[0.0, 0.0], T=1.0)
    log, ref = simulate(arm2r, policy, **kw), simulate(arm2r, computed_torque, **kw)
    np.testing.assert_allclose(log.tau, ref.tau, rtol=0, atol=1e-7)
    np.testing.assert_allclose(log.q, ref.q, rtol=0, atol=1e-9)


def test_qp_policy_respects_torque_limits_and_records(arm2r):
    traj = quintic([0.0, 0.0], [1.5, -1.0], 0.4)         # peaks near 2000 N m: far too fast
    tau_max = np.array([400.0, 150.0])                  # but enough to hold the arm (337, 96 N m)
    ctrl = IDQPController(arm2r, -tau_max, tau_max)
    policy = ctrl.policy(traj, 400.0, 40.0, dt=1e-3, record=True)
    log = simulate(arm2r, policy, [0.0, 0.0], [0.0, 0.0], T=1.5)
    assert np.all(np.abs(log.tau) <= tau_max + 1e-9)
    saturated = [t for t, res in policy.results if res.active["tau_max"].any() or res.active["tau_min"].any()]
    assert len(policy.results) == len(log) and len(saturated) > 50
    assert np.abs(log.q[-1] - [1.5, -1.0]).max() < 1e-3          # it still gets there


def test_tsid_on_square_jacobian_is_task_space_inverse_dynamics(arm2r, rng):
    for _ in range(10):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.3, 2.8)])   # away from q2 = 0
        v = rng.uniform(-1, 1, 2)
        xdd = rng.normal(0, 5, 2)
        J, dJv = arm2r.jacobian(q), arm2r.dJv(q, v)
        res = tsid_qp(arm2r.M(q), arm2r.h(q, v), J, dJv, xdd, w_posture=0.0)
        a = np.linalg.solve(J, xdd - dJv)
        np.testing.assert_allclose(res.dv, a, rtol=0, atol=1e-8)
        np.testing.assert_allclose(res.tau, arm2r.inverse_dynamics(q, v, a), rtol=0, atol=1e-8)


def test_tsid_on_redundant_ur5_meets_the_task(ur5, rng):
    for _ in range(10):
        q, v = random_state(ur5, rng)
        J, dJv = ur5.position_jacobian(q), ur5.position_dJv(q, v)
        if np.linalg.svd(J, compute_uv=False)[-1] < 0.05:
            continue
        xdd = rng.normal(0, 3, 3)
        res = tsid_qp(ur5.M(q), ur5.h(q, v), J, dJv, xdd, w_posture=1e-9)
        np.testing.assert_allclose(J @ res.dv + dJv, xdd, atol=1e-6)
        # the posture term picks the least-norm acceleration among those that do
        np.testing.assert_allclose(res.dv, np.linalg.pinv(J) @ (xdd - dJv), atol=1e-5)


def test_tsid_with_torque_limits_matches_bounded_least_squares(ur5, rng):
    w_t, w_p, binding = 1.0, 1e-2, 0
    for _ in range(15):
        q, v = random_state(ur5, rng)
        J, dJv = ur5.position_jacobian(q), ur5.position_dJv(q, v)
        xdd, a_p = rng.normal(0, 30, 3), rng.normal(0, 5, ur5.nv)
        M, h = ur5.M(q), ur5.h(q, v)
        res = tsid_qp(M, h, J, dJv, xdd, a_p, -ur5.tau_max, ur5.tau_max, w_task=w_t, w_posture=w_p)
        rows = np.vstack([np.sqrt(w_t) * J, np.sqrt(w_p) * np.eye(ur5.nv)])
        target = np.concatenate([np.sqrt(w_t) * (xdd - dJv), np.sqrt(w_p) * a_p])
        tau_ref, mask = bvls_torque(M, h, rows, target, -ur5.tau_max, ur5.tau_max)
        np.testing.assert_allclose(res.tau, tau_ref, atol=1e-6)
        assert np.all(np.abs(res.tau) <= ur5.tau_max + 1e-9) and res.kkt_residual <= 1e-8
        a = res.dv
        cost = w_t * np.sum((J @ a + dJv - xdd) ** 2) + w_p * np.sum((a - a_p) ** 2)
        assert res.cost == pytest.approx(cost, rel=1e-9)
        binding += (mask != 0).any()
    assert binding >= 5


def test_tsid_tracks_a_cartesian_line_on_the_ur5(ur5):
    """A 17 cm line in 1 s (cubic time law) under the URDF torque limits, Kp = 400, Kd = 40.

    Two error sources: the posture term pulls against the task, a steady bias of about
    (w_posture / w_task) (Kp_posture / Kp) |J^+T (q - q_posture)| (0.4 mm at w_posture = 1e-3,
    0.04 mm at 1e-4 for the 0.37 rad the wrist moves), and the zero-order hold,
    dt |a| Kd / (2 Kp) (0.03 mm here).  Bound: 0.2 mm all along, 0.1 mm at the end.
    """
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    p0 = ur5.fk(q0)
    path = line(p0, p0 + np.array([0.1, -0.1, 0.1]), 1.0)
    ctrl = TSIDController(ur5, -ur5.tau_max, ur5.tau_max, w_posture=1e-4)
    log = simulate(ur5, ctrl.policy(path, 400.0, 40.0, q_posture=q0, dt=1e-3), q0, np.zeros(6), T=1.3)
    err = np.linalg.norm([ur5.fk(q) - path(t)[0] for t, q in zip(log.t, log.q)], axis=1)
    assert err.max() < 2e-4
    assert err[-1] < 1e-4
    assert np.ptp(log.q, axis=0).max() > 0.3, "the arm must actually move"
    assert np.all(np.abs(log.tau) <= ur5.tau_max + 1e-9)


def test_diff_ik_pinv_dls_and_qp(ur5, rng):
    q = np.array([0.3, -1.0, 1.4, -1.5, -1.2, 0.4])
    J = ur5.position_jacobian(q)
    xdot = np.array([0.2, -0.1, 0.3])
    u = diff_ik(J, xdot)
    np.testing.assert_allclose(u, np.linalg.pinv(J) @ xdot, atol=1e-12)
    np.testing.assert_allclose(u, J.T @ np.linalg.solve(J @ J.T, xdot), atol=1e-10)  # least norm
    np.testing.assert_allclose(diff_ik(J, xdot, "dls", damping=1e-7), u, atol=1e-9)
    # the QP's Hessian J^T J + damping^2 I has condition ~ 1/damping^2: keep damping >= 1e-4
    np.testing.assert_allclose(diff_ik(J, xdot, "qp", damping=1e-4), u, atol=1e-6)
    for lam in (1e-3, 0.1):
        dls = diff_ik(J, xdot, "dls", damping=lam)
        np.testing.assert_allclose(diff_ik(J, xdot, "qp", damping=lam, v_max=10.0), dls, atol=1e-9)


def test_diff_ik_dls_stays_bounded_at_a_singularity(arm2r):
    xdot = np.array([1.0, 0.0])                       # along the stretched arm: unreachable
    J_near = arm2r.jacobian([0.0, 1e-7])
    assert np.linalg.norm(diff_ik(J_near, xdot)) > 1e5
    for lam in (0.1, 0.01):
        u = diff_ik(J_near, xdot, "dls", damping=lam)
        assert np.linalg.norm(u) <= np.linalg.norm(xdot) / (2 * lam) + 1e-9
    J = arm2r.jacobian([0.0, 0.0])
    assert np.isfinite(diff_ik(J, xdot, "dls", damping=0.01)).all()


def test_diff_ik_qp_respects_velocity_and_position_limits(ur5, rng):
    dt = 0.01
    for _ in range(10):
        q = rng.uniform(-1, 1, 6)
        J = ur5.position_jacobian(q)
        xdot = rng.normal(0, 1.0, 3)
        v_max = np.full(6, 0.5)
        q_min, q_max = q - rng.uniform(0, 0.01, 6), q + rng.uniform(0, 0.01, 6)
        u = diff_ik(J, xdot, "qp", damping=0.05, q=q, q_min=q_min, q_max=q_max, v_max=v_max, dt=dt)
        assert np.all(np.abs(u) <= v_max + 1e-9)
        assert np.all(q + dt * u >= q_min - 1e-9) and np.all(q + dt * u <= q_max + 1e-9)
        lo, hi = np.maximum(-v_max, (q_min - q) / dt), np.minimum(v_max, (q_max - q) / dt)
        A = np.vstack([J, 0.05 * np.eye(6)])
        ref = lsq_linear(A, np.concatenate([xdot, np.zeros(6)]), bounds=(lo, hi), method="bvls",
                         tol=1e-14).x
        np.testing.assert_allclose(u, ref, atol=1e-7)
    with pytest.raises(QPInfeasible, match="joint 0"):
        diff_ik(J, xdot, "qp", q=q, q_min=q + 1.0, q_max=q + 2.0, v_max=0.5, dt=dt)


@pytest.mark.parametrize("call, match", [
    (lambda M, h: id_qp(M, h, [0.0, 0.0], tau_min=[1.0, 0.0], tau_max=[0.0, 1.0]), "tau_min"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], v=[0, 0], v_min=2.0, v_max=1.0, dt=1e-3), "v_min"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], tau_max=[np.nan, 1.0]), "tau_max"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0, 0.0]), "a_des"),
    (lambda M, h: id_qp(M, h, [0.0, np.nan]), "a_des"),
    (lambda M, h: id_qp(M[:, :1], h, [0.0, 0.0]), "M"),
    (lambda M, h: id_qp(M * np.nan, h, [0.0, 0.0]), "M"),
    (lambda M, h: id_qp(M, [1.0, 2.0, 3.0], [0.0, 0.0]), "h"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], i_max=1.0), "k_tau"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], k_tau=[1.0, -1.0], i_max=1.0), "k_tau"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], v=[0, 0], v_max=1.0), "dt"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], v_max=1.0, dt=1e-3), "v is required"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], v=[0, np.nan], v_max=1.0, dt=1e-3), "v must be finite"),
    (lambda M, h: id_qp(M, h, [0.0, 0.0], v=[0, 0], q=[0, 0, 0], q_max=1.0, dt=1e-3), "q must"),
    (lambda M, h: tsid_qp(M, h, np.ones((2, 3)), [0, 0], [0, 0]), "J"),
    (lambda M, h: tsid_qp(M, h, np.eye(2), [0, 0, 0], [0, 0]), "dJv"),
    (lambda M, h: tsid_qp(M, h, np.eye(2), [0, 0], [0, np.nan]), "xddot_des"),
    (lambda M, h: tsid_qp(M, h, np.ones((1, 2)), [0], [1.0], w_posture=0.0), "w_posture"),
    (lambda M, h: tsid_qp(M, h, np.eye(2), [0, 0], [0, 0], w_task=0.0), "w_task"),
    (lambda M, h: diff_ik(np.eye(2), [1.0, 0.0], "jacobian-transpose"), "method"),
    (lambda M, h: diff_ik(np.eye(2), [1.0, 0.0], "dls", damping=0.0), "damping"),
    (lambda M, h: diff_ik(np.ones((1, 2)), [1.0], "qp", damping=0.0), "damping"),
    (lambda M, h: diff_ik(np.eye(2), [1.0, 0.0], "qp", v_max=[1.0, -1.0]), "v_max"),
    (lambda M, h: diff_ik(np.eye(2), [1.0], "pinv"), "xdot_des"),
    (lambda M, h: diff_ik(np.eye(2), [1.0, 0.0], "qp", q_max=1.0), "q and dt"),
])
def test_bad_input_names_the_argument(call, match):
    arm = Planar2R()
    with pytest.raises(ValueError, match=match):
        call(arm.M([0.1, 0.2]), arm.h([0.1, 0.2], [0.0, 0.0]))


def test_controllers_check_their_input(arm2r, ur5):
    ctrl = IDQPController(ur5, -ur5.tau_max, ur5.tau_max)
    q, v = np.full(6, 0.2), np.zeros(6)
    with pytest.raises(ValueError, match="q must be finite"):
        ctrl(np.full(6, np.nan), v, np.zeros(6))
    with pytest.raises(ValueError, match="q must have 6"):
        ctrl(np.zeros(5), v, np.zeros(6))
    with pytest.raises(ValueError, match="a_des must have 6"):
        ctrl(q, v, np.zeros(5))
    with pytest.raises(ValueError, match="a_des must be finite"):
        ctrl(q, v, np.full(6, np.nan))
    with pytest.raises(ValueError, match="h must be finite"):
        ctrl.solve(ur5.M(q), np.full(6, np.nan), np.zeros(6))
    assert ctrl(list(q), list(v), [0, 0, 0, 0, 0, 0]).status == "optimal"     # lists and ints are fine
    with pytest.raises(ValueError, match="tau_min"):
        IDQPController(arm2r, tau_min=10.0, tau_max=5.0)
    tsid = TSIDController(arm2r)
    with pytest.raises(ValueError, match="xddot_des"):
        tsid([0.1, 0.2], [0.0, 0.0], [1.0, 2.0, 3.0])
