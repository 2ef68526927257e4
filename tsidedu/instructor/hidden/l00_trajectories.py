"""Hidden-test helpers of lecture 00 (Module 7, lecture 1): random polynomials, quaternions, points and lines
inside the 2R's workspace."""
from __future__ import annotations

import numpy as np

from tsidedu.instructor.hidden import ROBOT_KEPT

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
    exercises={
        "tr_cubic_coefficients": ("tsidedu.trajectory.cubic", "tsidedu.trajectory.via_points"),
        "tr_horner": ("tsidedu.trajectory.PiecewisePolynomial",),
        "tr_quintic_duration": (),
        "tr_via_c1": ("tsidedu.trajectory.via_points", "tsidedu.trajectory.cubic"),
        "tr_via_c2": ("tsidedu.trajectory.via_points",),
        "tr_c2_via_velocity": ("tsidedu.trajectory.via_points",),
        "tr_line_duration": ("tsidedu.trajectory.joint_reference",),
        "tr_circle_centre": ("tsidedu.trajectory.circle_arc",),
        "tr_slerp_peak_speed": ("tsidedu.trajectory.slerp",),
        "tr_in_workspace": ("tsidedu.robots.Planar2R",),
        "tr_det_jacobian": ("tsidedu.robots.Planar2R",),
    },
    kept={
        "tsidedu.trajectory.PiecewisePolynomial": "every trajectory of every lecture is evaluated by it",
        "tsidedu.trajectory.joint_reference": "the worked examples plot and play the arm along the paths "
                                              "(its arguments, a robot and a path, stay in the kernel)",
        "tsidedu.robots.Planar2R": ROBOT_KEPT,
    },
    why_none={"tr_quintic_duration": "an inverse problem: the package builds a quintic for a given tf"})


def random_line(rng):
    """Two points 0.4 to 1.8 m from the base, at least 0.2 m apart, the line between them 0.4 m or more from it."""
    while True:
        pA, pB = (r * np.array([np.cos(a), np.sin(a)]) for r, a in rng.uniform([0.4, -np.pi], [1.8, np.pi], (2, 2)))
        s = np.clip(-pA @ (pB - pA) / ((pB - pA) @ (pB - pA)), 0.0, 1.0)
        if np.linalg.norm(pA + s * (pB - pA)) >= 0.4 and np.linalg.norm(pB - pA) > 0.2:
            return pA, pB


def random_coeffs(rng):
    """1 to 7 coefficients in [-20, 20]."""
    return rng.uniform(-20, 20, int(rng.integers(1, 8)))


def random_quaternion(rng):
    """A unit quaternion, uniform on the sphere."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def random_points(rng):
    """5 to 39 points in [-2.5, 2.5]^2 m."""
    return rng.uniform(-2.5, 2.5, (int(rng.integers(5, 40)), 2))
