"""Hidden-test helpers of lecture 01 (Module 7, lecture 2): random motors within the ranges the exercises state."""
from __future__ import annotations

from tsidedu.grading.exercises.l01_dc_motor import loop_damping
from tsidedu.motor import DCMotorLink


def motor_with_inductance(rng):
    """A motor with La in [1e-4, 3e-2] H (exercises 11 and 12: the ZOH model and the Euler step)."""
    return DCMotorLink(Jm=rng.uniform(1e-6, 1e-4), fm=rng.uniform(0, 1e-4), Jl=rng.uniform(0.1, 3),
                       fl=rng.uniform(0, 0.1), n=rng.uniform(0.005, 0.05), Kt=rng.uniform(0.02, 0.2),
                       Kg=rng.uniform(0.02, 0.2), Ra=rng.uniform(0.3, 5), La=rng.uniform(1e-4, 3e-2))


def motor_damped_above(rng, zeta):
    """A motor (exercise 13's ranges, fm = fl = 0) whose loop without control is better damped than zeta."""
    while True:
        m = DCMotorLink(Jm=rng.uniform(1e-6, 1e-4), fm=0.0, Jl=rng.uniform(0.1, 3), fl=0.0, n=rng.uniform(0.005, 0.05),
                        Kt=rng.uniform(0.02, 0.2), Kg=rng.uniform(0.02, 0.2), Ra=rng.uniform(0.3, 5),
                        La=rng.uniform(5e-4, 2e-2))
        if loop_damping(m, 1e-9) > zeta * 1.05:
            return m
