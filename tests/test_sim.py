"""Simulator: energy conservation, closed-loop tracking, saturation, disturbance, contact."""
import numpy as np
import pytest

from tsidedu.contact import SpringWall
from tsidedu.control import computed_torque
from tsidedu.sim import SimulationDiverged, simulate


def zero_torque(t, q, v):
    return np.zeros_like(q)


@pytest.mark.parametrize("robot_name", ["arm2r", "pin2r"])
def test_rk4_conserves_energy_of_unactuated_arm(robot_name, request):
    """Undamped, unactuated 2R: with RK4 at 1 kHz the energy drifts < 1e-6 J over 2 s of free fall."""
    robot = request.getfixturevalue(robot_name)
    log = simulate(robot, zero_torque, [0.3, 0.1], [0.0, 0.0], T=2.0, method="rk4")
    E = np.array([robot.energy(q, v) for q, v in zip(log.q, log.v)])
    assert np.ptp(E) < 1e-6
    assert np.ptp(log.q[:, 0]) > 1.0, "the arm must actually swing"


def test_rk4_is_fourth_order_accurate(arm2r):
    ref = simulate(arm2r, zero_torque, [0.3, 0.1], [0.0, 0.0], T=0.5, dt=1e-4, method="rk4").q[-1]
    err = [np.abs(simulate(arm2r, zero_torque, [0.3, 0.1], [0.0, 0.0], T=0.5, dt=dt,
                           method="rk4").q[-1] - ref).max() for dt in (4e-3, 2e-3)]
    assert 10 < err[0] / err[1] < 22    # 2^4 = 16


def test_euler_is_first_order(arm2r):
    ref = simulate(arm2r, zero_torque, [0.3, 0.1], [0.0, 0.0], T=0.5, dt=1e-4, method="rk4").q[-1]
    err = [np.abs(simulate(arm2r, zero_torque, [0.3, 0.1], [0.0, 0.0], T=0.5, dt=dt).q[-1] - ref).max()
           for dt in (2e-3, 1e-3)]
    assert 1.6 < err[0] / err[1] < 2.5


def cubic_reference(t, q0, qf, tf):
    s = np.clip(t / tf, 0, 1)
    q = q0 + (qf - q0) * (3 * s**2 - 2 * s**3)
    v = (qf - q0) * (6 * s - 6 * s**2) / tf * (t < tf)
    a = (qf - q0) * (6 - 12 * s) / tf**2 * (t < tf)
    return q, v, a


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_computed_torque_tracks_a_cubic(robot_name, request):
    """Exact-model computed torque, torque held over each step (ZOH).

    Sampling leaves a first-order error: held over dt, the acceleration lags by dt/2,
    a velocity bias dt/2 |a_ref| that the PD turns into |e| <= dt |a_ref|max Kd / (2 Kp).
    The error must respect that bound, halve with dt, and an initial 0.05 rad offset must die out.
    """
    robot = request.getfixturevalue(robot_name)
    n = robot.nv
    q0, qf, tf = np.full(n, 0.2), np.linspace(-0.5, 0.8, n), 1.0
    Kp, Kd = 400.0, 40.0

    def policy(t, q, v):
        q_r, v_r, a_r = cubic_reference(t, q0, qf, tf)
        return computed_torque(robot.M(q), robot.h(q, v), q, v, q_r, v_r, a_r, Kp, Kd)

    def max_error(dt, offset=0.0):
        log = simulate(robot, policy, q0 + offset, np.zeros(n), T=1.5, dt=dt)
        q_ref = np.array([cubic_reference(t, q0, qf, tf)[0] for t in log.t])
        return log.t, np.abs(log.q - q_ref).max(axis=1)

    a_max = 6 * np.abs(qf - q0).max() / tf**2
    _, err = max_error(1e-3)
    _, err_half = max_error(5e-4)
    assert err.max() <= 1e-3 * a_max * Kd / (2 * Kp)
    assert err_half.max() / err.max() == pytest.approx(0.5, abs=0.05)
    t, err = max_error(1e-3, offset=0.05)
    assert err[0] == pytest.approx(0.05)
    assert err[t > 0.8].max() < 1e-3


def test_torque_saturation_is_applied_and_logged(arm2r):
    log = simulate(arm2r, lambda t, q, v: np.array([500.0, -500.0]), [0.0, 0.0], [0.0, 0.0], T=0.1,
                   tau_limits=[100.0, 50.0])
    np.testing.assert_allclose(log.tau, np.tile([100.0, -50.0], (len(log), 1)))
    log2 = simulate(arm2r, lambda t, q, v: np.array([100.0, -50.0]), [0.0, 0.0], [0.0, 0.0], T=0.1)
    np.testing.assert_allclose(log.q, log2.q)


def test_constant_disturbance_equals_extra_torque(arm2r):
    d = np.array([3.0, -1.0])
    a = simulate(arm2r, zero_torque, [0.2, 0.4], [0.0, 0.0], T=0.3, disturbance=d)
    b = simulate(arm2r, lambda t, q, v: d, [0.2, 0.4], [0.0, 0.0], T=0.3)
    np.testing.assert_allclose(a.q, b.q)
    np.testing.assert_allclose(a.tau, 0.0)


def test_spring_wall_static_equilibrium(arm2r):
    """Push with a constant tip force F into a wall x = 1.2: at rest, K_e * depth = F."""
    wall = SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=5e3, damping=200.0)
    F = np.array([40.0, 0.0])
    q0 = arm2r.ik([1.2, 0.6], elbow_up=False)

    def push(t, q, v):
        return arm2r.g(q) + arm2r.jacobian(q).T @ F - 30.0 * v

    log = simulate(arm2r, push, q0, [0.0, 0.0], T=3.0, environment=wall)
    assert log.f_ext.shape == (len(log), 2)
    np.testing.assert_allclose(log.f_ext[-1], -F, atol=0.5)
    assert wall.penetration(arm2r.fk(log.q[-1])) == pytest.approx(40.0 / 5e3, rel=0.02)


def test_log_layout(arm2r):
    log = simulate(arm2r, zero_torque, [0.0, 0.0], [0.0, 0.0], T=0.01, dt=1e-3)
    assert len(log) == 11 and log.t[-1] == pytest.approx(0.01)
    np.testing.assert_allclose(log.q[0], 0.0)
    assert log.f_ext.shape == (11, 0)


def test_bad_input(arm2r):
    with pytest.raises(ValueError, match="q0 must have 2"):
        simulate(arm2r, zero_torque, [0.0], [0.0, 0.0], T=1.0)
    with pytest.raises(ValueError, match="T must be > 0"):
        simulate(arm2r, zero_torque, [0.0, 0.0], [0.0, 0.0], T=0.0)
    with pytest.raises(ValueError, match="method"):
        simulate(arm2r, zero_torque, [0.0, 0.0], [0.0, 0.0], T=1.0, method="euler2")
    with pytest.raises(ValueError, match="policy output tau must have 2"):
        simulate(arm2r, lambda t, q, v: np.zeros(3), [0.0, 0.0], [0.0, 0.0], T=1.0)
    with pytest.raises(ValueError, match="tau_min must be <= tau_max"):
        simulate(arm2r, zero_torque, [0.0, 0.0], [0.0, 0.0], T=1.0, tau_limits=[[1, 1], [0, 0]])
    with pytest.raises(ValueError, match="stiffness"):
        SpringWall([0, 0], [1, 0], stiffness=-1.0)
    with pytest.raises(SimulationDiverged, match="diverged"), np.errstate(over="ignore", invalid="ignore"):
        simulate(arm2r, lambda t, q, v: -1e6 * v, [0.0, 0.0], [1.0, 1.0], T=1.0, dt=1e-2)


def test_slot_pushes_out_through_the_nearest_free_boundary():
    """SpringSlot: the face, the slot's sides and its bottom push back K_e times the depth; inside the slot
    and in front of the face nothing pushes; a tip that drops in stops on the bottom."""
    from tsidedu.contact import SpringSlot
    slot = SpringSlot(x_s=1.0, y_hole=0.2, width=0.004, depth=0.02, stiffness=1e4)
    cases = {(0.99, 0.2): (0.0, 0.0), (1.01, 0.2): (0.0, 0.0),               # in front of the face, in the slot
             (1.002, 0.25): (-20.0, 0.0),                                     # 2 mm into the face
             (1.01, 0.2025): (0.0, -5.0), (1.01, 0.1975): (0.0, 5.0),          # 0.5 mm into a side
             (1.0215, 0.2): (-15.0, 0.0),                                     # 1.5 mm into the bottom
             (1.0005, 0.2021): (0.0, -1.0),                                   # at the edge: its side is nearer
             (1.0005, 0.2030): (-5.0, 0.0)}                                   # 1 mm from the edge: the face
    for p, f in cases.items():
        np.testing.assert_allclose(slot.force(np.array(p)), f, atol=1e-9, err_msg=str(p))
    assert slot.bottom == pytest.approx(1.02)
    with pytest.raises(ValueError, match="width"):
        SpringSlot(1.0, 0.0, 0.0, 0.02, 1e4)


def test_mass_spring_contact_is_free_before_contact_and_a_spring_after():
    """MassSpringContact: from 1 cm in front, a constant push f reaches the spring at t = sqrt(2 m d / f) and
    comes to rest, damped, at f_e = f (the force on the spring equals the push)."""
    from tsidedu.contact import MassSpringContact
    plant = MassSpringContact(m=2.0, K_e=1e3)
    push = 4.0
    log = simulate(plant, lambda t, q, v: np.array([push - 20.0 * v[0] * (q[0] > 0)]), [-0.01], [0.0], T=3.0,
                   method="rk4")
    contact = log.t[np.flatnonzero(log.q[:, 0] >= 0.0)[0]]
    assert contact == pytest.approx(np.sqrt(2 * 2.0 * 0.01 / push), abs=2e-3)
    np.testing.assert_allclose(plant.force(log.q[-1]), push, rtol=1e-3)
    np.testing.assert_allclose(plant.force([-0.5, 0.0, 0.01]), [0.0, 0.0, 10.0])
