"""Judges only lecture 04's hidden tests use: the measured ranking of the laws of Del Prete, *Joint-Space
Control* (PD, PD + gravity, feedforward, computed torque eq. (3)) on the fast motion of the Module 7 study."""
from __future__ import annotations

import numpy as np

from tsidedu.control import ComputedTorqueController, pd, pd_gravity
from tsidedu.grading.checks import check_value
from tsidedu.grading.exercises.l04_computed_torque import study_reference
from tsidedu.instructor.hidden import ROBOT_KEPT
from tsidedu.robots import Planar2R
from tsidedu.sim import simulate

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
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
    kept={"tsidedu.robots.Planar2R": ROBOT_KEPT, "tsidedu.robots.PinRobot": ROBOT_KEPT},
    why_none={"ct_ranking": "a judgement read off the lecture's simulations",
              "ct_gain_design": "a design: gains for a specification",
              "ct_tracking_policy": "a design: the package's controllers are its tools"})


def measured_ranking(true_arm, model, laws, gain=10.0, dt=2e-3):
    """``laws`` sorted by their largest joint error on the study's fast motion, with Kp = gain^2, Kd = 2 gain."""
    Kp, Kd = np.full(2, gain**2), np.full(2, 2.0 * gain)
    ref = study_reference(true_arm, dt=dt)
    tau_ff = np.array([model.inverse_dynamics(*r) for r in zip(ref.q, ref.qd, ref.qdd)])
    policies = {
        "PD": lambda t, q, v: pd(q, v, *ref(t)[:2], Kp, Kd),
        "PD + gravity": lambda t, q, v: pd_gravity(model.g(q), q, v, *ref(t)[:2], Kp, Kd),
        "feedforward": lambda t, q, v: tau_ff[int(t / dt + 0.5)] + pd(q, v, *ref(t)[:2], Kp, Kd),
        "computed torque": ComputedTorqueController(model, Kp, Kd).policy(ref),
    }
    errors = {law: np.abs(simulate(true_arm, policies[law], ref.q[0], np.zeros(2), 2.0, dt=dt).q - ref.q).max()
              for law in laws}
    return sorted(laws, key=errors.get)


def check_ranking(answer, mass_scale, com_scale, laws, what):
    """The answer is the measured order with a model of these scales; the message does not give the order."""
    true_arm = Planar2R(payload=2.5)
    order = measured_ranking(true_arm, true_arm.perturbed(mass_scale, com_scale), laws)
    check_value(answer == order, True, label=f"your ranking {answer} {what} is the measured order")
