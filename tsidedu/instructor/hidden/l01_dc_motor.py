"""Hidden-test helpers of lecture 01 (Module 7, lecture 2): random motors and speed-loop specifications within the
ranges the exercises state."""
from __future__ import annotations

from tsidedu.grading.exercises.l01_dc_motor import loop_damping
from tsidedu.motor import DCMotorLink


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
