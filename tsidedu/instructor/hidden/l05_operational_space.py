"""Judges only lecture 05's hidden tests use: random Jacobians of any shape, regular or exactly singular
(MEE5114, damped least squares at a singularity)."""
from __future__ import annotations

from tsidedu.instructor.hidden import IN_THE_LOOP, ROBOT_KEPT

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
    exercises={
        "os_jacobian": ("tsidedu.robots.Planar2R",),
        "os_dls": ("tsidedu.control.diff_ik",),
        "os_jt_setpoint": ("tsidedu.control.jacobian_transpose",),
        "os_task_space_id": ("tsidedu.control.task_inverse_dynamics", "tsidedu.control.operational_space"),
        "os_damping_choice": (),
        "os_task_inertia": ("tsidedu.control.task_inertia", "tsidedu.control.task_space.TaskSpace"),
        "os_null_space": ("tsidedu.control.task_space.TaskSpace",),
        "os_osc_posture": ("tsidedu.control.operational_space", "tsidedu.control.task_space.TaskSpace"),
        "os_repulsive": (),
        "os_orientation_error": ("scipy.spatial.transform.Rotation.as_rotvec",),
    },
    kept={"tsidedu.robots.Planar2R": ROBOT_KEPT,
          "tsidedu.control.diff_ik": IN_THE_LOOP + " (the velocity-resolved tracking of section 2)",
          "tsidedu.control.jacobian_transpose": IN_THE_LOOP + " (the set-point and obstacle runs)",
          "tsidedu.control.task_inverse_dynamics": IN_THE_LOOP + " (the damping study)",
          "tsidedu.control.operational_space": IN_THE_LOOP + " (the UR5 runs)",
          "tsidedu.control.task_space.TaskSpace": "task_inverse_dynamics and operational_space build on it"},
    why_none={"os_damping_choice": "a design: one number read off the lecture's simulation",
              "os_repulsive": "a potential field the package does not compute"})


def jacobian_case(m, n, singular):
    """A draw ``rng -> J`` of an m x n Jacobian with entries in [-1, 1], of rank m - 1 when ``singular``."""
    def draw(r):
        J = r.uniform(-1.0, 1.0, (m, n))
        if singular:
            J[-1] = r.uniform(-1.0, 1.0) * J[0]
        return J
    return draw
