"""Hidden-test helpers of lecture 01 (Module 7, lecture 2): random motors and speed-loop specifications within the
ranges the exercises state."""
from __future__ import annotations

from tsidedu.grading.exercises.l01_dc_motor import loop_damping
from tsidedu.motor import DCMotorLink

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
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
              "dc_kp_for_damping": "an inverse problem (a gain for a given damping ratio)"})


def motor_with_inductance(rng):
    """A motor with La in [1e-4, 3e-2] H (exercises 10 and 11: the ZOH model and the Euler step)."""
    return DCMotorLink(Jm=rng.uniform(1e-6, 1e-4), fm=rng.uniform(0, 1e-4), Jl=rng.uniform(0.1, 3),
                       fl=rng.uniform(0, 0.1), n=rng.uniform(0.005, 0.05), Kt=rng.uniform(0.02, 0.2),
                       Kg=rng.uniform(0.02, 0.2), Ra=rng.uniform(0.3, 5), La=rng.uniform(1e-4, 3e-2))


def motor_damped_above(rng, zeta):
    """A motor (exercise 12's ranges, fm = fl = 0) whose loop without control is better damped than zeta."""
    while True:
        m = DCMotorLink(Jm=rng.uniform(1e-6, 1e-4), fm=0.0, Jl=rng.uniform(0.1, 3), fl=0.0, n=rng.uniform(0.005, 0.05),
                        Kt=rng.uniform(0.02, 0.2), Kg=rng.uniform(0.02, 0.2), Ra=rng.uniform(0.3, 5),
                        La=rng.uniform(5e-4, 2e-2))
        if loop_damping(m, 1e-9) > zeta * 1.05:
            return m


def speed_loop_case(rng, feasible):
    """Exercise 7's (J, F, K, tau_max, Td, max_drop, Omega_d, V_max): J in [1e-5, 1e-2] kg·m², F in [1e-4, 0.05]
    N·m·s/rad, K in [0.01, 0.5] N·m/V, tau_max = J/F x [0.01, 0.9], |Td| in [0.01, 1] N·m either sign, max_drop =
    |Td|/F x [0.01, 0.9], Omega_d in +-[10, 200] rad/s, V_max = the smallest sufficient gain's |Va| at the step x
    [1.1, 3] (``feasible``) or x [0.3, 0.9]."""
    J, F, K = rng.uniform(1e-5, 1e-2), rng.uniform(1e-4, 0.05), rng.uniform(0.01, 0.5)
    tau_max = J / F * rng.uniform(0.01, 0.9)
    Td = rng.uniform(0.01, 1.0) * rng.choice([-1.0, 1.0])
    max_drop = abs(Td) / F * rng.uniform(0.01, 0.9)
    Omega_d = rng.uniform(10.0, 200.0) * rng.choice([-1.0, 1.0])
    needed = max(J / tau_max - F, abs(Td) / max_drop - F) / K * abs(Omega_d)
    V_max = needed * (rng.uniform(1.1, 3.0) if feasible else rng.uniform(0.3, 0.9))
    return J, F, K, tau_max, Td, max_drop, Omega_d, float(V_max)
