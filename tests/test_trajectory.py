"""Tests of tsidedu.trajectory against the Module 7 slide numbers and independent checks."""
import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.spatial.transform import Rotation

from tsidedu import trajectory as tr

RNG = np.random.default_rng(3)


def _poly_end(coeffs, T, order):
    """Value of the `order`-th derivative of one segment at local time T (from coeffs only)."""
    return P.polyval(T, P.polyder(coeffs, order))


def _finite_difference(traj, t, h=1e-6):
    q_plus, q_minus = traj(t + h)[0], traj(t - h)[0]
    qd_plus, qd_minus = traj(t + h)[1], traj(t - h)[1]
    return (q_plus - q_minus) / (2 * h), (qd_plus - qd_minus) / (2 * h)


# ------------------------------------------------------------------ slide numbers
def test_cubic_slide_example():
    # 30 deg -> 60 deg in 3 s, 10 deg/s -> -30 deg/s.  Exact: 40/3 = 13.333.., -40/9 = -4.444..;
    # the slide prints 13.34 and -4.45, so compare with abs=0.01 (accepts the slide's rounding).
    a = tr.cubic(30, 60, 3, v0=10, vf=-30).coeffs[0]
    assert a == pytest.approx([30, 10, 13.34, -4.45], abs=0.01)
    # independent: the 4 boundary conditions of eq. (2) as a linear system
    A = np.array([[1, 0, 0, 0], [1, 3, 9, 27], [0, 1, 0, 0], [0, 1, 6, 27]], float)
    assert a == pytest.approx(np.linalg.solve(A, [30, 60, 10, -30]), abs=1e-12)


def test_via_point_given_velocity_slide_example():
    # same example with a via point theta(2) = 55 deg, theta_dot(2) = -10 deg/s (case 1)
    traj = tr.via_points([0, 2, 3], [30, 55, 60], velocities=[10, -10, -30])
    assert traj.coeffs == pytest.approx(np.array([[30, 10, 13.75, -6.25], [55, -10, 65, -50]]), abs=1e-12)
    # C^1 but not C^2 at the via ("clearly theta_ddot is discontinuous")
    c1, c2 = traj.coeffs
    assert _poly_end(c1, 2.0, 1) == pytest.approx(_poly_end(c2, 0.0, 1))
    assert _poly_end(c1, 2.0, 2) == pytest.approx(-47.5) and _poly_end(c2, 0.0, 2) == pytest.approx(130.0)


def test_via_point_continuous_acceleration_slide_example():
    # case 2: theta(2) = 55 deg, velocity free.  Slide: a21 = -1.04, a31 = 1.15 (segment 1)
    # and a12 = 19.58, a22 = 5.83, a32 = -20.42 (segment 2), rounded to 2 decimals -> abs=0.005.
    c = tr.via_points([0, 2, 3], [30, 55, 60], v0=10, vf=-30).coeffs
    assert c[0] == pytest.approx([30, 10, -1.04, 1.15], abs=0.005)
    assert c[1] == pytest.approx([55, 19.58, 5.83, -20.42], abs=0.005)


# ------------------------------------------------------------------ boundary conditions / continuity
def test_cubic_and_quintic_boundary_conditions_vector_joints():
    q0, qf, v0, vf, a0, af = RNG.normal(size=(6, 3))
    tf = 1.7
    for traj, acc in ((tr.cubic(q0, qf, tf, v0, vf), None), (tr.quintic(q0, qf, tf, v0, vf, a0, af), (a0, af))):
        assert traj.coeffs.shape[::2] == (1, 3) and traj.duration == tf
        (qa, va, aa), (qb, vb, ab) = traj(0.0), traj(tf)
        np.testing.assert_allclose([qa, qb, va, vb], [q0, qf, v0, vf], atol=1e-12)
        if acc is not None:
            np.testing.assert_allclose([aa, ab], acc, atol=1e-10)


def test_quintic_matches_linear_solve():
    T, b = 2.5, [0.3, -1.2, 0.5, 0.1, -0.7, 2.0]      # q0, qf, v0, vf, a0, af
    rows = [[T**j for j in range(6)], [j * T ** (j - 1) if j else 0 for j in range(6)],
            [j * (j - 1) * T ** (j - 2) if j > 1 else 0 for j in range(6)]]
    A = np.array([[1, 0, 0, 0, 0, 0], rows[0], [0, 1, 0, 0, 0, 0], rows[1], [0, 0, 2, 0, 0, 0], rows[2]], float)
    expected = np.linalg.solve(A, [b[0], b[1], b[2], b[3], b[4], b[5]])
    np.testing.assert_allclose(tr.quintic(*b[:2], T, *b[2:]).coeffs[0], expected, atol=1e-12)


def test_continuous_acceleration_is_c2_with_many_vias_and_joints():
    times = np.cumsum(RNG.uniform(0.2, 1.0, 8))
    q = RNG.normal(size=(8, 2))
    traj = tr.via_points(times, q, v0=[0.5, 0.0], vf=0.0)
    c, T = traj.coeffs, np.diff(times)
    assert c.shape == (7, 4, 2)
    for i in range(6):
        for order in range(3):
            np.testing.assert_allclose(_poly_end(c[i], T[i], order), _poly_end(c[i + 1], 0.0, order), atol=1e-9)
    np.testing.assert_allclose(traj(times)[0], q, atol=1e-12)
    np.testing.assert_allclose(traj(times[0])[1], [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(traj(times[-1])[1], [0.0, 0.0], atol=1e-12)
    # each joint equals the scalar problem
    np.testing.assert_allclose(c[..., 1], tr.via_points(times, q[:, 1]).coeffs, atol=1e-12)


def test_given_velocities_are_c1_and_hit_the_points():
    times, q, v = [0.0, 1.0, 2.5, 3.0], RNG.normal(size=4), RNG.normal(size=4)
    traj = tr.via_points(times, q, velocities=v)
    np.testing.assert_allclose(traj(times)[0], q, atol=1e-12)
    np.testing.assert_allclose(traj(times)[1], v, atol=1e-12)


def test_piecewise_linear_interpolates_and_is_not_c1():
    traj = tr.piecewise_linear([0, 2, 3], [30, 55, 60])
    np.testing.assert_allclose(traj([0, 1, 2, 2.5, 3])[0], [30, 42.5, 55, 57.5, 60])
    np.testing.assert_allclose(traj([1.0, 2.5])[1], [12.5, 5.0])
    assert np.all(traj([1.0, 2.5])[2] == 0.0)


def test_hold_outside_the_time_range():
    traj = tr.via_points([1.0, 2.0, 4.0], [0.0, 1.0, -1.0], v0=2.0, vf=3.0)
    q, qd, qdd = traj(np.array([-5.0, 0.999, 4.001, 10.0]))
    np.testing.assert_allclose(q, [0.0, 0.0, -1.0, -1.0], atol=1e-12)
    assert np.all(qd == 0.0) and np.all(qdd == 0.0)
    assert traj(4.0)[1] == pytest.approx(3.0)              # the end point itself is inside


# ------------------------------------------------------------------ Cartesian paths
def _arc_cases():
    axis = Rotation.from_rotvec([0.3, -0.8, 0.4])
    centre, r = np.array([0.2, -0.1, 0.7]), 0.35
    p = [centre + r * axis.apply([np.cos(a), np.sin(a), 0.0]) for a in (2.0, 3.1, 4.5)]
    return [(p, centre, r), ([np.array([1.0, 0.0]), np.array([0.0, -1.0]), np.array([-1.0, 0.0])], np.zeros(2), 1.0)]


@pytest.mark.parametrize("points, centre, radius", _arc_cases())
def test_circle_arc_recovers_circle_and_passes_through_points(points, centre, radius):
    times = [0.5, 1.5, 3.0]
    arc = tr.circle_arc(*points, times)
    np.testing.assert_allclose(arc.centre, centre, atol=1e-12)
    assert arc.radius == pytest.approx(radius) and arc.coeffs.shape == (2, 4)
    np.testing.assert_allclose(arc(times)[0], points, atol=1e-12)
    p, v, a = arc(np.linspace(0.0, 3.5, 50))
    np.testing.assert_allclose(np.linalg.norm(p - centre, axis=1), radius, atol=1e-12)
    if len(centre) == 3:
        np.testing.assert_allclose((p - centre) @ arc.rotation[:, 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(v * (p - centre), axis=1), 0.0, atol=1e-12)  # tangent
    assert np.all(v[[0, -1]] == 0.0)                                           # at rest (hold)


@pytest.mark.parametrize("angles, sweep", [((0, -90, 90), -270),        # clockwise, the long way via p2
                                            ((225, 315, 200), 335)])      # counter-clockwise across +-180 deg
def test_circle_arc_sweeps_from_p1_via_p2_to_p3(angles, sweep):
    p1, p2, p3 = (np.array([np.cos(a), np.sin(a)]) for a in np.radians(angles))
    arc = tr.circle_arc(p1, p2, p3, [0, 1, 2])
    p = arc(np.linspace(0, 2, 401))[0]
    step = np.diff(np.unwrap(np.arctan2(p[:, 1], p[:, 0])))
    assert np.all(step * np.sign(sweep) >= 0)                                  # one direction only
    assert np.degrees(step.sum()) == pytest.approx(sweep)


@pytest.mark.parametrize("p0, pf", [([0.1, 0.2, 0.3], [0.1, 0.2, 1.3]),      # vertical (x_f = x_0)
                                    ([0.0, 1.0], [0.0, -2.0]), ([1.0, 2.0, 3.0], [-1.0, 0.5, 2.0])])
@pytest.mark.parametrize("law", ["cubic", "quintic"])
def test_line_is_straight_and_hits_both_ends(p0, pf, law):
    p0, pf = np.array(p0), np.array(pf)
    traj = tr.line(p0, pf, 2.0, law=law)
    p, v, a = traj(np.linspace(0.0, 2.0, 41))
    np.testing.assert_allclose(p[[0, -1]], [p0, pf], atol=1e-12)
    u = (pf - p0) / np.linalg.norm(pf - p0)
    off_line = (p - p0) - np.outer((p - p0) @ u, u)
    np.testing.assert_allclose(off_line, 0.0, atol=1e-12)
    np.testing.assert_allclose(v - np.outer(v @ u, u), 0.0, atol=1e-12)
    assert np.all((p - p0) @ u >= -1e-12) and np.all((p - p0) @ u <= np.linalg.norm(pf - p0) + 1e-12)


def test_line_with_path_speeds():
    traj = tr.line([0, 0], [3, 4], 2.0, v0=1.0, vf=0.5)
    np.testing.assert_allclose(traj(0.0)[1], [0.6, 0.8])
    np.testing.assert_allclose(traj(2.0)[1], [0.3, 0.4])


def test_slerp_unit_ends_and_angular_velocity():
    q0, q1 = Rotation.from_rotvec([0.2, 0.5, -0.3]), Rotation.from_rotvec([-1.0, 0.4, 1.2])
    traj = tr.slerp(q0.as_quat(), q1.as_quat(), 1.5, law="quintic")
    t = np.linspace(0.0, 1.5, 31)
    quat, w, dw = traj(t)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat[0], q0.as_quat(), atol=1e-12)
    assert abs(quat[-1] @ q1.as_quat()) == pytest.approx(1.0, abs=1e-12)       # q1 or -q1
    # omega against a finite difference of the rotations: R(t+h) R(t)^-1 = exp(h omega)
    h, tm = 1e-6, t[1:-1]
    fd = (Rotation.from_quat(traj(tm + h)[0]) * Rotation.from_quat(traj(tm - h)[0]).inv()).as_rotvec() / (2 * h)
    np.testing.assert_allclose(w[1:-1], fd, atol=1e-6)
    np.testing.assert_allclose(dw[1:-1], (traj(tm + h)[1] - traj(tm - h)[1]) / (2 * h), atol=1e-5)


# ------------------------------------------------------------------ generic properties of every trajectory
ALL = {
    "cubic": lambda: tr.cubic([0.1, -0.4], [1.0, 0.3], 2.0, v0=[0.2, 0.0], vf=-0.5),
    "quintic": lambda: tr.quintic(0.0, 1.0, 2.0, v0=0.3, a0=1.0, af=-2.0),
    "via_c1": lambda: tr.via_points([0, 0.7, 2.0], [0.0, 1.0, 0.5], velocities=[0, 1, 0]),
    "via_c2": lambda: tr.via_points([0, 0.7, 1.2, 2.0], [[0, 1], [1, 0], [0.5, 2], [0, 0]]),
    "line": lambda: tr.line([0, 0, 0], [1, 2, -1], 2.0, law="quintic"),
    "arc": lambda: tr.circle_arc([1, 0, 0], [0, 1, 0.5], [-1, 0, 1], [0, 1, 2]),
    "slerp": lambda: tr.slerp([0, 0, 0, 1], Rotation.from_rotvec([0, 1, 1]).as_quat(), 2.0),
}


@pytest.mark.parametrize("name", ALL)
def test_derivatives_match_finite_differences(name):
    traj = ALL[name]()
    t = np.array([0.13, 0.55, 0.9, 1.37, 1.81])                # away from the knots
    fd_q, fd_qd = _finite_difference(traj, t)
    if name != "slerp":                                       # quaternion rates are not omega (see above)
        np.testing.assert_allclose(traj(t)[1], fd_q, atol=1e-6)
    np.testing.assert_allclose(traj(t)[2], fd_qd, atol=1e-5)


@pytest.mark.parametrize("name", ALL)
def test_vectorised_call_equals_loop(name):
    traj = ALL[name]()
    t = np.linspace(-0.5, 2.5, 12)
    vec = traj(t)
    for k, tk in enumerate(t):
        for out, scalar in zip(vec, traj(tk)):
            np.testing.assert_allclose(out[k], scalar, atol=1e-14)
    grid = traj(t.reshape(3, 4))
    assert all(g.shape[:2] == (3, 4) for g in grid)
    np.testing.assert_allclose(grid[0].reshape(vec[0].shape), vec[0], atol=1e-14)
    assert traj.times[0] == 0.0 and traj.duration == 2.0


# ------------------------------------------------------------------ bad inputs
BAD = [
    (lambda: tr.cubic(0, 1, 0.0), "tf"),
    (lambda: tr.cubic(0, 1, -1.0), "tf"),
    (lambda: tr.cubic(np.nan, 1, 1.0), "q0"),
    (lambda: tr.cubic([0, 1], [1, 2, 3], 1.0), "qf"),
    (lambda: tr.cubic([0, 1], [1, 2], 1.0, v0=[1, 2, 3]), "v0"),
    (lambda: tr.quintic(0, 1, 1.0, af=np.inf), "af"),
    (lambda: tr.via_points([0, 2, 1], [0, 1, 2]), "times"),
    (lambda: tr.via_points([0, 1, 1], [0, 1, 2]), "times"),
    (lambda: tr.via_points([0, 1, 2], [0, 1]), "positions"),
    (lambda: tr.via_points([0, 1, 2], [[0, 1], [1, 2], [np.nan, 0]]), "positions"),
    (lambda: tr.via_points([0, 1, 2], [0, 1, 2], velocities=[0, 1]), "velocities"),
    (lambda: tr.via_points([0, 1, 2], [0, 1, 2], velocities=[0, 1, 2], v0=1.0), "velocities"),
    (lambda: tr.via_points([0, 1, 2], [0, 1, 2], v0=[1.0, 2.0]), "v0"),
    (lambda: tr.piecewise_linear([0], [1]), "times"),
    (lambda: tr.line([0, 0, 0], [0, 0, 0], 1.0), "pf"),
    (lambda: tr.line([0, 0, 0], [1, 0], 1.0), "pf"),
    (lambda: tr.line([0, 0], [1, 0], 1.0, law="linear"), "law"),
    (lambda: tr.circle_arc([0, 0], [1, 1], [2, 2], [0, 1, 2]), "collinear"),
    (lambda: tr.circle_arc([0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 1, 2]), "p2"),
    (lambda: tr.circle_arc([0, 0], [1, 0], [1, 0], [0, 1, 2]), "p3"),
    (lambda: tr.circle_arc([0, 0], [1, 0], [0, 1], [0, 2, 1]), "times"),
    (lambda: tr.circle_arc([0, 0], [1, 0], [0, 1], [0, 2]), "times"),
    (lambda: tr.circle_arc([0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 1, 2]), "p1"),
    (lambda: tr.slerp([0, 0, 0, 2], [0, 0, 0, 1], 1.0), "q0"),
    (lambda: tr.slerp([0, 0, 0, 1], [0, 0, 1], 1.0), "q1"),
    (lambda: tr.cubic(0, 1, 1.0)(np.nan), "t"),
]


@pytest.mark.parametrize("call, name", BAD)
def test_bad_input_raises_value_error_naming_the_argument(call, name):
    with pytest.raises(ValueError, match=name):
        call()


def test_docstring_examples_are_true():
    import doctest
    result = doctest.testmod(tr)
    assert result.attempted > 0 and result.failed == 0
