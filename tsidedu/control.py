"""Control laws as pure functions of the model terms (seeds 000, 003, 004).

Sign convention: tracking errors are e = q - q_ref, e' = v - v_ref (seed 000), so
every law below contains -Kp e - Kd e'. Gains may be scalars, vectors (diagonal)
or symmetric positive-definite matrices.
"""
from __future__ import annotations

import numpy as np

from ._checks import as_gain, as_matrix, as_vector

__all__ = ["pd", "pd_gravity", "computed_torque", "feedforward"]


def _errors(q, v, q_ref, v_ref):
    q = as_vector(q, "q")
    n = q.size
    return (q - as_vector(q_ref, "q_ref", n), as_vector(v, "v", n) - as_vector(v_ref, "v_ref", n))


def pd(q, v, q_ref, v_ref, Kp, Kd):
    """PD law tau = -Kp e - Kd e' (seed 000 eq. (5) without gravity; seed 003 "PD control").

    >>> pd([0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], Kp=100.0, Kd=20.0)
    array([-10.,   0.])
    """
    e, de = _errors(q, v, q_ref, v_ref)
    n = e.size
    return -as_gain(Kp, "Kp", n) @ e - as_gain(Kd, "Kd", n) @ de


def pd_gravity(g, q, v, q_ref, v_ref, Kp, Kd):
    """PD plus gravity compensation tau = -Kp e - Kd e' + g(q) (seed 000 eq. (5), seed 004).

    >>> pd_gravity([5.0, 1.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], 100.0, 20.0)
    array([-5.,  1.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    return tau + as_vector(g, "g", tau.size)


def computed_torque(M, h, q, v, q_ref, v_ref, a_ref, Kp, Kd, variant="inner"):
    """Computed torque (inverse-dynamics control), seed 000 eq. (3):

        tau = M (a_ref - Kd e' - Kp e) + h          (variant="inner", eq. (3))
        tau = M a_ref - Kd e' - Kp e + h            (variant="outer", eq. (4))

    With the exact model, eq. (3) gives the linear closed loop e'' + Kd e' + Kp e = 0.

    >>> computed_torque(np.diag([2.0, 1.0]), [1.0, 0.0], [0.1, 0.0], [0.0, 0.0],
    ...                 [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], Kp=100.0, Kd=20.0)
    array([-17.,   1.])
    """
    e, de = _errors(q, v, q_ref, v_ref)
    n = e.size
    M = as_matrix(M, "M", (n, n))
    h = as_vector(h, "h", n)
    a_ref = as_vector(a_ref, "a_ref", n)
    feedback = -as_gain(Kp, "Kp", n) @ e - as_gain(Kd, "Kd", n) @ de
    if variant == "inner":
        return M @ (a_ref + feedback) + h
    if variant == "outer":
        return M @ a_ref + feedback + h
    raise ValueError(f"variant must be 'inner' (eq. 3) or 'outer' (eq. 4), got {variant!r}")


def feedforward(M_ref, h_ref, q, v, q_ref, v_ref, a_ref, Kp, Kd):
    """Feedforward of the model evaluated on the reference, plus PD (seed 003):

        tau = M(q_ref) a_ref + h(q_ref, v_ref) - Kp e - Kd e'

    The model terms depend only on the reference, so they can be computed off line.

    >>> feedforward(np.eye(2), [3.0, 0.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.0],
    ...             [0.0, 0.0], [1.0, 0.0], Kp=100.0, Kd=20.0)
    array([-6.,  0.])
    """
    tau = pd(q, v, q_ref, v_ref, Kp, Kd)
    n = tau.size
    return as_matrix(M_ref, "M_ref", (n, n)) @ as_vector(a_ref, "a_ref", n) + as_vector(h_ref, "h_ref", n) + tau
