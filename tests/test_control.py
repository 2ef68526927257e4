"""Control laws: closed-loop identities against forward dynamics, and behaviour in simulation.

Sampling bound used below (see tests/test_sim.py): the torque is held over dt and the
plant integrated with semi-implicit Euler, which acts like a velocity bias of
dt/2 |a_ref|; the PD turns it into a tracking error |e| <= dt |a_ref|max Kd / (2 Kp).
"""
import numpy as np
import pytest

from tsidedu.contact import SpringWall
from tsidedu.control import (
    PID,
    ComputedTorqueController,
    computed_torque,
    force_control,
    hybrid_force_position,
    impedance,
    jacobian_transpose,
    model_uncertainty,
    operational_space,
    pd,
    pd_gravity,
    reference_policy,
    task_inertia,
    task_inverse_dynamics,
)
from tsidedu.lyapunov import pd_equilibrium
from tsidedu.plants import MassSpring
from tsidedu.robots import PinRobot, Planar2R
from tsidedu.sim import simulate
from tsidedu.trajectory import cubic, line


def random_state(robot, rng):
    n = robot.nv
    return [rng.uniform(-1.5, 1.5, n) for _ in range(5)]  # q, v, q_ref, v_ref, a_ref


def spd(rng, n, scale):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + np.eye(n))


# -- computed torque -------------------------------------------------------------------

@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_computed_torque_closed_loop_forms(robot_name, request, rng):
    """Exact model: eq. (3) gives a = a_ref - Kd e' - Kp e, eq. (4) gives M (a - a_ref) = -Kd e' - Kp e."""
    robot = request.getfixturevalue(robot_name)
    n = robot.nv
    Kp, Kd = rng.uniform(50, 500, n), spd(rng, n, 30.0)
    for _ in range(5):
        q, v, q_ref, v_ref, a_ref = random_state(robot, rng)
        fb = -Kp * (q - q_ref) - Kd @ (v - v_ref)
        M, h = robot.M(q), robot.h(q, v)
        a_in = robot.forward_dynamics(q, v, computed_torque(M, h, q, v, q_ref, v_ref, a_ref, Kp, Kd))
        np.testing.assert_allclose(a_in, a_ref + fb, rtol=0, atol=1e-9 * np.abs(fb).max())
        a_out = robot.forward_dynamics(q, v, computed_torque(M, h, q, v, q_ref, v_ref, a_ref, Kp, Kd,
                                                             variant="outer"))
        np.testing.assert_allclose(M @ (a_out - a_ref), fb, rtol=0, atol=1e-9 * np.abs(fb).max())


@pytest.mark.parametrize("robot_name", ["arm2r", "pin2r", "ur5"])
@pytest.mark.parametrize("variant", ["inner", "outer"])
def test_controller_equals_computed_torque(robot_name, variant, request, rng):
    robot = request.getfixturevalue(robot_name)
    n = robot.nv
    for Kp, Kd in [(100.0, 20.0), (rng.uniform(50, 500, n), rng.uniform(5, 50, n)),
                   (spd(rng, n, 200.0), spd(rng, n, 20.0))]:
        ctrl = ComputedTorqueController(robot, Kp, Kd, variant)
        assert ctrl.Kp.ndim == (2 if np.ndim(Kp) == 2 else 1)       # diagonal gains kept as vectors
        for _ in range(3):
            state = random_state(robot, rng)
            q, v = state[:2]
            expected = computed_torque(robot.M(q), robot.h(q, v), *state, Kp, Kd, variant=variant)
            np.testing.assert_allclose(ctrl(*state), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_reference_policy_tracks_a_cubic(arm2r):
    """Controller + tsidedu.trajectory.cubic through reference_policy: the sampling bound holds."""
    q0, qf, tf, Kp, Kd = np.array([0.2, -0.3]), np.array([1.0, 0.6]), 1.0, 400.0, 40.0
    ctrl = ComputedTorqueController(arm2r, Kp, Kd)
    traj = cubic(q0, qf, tf)
    log = simulate(arm2r, reference_policy(ctrl, traj), q0, np.zeros(2), T=1.5)
    a_max = 6 * np.abs(qf - q0).max() / tf**2
    err = np.abs(log.q - traj(log.t)[0]).max()
    assert 0 < err <= 1e-3 * a_max * Kd / (2 * Kp)          # measured 2.5e-4 rad vs 2.7e-4
    assert ctrl.policy(traj)(0.3, q0, np.zeros(2)) == pytest.approx(reference_policy(ctrl, traj)(0.3, q0, np.zeros(2)))


# -- model error (Module 7 study, Mathiassen, Motion control 8.62-8.67) -------------------------------------

def test_perturbed_parameters(arm2r, ur5):
    est = arm2r.perturbed()
    assert (est.m1, est.m2) == pytest.approx((1.1 * arm2r.m1, 1.1 * arm2r.m2))
    assert (est.r1, est.r2) == pytest.approx((1.05 * arm2r.r1, 1.05 * arm2r.r2))
    assert (est.I1, est.payload, est.l2) == (arm2r.I1, arm2r.payload, arm2r.l2)
    est6 = ur5.perturbed(mass_scale=1.2, com_scale=1.0)
    masses = [b.mass for b in ur5.model.inertias]
    assert [b.mass for b in est6.model.inertias] == pytest.approx([1.2 * m for m in masses])
    q = np.linspace(-1, 1, 6)
    np.testing.assert_allclose(est6.g(q), 1.2 * ur5.g(q), atol=1e-10)   # same CoMs: gravity scales
    assert ur5.model.inertias[2].mass == pytest.approx(masses[2])      # the true robot is untouched


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_model_uncertainty_predicts_closed_loop(robot_name, request, rng):
    """tau = M_hat y + h_hat on the true robot accelerates by y - eta (Mathiassen, Motion control, eq. 8.65)."""
    robot = request.getfixturevalue(robot_name)
    est = robot.perturbed()
    ctrl = ComputedTorqueController(est, 100.0, 20.0)
    q, v, q_ref, v_ref, a_ref = random_state(robot, rng)
    y = a_ref - 100.0 * (q - q_ref) - 20.0 * (v - v_ref)
    eta = model_uncertainty(robot.M(q), robot.h(q, v), est.M(q), est.h(q, v), y)
    a = robot.forward_dynamics(q, v, ctrl(q, v, q_ref, v_ref, a_ref))
    np.testing.assert_allclose(a, y - eta, atol=1e-9 * np.abs(y).max())
    assert np.abs(eta).max() > 1e-3 * np.abs(y).max()                   # the model error is visible


def test_2r_study_model_error(arm2r):
    """Module 7 fast motion (tip (0, 0.55) -> (0, 1.45) -> back in 2 s, w = 85, 75 rad/s, zeta = 2):
    computed torque with 10 % mass / 5 % CoM error is less accurate than with the exact model but
    more accurate than PD + gravity with the same bandwidth at the start (slide: "more accurate than PD")."""
    qa, qb = arm2r.ik([0.0, 0.55], elbow_up=False), arm2r.ik([0.0, 1.45], elbow_up=False)
    up, down = cubic(qa, qb, 1.0), cubic(qb, qa, 1.0)

    def ref(t):
        return up(t) if t < 1.0 else down(t - 1.0)

    w = np.array([85.0, 75.0])
    Kp, Kd = w**2, 2 * 2.0 * w

    def max_error(policy):
        log = simulate(arm2r, policy, qa, np.zeros(2), T=2.0)
        return np.abs(log.q - np.array([ref(t)[0] for t in log.t])).max()

    exact = max_error(ComputedTorqueController(arm2r, Kp, Kd).policy(ref))
    wrong = max_error(ComputedTorqueController(arm2r.perturbed(), Kp, Kd).policy(ref))
    Md = np.diag(arm2r.M(qa))
    pdg = max_error(lambda t, q, v: pd_gravity(arm2r.g(q), q, v, *ref(t)[:2], Md * Kp, Md * Kd))
    assert 2 * exact < wrong < pdg                 # measured 1.6e-4 < 4.7e-4 < 8.9e-4 rad


# -- PD, PID ---------------------------------------------------------------------------------

Q0, QREF = np.array([-0.2, 0.9]), np.array([0.3, 0.4])
KP, KD = np.array([3000.0, 1000.0]), np.array([600.0, 150.0])


def test_pd_gravity_converges_to_set_point(arm2r):
    log = simulate(arm2r, lambda t, q, v: pd_gravity(arm2r.g(q), q, v, QREF, np.zeros(2), KP, KD),
                   Q0, np.zeros(2), T=3.0)
    assert np.abs(log.q[-1] - QREF).max() < 1e-5             # measured 1.1e-6 rad


def test_pid_removes_the_gravity_error(arm2r):
    """Eq. 6: the integral replaces gravity compensation, I -> g(q_ref) (I holds the gravity torque)."""
    pid = PID(KP, [6000.0, 2000.0], KD)
    log = simulate(arm2r, pid.policy(lambda t: (QREF, np.zeros(2), np.zeros(2)), 1e-3), Q0, np.zeros(2), T=4.0)
    pd_error = np.abs(pd_equilibrium(arm2r, QREF, KP) - QREF).max()      # PD alone: 0.107 rad
    assert np.abs(log.q[-1] - QREF).max() < 1e-3 * pd_error           # measured 2.2e-5 rad
    np.testing.assert_allclose(pid.integral, arm2r.g(QREF), rtol=1e-3)
    pid.reset()
    np.testing.assert_array_equal(pid.integral, 0.0)


def test_anti_windup_reduces_overshoot(arm2r):
    """Saturated step (|tau| <= 500, 200 N m; gravity alone needs up to 337 N m): without anti-windup
    the integral winds up (0.56 rad overshoot); clamping it to the limits or back-calculation cut that
    by more than half, and all three settle."""
    q0, q_ref, tau_max = np.array([-0.5, 0.5]), np.array([0.5, 0.0]), np.array([500.0, 200.0])

    def overshoot_and_error(**anti_windup):
        pid = PID(KP, [6000.0, 2000.0], KD, tau_max=tau_max, **anti_windup)
        log = simulate(arm2r, pid.policy(lambda t: (q_ref, np.zeros(2)), 1e-3), q0, np.zeros(2), T=4.0,
                       tau_limits=tau_max)
        assert np.all(np.abs(log.tau) <= tau_max + 1e-9)
        return log.q[:, 0].max() - q_ref[0], np.abs(log.q[-1] - q_ref).max()

    windup, err = overshoot_and_error()
    assert windup > 0.3 and err < 1e-2                       # measured 0.56 rad, 5.9e-4
    for kw in ({"integral_limit": tau_max}, {"Kb": 20.0}):
        over, err = overshoot_and_error(**kw)
        assert over < 0.5 * windup and err < 1e-3           # measured 0.085 (clamp), 0.032 (Kb)


def test_pid_back_calculation_bleeds_the_integral():
    """One saturated step: I' = Ki e + Kb (sat(tau) - tau), e = q_ref - q: the excess is fed back."""
    pid = PID(Kp=100.0, Ki=10.0, Kd=1.0, n=1, tau_max=[5.0], Kb=2.0)
    out = pid([-1.0], [0.0], [0.0], [0.0], dt=0.1)           # tau = 100 -> 5
    assert out == pytest.approx([5.0])
    assert pid.integral == pytest.approx([0.1 * (10.0 * 1.0 + 2.0 * (5.0 - 100.0))])


# -- task space ---------------------------------------------------------------------------------

def non_singular_ur5(rng):
    q = rng.uniform(-1.5, 1.5, 6)
    q[[2, 4]] = rng.choice([-1.0, 1.0], 2) * rng.uniform(0.6, 2.0, 2)   # elbow and wrist bent
    return q


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_jacobian_transpose_converges_from_random_starts(robot_name, request, rng):
    """Eq. (8.110) from rest at 10 random non-singular starts to the tip position of another random
    configuration: |x - x_ref| < 1 mm after 2.5 s (measured max 1.9e-4 m 2R, 5.8e-5 m UR5).
    The UR5 position task is redundant, so a joint damping 2 N m s/rad damps the null space."""
    robot = request.getfixturevalue(robot_name)
    if robot_name == "arm2r":
        def draw():
            return np.array([rng.uniform(-1, 1), rng.uniform(0.4, 2.4)])
        Kp, Kd, Kdj = 2000.0, 300.0, None
    else:
        def draw():
            return non_singular_ur5(rng)
        Kp, Kd, Kdj = 1000.0, 80.0, 2.0
    for _ in range(10):
        q0, x_ref = draw(), robot.fk(draw())

        def policy(t, q, v, x_ref=x_ref):
            J = robot.jacobian(q)
            return jacobian_transpose(J, robot.g(q), robot.fk(q), x_ref, J @ v, Kp, Kd, v=v, Kd_joint=Kdj)

        log = simulate(robot, policy, q0, np.zeros(robot.nv), T=2.5)
        assert np.linalg.norm(robot.fk(log.q[-1]) - x_ref) < 1e-3


def line_task(robot):
    """A 1 s straight line (cubic time law) from the tip's start: 2R up 0.9 m, UR5 0.3 m in 3-D."""
    if isinstance(robot, Planar2R):
        q0 = robot.ik([0.0, 0.55], elbow_up=False)
        return q0, line([0.0, 0.55], [0.0, 1.45], 1.0), 0.9
    q0 = np.array([0.3, -1.2, 1.5, -1.8, -1.5, 0.4])
    p0 = robot.fk(q0)
    return q0, line(p0, p0 + np.array([0.1, -0.2, 0.2]), 1.0), 0.3


def track_line(robot, law, dt=1e-3, Kp=400.0, Kd=40.0):
    q0, traj, length = line_task(robot)
    posture = {} if robot.nv == 2 else {"q_posture": q0}

    def policy(t, q, v):
        x_ref, xd_ref, xdd_ref = traj(t)
        J = robot.jacobian(q)
        kw = {"q": q, "v": v, **posture} if posture else {}
        return law(robot.M(q), robot.h(q, v), J, robot.dJv(q, v), robot.fk(q), J @ v,
                   x_ref, xd_ref, xdd_ref, Kp, Kd, **kw)

    log = simulate(robot, policy, q0, np.zeros(robot.nv), T=1.5, dt=dt)
    err = max(np.linalg.norm(robot.fk(q) - traj(t)[0]) for t, q in zip(log.t, log.q))
    a_max = 6 * length                          # cubic time law over 1 s
    return err, dt * a_max * Kd / (2 * Kp)


@pytest.mark.parametrize("law", [task_inverse_dynamics, operational_space])
@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_task_space_laws_track_a_line(law, robot_name, request):
    """Exact model, eqs. (8.114)/(8.115) and Khatib: the only error is sampling, below
    dt |xdd_ref|max Kd / (2 Kp) (measured 2.4e-4 <= 2.7e-4 m for the 2R, 8.2e-5 <= 9e-5 m for the UR5,
    which holds its posture in the null space)."""
    robot = request.getfixturevalue(robot_name)
    err, bound = track_line(robot, law)
    assert 0 < err <= bound


def test_task_inverse_dynamics_error_is_first_order_in_dt(arm2r):
    err, _ = track_line(arm2r, task_inverse_dynamics)
    err_half, _ = track_line(arm2r, task_inverse_dynamics, dt=5e-4)
    assert err_half / err == pytest.approx(0.5, abs=0.05)


def test_task_inverse_dynamics_damping_trades_accuracy_near_singularity(arm2r):
    """Damped least squares stays finite at the stretched arm (q2 = 0) where J^-1 does not exist."""
    q, v = np.array([0.3, 0.0]), np.zeros(2)
    args = (arm2r.M(q), arm2r.h(q, v), arm2r.jacobian(q), arm2r.dJv(q, v), arm2r.fk(q), np.zeros(2),
            arm2r.fk(q) + [0.01, 0.0], np.zeros(2), np.zeros(2), 100.0, 20.0)
    tau = task_inverse_dynamics(*args, damping=0.1)
    a = arm2r.forward_dynamics(q, v, tau)
    J = arm2r.jacobian(q)
    JJt = J @ J.T
    np.testing.assert_allclose(a, J.T @ np.linalg.solve(JJt + 0.01 * np.eye(2), [1.0, 0.0]), atol=1e-10)


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_task_inertia(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    q = non_singular_ur5(rng) if robot.nv == 6 else np.array([0.4, 1.1])
    M, J = robot.M(q), robot.jacobian(q)
    Lam = task_inertia(M, J)
    np.testing.assert_allclose(Lam, np.linalg.inv(J @ np.linalg.inv(M) @ J.T), rtol=1e-9)
    if robot.nv == 2:                                  # Module 7: M_X = J^-T M J^-1
        Jinv = np.linalg.inv(J)
        np.testing.assert_allclose(Lam, Jinv.T @ M @ Jinv, rtol=1e-9)


def test_operational_space_null_space_does_not_disturb_the_task(ur5, rng):
    """J M^-1 N^T tau0 = 0: with and without the posture torque the task acceleration is
    xdd_des; with it the joint acceleration is J_bar (xdd_des - J'v) + N a0."""
    q, v = non_singular_ur5(rng), rng.uniform(-1, 1, 6)
    M, h, J, dJv = ur5.M(q), ur5.h(q, v), ur5.jacobian(q), ur5.dJv(q, v)
    x, xd = ur5.fk(q), J @ v
    x_ref, xd_ref, xdd_ref = x + [0.02, -0.01, 0.03], np.array([0.1, 0.0, -0.2]), np.array([1.0, 2.0, -1.0])
    xdd_des = xdd_ref - 20.0 * (xd - xd_ref) - 100.0 * (x - x_ref)
    q_post = q + rng.uniform(-0.5, 0.5, 6)
    a0 = -25.0 * (q - q_post) - 10.0 * v
    tau_plain = operational_space(M, h, J, dJv, x, xd, x_ref, xd_ref, xdd_ref, 100.0, 20.0)
    tau_post = operational_space(M, h, J, dJv, x, xd, x_ref, xd_ref, xdd_ref, 100.0, 20.0,
                                 q=q, v=v, q_posture=q_post)
    np.testing.assert_allclose(J @ np.linalg.solve(M, tau_post - tau_plain), 0.0,
                               atol=1e-10 * np.abs(tau_post - tau_plain).max())
    for tau in (tau_plain, tau_post):
        np.testing.assert_allclose(J @ ur5.forward_dynamics(q, v, tau) + dJv, xdd_des, atol=1e-8)
    Minv = np.linalg.inv(M)
    J_bar = Minv @ J.T @ np.linalg.inv(J @ Minv @ J.T)
    N = np.eye(6) - J_bar @ J
    np.testing.assert_allclose(ur5.forward_dynamics(q, v, tau_post), J_bar @ (xdd_des - dJv) + N @ a0, atol=1e-8)


# -- force, hybrid, impedance --------------------------------------------------------------------

M_MASS, KE, KPF, KDF, F_REF = 2.0, 1e4, 200.0, 100.0, 50.0


def test_force_control_matches_the_zoh_closed_loop():
    """The simulated force step equals python-control's ZOH discretisation of plant + law (RK4 plant)."""
    import control as ct

    plant, dt = MassSpring(M_MASS, KE), 1e-3
    log = simulate(plant, lambda t, x, v: force_control(plant.force(x), F_REF, v, M_MASS, KE, KPF, KDF),
                   [0.0], [0.0], T=0.5, method="rk4")
    plant_d = ct.c2d(ct.ss([[0, 1], [-KE / M_MASS, 0]], [[0], [1 / M_MASS]], [[KE, 0]], 0), dt, "zoh")
    K, N = np.array([[M_MASS * KPF, M_MASS * KDF]]), M_MASS * KPF / KE + 1   # f = -K [x, x'] + N f_ref
    closed = ct.ss(plant_d.A - plant_d.B @ K, plant_d.B * N, plant_d.C, 0, dt)
    _, y = ct.step_response(closed, log.t)
    np.testing.assert_allclose(plant.force(log.q[:, 0]), F_REF * y, atol=1e-4)   # measured 7e-6 N
    assert plant.force(log.q[-1, 0]) == pytest.approx(F_REF, abs=1e-6)


def test_force_control_disturbance_error_and_pi():
    """Constant f_dist: PD leaves e_f = f_dist / (1 + m Kpf / K_e); PI (Kif) removes it."""
    plant, f_dist, dt = MassSpring(M_MASS, KE), 5.0, 1e-3
    log = simulate(plant, lambda t, x, v: force_control(plant.force(x), F_REF, v, M_MASS, KE, KPF, KDF),
                   [0.0], [0.0], T=1.0, disturbance=[-f_dist])
    e_f = F_REF - plant.force(log.q[-1, 0])
    assert e_f == pytest.approx(f_dist / (1 + M_MASS * KPF / KE), rel=1e-6)
    integral = [0.0]

    def pi(t, x, v):
        f = force_control(plant.force(x), F_REF, v, M_MASS, KE, KPF, KDF, Kif=1e5, e_int=integral)
        integral[0] += dt * (F_REF - plant.force(x[0]))
        return f

    log = simulate(plant, pi, [0.0], [0.0], T=1.0, disturbance=[-f_dist])
    assert np.abs(F_REF - plant.force(log.q[log.t > 0.5, 0])).max() < 1e-3   # measured 1.7e-6 N


def test_hybrid_control_of_the_2r_against_a_wall(arm2r):
    """Wall x = 1.2 m (K_e = 1e4 N/m); {C} = (tangent +y, outward normal -x), S = diag(1, 0).
    Push 40 N into the wall while the tip slides 0.5 m up in 1.5 s: after the 0.5 s force transient
    (closed-loop force dynamics ~35 rad/s, zeta ~0.9) |f - 40| < 0.5 N (measured 0.05 N) and the
    tangential error stays < 2 mm over the whole run (measured 1.0 mm)."""
    wall = SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=1e4)
    R = np.array([[0.0, -1.0], [1.0, 0.0]])
    traj, f_ref = line([1.2, 0.3], [1.2, 0.8], 1.5), np.array([40.0, 0.0])

    def policy(t, q, v):
        x_ref, xd_ref, xdd_ref = traj(t)
        J = arm2r.jacobian(q)
        f = -wall.force(arm2r.fk(q), J @ v)                      # force on the wall
        return hybrid_force_position(arm2r.M(q), arm2r.h(q, v), J, arm2r.dJv(q, v), arm2r.fk(q), J @ v,
                                     x_ref, xd_ref, xdd_ref, f, f_ref, S=[1, 0], Kp=400.0, Kd=40.0,
                                     Kpf=100.0, Kdf=60.0, K_e=1e4, R=R)

    log = simulate(arm2r, policy, arm2r.ik([1.2, 0.3], elbow_up=False), np.zeros(2), T=2.0, environment=wall)
    f_normal = -log.f_ext[:, 0]
    assert np.abs(f_normal[log.t > 0.5] - 40.0).max() < 0.5
    y = np.array([arm2r.fk(q)[1] for q in log.q])
    assert np.abs(y - traj(log.t)[0][:, 1]).max() < 2e-3
    assert y[-1] == pytest.approx(0.8, abs=1e-4)


def test_hybrid_law_commands_the_documented_acceleration(rng):
    """The docstring's law, checked by pinocchio's forward dynamics of the arm in contact:
    with the measured force f on the environment acting on the tip as -f,
    x'' = R a_C + Lambda^-1 (R S' R^T f_ref - f), a_C = S a_pos + S' a_force in {C}
    (F = Lambda R a_C + mu + p + R S' R^T f_ref subtracts Lambda J'v once, inside mu + p)."""
    arm = PinRobot.planar2r(payload=1.0)
    S, Kp, Kd, Kpf, Kdf, K_e = np.diag([1.0, 0.0]), 400.0, 40.0, 100.0, 60.0, 1e4
    for _ in range(5):
        q, v = np.array([0.4, 1.1]) + rng.uniform(-0.3, 0.3, 2), rng.normal(size=2)
        a = rng.uniform(0.0, 2 * np.pi)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        x_ref, xd_ref, xdd_ref = rng.normal(size=(3, 2))
        f, f_ref = rng.normal(size=2) * 10.0, rng.normal(size=2) * 10.0
        J, dJv = arm.jacobian(q)[:2], arm.dJv(q, v)[:2]
        x, xdot = arm.fk(q)[:2], J @ v
        tau = hybrid_force_position(arm.M(q), arm.h(q, v), J, dJv, x, xdot, x_ref, xd_ref, xdd_ref, f, f_ref, S,
                                    Kp, Kd, Kpf, Kdf, K_e, R=R)
        xdd = J @ arm.forward_dynamics(q, v, tau - J.T @ f) + dJv             # the contact pushes back with -f
        a_pos = R.T @ (xdd_ref + Kd * (xd_ref - xdot) + Kp * (x_ref - x))
        a_force = Kpf / K_e * (R.T @ (f_ref - f)) - Kdf * (R.T @ xdot)
        Lambda = np.linalg.inv(J @ np.linalg.solve(arm.M(q), J.T))
        S_f = np.eye(2) - S
        want = R @ (S @ a_pos + S_f @ a_force) + np.linalg.solve(Lambda, R @ S_f @ R.T @ f_ref - f)
        np.testing.assert_allclose(xdd, want, rtol=1e-9, atol=1e-8)


@pytest.mark.parametrize("M_d", [None, 5.0])
def test_impedance_static_deflection(arm2r, M_d):
    """A constant tip force F_ext (applied as disturbance J^T F_ext): at rest x - x_ref = K^-1 F_ext."""
    x_ref, F = np.array([1.2, 0.6]), np.array([30.0, -20.0])
    K, D = np.array([[2000.0, 500.0], [500.0, 1500.0]]), 250.0
    z = np.zeros(2)

    def policy(t, q, v):
        J = arm2r.jacobian(q)
        return impedance(arm2r.M(q), arm2r.h(q, v), J, arm2r.dJv(q, v), arm2r.fk(q), J @ v, x_ref, z, z,
                         K, D, M_d=M_d, f_ext=F)

    log = simulate(arm2r, policy, arm2r.ik(x_ref, elbow_up=False), z, T=2.0,
                   disturbance=lambda t, q, v: arm2r.jacobian(q).T @ F)
    np.testing.assert_allclose(arm2r.fk(log.q[-1]) - x_ref, np.linalg.solve(K, F), atol=1e-5)  # meas. 6e-7


def test_impedance_against_a_wall(arm2r):
    """x_ref 5 cm behind a wall: the tip rests where the wall force f_ext balances the spring, e = K^-1 f_ext."""
    wall = SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=2e4)
    x_ref, K, z = np.array([1.25, 0.6]), np.array([[2000.0, 500.0], [500.0, 1500.0]]), np.zeros(2)

    def policy(t, q, v):
        J = arm2r.jacobian(q)
        return impedance(arm2r.M(q), arm2r.h(q, v), J, arm2r.dJv(q, v), arm2r.fk(q), J @ v, x_ref, z, z, K, 250.0)

    log = simulate(arm2r, policy, arm2r.ik([1.19, 0.6], elbow_up=False), z, T=2.0, environment=wall)
    assert log.f_ext[-1, 0] < -50.0                                    # in contact, pushing back
    np.testing.assert_allclose(arm2r.fk(log.q[-1]) - x_ref, np.linalg.solve(K, log.f_ext[-1]), atol=1e-5)


# -- bad input -------------------------------------------------------------------------------------

def test_bad_input(arm2r):
    z2, I2 = np.zeros(2), np.eye(2)
    with pytest.raises(ValueError, match="Kp must be positive definite"):
        pd(z2, z2, z2, z2, Kp=[1.0, -1.0], Kd=1.0)
    with pytest.raises(ValueError, match="Kd must be symmetric"):
        ComputedTorqueController(arm2r, 1.0, [[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="variant"):
        ComputedTorqueController(arm2r, 1.0, 1.0, variant="middle")
    with pytest.raises(ValueError, match="q_ref must have 2"):
        computed_torque(I2, z2, z2, z2, [0.0], z2, z2, 1.0, 1.0)
    with pytest.raises(ValueError, match="h must be finite"):
        computed_torque(I2, [np.nan, 0.0], z2, z2, z2, z2, z2, 1.0, 1.0)
    with pytest.raises(ValueError, match="M must have shape"):
        computed_torque(np.eye(3), z2, z2, z2, z2, z2, z2, 1.0, 1.0)
    with pytest.raises(ValueError, match="n must be given"):
        PID(1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="Ki must be positive definite"):
        PID(1.0, -1.0, 1.0, n=2)
    with pytest.raises(ValueError, match="Kb"):
        PID(1.0, 1.0, 1.0, n=2, Kb=1.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        PID(1.0, 1.0, 1.0, n=2)(z2, z2, z2, z2, dt=0.0)
    with pytest.raises(ValueError, match="reference must be callable"):
        reference_policy(ComputedTorqueController(arm2r, 1.0, 1.0), [0.0, 0.0])
    with pytest.raises(ValueError, match="mass_scale must be > 0"):
        arm2r.perturbed(mass_scale=-1.0)
    with pytest.raises(ValueError, match="x_ref must have 2"):
        jacobian_transpose(I2, z2, z2, [0.0, 0.0, 0.0], z2, 1.0, 1.0)
    with pytest.raises(ValueError, match="Kd_joint"):
        jacobian_transpose(I2, z2, z2, z2, z2, 1.0, 1.0, Kd_joint=1.0)
    task = (I2, z2, I2, z2, z2, z2, z2, z2, z2, 1.0, 1.0)
    with pytest.raises(ValueError, match="J .* full row rank"):
        operational_space(I2, z2, [[1.0, 0.0], [2.0, 0.0]], *task[3:])
    for M in (-I2, [[1.0, 0.5], [0.0, 1.0]]):
        with pytest.raises(ValueError, match="M must be symmetric positive definite"):
            operational_space(M, *task[1:])
    with pytest.raises(ValueError, match="Kb must be a real number"):
        PID(1.0, 1.0, 1.0, n=2, tau_max=[1.0, 1.0], Kb="fast")
    with pytest.raises(ValueError, match="damping must be >= 0"):
        task_inverse_dynamics(*task, damping=-0.1)
    with pytest.raises(ValueError, match="q and v must be given with q_posture"):
        operational_space(*task, q_posture=z2)
    with pytest.raises(ValueError, match="e_int"):
        force_control(1.0, 2.0, 0.0, 1.0, 100.0, 10.0, 10.0, Kif=1.0)
    with pytest.raises(ValueError, match="K_e must be positive definite"):
        force_control(1.0, 2.0, 0.0, 1.0, -100.0, 10.0, 10.0)
    hyb = task[:9] + (z2, z2)
    for S in ([[1.0, 0.5], [0.0, 0.0]], [0.5, 1.0], np.eye(3), [[1.0, 0.0], [0.0, 2.0]]):
        with pytest.raises(ValueError, match="S must"):
            hybrid_force_position(*hyb, S, 1.0, 1.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="R must be a rotation"):
        hybrid_force_position(*hyb, [1, 0], 1.0, 1.0, 1.0, 1.0, 1.0, R=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ValueError, match="f_ext"):
        impedance(*task, M_d=1.0)
    with pytest.raises(ValueError, match="K_e must be > 0"):
        MassSpring(1.0, 0.0)


# -- the module map ------------------------------------------------------------------------------
def test_facade_names_live_in_their_lecture_module():
    from tsidedu import control

    homes = {"joint_space": ("pd", "pd_gravity", "computed_torque", "feedforward", "PID", "ComputedTorqueController",
                             "reference_policy", "model_uncertainty"),
             "task_space": ("jacobian_transpose", "task_inverse_dynamics", "task_inertia", "operational_space",
                            "task_policy", "diff_ik"),
             "force": ("force_control", "hybrid_force_position", "impedance")}
    assert sorted(control.__all__) == sorted(n for names in homes.values() for n in names)
    for module, names in homes.items():
        for name in names:
            assert getattr(control, name).__module__ == f"tsidedu.control.{module}", name
