"""Control laws as pure functions of the model terms, one module per lecture.

* :mod:`tsidedu.control.joint_space` -- lecture 04_computed_torque: PD, PD + gravity, PID,
  computed torque, feedforward, model error (Del Prete, *Joint-Space Control*; Module 7,
  the 2R simulation study; Mathiassen, *Motion control: centralized control*);
* :mod:`tsidedu.control.task_space` -- lecture 05_operational_space: Jacobian transpose,
  task-space inverse dynamics, operational space, the policy builder ``task_policy``, and
  the velocity-resolved ``diff_ik`` of lecture 07;
* :mod:`tsidedu.control.force` -- lecture 06_hybrid_force_position: force control,
  hybrid force/position, impedance.

Every name is importable from here (``from tsidedu.control import pd``). Errors are
e = q_ref - q (and x_ref - x), so every law contains +Kp e + Kd e'. Gains may be scalars,
vectors (diagonal) or symmetric positive-definite matrices. The QP laws of lecture
07_qp_limits live in :mod:`tsidedu.qp`.
"""
from __future__ import annotations

from .force import force_control, hybrid_force_position, impedance
from .joint_space import (
    PID,
    ComputedTorqueController,
    computed_torque,
    feedforward,
    model_uncertainty,
    pd,
    pd_gravity,
    reference_policy,
)
from .task_space import (
    diff_ik,
    jacobian_transpose,
    operational_space,
    task_inertia,
    task_inverse_dynamics,
    task_policy,
)

__all__ = ["pd", "pd_gravity", "computed_torque", "feedforward", "PID", "ComputedTorqueController",
           "reference_policy", "model_uncertainty",
           "jacobian_transpose", "task_inverse_dynamics", "task_inertia", "operational_space", "task_policy",
           "diff_ik", "force_control", "hybrid_force_position", "impedance"]
