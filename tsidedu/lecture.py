"""Helpers of the lecture notebooks that belong to no lecture module.

* :func:`is_grading` -- True while nbgrader executes the notebook (keep long runs short).
* :func:`limits_for` -- torque limits a motion is sure to exceed (the torque-limit exercises).

The other lecture helpers live where their subject does: sampled references and joint
references of tip paths in :mod:`tsidedu.trajectory`, the task-space policy builder in
:mod:`tsidedu.control`, contact environments in :mod:`tsidedu.contact`, the 2-D arm
drawing in :mod:`tsidedu.viz.arm` (``docs/conventions.md``, "Where things live").
"""
from __future__ import annotations

import os

import numpy as np

from ._checks import as_finite_scalar, as_positive, as_robot

__all__ = ["is_grading", "limits_for"]


def is_grading():
    """True when nbgrader executes the notebook (``NBGRADER_EXECUTION`` set and not empty).

    >>> T_run = 12.0 if is_grading() else 120.0      # keep the long runs short when graded
    """
    return bool(os.environ.get("NBGRADER_EXECUTION"))


def limits_for(robot, reference, T, fraction, samples=401):
    """Per-joint torque limits between holding the arm and following ``reference`` exactly.

        tau_max = max_t |g(q_ref)| + fraction (max_t |tau_ct| - max_t |g(q_ref)|),
        tau_ct = M(q_ref) a_ref + h(q_ref, v_ref)

    over ``samples`` times in [0, T]: ``fraction`` < 1 gives limits the computed torque of the
    motion exceeds while gravity can still be held (Del Prete, Joint-Space Control: the torque
    limits of the inverse-dynamics QP).

    >>> from tsidedu.robots import Planar2R
    >>> from tsidedu.trajectory import quintic
    >>> arm, ref = Planar2R(), quintic([0.0, 0.0], [1.0, 0.5], 1.0)
    >>> lim = limits_for(arm, ref, 1.0, 0.5)
    >>> bool(np.all(lim < limits_for(arm, ref, 1.0, 1.0)))
    True
    """
    as_robot(robot, needs=("nq", "nv", "inverse_dynamics", "g"))
    if not callable(reference):
        raise ValueError(f"reference must be callable t -> (q, qd, qdd), got {type(reference).__name__}")
    fraction = as_finite_scalar(fraction, "fraction")
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction must be in [0, 1], got {fraction}")
    t = np.linspace(0.0, as_positive(T, "T"), int(as_positive(samples, "samples")))
    Q, V, A = (np.asarray(x, dtype=float).reshape(t.size, robot.nv) for x in reference(t))
    peak = np.abs([robot.inverse_dynamics(q, v, a) for q, v, a in zip(Q, V, A)]).max(axis=0)
    hold = np.abs([robot.g(q) for q in Q]).max(axis=0)
    return hold + fraction * (peak - hold)
