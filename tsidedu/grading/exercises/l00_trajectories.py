"""Judges of lecture 00's tests (Module 7, lecture 1, "Motion planning"): references built on
:mod:`tsidedu.trajectory`, the slides' worked examples, and for the designs a trajectory built with the answer's
duration, sampled and held against the limits it must meet."""
from __future__ import annotations

import numpy as np

from tsidedu import trajectory
from tsidedu.grading.checks import check_value
from tsidedu.robots import Planar2R


def check_quintic_design(quintic_duration, h, v_max, a_max, rtol=1e-3):
    """The rest-to-rest quintic over h in the answer's tf keeps |qd| <= v_max, |qdd| <= a_max and reaches one."""
    tf = quintic_duration(h, v_max, a_max)
    assert np.ndim(tf) == 0 and tf > 0, f"quintic_duration must return one positive number, got {tf!r}"
    _, qd, qdd = trajectory.quintic(0.0, h, float(tf))(np.linspace(0.0, float(tf), 4001))
    where = f"(h={h:.4g} deg, v_max={v_max:.4g} deg/s, a_max={a_max:.4g} deg/s², your tf={float(tf):.4g} s)"
    peak_v, peak_a = np.abs(qd).max(), np.abs(qdd).max()
    assert peak_v <= v_max * (1 + rtol), f"the peak velocity {peak_v:.4g} deg/s exceeds v_max {where}"
    assert peak_a <= a_max * (1 + rtol), f"the peak acceleration {peak_a:.4g} deg/s² exceeds a_max {where}"
    check_value(max(peak_v / v_max, peak_a / a_max), 1.0, rtol=rtol,
                label=f"largest peak / limit {where}: a shorter tf also keeps the limits")


def check_line_design(line_duration, pA, pB, qd_max, rtol=0.01):
    """The 2R's joints along traj.line(pA, pB, T) for the answer's T peak at qd_max (elbow up)."""
    arm = Planar2R()
    T = line_duration(arm, np.array(pA, dtype=float), np.array(pB, dtype=float), qd_max)
    assert np.ndim(T) == 0 and T > 0, f"line_duration must return one positive number, got {T!r}"
    _, qd, _ = trajectory.joint_reference(arm, trajectory.line(pA, pB, float(T)), np.linspace(0.0, float(T), 401))
    where = f"(pA={np.round(pA, 3)}, pB={np.round(pB, 3)} m)"
    check_value(np.abs(qd).max(), qd_max, rtol=rtol, units="rad/s",
                label=f"largest joint speed with your T={float(T):.4g} s {where}")


def cubic_reference(q0, qf, tf, v0, vf):
    """a0..a3 of the package's cubic (eq. (3))."""
    return trajectory.cubic(q0, qf, tf, v0=v0, vf=vf).coeffs[0]


def cubic_by_solve(q0, qf, tf, v0=0.0, vf=0.0):
    """Exercise 1's answer from the 4 x 4 boundary-condition system (it stands in for the student's)."""
    A = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [1, tf, tf**2, tf**3], [0, 1, 2 * tf, 3 * tf**2]], dtype=float)
    return np.linalg.solve(A, np.array([q0, v0, qf, vf], dtype=float))


def horner_reference(coeffs, t):
    """(q, qd, qdd) of one polynomial segment, by the package's PiecewisePolynomial."""
    return trajectory.PiecewisePolynomial([0.0, 100.0], [coeffs])(t)


def via_c1_reference(times, positions, velocities):
    """Segment coefficients of the package's via points with given velocities."""
    return trajectory.via_points(times, positions, velocities=velocities).coeffs


def via_c1_slide_example(times, positions, velocities):
    """Module 7, "Cubic trajectory with via point - example": the slide's two segments."""
    return np.array([[30, 10, 13.75, -6.25], [55, -10, 65, -50]], dtype=float)


def via_c2_reference(times, positions, v0, vf):
    """Segment coefficients of the package's C2 via points."""
    return trajectory.via_points(times, positions, v0=v0, vf=vf).coeffs


def random_times(rng, segments):
    """0 and the cumulative sum of 2 to ``segments`` durations in [0.3, 3] s."""
    return np.concatenate([[0.0], np.cumsum(rng.uniform(0.3, 3.0, int(rng.integers(2, segments + 1))))])


def random_via_c1_case(rng):
    """Times (2 to 6 segments), positions in [-90, 90] deg and velocities in [-60, 60] deg/s."""
    times = random_times(rng, 6)
    return dict(times=times, positions=rng.uniform(-90, 90, times.size), velocities=rng.uniform(-60, 60, times.size))


def random_via_c2_case(rng):
    """Times (2 to 8 segments), positions in [-90, 90] deg, end velocities in [-60, 60] deg/s."""
    times = random_times(rng, 8)
    return dict(times=times, positions=rng.uniform(-90, 90, times.size), v0=rng.uniform(-60, 60),
                vf=rng.uniform(-60, 60))


def solved_c2(times, positions, v0, vf):
    """Exercise 5's answer for one via point: the 8 x 8 system (it stands in for the student's)."""
    (T1, T2), (p0, pv, pf) = np.diff(times), positions
    A = np.array([[1, 0, 0, 0, 0, 0, 0, 0], [1, T1, T1**2, T1**3, 0, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0, 0],
                  [0, 0, 0, 0, 1, T2, T2**2, T2**3], [0, 1, 0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1, 2 * T2, 3 * T2**2],
                  [0, 1, 2 * T1, 3 * T1**2, 0, -1, 0, 0], [0, 0, 2, 6 * T1, 0, 0, -2, 0]], dtype=float)
    return np.linalg.solve(A, [p0, pv, pv, pf, v0, vf, 0, 0]).reshape(2, 4)


def via_velocity_reference(times, positions, v0, vf):
    """The velocity at which segment 2 of the C2 cubic through one via point starts."""
    return solved_c2(times, positions, v0, vf)[1, 1]


def circle_reference(p1, p2, p3):
    """(centre, radius) of the package's circle arc through three points."""
    arc = trajectory.circle_arc(p1, p2, p3, [0.0, 1.0, 2.0])
    return arc.centre, arc.radius


def random_circle_case(rng, dim):
    """Three points at least 0.3 rad apart on a random circle in a random plane of R^dim."""
    centre, r = rng.uniform(-2, 2, dim), rng.uniform(0.2, 3.0)
    X, Y = np.linalg.qr(rng.normal(size=(dim, 2)))[0].T
    phi = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.uniform(0.3, 2.0, 3))
    return {f"p{i + 1}": centre + r * (np.cos(f) * X + np.sin(f) * Y) for i, f in enumerate(phi)}


def peak_speed_reference(quat0, quat1, T):
    """The largest |omega| of the package's slerp sampled at 2001 instants."""
    _, omega, _ = trajectory.slerp(quat0, quat1, T)(np.linspace(0.0, T, 2001))
    return np.linalg.norm(omega, axis=1).max()


def in_workspace_reference(points, l1, l2):
    """Whether the package's 2R inverse kinematics reaches each point."""
    arm = Planar2R(l1=l1, l2=l2)

    def reachable(p):
        try:
            arm.ik(p)
        except ValueError:
            return False
        return True

    return np.array([reachable(p) for p in points])


def det_jacobian_reference(q, l1, l2):
    """det of the package's 2R Jacobian."""
    return np.linalg.det(Planar2R(l1=l1, l2=l2).jacobian(q))
