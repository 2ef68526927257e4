"""The lecture-support layer: grading flag, sampled and IK references, task-space policies,
contact environments, arm drawing and torque limits, each against an independent computation."""
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from tsidedu.contact import Environment, SpringDisc, SpringWall  # noqa: E402
from tsidedu.control import hybrid_force_position, impedance, operational_space, task_inverse_dynamics, task_policy  # noqa: E402
from tsidedu.lecture import is_grading, limits_for  # noqa: E402
from tsidedu.robots import Planar2R  # noqa: E402
from tsidedu.sim import simulate  # noqa: E402
from tsidedu.trajectory import Sampled, circle_arc, cubic, joint_reference, line, quintic, sampled  # noqa: E402
from tsidedu.viz.arm import draw_arm  # noqa: E402


# ---------------------------------------------------------------- is_grading
@pytest.mark.parametrize("value, expected", [(None, False), ("", False), ("1", True), ("yes", True)])
def test_is_grading_follows_nbgrader_execution(monkeypatch, value, expected):
    if value is None:
        monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    else:
        monkeypatch.setenv("NBGRADER_EXECUTION", value)
    assert is_grading() is expected


# ---------------------------------------------------------------- sampled references
def test_sampled_matches_the_trajectory_on_the_grid_and_holds_outside():
    traj = quintic([0.2, -0.4], [1.0, 0.6], 1.5)
    ref = sampled(traj, T=2.0, dt=1e-2)
    for t in (0.0, 0.37, 1.0, 1.5, 1.73, 2.0):
        for got, want in zip(ref(t), traj(t)):
            np.testing.assert_allclose(got, want, atol=1e-12)
    q_end = traj(1.5)[0]
    for got, want in zip(ref(7.0), (q_end, np.zeros(2), np.zeros(2))):
        np.testing.assert_allclose(got, want, atol=1e-12)
    for got, want in zip(ref(-1.0), (traj(0.0)[0], np.zeros(2), np.zeros(2))):
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_sampled_vectorised_equals_scalar_calls():
    ref = sampled(cubic(0.0, 1.0, 1.0), T=1.0, dt=0.1)
    t = np.array([-0.5, 0.0, 0.24, 0.5, 1.0, 3.0])
    Q, V, A = ref(t)
    assert Q.shape == V.shape == A.shape == (6, 1)
    for k, tk in enumerate(t.tolist()):
        q, v, a = ref(tk)
        np.testing.assert_array_equal([Q[k], V[k], A[k]], [q, v, a])


def test_sampled_unpacks_as_its_arrays_and_the_policy_gets_grid_times():
    ref = sampled(line([0.0, 0.0], [1.0, 1.0], 1.0), T=1.0, dt=0.25)
    Q, V, A = ref
    assert Q.shape == (5, 2) and ref.duration == 1.0
    np.testing.assert_allclose(Q[2], [0.5, 0.5])
    seen = []
    simulate(Planar2R(), lambda t, q, v: seen.append(ref(t)[0]) or Planar2R().g(q), [0.3, 0.2], [0.0, 0.0],
             T=1.0, dt=0.25)
    np.testing.assert_allclose(np.array(seen), Q)


def test_sampled_half_steps_give_the_same_sample_for_a_float_and_an_array():
    """At t = (k + 1/2) dt the later sample, k + 1, whether t comes as a float or in an array
    (dt = 0.5 and the times are exact binary fractions, so the tie is real)."""
    q = np.arange(4.0)[:, None]
    ref = Sampled(0.5, q, 10.0 + q, 20.0 + q)
    times = [-0.25, 0.0, 0.25, 0.75, 1.25, 1.5, 1.74, 1.75, 2.0]
    expected = {-0.25: None, 0.0: 0, 0.25: 1, 0.75: 2, 1.25: 3, 1.5: 3, 1.74: 3, 1.75: None, 2.0: None}
    Q, V, A = ref(np.array(times))
    for k, t in enumerate(times):
        want = expected[t]
        scalar = ref(t)
        for got in (scalar, (Q[k], V[k], A[k])):
            if want is None:                        # held before the first / after the last sample
                np.testing.assert_array_equal(np.ravel(got), [0.0 if t < 0 else 3.0, 0.0, 0.0])
            else:
                np.testing.assert_array_equal(np.ravel(got), [want, 10.0 + want, 20.0 + want])


@pytest.mark.parametrize("bad, match", [(dict(dt=0.0), "dt"), (dict(qd=np.zeros((2, 1))), "qd")])
def test_sampled_rejects_bad_input(bad, match):
    args = dict(dt=0.1, q=np.zeros((3, 1)), qd=np.zeros((3, 1)), qdd=np.zeros((3, 1)))
    args.update(bad)
    with pytest.raises(ValueError, match=match):
        Sampled(**args)


# ---------------------------------------------------------------- joint references by IK
def test_joint_reference_follows_the_path_and_is_its_derivative():
    """fk(q) = p, J qd = p', and qd, qdd agree with finite differences of q, qd."""
    arm = Planar2R()
    path = circle_arc([1.5, 0.2], [1.0, 0.7], [0.5, 0.2], [0.0, 1.0, 2.0])
    t = np.arange(2001) * 1e-3
    Q, V, A = joint_reference(arm, path, t)
    P, Pd, _ = path(t)
    np.testing.assert_allclose([arm.fk(q) for q in Q], P, atol=1e-12)
    np.testing.assert_allclose([arm.jacobian(q) @ v for q, v in zip(Q, V)], Pd, atol=1e-10)
    np.testing.assert_allclose(np.gradient(Q, t, axis=0)[1:-1], V[1:-1], atol=2e-4)
    np.testing.assert_allclose(np.gradient(V, t, axis=0)[5:-5], A[5:-5], atol=5e-3)


def test_joint_reference_is_continuous_across_the_arctan2_branch_cut():
    arm = Planar2R()
    path = line([-1.5, 0.3], [-1.5, -0.3], 1.0)       # the tip crosses the negative x axis
    Q, _, _ = joint_reference(arm, path, np.linspace(0.0, 1.0, 201))
    assert np.abs(np.diff(Q, axis=0)).max() < 0.05


def test_joint_reference_on_the_ur5_holds_the_orientation(ur5):
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -np.pi / 2, 0.0])
    start = ur5.pose(q0)
    path = line(start[:3, 3], start[:3, 3] + [0.05, 0.05, 0.0], 0.2)
    t = np.arange(21) * 1e-2
    ref = joint_reference(ur5, path, t, q_guess=q0, rotation=start[:3, :3])
    for k in (0, 10, 20):
        pose = ur5.pose(ref.q[k])
        np.testing.assert_allclose(pose[:3, 3], path(t[k])[0], atol=1e-9)
        np.testing.assert_allclose(pose[:3, :3], start[:3, :3], atol=1e-9)
        twist = ur5.frame_jacobian(ref.q[k]) @ ref.qd[k]
        np.testing.assert_allclose(twist, np.r_[path(t[k])[1], 0.0, 0.0, 0.0], atol=1e-9)


def test_joint_reference_on_the_ur5_needs_the_rotation_and_its_qd_is_dq_dt(ur5):
    """Six joints, three coordinates: without rotation= the orientation would drift while qd
    assumed it fixed, so it is required; with it qd is the derivative of q (finite differences)."""
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -np.pi / 2, 0.0])
    start = ur5.pose(q0)
    path = line(start[:3, 3], start[:3, 3] + [0.1, -0.05, 0.05], 0.5)
    t = np.arange(501) * 1e-3
    with pytest.raises(ValueError, match="rotation= .* is required"):
        joint_reference(ur5, path, t, q_guess=q0)
    Q, V, _ = joint_reference(ur5, path, t, q_guess=q0, rotation=start[:3, :3])
    np.testing.assert_allclose(np.gradient(Q, t, axis=0)[1:-1], V[1:-1], atol=1e-4 * np.abs(V).max())


def test_joint_reference_rejects_a_non_uniform_grid():
    with pytest.raises(ValueError, match="uniform grid"):
        joint_reference(Planar2R(), line([1.5, 0.0], [1.0, 0.5], 1.0), [0.0, 0.1, 0.3])


# ---------------------------------------------------------------- task-space policies
def _closure(law, robot, ref, *args, **kwargs):
    """The closure the notebooks wrote by hand."""
    def policy(t, q, v):
        x_r, xd_r, xdd_r = ref(t)
        J = robot.jacobian(q)
        return law(robot.M(q), robot.h(q, v), J, robot.dJv(q, v), robot.fk(q), J @ v, x_r, xd_r, xdd_r,
                   *args, **kwargs)
    return policy


@pytest.mark.parametrize("law, gains", [(task_inverse_dynamics, (400.0, 40.0)),
                                        (operational_space, (400.0, 40.0)), (impedance, (500.0, 60.0))])
def test_task_policy_equals_the_hand_written_closure(law, gains, rng):
    model = Planar2R(payload=1.0).perturbed(1.1, 1.05)
    ref = circle_arc([1.5, 0.2], [1.0, 0.7], [0.5, 0.2], [0.0, 1.0, 2.0])
    built = task_policy(law, model, ref, *gains, dt=1e-3)
    by_hand = _closure(law, model, ref, *gains)
    for _ in range(5):
        t = float(rng.integers(0, 2000)) * 1e-3
        q, v = rng.uniform(-1.0, 1.0, 2) + [0.3, 1.2], rng.uniform(-1.0, 1.0, 2)
        np.testing.assert_allclose(built(t, q, v), by_hand(t, q, v), rtol=1e-12, atol=1e-9)


def test_task_policy_posture_passes_the_state(ur5):
    q_home = np.array([0.0, -1.2, 1.5, -1.9, -np.pi / 2, 0.0])
    p = ur5.fk(q_home)
    ref = line(p, p + [0.0, 0.1, 0.0], 1.0)
    built = task_policy(operational_space, ur5, ref, 400.0, 40.0, q_posture=q_home)
    by_hand = _closure(operational_space, ur5, ref, 400.0, 40.0, q=None, v=None, q_posture=q_home)
    q, v = q_home + 0.05, np.full(6, 0.1)
    J = ur5.jacobian(q)
    want = operational_space(ur5.M(q), ur5.h(q, v), J, ur5.dJv(q, v), ur5.fk(q), J @ v, *ref(0.3),
                             400.0, 40.0, q=q, v=v, q_posture=q_home)
    np.testing.assert_allclose(built(0.3, q, v), want, rtol=1e-12)
    with pytest.raises(ValueError, match="q and v"):
        by_hand(0.3, q, v)


def test_task_policy_measures_the_contact_force_for_the_hybrid_law():
    arm = Planar2R()
    wall = SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=1e4)
    ref = line([1.2, -0.3], [1.2, 0.5], 3.0, law="quintic")
    gains = dict(f_ref=[20.0, 0.0], S=[0, 1], Kp=400.0, Kd=40.0, Kpf=100.0, Kdf=80.0, K_e=1e4)
    built = task_policy(hybrid_force_position, arm, ref, environment=wall, **gains)
    q, v = arm.ik([1.205, 0.1]), np.array([0.2, -0.1])
    J = arm.jacobian(q)
    x, xdot = arm.fk(q), J @ v
    f_wall = -wall.force(x, xdot)                     # the force ON the wall, 50 N here
    assert f_wall[0] == pytest.approx(50.0, rel=1e-6)
    want = hybrid_force_position(arm.M(q), arm.h(q, v), J, arm.dJv(q, v), x, xdot, *ref(1.0), f=f_wall, **gains)
    np.testing.assert_allclose(built(1.0, q, v), want, rtol=1e-12)


def test_task_policy_rejects_an_environment_the_law_cannot_use():
    wall = SpringWall(point=[1.2, 0.0], normal=[-1.0, 0.0], stiffness=1e4)
    with pytest.raises(ValueError, match="measured-force"):
        task_policy(operational_space, Planar2R(), line([1.0, 0.0], [1.0, 0.5], 1.0), 1.0, 1.0,
                    environment=wall)


# ---------------------------------------------------------------- contact environments
def test_disc_force_is_radial_and_proportional_to_the_depth():
    disc = SpringDisc(centre=[1.3, 0.2], radius=0.3, stiffness=1e4, damping=50.0)
    u = np.array([np.cos(2.5), np.sin(2.5)])
    inside, outside = disc.centre + 0.29 * u, disc.centre + 0.31 * u
    np.testing.assert_allclose(disc.force(inside), 1e4 * 0.01 * u, rtol=1e-9)
    np.testing.assert_allclose(disc.force(inside, -0.4 * u), (100.0 + 50.0 * 0.4) * u, rtol=1e-9)
    np.testing.assert_array_equal(disc.force(outside), [0.0, 0.0])
    np.testing.assert_array_equal(disc.force(inside, 10.0 * u), [0.0, 0.0])      # never pulls
    assert isinstance(disc, Environment) and isinstance(SpringWall([0.0], [1.0], 1.0), Environment)


def test_simulate_with_a_disc_equals_the_disturbance_the_notebook_wrote():
    """environment=disc gives the run the notebook got from disturbance = J^T f(fk(q))."""
    arm = Planar2R()
    disc = SpringDisc(centre=[1.3, 0.2], radius=0.3, stiffness=1e4)
    push = disc.centre + 0.3 * np.array([np.cos(np.pi), np.sin(np.pi)]) + [0.02, 0.0]
    target = arm.ik(push)
    hold = lambda t, q, v: arm.g(q) + 800.0 * (target - q) - 80.0 * v  # noqa: E731
    q0 = arm.ik(push - [0.03, 0.0])
    log = simulate(arm, hold, q0, [0.0, 0.0], T=0.5, dt=1e-3, environment=disc)
    ref = simulate(arm, hold, q0, [0.0, 0.0], T=0.5, dt=1e-3,
                   disturbance=lambda t, q, v: arm.jacobian(q).T @ disc.force(arm.fk(q)))
    np.testing.assert_allclose(log.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(log.f_ext, [disc.force(arm.fk(q)) for q in log.q], atol=1e-9)
    assert np.abs(log.f_ext).max() > 10.0, "the tip must touch the rim"


def test_simulate_rejects_an_object_that_is_not_an_environment():
    with pytest.raises(ValueError, match="contact environment"):
        simulate(Planar2R(), lambda t, q, v: np.zeros(2), [0.0, 0.0], [0.0, 0.0], T=0.1, environment=object())


# ---------------------------------------------------------------- drawing and limits
def test_draw_arm_plots_the_joint_positions(pin2r):
    fig, ax = plt.subplots()
    for robot in (Planar2R(payload=2.5), pin2r):
        line2d = draw_arm(ax, robot, [0.4, -0.9], color="0.5", lw=1)
        q1, q12 = 0.4, 0.4 - 0.9
        want = [[0.0, 0.0], [np.cos(q1), np.sin(q1)], [np.cos(q1) + np.cos(q12), np.sin(q1) + np.sin(q12)]]
        np.testing.assert_allclose(line2d.get_xydata(), want, atol=1e-12)
        assert line2d.get_marker() == "o" and line2d.get_color() == "0.5"
    plt.close(fig)


def test_limits_for_lies_between_holding_and_tracking():
    arm = Planar2R(payload=1.0)
    ref = quintic([-1.2, 0.3], [0.6, 1.2], 1.0)
    t = np.linspace(0.0, 1.0, 401)
    Q, V, A = ref(t)
    tau_ct = np.array([arm.M(q) @ a + arm.C(q, v) @ v + arm.g(q) for q, v, a in zip(Q, V, A)])
    hold = np.abs([arm.g(q) for q in Q]).max(axis=0)
    np.testing.assert_allclose(limits_for(arm, ref, 1.0, 0.0), hold, rtol=1e-12)
    np.testing.assert_allclose(limits_for(arm, ref, 1.0, 1.0), np.abs(tau_ct).max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(limits_for(arm, ref, 1.0, 0.25), 0.75 * hold + 0.25 * np.abs(tau_ct).max(axis=0),
                               rtol=1e-12)
    with pytest.raises(ValueError, match="fraction"):
        limits_for(arm, ref, 1.0, 1.5)
