"""Planar2R closed form vs pinocchio, structural properties, kinematics vs finite differences."""
import numpy as np
import pytest

from tsidedu.robots import PinRobot, Planar2R

EPS = 1e-6


def random_states(rng, n=20, dim=2):
    return [(rng.uniform(-np.pi, np.pi, dim), rng.normal(0, 2, dim), rng.normal(0, 5, dim))
            for _ in range(n)]


@pytest.mark.parametrize("payload", [0.0, 2.5])
def test_closed_form_matches_pinocchio(rng, payload):
    arm, pin2r = Planar2R(payload=payload), PinRobot.planar2r(payload=payload)
    for q, v, a in random_states(rng):
        np.testing.assert_allclose(arm.M(q), pin2r.M(q), atol=1e-10)
        np.testing.assert_allclose(arm.C(q, v) @ v, pin2r.C(q, v) @ v, atol=1e-10)
        np.testing.assert_allclose(arm.C(q, v), pin2r.C(q, v), atol=1e-10)
        np.testing.assert_allclose(arm.g(q), pin2r.g(q), atol=1e-10)
        np.testing.assert_allclose(arm.h(q, v), pin2r.h(q, v), atol=1e-10)
        tau = arm.inverse_dynamics(q, v, a)
        np.testing.assert_allclose(tau, pin2r.inverse_dynamics(q, v, a), atol=1e-10)
        np.testing.assert_allclose(arm.forward_dynamics(q, v, tau), a, atol=1e-10)
        np.testing.assert_allclose(pin2r.forward_dynamics(q, v, tau), a, atol=1e-10)
        np.testing.assert_allclose(arm.fk(q), pin2r.fk(q)[:2], atol=1e-12)
        np.testing.assert_allclose(arm.jacobian(q), pin2r.jacobian(q)[:2], atol=1e-12)
        np.testing.assert_allclose(arm.dJv(q, v), pin2r.dJv(q, v)[:2], atol=1e-10)
        assert arm.energy(q, v) - pin2r.energy(q, v) == pytest.approx(
            arm.energy(np.zeros(2), np.zeros(2)) - pin2r.energy(np.zeros(2), np.zeros(2)), abs=1e-9)


def test_non_default_parameters_match(rng):
    params = dict(l1=0.7, l2=0.4, r1=0.3, r2=0.25, m1=3.0, m2=1.5, I1=0.1, I2=0.05, payload=0.8, g=3.7)
    arm, pin2r = Planar2R(**params), PinRobot.planar2r(**params)
    for q, v, a in random_states(rng, 5):
        np.testing.assert_allclose(arm.inverse_dynamics(q, v, a), pin2r.inverse_dynamics(q, v, a), atol=1e-10)


def test_mass_matrix_spd_and_skew_symmetry(rng, arm2r):
    for q, v, _ in random_states(rng):
        M = arm2r.M(q)
        np.testing.assert_allclose(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0
        Mdot = (arm2r.M(q + EPS * v) - arm2r.M(q - EPS * v)) / (2 * EPS)
        N = Mdot - 2 * arm2r.C(q, v)
        np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_ur5_skew_symmetry_and_spd(rng, ur5):
    for q, v, _ in random_states(rng, 5, 6):
        M = ur5.M(q)
        assert np.linalg.eigvalsh(M).min() > 0
        Mdot = (ur5.M(q + EPS * v) - ur5.M(q - EPS * v)) / (2 * EPS)
        N = Mdot - 2 * ur5.C(q, v)
        np.testing.assert_allclose(N, -N.T, atol=1e-6)


def test_gravity_is_gradient_of_potential(rng, arm2r):
    for q, _, _ in random_states(rng, 5):
        zero = np.zeros(2)
        grad = [(arm2r.energy(q + EPS * e, zero) - arm2r.energy(q - EPS * e, zero)) / (2 * EPS)
                for e in np.eye(2)]
        np.testing.assert_allclose(grad, arm2r.g(q), rtol=1e-7, atol=1e-6)


@pytest.mark.parametrize("robot_name", ["arm2r", "ur5"])
def test_kinematics_vs_finite_differences(rng, robot_name, request):
    robot = request.getfixturevalue(robot_name)
    for q, v, _ in random_states(rng, 5, robot.nq):
        J = robot.jacobian(q)
        J_fd = np.column_stack([(robot.fk(q + EPS * e) - robot.fk(q - EPS * e)) / (2 * EPS)
                                for e in np.eye(robot.nq)])
        np.testing.assert_allclose(J, J_fd, atol=1e-7)
        Jdot = (robot.jacobian(q + EPS * v) - robot.jacobian(q - EPS * v)) / (2 * EPS)
        np.testing.assert_allclose(robot.dJv(q, v), Jdot @ v, atol=1e-6)


def test_ur5_angular_jacobian_and_pose(rng, ur5):
    q = rng.uniform(-np.pi, np.pi, 6)
    v = rng.normal(size=6)
    R0 = ur5.pose(q)[:3, :3]
    R1 = ur5.pose(q + EPS * v)[:3, :3]
    W = (R1 - R0) / EPS @ R0.T                   # skew(omega) to first order
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(ur5.frame_jacobian(q)[3:] @ v, omega, atol=1e-5)
    np.testing.assert_allclose(ur5.frame_jacobian(q)[:3], ur5.jacobian(q), atol=1e-14)
    np.testing.assert_allclose(ur5.fk(q), ur5.pose(q)[:3, 3])
    Jdot = (ur5.frame_jacobian(q + EPS * v) - ur5.frame_jacobian(q - EPS * v)) / (2 * EPS)
    np.testing.assert_allclose(ur5.frame_dJv(q, v), Jdot @ v, atol=1e-6)


def test_ur5_limits_from_urdf(ur5):
    assert ur5.nq == ur5.nv == 6
    np.testing.assert_allclose(ur5.tau_max, [150, 150, 150, 28, 28, 28])
    assert np.all(ur5.v_max > 3.0) and np.all(ur5.q_min < ur5.q_max)


@pytest.mark.parametrize("elbow_up", [True, False])
def test_ik_inverts_fk(rng, arm2r, elbow_up):
    for _ in range(50):
        q = np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.05, np.pi - 0.05)])
        q = q if not elbow_up else np.array([q[0], -q[1]])
        q_ik = arm2r.ik(arm2r.fk(q), elbow_up=elbow_up)
        np.testing.assert_allclose(np.angle(np.exp(1j * (q_ik - q))), 0, atol=1e-9)


def test_ik_both_solutions_reach_the_point(arm2r):
    p = np.array([0.0, 1.45])
    up, down = arm2r.ik(p, elbow_up=True), arm2r.ik(p, elbow_up=False)
    np.testing.assert_allclose(arm2r.fk(up), p, atol=1e-12)
    np.testing.assert_allclose(arm2r.fk(down), p, atol=1e-12)
    assert up[1] < 0 < down[1]


@pytest.mark.parametrize("p", [[2.5, 0.0], [0.0, 0.0], [1.5, 1.5]])
def test_ik_outside_workspace(p):
    with pytest.raises(ValueError, match="outside the workspace"):
        Planar2R(l1=1.0, l2=0.8).ik(p)


@pytest.mark.parametrize("kwargs, name", [
    (dict(m1=-1.0), "m1"), (dict(l2=0.0), "l2"), (dict(payload=-0.1), "payload"),
    (dict(I1=float("nan")), "I1"), (dict(r2="x"), "r2")])
def test_bad_parameters(kwargs, name):
    with pytest.raises(ValueError, match=name):
        Planar2R(**kwargs)
    with pytest.raises(ValueError, match=name):
        PinRobot.planar2r(**kwargs)


@pytest.mark.parametrize("robot_name", ["arm2r", "pin2r"])
def test_bad_states(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    with pytest.raises(ValueError, match="q must have 2 entries"):
        robot.M([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="v must be finite"):
        robot.h([0.1, 0.2], [np.nan, 0.0])
    with pytest.raises(ValueError, match="tau"):
        robot.forward_dynamics([0.1, 0.2], [0.0, 0.0], [[1.0, 2.0]])
    with pytest.raises(ValueError, match="x must have 2 entries"):
        Planar2R().ik([1.0])


def test_unknown_frame(ur5):
    with pytest.raises(ValueError, match="frame='nope'"):
        PinRobot(ur5.model, "nope")


# ---------------------------------------------------------------- one interface
def test_both_robots_implement_the_protocol(arm2r, pin2r, ur5):
    from tsidedu._checks import as_robot
    from tsidedu.plants import MassSpring
    from tsidedu.robots import Robot

    members = tuple(sorted(set(Robot.__annotations__) | {k for k, v in vars(Robot).items()
                                                         if callable(v) and not k.startswith("_")}))
    assert {"M", "ik", "jacobian", "dJv", "perturbed", "with_payload"} <= set(members)
    for robot in (arm2r, pin2r, ur5):
        assert isinstance(robot, Robot) and as_robot(robot, needs=members) is robot
        q = np.zeros(robot.nq)
        assert robot.jacobian(q).shape == (robot.fk(q).size, robot.nv)
        assert robot.dJv(q, q).shape == robot.fk(q).shape
    assert arm2r.visual_model is None and ur5.visual_model is not None
    with pytest.raises(ValueError, match="robot must be a robot model .* without .*jacobian"):
        as_robot(MassSpring(1.0, 1.0), needs=members)


def test_one_ik_signature_on_every_robot(arm2r, ur5):
    """ik(x, q_guess=None, **options): the target first, the guess second (positional or keyword)."""
    import inspect

    for robot in (arm2r, ur5):
        params = list(inspect.signature(robot.ik).parameters.values())
        assert [p.name for p in params[:2]] == ["x", "q_guess"] and params[1].default is None
        assert all(p.kind is p.KEYWORD_ONLY for p in params[2:])
        q = np.linspace(0.2, 0.7, robot.nq)
        x = robot.fk(q)
        np.testing.assert_allclose(robot.fk(robot.ik(x, q + 0.05)), x, atol=1e-9)
    np.testing.assert_allclose(arm2r.ik([1.0, 1.0], None, elbow_up=False), [0.0, np.pi / 2], atol=1e-12)


@pytest.mark.parametrize("payload", [0.0, 2.5])
def test_variants_and_kinematics_agree_with_pinocchio(rng, payload):
    """jacobian, dJv, joint_positions, perturbed and with_payload: closed form == pinocchio to 1e-10."""
    arm, pin2r = Planar2R(payload=payload), PinRobot.planar2r(payload=payload)
    pairs = {"as built": (arm, pin2r), "perturbed": (arm.perturbed(1.1, 1.05), pin2r.perturbed(1.1, 1.05)),
             "with payload": (arm.with_payload(1.5), pin2r.with_payload(1.5)),
             "perturbed with payload": (arm.with_payload(1.5).perturbed(0.8, 1.2),
                                        pin2r.with_payload(1.5).perturbed(0.8, 1.2))}
    for label, (a, b) in pairs.items():
        for q, v, acc in random_states(rng, 5):
            np.testing.assert_allclose(a.M(q), b.M(q), atol=1e-10, err_msg=label)
            np.testing.assert_allclose(a.h(q, v), b.h(q, v), atol=1e-10, err_msg=label)
            np.testing.assert_allclose(a.rnea(q, v, acc), b.rnea(q, v, acc), atol=1e-10, err_msg=label)
            np.testing.assert_allclose(a.jacobian(q), b.jacobian(q)[:2], atol=1e-10, err_msg=label)
            np.testing.assert_allclose(a.dJv(q, v), b.dJv(q, v)[:2], atol=1e-10, err_msg=label)
            np.testing.assert_allclose(a.joint_positions(q), b.joint_positions(q), atol=1e-10, err_msg=label)
    assert pin2r.perturbed().payload == payload and arm.perturbed().payload == payload


def test_perturbed_scales_masses_and_levers_only(ur5):
    est = ur5.perturbed(1.2, 0.9)
    for true, guess in zip(ur5.model.inertias, est.model.inertias):
        assert guess.mass == pytest.approx(1.2 * true.mass)
        np.testing.assert_allclose(guess.lever, 0.9 * true.lever, atol=1e-15)
        np.testing.assert_allclose(guess.inertia, true.inertia, atol=1e-15)
    assert est.name == "ur5 (estimate)"
    assert ur5.model.inertias[1].mass == pytest.approx(est.model.inertias[1].mass / 1.2)   # the robot is unchanged


def test_with_payload_adds_the_weight_of_a_tip_mass(ur5):
    """g(q) of the loaded arm - g(q) of the bare arm = J^T (m g_vec) ... with the sign of gravity: -J^T m g."""
    q = np.array([0.0, -1.2, 1.5, -1.9, -np.pi / 2, 0.0])
    loaded = ur5.with_payload(5.0)
    weight = 5.0 * ur5.model.gravity.linear               # (0, 0, -9.81 * 5) N, on the tip
    np.testing.assert_allclose(loaded.g(q) - ur5.g(q), -ur5.jacobian(q).T @ weight, atol=1e-9)
    assert loaded.payload == 5.0 and loaded.with_payload(1.0).payload == 6.0


def test_joint_positions_end_at_the_tip_and_follow_the_links(rng, ur5, arm2r):
    for robot in (arm2r, ur5):
        for q, _, _ in random_states(rng, 3, robot.nq):
            points = robot.joint_positions(q)
            assert points.shape[1] == 3
            np.testing.assert_allclose(points[-1][: robot.fk(q).size], robot.fk(q), atol=1e-12)
            np.testing.assert_allclose(points[0], 0.0, atol=1e-12)
    q = rng.uniform(-np.pi, np.pi, 2)
    np.testing.assert_allclose(np.linalg.norm(np.diff(arm2r.joint_positions(q), axis=0), axis=1), [1.0, 1.0])


def test_ur5_ik_round_trips(rng, ur5):
    for _ in range(5):
        q = rng.uniform(-1.5, 1.5, 6)
        guess = q + rng.uniform(-0.1, 0.1, 6)
        q_pos = ur5.ik(ur5.fk(q), q_guess=guess)
        np.testing.assert_allclose(ur5.fk(q_pos), ur5.fk(q), atol=1e-9)
        q_pose = ur5.ik(ur5.fk(q), q_guess=guess, rotation=ur5.pose(q)[:3, :3])
        np.testing.assert_allclose(ur5.pose(q_pose), ur5.pose(q), atol=1e-9)
    with pytest.raises(ValueError, match="out of reach"):
        ur5.ik([2.0, 0.0, 0.0])


def test_planar_ik_guess_picks_the_nearest_turn(rng, arm2r):
    for _ in range(20):
        q = rng.uniform(-3 * np.pi, 3 * np.pi, 2) * [1.0, 0.0] + [0.0, rng.uniform(-3.0, -0.1)]
        np.testing.assert_allclose(arm2r.ik(arm2r.fk(q), q_guess=q + 0.2), q, atol=1e-9)


def test_fast_tier_equals_the_checked_methods(rng, arm2r, ur5):
    for robot in (arm2r, ur5):
        for q, v, a in random_states(rng, 3, robot.nq):
            M, h = robot.dynamics(q, v)
            np.testing.assert_allclose(M, robot.M(q), atol=1e-10)
            np.testing.assert_allclose(h, robot.h(q, v), atol=1e-10)
            np.testing.assert_allclose(robot.rnea(q, v, a), robot.inverse_dynamics(q, v, a), atol=1e-10)
            np.testing.assert_allclose(robot.aba(q, v, M @ a + h), a, atol=1e-8)
