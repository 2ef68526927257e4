"""Control laws as pure functions of the model terms, one module per lecture.

* :mod:`tsidedu.control.joint_space` -- lecture 04_computed_torque: PD, PD + gravity, PID,
  computed torque, feedforward, model error (Del Prete, *Joint-Space Control*; Module 7,
  the 2R simulation study; Mathiassen, *Motion control: centralized control*);
* :mod:`tsidedu.control.task_space` -- lecture 05_operational_space: Jacobian transpose,
  task-space inverse dynamics, operational space, the policy builder ``task_policy``;
* :mod:`tsidedu.control.force` -- lecture 06_hybrid_force_position: force control,
  hybrid force/position, impedance.

Every name is importable from here (``from tsidedu.control import pd``). Errors are
e = q_ref - q (and x_ref - x), so every law contains +Kp e + Kd e'. Gains may be scalars,
vectors (diagonal) or symmetric positive-definite matrices. The QP laws of lecture
07_qp_limits live in :mod:`tsidedu.qp`.
"""
from __future__ import annotations

import importlib

from .._deprecation import warn_renamed
from .force import force_control, hybrid_force_position, impedance
from .joint_space import (
    PID,
    ComputedTorqueController,
    computed_torque,
    feedforward,
    model_uncertainty,
    pd,
    pd_gravity,
    perturbed_model,
    reference_policy,
)
from .task_space import jacobian_transpose, operational_space, task_inertia, task_inverse_dynamics, task_policy

__all__ = ["pd", "pd_gravity", "computed_torque", "feedforward", "PID", "ComputedTorqueController",
           "reference_policy", "perturbed_model", "model_uncertainty",
           "jacobian_transpose", "task_inverse_dynamics", "task_inertia", "operational_space", "task_policy",
           "force_control", "hybrid_force_position", "impedance"]

#: names that lived here before: old name -> module that has it now
_MOVED = {name: "tsidedu.qp" for name in ("diff_ik", "id_qp", "tsid_qp", "IDQPController", "TSIDController")}
_MOVED["MassSpring"] = "tsidedu.plants"


def __getattr__(name):
    """``control.id_qp`` and the other moved names keep working, with a DeprecationWarning."""
    if name in _MOVED:
        warn_renamed(f"tsidedu.control.{name}", f"{_MOVED[name]}.{name}")
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module 'tsidedu.control' has no attribute {name!r}")
