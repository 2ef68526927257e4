"""ID / TSID quadratic programs and differential IK (tsidedu.qp), against independent solutions.

Independent references: the robots' inverse dynamics (closed form / RNEA) for the
unbounded program; an enumerated active set (2R) and scipy's bounded-variable least
squares on the torque as unknown (a = M^-1 (tau - h) turns torque limits into a box)
for the bounded one; closed forms for boxes on a; scipy for the diff-IK QP.  Equal
bounds (a passive, a locked, a held joint): the same least squares with the pinned
torques substituted, a direct numpy solve of the KKT system when only equalities are
left, and for programs infeasible by construction the exact range of an acceleration
over the torque box and scipy's LP feasibility test (linprog).
"""
import itertools

import numpy as np
import pytest
import quadprog
from scipy.optimize import linprog, lsq_linear

from tsidedu.qp import BOUNDS, IDQPController, QPInfeasible, TSIDController, diff_ik, id_qp, tsid_qp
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
    """Del Prete, Joint-Space Control, eq. (8): without limits the program's torque is M a_des + h."""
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
        # a - a_des = -A^T mu: mu >= 0 on an upper, <= 0 on a lower bound
        sign = np.array([1.0 if S[j] == "max" else -1.0 for j in rows])
        if np.all(tau >= lo - 1e-9) and np.all(tau <= hi + 1e-9) and np.all(sign * mu >= -1e-9):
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
    """Del Prete, Joint-Space Control, eqs. (11)-(12): i = k_tau tau, current limits tighter than
    torque limits."""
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
    """Del Prete, Joint-Space Control, eqs. (13)-(14): v + dt a within [v_min, v_max]; alone they
    clip a to a box."""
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
    """Del Prete, Joint-Space Control, eq. (15): at the limit and moving towards it, stopping in
    one step needs a <= -2 v / dt = -1000 rad/s^2, which 50 N m cannot give: infeasible."""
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


@pytest.mark.parametrize("make", [quintic, line])
def test_qp_policy_step_is_id_qp_on_the_sampled_reference(arm2r, rng, make):
    """A policy step (its a_des from the reference sampled once) gives id_qp's torque for
    a_des = a_ref + Kd (v_ref - v) + Kp (q_ref - q) at the nearest sample (a half step: the later
    one), before the first and after the last sample the trajectory's own hold; a full Kp
    matrix, a diagonal Kd."""
    dt, T = 1e-3, 0.4
    traj = make([0.2, -0.4], [1.0, 0.6], T)
    Kp, Kd = np.array([[400.0, 30.0], [30.0, 300.0]]), np.array([40.0, 35.0])
    tau_max = np.array([300.0, 90.0])
    policy = IDQPController(arm2r, -tau_max, tau_max).policy(traj, Kp, Kd, dt=dt)
    active = 0
    times = [(0.0, 0.0), (0.1, 0.1), (0.1234, 0.123), (0.2005, 0.201), (T, T), (-0.3, -0.3), (T + 0.2, T + 0.2),
             (-0.0004, -0.0004), (T + 0.0004, T)]
    for t, t_ref in times:
        for _ in range(5):
            q, v = random_state(arm2r, rng)
            q_r, v_r, a_r = traj(t_ref)
            a_des = a_r + Kd * (v_r - v) + Kp @ (q_r - q)
            res = id_qp(arm2r.M(q), arm2r.h(q, v), a_des, -tau_max, tau_max)
            np.testing.assert_allclose(policy(t, q, v), res.tau, rtol=1e-9, atol=1e-7)
            active += res.active["tau_max"].any() or res.active["tau_min"].any()
    assert active >= 10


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
        J, dJv = ur5.jacobian(q), ur5.dJv(q, v)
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
        J, dJv = ur5.jacobian(q), ur5.dJv(q, v)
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
    J = ur5.jacobian(q)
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
        J = ur5.jacobian(q)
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


# -- equal bounds: equalities, never a false "infeasible" --------------------------------------
def test_passive_joint_repro_is_feasible_with_its_analytic_solution():
    """Planar2R(), q = (1.88, 2.48), v = (0.43, 0.92), joint 0 passive (tau_0 = 0), a_des = (1, 1).

    a = (-(M01 + h0) / M00, 1) gives tau_0 = 0 (a feasible point); the optimum is the
    projection of a_des on the line M_0 a = -h_0: a_des - M_0^T (M_0 a_des + h_0) / |M_0|^2.
    """
    arm = Planar2R()
    q, v = np.array([1.88, 2.48]), np.array([0.43, 0.92])
    M, h = arm.M(q), arm.h(q, v)
    witness = np.array([-(M[0, 1] + h[0]) / M[0, 0], 1.0])
    assert abs(M[0] @ witness + h[0]) < 1e-12
    res = id_qp(M, h, [1, 1], tau_min=[0, -np.inf], tau_max=[0, np.inf])
    assert res.status == "optimal"
    a_star = np.ones(2) - M[0] * (M[0] @ np.ones(2) + h[0]) / (M[0] @ M[0])
    np.testing.assert_allclose(res.dv, a_star, rtol=0, atol=1e-12)
    assert abs(res.tau[0]) < 1e-12
    assert res.cost <= np.sum((witness - 1.0) ** 2)
    assert res.active["tau_min"][0] and res.active["tau_max"][0] and not res.active["tau_min"][1]
    assert res.kkt_residual < 1e-10


def torque_space_reference(M, h, R, t, tau_pin, box, a_pin):
    """min ||R a - t||^2 subject to tau_S = tau_pin, lo <= tau_B <= hi (box: j -> (lo, hi)), a_T = a_pin.

    Independent of quadprog: when |S| + |B| = n - |T| and M[S+B, F] is invertible (F the
    joints not in T), a_F is an affine function of tau_{S+B}; the pinned torques are
    substituted and scipy's bounded-variable least squares solves for tau_B.
    """
    n = M.shape[0]
    T = sorted(a_pin)
    F = [j for j in range(n) if j not in a_pin]
    S, B = sorted(tau_pin), sorted(box)
    SB = S + B
    a_T = np.array([a_pin[j] for j in T])
    Ainv = np.linalg.inv(M[np.ix_(SB, F)])
    E, e = np.zeros((n, len(SB))), np.zeros(n)         # a = E tau_SB + e
    E[F] = Ainv
    e[F] = -Ainv @ (h[SB] + M[np.ix_(SB, T)] @ a_T)
    e[T] = a_T
    RE, r0 = R @ E, t - R @ e
    tau_S = np.array([tau_pin[j] for j in S])
    rhs = r0 - RE[:, : len(S)] @ tau_S
    if B:
        lo, hi = np.array([box[j][0] for j in B]), np.array([box[j][1] for j in B])
        tau_B = lsq_linear(RE[:, len(S):], rhs, bounds=(lo, hi), method="bvls", tol=1e-14).x
    else:
        tau_B = np.zeros(0)
    return E @ np.concatenate([tau_S, tau_B]) + e


def random_pinned_program(robot, rng, dt=1e-3):
    """A state, a feasible point a* and limits built around it (so feasible by construction).

    Some joints have their torque pinned at tau*_j (tau_min = tau_max or i_min = i_max),
    some their acceleration (v_min = v_max = v + dt a*_j, or q_min = q_max at q + dt v +
    dt^2/2 a*_j), some a torque box that contains tau*_j, often with tau*_j on an edge.
    Returns the id_qp keyword arguments and (tau_pin, box, a_pin) for the reference.
    """
    n = robot.nv
    while True:
        q, v = random_state(robot, rng)
        M, h = robot.dynamics(q, v)
        a_star = rng.normal(0, 10, n)
        tau_star = M @ a_star + h
        perm, SB = rng.permutation(n), rng.permutation(n)
        cut = rng.integers(0, n)
        T, F, SB = perm[:cut], np.sort(perm[cut:]), SB[: n - cut]
        if np.linalg.cond(M[np.ix_(SB, F)]) < 1e6:
            break
    S, B = np.split(SB, [rng.integers(1, SB.size + 1)])
    k_tau = rng.uniform(0.05, 0.5, n)
    lim = {name: np.full(n, -np.inf if name.endswith("min") else np.inf) for name in BOUNDS}
    tau_pin, box, a_pin = {}, {}, {}
    for j in S:
        kind = rng.choice(["tau", "i"])
        value = tau_star[j] * (k_tau[j] if kind == "i" else 1.0)
        lim[f"{kind}_min"][j] = lim[f"{kind}_max"][j] = value
        tau_pin[j] = value / (k_tau[j] if kind == "i" else 1.0)
    for j in B:
        below, above = rng.permutation([rng.choice([0.0, 5.0, 50.0]), rng.choice([5.0, 50.0])])
        lo, hi = tau_star[j] - below, tau_star[j] + above
        lim["tau_min"][j], lim["tau_max"][j] = lo, hi
        box[j] = lo, hi
    for j in T:
        if rng.random() < 0.5:
            lim["v_min"][j] = lim["v_max"][j] = v[j] + dt * a_star[j]
            a_pin[j] = (lim["v_max"][j] - v[j]) / dt
        else:
            lim["q_min"][j] = lim["q_max"][j] = q[j] + dt * v[j] + dt**2 / 2 * a_star[j]
            a_pin[j] = (lim["q_max"][j] - q[j] - dt * v[j]) * 2 / dt**2
    kw = dict(lim, k_tau=k_tau, v=v, q=q, dt=dt)
    return q, v, M, h, a_star, kw, (tau_pin, box, a_pin)


@pytest.mark.parametrize("robot_name, count", [("arm2r", 500), ("ur5", 250)])
def test_random_equal_bounds_match_torque_space_least_squares(robot_name, count, request, rng):
    """Hundreds of programs per robot with pinned torques, currents, velocities, positions (feasible by
    construction): id_qp is optimal and equals scipy's BVLS on the torques; the pins hold."""
    robot = request.getfixturevalue(robot_name)
    n, binding = robot.nv, 0
    for _ in range(count):
        q, v, M, h, a_star, kw, pins = random_pinned_program(robot, rng)
        a_des = a_star + rng.normal(0, 30, n)
        res = id_qp(M, h, a_des, **kw)
        assert res.status == "optimal"
        ref = torque_space_reference(M, h, np.eye(n), a_des, *pins)
        scale = 1.0 + np.abs(ref).max()
        np.testing.assert_allclose(res.dv, ref, rtol=0, atol=1e-6 * scale)
        tau_pin, box, a_pin = pins
        S, T, B = list(tau_pin), list(a_pin), list(box)
        np.testing.assert_allclose(res.tau[S], list(tau_pin.values()), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.dv[T], list(a_pin.values()), rtol=1e-9, atol=1e-6)
        binding += bool(res.active["tau_min"][B].any() or res.active["tau_max"][B].any())
    assert binding >= count // 10, "the boxes must bind in a good share of the programs"


def test_random_equal_bounds_in_tsid_match_torque_space_least_squares(ur5, arm2r, rng):
    w_t, w_p = 1.0, 1e-2
    for robot, count in ((ur5, 200), (arm2r, 100)):
        n = robot.nv
        for _ in range(count):
            q, v, M, h, a_star, kw, pins = random_pinned_program(robot, rng)
            J, dJv = robot.jacobian(q), robot.dJv(q, v)
            xdd, a_p = J @ a_star + dJv + rng.normal(0, 20, J.shape[0]), rng.normal(0, 5, n)
            res = tsid_qp(M, h, J, dJv, xdd, a_p, w_task=w_t, w_posture=w_p, **kw)
            assert res.status == "optimal"
            R = np.vstack([np.sqrt(w_t) * J, np.sqrt(w_p) * np.eye(n)])
            t = np.concatenate([np.sqrt(w_t) * (xdd - dJv), np.sqrt(w_p) * a_p])
            ref = torque_space_reference(M, h, R, t, *pins)
            np.testing.assert_allclose(res.dv, ref, rtol=0, atol=1e-6 * (1.0 + np.abs(ref).max()))


def kkt_equality(H, g, A, r):
    """min 1/2 x^T H x - g^T x subject to A x = r: one linear solve of the KKT system (numpy)."""
    k = A.shape[0]
    K = np.block([[H, A.T], [A, np.zeros((k, k))]])
    return np.linalg.solve(K, np.concatenate([g, r]))[: H.shape[0]]


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_equalities_alone_match_the_kkt_solution(robot_name, request, rng):
    """Fewer pins than joints and no other limit: the KKT system, solved directly."""
    robot = request.getfixturevalue(robot_name)
    n, dt = robot.nv, 1e-3
    for _ in range(150):
        q, v = random_state(robot, rng)
        M, h = robot.dynamics(q, v)
        S = rng.choice(n, rng.integers(1, n + 1), replace=False)
        T = rng.choice(np.setdiff1d(np.arange(n), S), rng.integers(0, n - S.size + 1), replace=False)
        tau_b, v_b = rng.normal(0, 50, S.size), v[T] + dt * rng.normal(0, 10, T.size)
        tau_min, tau_max, v_min, v_max = (np.full(n, s * np.inf) for s in (-1, 1, -1, 1))
        tau_min[S] = tau_max[S] = tau_b
        v_min[T] = v_max[T] = v_b
        a_des = rng.normal(0, 30, n)
        res = id_qp(M, h, a_des, tau_min, tau_max, v=v, v_min=v_min, v_max=v_max, dt=dt)
        A = np.vstack([M[S], np.eye(n)[T]])
        ref = kkt_equality(np.eye(n), a_des, A, np.concatenate([tau_b - h[S], (v_b - v[T]) / dt]))
        assert res.status == "optimal"
        np.testing.assert_allclose(res.dv, ref, rtol=0, atol=1e-8 * (1.0 + np.abs(ref).max()))
        assert res.kkt_residual < 1e-6
        assert res.active["tau_min"][S].all() and res.active["v_max"][T].all()


def test_passive_joint_in_the_loop_keeps_zero_torque(arm2r, ur5):
    """A passive joint (tau_min = tau_max = 0) through IDQPController.policy and simulate."""
    for robot, j in ((arm2r, 1), (ur5, 4)):
        n = robot.nv
        tau_min, tau_max = -np.asarray(robot.tau_max, float), np.asarray(robot.tau_max, float).copy()
        tau_min[j] = tau_max[j] = 0.0
        ctrl = IDQPController(robot, tau_min, tau_max)
        q0 = np.full(n, 0.3)
        policy = ctrl.policy(q0 + 0.2, 100.0, 20.0, record=True)
        log = simulate(robot, policy, q0, np.zeros(n), T=0.3)
        assert np.abs(log.tau[:, j]).max() < 1e-9
        assert all(res.status == "optimal" and res.active["tau_min"][j] for _, res in policy.results)
        M, h = robot.M(log.q[100]), robot.h(log.q[100], log.v[100])
        _, res = policy.results[100]
        np.testing.assert_allclose(res.tau, id_qp(M, h, res.dv, tau_min, tau_max).tau, atol=1e-9)


def test_locked_joint_in_the_loop_does_not_move(arm2r, ur5):
    """A locked joint (v_min = v_max = 0) under torque limits: its velocity stays 0."""
    dt = 1e-3
    for robot, j in ((arm2r, 0), (ur5, 2)):
        n = robot.nv
        v_lock = np.where(np.arange(n) == j, 0.0, np.inf)
        ctrl = IDQPController(robot, -robot.tau_max, robot.tau_max, v_min=-v_lock, v_max=v_lock, dt=dt)
        q0 = np.full(n, -0.4)
        log = simulate(robot, ctrl.policy(q0 + 0.3, 100.0, 20.0), q0, np.zeros(n), T=0.3, dt=dt)
        assert np.abs(log.v[:, j]).max() < 1e-9 and np.ptp(log.q[:, j]) < 1e-9
        others = np.arange(n) != j
        assert np.ptp(log.q[:, others], axis=0).min() > 0.05, "the other joints move"


def test_diff_ik_with_held_joints_matches_bounded_least_squares(ur5, rng):
    """v_max = 0 on some joints (and q limits that pin others) in diff_ik('qp'): never a raw error."""
    dt, lam = 0.01, 0.05
    for _ in range(600):
        q = rng.uniform(-1, 1, 6)
        J, xdot = ur5.jacobian(q), rng.normal(0, 1.0, 3)
        v_max = rng.uniform(0.2, 1.0, 6)
        v_max[rng.choice(6, rng.integers(1, 4), replace=False)] = 0.0
        q_min, q_max = q - rng.uniform(0, 0.01, 6), q + rng.uniform(0, 0.01, 6)
        pin_q = rng.choice(6)
        q_min[pin_q] = q_max[pin_q] = q[pin_q] + dt * rng.uniform(-v_max[pin_q], v_max[pin_q])
        u = diff_ik(J, xdot, "qp", damping=lam, q=q, q_min=q_min, q_max=q_max, v_max=v_max, dt=dt)
        lo, hi = np.maximum(-v_max, (q_min - q) / dt), np.minimum(v_max, (q_max - q) / dt)
        fixed = lo == hi
        A = np.vstack([J, lam * np.eye(6)])
        rhs = np.concatenate([xdot, np.zeros(6)]) - A[:, fixed] @ lo[fixed]
        ref = lo.copy()
        ref[~fixed] = lsq_linear(A[:, ~fixed], rhs, bounds=(lo[~fixed], hi[~fixed]), method="bvls",
                                 tol=1e-14).x
        np.testing.assert_allclose(u, ref, rtol=0, atol=1e-7)
        np.testing.assert_array_equal(u[fixed], lo[fixed])          # held exactly


# -- infeasible by construction -----------------------------------------------------------------
def acceleration_range(M, h, lo, hi, j):
    """The interval of a_j = (M^-1 (tau - h))_j over the torque box lo <= tau <= hi (exact)."""
    row = np.linalg.inv(M)[j]
    return row @ np.where(row > 0, lo, hi) - row @ h, row @ np.where(row > 0, hi, lo) - row @ h


@pytest.mark.parametrize("robot_name, tau_max", [("arm2r", [400.0, 150.0]), ("ur5", None)])
def test_pins_beyond_the_torque_box_are_infeasible_and_agree_with_an_lp(robot_name, tau_max, request, rng):
    """A joint's acceleration pinned outside what the torque box can give: infeasible, by construction
    (the exact range of a_j over the box) and by scipy's LP feasibility test; inside: optimal."""
    robot = request.getfixturevalue(robot_name)
    n, dt = robot.nv, 1e-3
    tau_max = np.asarray(robot.tau_max if tau_max is None else tau_max, float)
    outcomes = {True: 0, False: 0}
    for _ in range(100):
        q, v = random_state(robot, rng)
        M, h = robot.M(q), robot.h(q, v)
        j = rng.integers(n)
        a_lo, a_hi = acceleration_range(M, h, -tau_max, tau_max, j)
        inside = rng.random() < 0.5
        width = a_hi - a_lo
        a_pin = rng.uniform(a_lo + 0.01 * width, a_hi - 0.01 * width) if inside else \
            rng.choice([a_lo - 0.01 * width, a_hi + 0.01 * width])
        v_b = np.full(n, np.inf)
        v_b[j] = v[j] + dt * a_pin
        kw = dict(v=v, v_min=np.where(np.isinf(v_b), -np.inf, v_b), v_max=v_b, dt=dt)
        lp = linprog(np.zeros(n), A_ub=np.vstack([M, -M]), b_ub=np.concatenate([tau_max - h, tau_max + h]),
                     A_eq=np.eye(n)[[j]], b_eq=[(v_b[j] - v[j]) / dt], bounds=(None, None), method="highs")
        assert (lp.status == 0) == inside
        for res in (id_qp(M, h, rng.normal(0, 30, n), -tau_max, tau_max, **kw),
                    tsid_qp(M, h, robot.jacobian(q), robot.dJv(q, v), rng.normal(0, 3, robot.jacobian(q).shape[0]),
                            None, -tau_max, tau_max, **kw)):
            assert res.status == ("optimal" if inside else "infeasible")
            assert (res.tau is None) == (not inside)
        outcomes[inside] += 1
        if not inside:
            with pytest.raises(QPInfeasible):
                id_qp(M, h, np.zeros(n), -tau_max, tau_max, raise_on_infeasible=True, **kw)
    assert min(outcomes.values()) >= 30


def test_inconsistent_pins_are_infeasible_never_a_raw_solver_error(arm2r, ur5, rng):
    """Every torque pinned and one acceleration pinned elsewhere; current above torque; the controllers."""
    dt = 1e-3
    for robot in (arm2r, ur5):
        n = robot.nv
        for _ in range(50):
            q, v = random_state(robot, rng)
            M, h = robot.M(q), robot.h(q, v)
            tau = rng.normal(0, 20, n)
            a = np.linalg.solve(M, tau - h)
            v_b = v + dt * (a + rng.choice([-1.0, 1.0], n) * rng.uniform(1.0, 10.0, n))
            kw = dict(v=v, v_min=v_b, v_max=v_b, dt=dt)
            assert id_qp(M, h, np.zeros(n), tau, tau, **kw).status == "infeasible"
            assert id_qp(M, h, np.zeros(n), tau, tau, v=v, v_min=v + dt * a, v_max=v + dt * a,
                         dt=dt).status == "optimal"                  # the consistent pins
            # current limits above the torque limits on one joint: tau_j >= 10 and tau_j <= 5
            k_tau, j = np.full(n, 0.1), rng.integers(n)
            i_min = np.where(np.arange(n) == j, 1.0, -np.inf)
            tau_max = np.where(np.arange(n) == j, 5.0, np.inf)
            assert id_qp(M, h, np.zeros(n), None, tau_max, k_tau=k_tau, i_min=i_min).status == "infeasible"
        ctrl = IDQPController(robot, tau, tau, v_min=v_b, v_max=v_b, dt=dt)
        assert ctrl(q, v, np.zeros(n)).status == "infeasible"
        with pytest.raises(QPInfeasible, match="admit no acceleration"):
            simulate(robot, ctrl.policy(q, 10.0, 5.0), q, v, T=0.01, dt=dt)
        tsid = TSIDController(robot, tau, tau, v_min=v_b, v_max=v_b, dt=dt, raise_on_infeasible=True)
        with pytest.raises(QPInfeasible):
            tsid(q, v, np.zeros(robot.jacobian(q).shape[0]))


def test_velocity_and_position_bounds_meeting_on_one_joint(ur5, rng):
    """v_min and q_max give the same bound on a_j from opposite sides: a_j is pinned through two
    different limits at this state; the program is optimal with a_j at that value."""
    dt, n = 1e-3, ur5.nv
    for _ in range(200):
        q, v = random_state(ur5, rng)
        M, h = ur5.dynamics(q, v)
        j, a_b = rng.integers(n), rng.normal(0, 50)
        v_min, q_max = np.full(n, -np.inf), np.full(n, np.inf)
        v_min[j], q_max[j] = v[j] + dt * a_b, q[j] + dt * v[j] + dt**2 / 2 * a_b
        a_des = rng.normal(0, 100, n)
        res = id_qp(M, h, a_des, v=v, v_min=v_min, q=q, q_max=q_max, dt=dt)
        assert res.status == "optimal"
        expected = a_des.copy()
        expected[j] = a_b                                  # G = I: the other joints keep a_des
        np.testing.assert_allclose(res.dv, expected, rtol=1e-9, atol=1e-6)


def test_a_des_that_meets_every_limit_is_the_answer_to_the_bit(ur5, rng):
    """When M a_des + h is within the limits the program's solution is a_des itself (computed torque,
    Del Prete, Joint-Space Control, eq. (8)) after quadprog's first pass, no limit active; otherwise
    id_qp, the controller and its policy step agree with quadprog.solve_qp on the program built here."""
    tau_max, dt = np.asarray(ur5.tau_max, float), 1e-3
    limits = dict(tau_min=-tau_max, tau_max=tau_max, v_min=-ur5.v_max, v_max=ur5.v_max, dt=dt)
    ctrl = IDQPController(ur5, **limits)
    step = ctrl._solver.stepper()
    outcomes = []
    for k in range(200):
        q, v = random_state(ur5, rng)
        M, h = ur5.dynamics(q, v)
        a_des = rng.normal(0, 5.0 if (k // 20) % 2 else 200.0, 6)      # phases of 20 steps
        res, by_ctrl = id_qp(M, h, a_des, v=v, **limits), ctrl(q, v, a_des)
        CT = np.vstack([M, -M, np.eye(6), -np.eye(6)])      # tau >= -tau_max, -tau >= -tau_max, v box
        b = np.concatenate([-tau_max - h, -tau_max + h, (-ur5.v_max - v) / dt, (v - ur5.v_max) / dt])
        x, f, *_ = quadprog.solve_qp(np.eye(6), a_des, CT.T, b)
        np.testing.assert_allclose(step(M, h, a_des, v, q), M @ x + h, rtol=0, atol=1e-8)
        for r in (res, by_ctrl):
            np.testing.assert_allclose(r.dv, x, rtol=0, atol=1e-9)
            np.testing.assert_allclose(r.tau, M @ x + h, rtol=0, atol=1e-8)
            assert r.cost == pytest.approx(2 * f + a_des @ a_des, abs=1e-8)
        feasible = bool(np.all(CT @ a_des >= b))
        if feasible:
            for r in (res, by_ctrl):
                np.testing.assert_array_equal(r.dv, a_des)
                assert r.iterations == 1 and r.cost < 1e-9 and r.kkt_residual < 1e-9
                assert not any(r.active[name].any() for name in BOUNDS)
        outcomes.append(feasible)
    assert 50 <= sum(outcomes) <= 150                         # both kinds of state met


# -- the rows of each limit kind (tsidedu.qp.limits) against the inequality they stand for -------------------
def _acceleration_giving(kind, u, M, h, v, q, k_tau, dt):
    """The acceleration whose torque, current, next velocity or next position is u."""
    if kind == "torque":
        return np.linalg.solve(M, u - h)
    if kind == "current":
        return np.linalg.solve(M, u / k_tau - h)
    if kind == "velocity":
        return (u - v) / dt
    return 2.0 * (u - q - dt * v) / dt**2


@pytest.mark.parametrize("kind", ["torque", "current", "velocity", "position"])
def test_each_limit_kind_admits_exactly_its_inequality(kind, rng):
    """Program(limits(...)).admits(a) is True exactly when lecture 07's inequality holds (Del Prete,
    Joint-Space Control, eqs. (10)-(15)), on random states and accelerations, decidable points only."""
    from tsidedu.qp.limits import limits
    from tsidedu.qp.program import Program

    n, dt = 3, 1e-2
    lo, hi = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
    k_tau = rng.uniform(0.1, 2.0, n)
    name = {"torque": "tau", "current": "i", "velocity": "v", "position": "q"}[kind]
    prog = Program(limits(n, {f"{name}_min": lo, f"{name}_max": hi}, k_tau=k_tau, dt=dt))
    outcomes = []
    for _ in range(300):
        A = rng.normal(size=(n, n))
        M, h = A @ A.T + n * np.eye(n), rng.normal(size=n)
        v, q, u = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(1.5 * lo, 1.5 * hi)
        a = _acceleration_giving(kind, u, M, h, v, q, k_tau, dt)
        value = {"torque": M @ a + h, "current": k_tau * (M @ a + h), "velocity": v + dt * a,
                 "position": q + dt * v + 0.5 * dt**2 * a}[kind]
        if np.min(np.abs(np.r_[value - lo, hi - value])) < 1e-9:
            continue
        prog.update(M, h, v, q)
        inside = bool(np.all((lo < value) & (value < hi)))
        assert prog.admits(a) == inside, (kind, value, lo, hi)
        outcomes.append(inside)
    assert len(outcomes) > 250 and 0 < sum(outcomes) < len(outcomes)      # both sides of the bounds met
    assert prog.m == 2 * n and prog.kinds() == [name]


# -- quadprog's routine on preallocated arrays (tsidedu._quadprog.Workspace) -----------------------------------
def _random_program(rng, n, m, meq, factorized):
    """A strictly convex program in quadprog's form; G passed as R^-1 (G = R^T R) if ``factorized``."""
    R = np.triu(rng.normal(size=(n, n))) + np.diag(rng.uniform(1.0, 2.0, n))
    G = R.T @ R
    CT, b = rng.normal(size=(m, n)), rng.normal(size=m) - 1.0
    return (np.linalg.inv(R) if factorized else G), G, rng.normal(size=n), CT, b


@pytest.mark.parametrize("routine", ["ctypes", "wrapper"])
def test_workspace_is_quadprog_to_the_bit_and_meets_the_kkt_conditions(routine, rng, monkeypatch):
    """Workspace.solve returns what quadprog.solve_qp returns on the same program (x, f, multipliers,
    active set, iterations, the same errors: inconsistent, not positive definite), through the C
    routine and through the wrapper it falls back to; and x meets the KKT conditions of the
    program (checked here with numpy)."""
    from tsidedu import _quadprog

    if routine == "wrapper":
        monkeypatch.setattr(_quadprog, "_QPGEN2", None)
    assert (_quadprog._QPGEN2 is None) == (routine == "wrapper")
    solved = failed = indefinite = 0
    for _ in range(300):
        n, m = int(rng.integers(1, 8)), int(rng.integers(0, 14))
        meq, factorized = int(rng.integers(0, min(m, n) + 1)), bool(rng.integers(2))
        G_arg, G, a, CT, b = _random_program(rng, n, m, meq, factorized)
        if not factorized and rng.random() < 0.1:
            G_arg = -G_arg                                   # not positive definite
        CT_ws, b_ws = np.zeros((m, n)), np.zeros(m)
        ws = _quadprog.Workspace(n, CT_ws.T if m else None, b_ws, meq, factorized)
        CT_ws[...], b_ws[...] = CT, b                        # refilled in place after construction
        C, bq = (CT.T, b) if m else (None, None)
        try:
            x_ref, f_ref, _, iters_ref, lam_ref, iact_ref = quadprog.solve_qp(G_arg, a, C, bq, meq, factorized)
        except ValueError as exc:
            with pytest.raises(ValueError, match=str(exc)):
                ws.solve(G_arg, a)
            failed += 1
            indefinite += "positive definite" in str(exc)
            continue
        x = ws.solve(G_arg, a)
        np.testing.assert_array_equal(x, x_ref)
        assert ws.obj[0] == f_ref
        np.testing.assert_array_equal(ws.iters, iters_ref)
        np.testing.assert_array_equal(ws.lagr[:m], lam_ref[:m])
        np.testing.assert_array_equal(ws.iact[: ws.nact[0]], iact_ref)
        # to 1e-3: on a few of these random programs (several active rows among 7 unknowns) quadprog's
        # own answer, to the bit the same, misses an equality by ~1e-5
        lam, slack = ws.lagr[:m], CT @ x - b
        np.testing.assert_allclose(G @ x - a - CT.T @ lam, 0.0, atol=1e-3)
        np.testing.assert_allclose(slack[:meq], 0.0, atol=1e-3)
        assert np.all(slack[meq:] >= -1e-3) and np.all(lam[meq:] >= -1e-10)
        np.testing.assert_allclose(lam[meq:] * slack[meq:], 0.0, atol=1e-3)
        solved += 1
    assert solved > 150 and failed - indefinite > 5 and indefinite > 3     # each outcome met


def test_workspace_takes_only_the_layout_its_routine_reads():
    from tsidedu._quadprog import Workspace

    CT = np.zeros((4, 3))
    with pytest.raises(ValueError, match="column-major"):
        Workspace(3, CT, np.zeros(3), 0, False)             # C-ordered 3 x 4: not C^T's transpose view
    with pytest.raises(ValueError, match="float64"):
        Workspace(3, CT.T, np.zeros(4, dtype=np.float32), 0, False)


def test_a_controller_is_not_copied_into_one_that_solves_another_program(arm2r):
    """A copy of a controller would solve on the original's arrays: copying one raises instead."""
    import copy
    import pickle

    ctrl = IDQPController(arm2r, -50.0, 50.0)
    for duplicate in (copy.deepcopy, pickle.dumps):
        with pytest.raises(TypeError, match="build a new controller"):
            duplicate(ctrl)
    res = ctrl(np.array([0.3, 0.1]), np.zeros(2), np.full(2, 50.0))
    assert np.all(np.abs(res.tau) <= 50.0 + 1e-9) and res.active["tau_max"].any()


def test_controller_on_the_workspace_equals_unfactorized_quadprog_and_least_squares(ur5, rng):
    """The controller's call (G = I passed as its own inverse Cholesky factor, quadprog's routine on
    its preallocated arrays) against quadprog.solve_qp with G factorized by quadprog itself on the
    program built here, and scipy's bounded least squares on the torque (torque limits only)."""
    n, tau_max = ur5.nv, np.asarray(ur5.tau_max, float)
    ctrl, binding = IDQPController(ur5, -tau_max, tau_max), 0
    for _ in range(40):
        q, v = random_state(ur5, rng)
        a_des = rng.normal(0, 150, n)
        M, h = ur5.dynamics(q, v)
        res = ctrl.solve(M, h, a_des)
        CT, b = np.vstack([M, -M]), np.concatenate([-tau_max - h, h - tau_max])
        x, *_ = quadprog.solve_qp(np.eye(n), a_des, CT.T, b, 0, False)
        tau_ref, mask = bvls_torque(M, h, np.eye(n), a_des, -tau_max, tau_max)
        np.testing.assert_allclose(res.dv, x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.tau, tau_ref, rtol=0, atol=1e-6)
        binding += (mask != 0).any()
    assert binding >= 20


def test_the_routine_is_called_only_for_the_quadprog_versions_whose_source_was_read(monkeypatch):
    from tsidedu import _quadprog

    assert _quadprog._routine() is not None                 # the pinned quadprog (environment.txt)
    for other in ("0.1.11", "0.1.15", "0.2.0", "1.0"):
        monkeypatch.setattr(_quadprog, "version", lambda name, v=other: v)
        assert _quadprog._routine() is None, other
