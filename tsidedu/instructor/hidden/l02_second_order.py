"""Hidden-test helpers of lecture 02 (Module 7, lecture 2): random specifications and damping ratios within the
ranges the exercises state."""
from __future__ import annotations

from tsidedu.response import settling_time, zeta_from_overshoot

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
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
              "so_modified_set_point": "a feedforward the package does not compute"})


def random_specification(rng):
    """Exercise 4's (Mp, ts, J, K, F): F at most 30 % of the damping 2 zeta wn J the specification needs."""
    spec = dict(Mp=rng.uniform(0.01, 0.25), ts=rng.uniform(0.02, 2.0), J=rng.uniform(1e-5, 1.0),
                K=rng.uniform(0.01, 10.0))
    zeta = zeta_from_overshoot(spec["Mp"])
    wn = settling_time(zeta, 1.0, 0.02, exact=True) / spec["ts"]
    return dict(spec, F=rng.uniform(0.0, 0.3) * 2 * zeta * wn * spec["J"])


def random_zeta(rng):
    """A damping ratio in [0.2, 0.9] or [1.1, 2] (under- or overdamped)."""
    return float(rng.choice([rng.uniform(0.2, 0.9), rng.uniform(1.1, 2.0)]))
