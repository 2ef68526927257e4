"""Judges only lecture 06's hidden tests use: random impedance stiffnesses (Hogan's impedance, K symmetric
positive definite along random axes) and the peg-in-hole draws (Module 7, Fig. 27)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tsidedu.instructor.hidden import IN_THE_LOOP

#: which package calls compute each exercise's answer (by the grade id of its answer cell), those the worked
#: examples keep in the grading kernel and why: a :class:`tsidedu.instructor.answers.Lecture`
ANSWERS = dict(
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
    kept={"tsidedu.control.force_control": IN_THE_LOOP + " (the mass-spring force loop)",
          "tsidedu.control.hybrid_force_position": IN_THE_LOOP + " (the wall, peg and disc runs; the peg and disc "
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
           "hf_disc_policy": ("tsidedu.control.hybrid_force_position",)})


def spd_stiffness(rng, m):
    """K = Q diag(k) Q^T with stiffnesses 200..5000 N/m along random axes (m = 2 or 3)."""
    Q = Rotation.random(random_state=rng).as_matrix()[:m, :m]
    Q, _ = np.linalg.qr(Q)
    return Q @ np.diag(rng.uniform(200.0, 5000.0, m)) @ Q.T


def insert_case(rng, k):
    """(x_s, y_hole, hole_offset, start_offset, depth, F_c) of hidden peg run k: the slot 4-6 mm from the
    nominal y_hole, beyond it seen from the start (k = 0), before it (k = 1), either side (k >= 2)."""
    start = rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.02)
    side = (1.0, -1.0)[k] if k < 2 else rng.choice([-1.0, 1.0])
    hole = -np.sign(start) * side * rng.uniform(0.004, 0.006)
    return rng.uniform(1.15, 1.25), rng.uniform(-0.1, 0.1), hole, start, rng.uniform(0.01, 0.03), rng.uniform(8.0, 15.0)
