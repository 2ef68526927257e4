"""Hidden-test helpers of lecture 03 (Module 7, lecture 6; Mathiassen, section 8.5.3): random 2R arms, moves and
the friction and load a robust controller does not model, within the ranges exercise 11 states."""
from __future__ import annotations

from tsidedu.robots import Planar2R

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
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
              "ly_thinnest_layer": "a sampled-loop stability bound the package does not compute"})


def random_arm(rng):
    """A 2R with m1, m2 in [5, 15] kg and a payload in [0, 3] kg."""
    return Planar2R(m1=rng.uniform(5, 15), m2=rng.uniform(5, 15), payload=rng.uniform(0, 3))


def random_move(rng):
    """(qa, qb, T): qa in [-1.5, 0.5] rad per joint, qb - qa in +-[0.5, 1.5] rad per joint, T in [0.4, 0.8] s."""
    qa = rng.uniform(-1.5, 0.5, 2)
    return qa, qa + rng.uniform(0.5, 1.5, 2) * rng.choice([-1.0, 1.0], 2), rng.uniform(0.4, 0.8)


def random_model_error(rng):
    """(f, d, f_max, d_max): bounds f_max in [2, 10] N·m·s/rad, d_max in [5, 20] N·m; friction f_i in
    [0, f_max], load |d_i| in [0.5, 1] d_max of either sign (so that w = 0 leaves a clear error)."""
    f_max, d_max = rng.uniform(2.0, 10.0), rng.uniform(5.0, 20.0)
    f = rng.uniform(0.0, f_max, 2)
    d = rng.uniform(0.5, 1.0, 2) * d_max * rng.choice([-1.0, 1.0], 2)
    return f, d, f_max, d_max
