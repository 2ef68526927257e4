"""Which package calls compute each exercise's answer, lecture by lecture: withheld, or flagged for review.

One :class:`Lecture` per ``solutions/NN_name`` (:data:`LECTURES`), keyed by the grade id of
each answer cell:

- ``exercises`` -- the calls that compute that exercise's answer (a function, a method, a
  class whose attribute is the answer, a third-party equivalent); an exercise that maps to
  ``()`` has no package call that computes it (a design, an inverse problem, a number);
- ``kept`` -- those of them that the lecture's own worked examples and simulations need in
  the grading kernel (a class the examples build and read, a function whose arguments are
  package objects), each with why. :mod:`tsidedu.instructor.withhold` withholds every other
  call of ``exercises`` from the grading kernel (it scores nothing there, and the grader
  never computes it during that exercise's test); :mod:`tsidedu.instructor.review` flags an
  answer cell that uses a kept one, naming the call.

``tests/test_answers.py`` checks each table against the kernel's package copy
and the solution notebook; ``docs/instructor.md`` ("Which exercises are withheld") is
:func:`markdown_table` of these tables.
"""
from __future__ import annotations

from typing import NamedTuple

__all__ = ["Lecture", "LECTURES", "exercise_calls", "kept", "tools", "withheld_calls", "third_party", "markdown_table"]


class Lecture(NamedTuple):
    """A lecture's table: ``exercises`` {answer grade id: calls}, ``kept`` {call: why}, ``why_none`` {id: why},
    ``tools`` {id: kept calls that exercise's answer is meant to build on (not flagged there)}."""

    exercises: dict
    kept: dict
    why_none: dict = {}
    tools: dict = {}


_ROBOT_KEPT = "every simulation, plot and view of the lecture runs the robot model in the kernel"
_LOOP = ("a worked example calls it at every step of a simulation in the kernel: computed by the grader it "
         "took the lecture past its time limit")

LECTURES = {
    "00_trajectories": Lecture(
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
            "tsidedu.robots.Planar2R": _ROBOT_KEPT,
        },
        why_none={"tr_quintic_duration": "an inverse problem: the package builds a quintic for a given tf"}),
    "01_dc_motor": Lecture(
        exercises={
            "dc_reflected_inertia": ("tsidedu.motor.DCMotorLink",),
            "dc_best_gear_ratio": (),
            "dc_motor_coefficients": ("tsidedu.motor.DCMotorLink",),
            "dc_speed_gain": ("tsidedu.motor.DCMotorLink",),
            "dc_kp_for_robustness": (),
            "dc_speed_error": ("tsidedu.motor.DCMotorLink",),
            "dc_speed_loop_gain": (),
            "dc_position_wn_zeta": ("tsidedu.motor.DCMotorLink", "control.damp", "control.LTI.damp"),
            "dc_pd_position_gains": ("tsidedu.response.pd_gains",),
            "dc_zoh": ("control.c2d", "control.sample_system", "control.dtime.c2d", "control.dtime.sample_system",
                       "control.StateSpace.sample", "control.TransferFunction.sample",
                       "scipy.signal.cont2discrete", "scipy.signal.lti.to_discrete",
                       "scipy.signal._ltisys.StateSpaceContinuous.to_discrete",
                       "scipy.signal._ltisys.TransferFunctionContinuous.to_discrete",
                       "scipy.signal._ltisys.ZerosPolesGainContinuous.to_discrete"),
            "dc_euler_step_limit": (),
            "dc_kp_for_damping": (),
        },
        kept={"tsidedu.motor.DCMotorLink": "the lecture's motor: every worked example builds one and reads its "
                                           "J, F, K, transfer functions and steady speeds"},
        why_none={"dc_best_gear_ratio": "an optimum the package does not compute",
                  "dc_kp_for_robustness": "an inverse problem (a gain for a given sensitivity)",
                  "dc_speed_loop_gain": "a design (the smallest gain meeting a time constant and a load budget "
                                        "within the supply) the package does not compute",
                  "dc_euler_step_limit": "a stability bound the package does not compute",
                  "dc_kp_for_damping": "an inverse problem (a gain for a given damping ratio)"}),
    "02_second_order": Lecture(
        exercises={
            "so_overshoot": ("tsidedu.response.overshoot",),
            "so_zeta_from_overshoot": ("tsidedu.response.zeta_from_overshoot",),
            "so_settling_time": ("tsidedu.response.settling_time",),
            "so_pd_design": ("tsidedu.response.pd_gains", "tsidedu.response.zeta_from_overshoot"),
            "so_pd_load_error": (),
            "so_critical_ki": (),
            "so_state_feedback": ("tsidedu.response.pd_gains",),
            "so_max_sampling_time": (),
            "so_count_voltage_jump": (),
            "so_modified_set_point": (),
        },
        kept={},
        why_none={"so_pd_load_error": "a steady state the package does not compute",
                  "so_critical_ki": "a Routh bound the package does not compute",
                  "so_max_sampling_time": "a stability bound found with python-control, the lecture's own tool",
                  "so_count_voltage_jump": "one line of arithmetic on the encoder",
                  "so_modified_set_point": "a feedforward the package does not compute"}),
    "03_lyapunov": Lecture(
        exercises={
            "ly_pendulum_energy": ("tsidedu.lyapunov.pendulum_energy",),
            "ly_mdot_minus_2c": (),
            "ly_pd_lyapunov": ("tsidedu.lyapunov.pd_lyapunov",),
            "ly_vdot_along": ("tsidedu.lyapunov.vdot_along",),
            "ly_pd_equilibrium": ("tsidedu.lyapunov.pd_equilibrium",),
            "ly_kp_for_rest_error": ("tsidedu.lyapunov.pd_equilibrium",),
            "ly_critical_kp": (),
            "ly_pendulum_rest_angle": (),
            "ly_pd_vdot": (),
            "ly_attraction_level": (),
            "ly_robust_rho": (),
            "ly_thinnest_layer": (),
        },
        kept={},
        why_none={"ly_mdot_minus_2c": "check_skew_symmetry returns a scalar, not N",
                  "ly_critical_kp": "a bound the package does not compute",
                  "ly_pendulum_rest_angle": "a single-link rest point the package does not compute",
                  "ly_pd_vdot": "a closed form the package does not compute",
                  "ly_attraction_level": "a level set the package does not compute",
                  "ly_robust_rho": "a bound on the model error the package does not compute",
                  "ly_thinnest_layer": "a sampled-loop stability bound the package does not compute"}),
    "04_computed_torque": Lecture(
        exercises={
            "ct_mass_matrix": ("tsidedu.robots.Planar2R", "tsidedu.robots.PinRobot"),
            "ct_gravity": ("tsidedu.robots.Planar2R", "tsidedu.robots.PinRobot"),
            "ct_computed_torque": ("tsidedu.control.computed_torque", "tsidedu.control.feedforward"),
            "ct_effective_wn_zeta": ("control.damp", "control.LTI.damp"),
            "ct_model_error_eta": ("tsidedu.control.model_uncertainty",),
            "ct_ranking": (),
            "ct_gain_design": (),
            "ct_tracking_policy": (),
        },
        kept={"tsidedu.robots.Planar2R": _ROBOT_KEPT, "tsidedu.robots.PinRobot": _ROBOT_KEPT},
        why_none={"ct_ranking": "a judgement read off the lecture's simulations",
                  "ct_gain_design": "a design: gains for a specification",
                  "ct_tracking_policy": "a design: the package's controllers are its tools"}),
    "05_operational_space": Lecture(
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
        kept={"tsidedu.robots.Planar2R": _ROBOT_KEPT,
              "tsidedu.control.diff_ik": _LOOP + " (the velocity-resolved tracking of section 2)",
              "tsidedu.control.jacobian_transpose": _LOOP + " (the set-point and obstacle runs)",
              "tsidedu.control.task_inverse_dynamics": _LOOP + " (the damping study)",
              "tsidedu.control.operational_space": _LOOP + " (the UR5 runs)",
              "tsidedu.control.task_space.TaskSpace": "task_inverse_dynamics and operational_space build on it"},
        why_none={"os_damping_choice": "a design: one number read off the lecture's simulation",
                  "os_repulsive": "a potential field the package does not compute"}),
    "06_hybrid_force_position": Lecture(
        exercises={
            "hf_force_law": ("tsidedu.control.force_control",),
            "hf_ss_error": (),
            "hf_antiwindup": (),
            "hf_selection": (),
            "hf_projectors": (),
            "hf_hybrid": ("tsidedu.control.hybrid_force_position",),
            "hf_force_gains": (),
            "hf_peg_policy": (),
            "hf_insert_policy": (),
            "hf_impedance_contact": (),
            "hf_disc_policy": (),
        },
        kept={"tsidedu.control.force_control": _LOOP + " (the mass-spring force loop)",
              "tsidedu.control.hybrid_force_position": _LOOP + " (the wall, peg and disc runs; the peg and disc "
                                                       "answers build on it)"},
        why_none={"hf_ss_error": "a steady state the package does not compute",
                  "hf_selection": "the selection matrix of a task description",
                  "hf_projectors": "two lines of linear algebra the package does not expose",
                  "hf_force_gains": "a design: gains for a range of walls",
                  "hf_antiwindup": "a design: force_control (with its integral) is its tool",
                  "hf_peg_policy": "a design: hybrid_force_position is its tool",
                  "hf_insert_policy": "a design: hybrid_force_position is its tool",
                  "hf_impedance_contact": "a contact rest point the package does not compute",
                  "hf_disc_policy": "a design: hybrid_force_position is its tool"},
        tools={"hf_antiwindup": ("tsidedu.control.force_control",),
               "hf_peg_policy": ("tsidedu.control.hybrid_force_position",),
               "hf_insert_policy": ("tsidedu.control.hybrid_force_position",),
               "hf_disc_policy": ("tsidedu.control.hybrid_force_position",)}),
    "07_qp_limits": Lecture(
        exercises={
            "qp_torque_arrays": ("tsidedu.qp.program.Program", "tsidedu.qp.limits.torque_rows"),
            "qp_kkt_residual": ("tsidedu.qp.IDQPResult",),
            "qp_active_bounds": ("tsidedu.qp.IDQPResult",),
            "qp_current_rows": ("tsidedu.qp.limits.current_bounds", "tsidedu.qp.limits.torque_rows"),
            "qp_velocity_rows": ("tsidedu.qp.limits.velocity_rows",),
            "qp_naive_feasible": ("tsidedu.qp.id_qp",),
            "qp_limited_move": (),
            "qp_tsid_policy": (),
        },
        kept={
            "tsidedu.qp.id_qp": "the worked examples solve, print and time the program in the kernel",
            "tsidedu.qp.IDQPResult": "what id_qp returns: the worked examples read its active set and KKT residual",
            "tsidedu.qp.program.Program": "id_qp and the controllers build the program in the kernel",
            "tsidedu.qp.limits.torque_rows": "id_qp and the controllers build the program in the kernel",
            "tsidedu.qp.limits.current_bounds": "id_qp and the controllers build the program in the kernel",
            "tsidedu.qp.limits.velocity_rows": "id_qp and the controllers build the program in the kernel",
        },
        why_none={"qp_limited_move": "a design: IDQPController is its tool",
                  "qp_tsid_policy": "a design: TSIDController (and tsid_qp under it) is its tool"}),
}


def _lecture(lecture):
    if lecture not in LECTURES:
        raise ValueError(f"no answer table for lecture {lecture!r}: expected one of {sorted(LECTURES)}")
    return LECTURES[lecture]


def exercise_calls(lecture, grade_id):
    """The calls that compute the answer of ``lecture``'s exercise ``grade_id`` (an answer's or its test's id)."""
    exercises = _lecture(lecture).exercises
    return tuple(exercises.get(grade_id, exercises.get(grade_id.removesuffix("_test"), ())))


def kept(lecture):
    """``{call: why}`` of ``lecture``'s answer-computing calls its worked examples need in the kernel."""
    return dict(_lecture(lecture).kept) if lecture in LECTURES else {}


def tools(lecture, grade_id):
    """The kept calls the answer of ``lecture``'s exercise ``grade_id`` is meant to build on."""
    return tuple(_lecture(lecture).tools.get(grade_id, ())) if lecture in LECTURES else ()


def withheld_calls(lecture):
    """The ``tsidedu`` calls of ``lecture``'s table that the grading kernel lacks (every one not kept)."""
    if lecture not in LECTURES:
        return set()
    table = _lecture(lecture)
    return {c for calls in table.exercises.values() for c in calls
            if c.startswith("tsidedu.") and c not in table.kept}


def third_party(lecture):
    """The third-party calls of ``lecture``'s table (replaced in the kernel by a start-up overlay)."""
    if lecture not in LECTURES:
        return ()
    return tuple(sorted({c for calls in _lecture(lecture).exercises.values() for c in calls
                         if not c.startswith("tsidedu.")}))


def markdown_table():
    """The instructor guide's list: per lecture, each exercise withheld, flagged (and why), or computed by nothing."""
    lines = ["| lecture | exercise | in the grading kernel |", "|---|---|---|"]
    for lecture, table in LECTURES.items():
        for grade_id, calls in table.exercises.items():
            lines.append(f"| {lecture} | `{grade_id}` | {_case(table, grade_id, calls)} |")
    return "\n".join(lines) + "\n"


def _case(table, grade_id, calls):
    if not calls:
        return f"nothing computes it ({table.why_none.get(grade_id, 'no package call')})"
    cut = [f"`{c}`" for c in calls if c not in table.kept]
    flagged = [f"`{c}` ({table.kept[c]})" for c in calls if c in table.kept]
    parts = (["withheld: " + ", ".join(cut)] if cut else []) + (["flagged for review: " + "; ".join(flagged)]
                                                                if flagged else [])
    return "; ".join(parts)
