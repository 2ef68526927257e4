"""The PD feedback every law of :mod:`tsidedu.control` shares, with one error sign.

e = y_ref - y, e' = yd_ref - yd (the tracking error, joint or task space), so the
feedback is +Kp e + Kd e' and the desired acceleration a_des = ydd_ref + Kd e' + Kp e
(Del Prete, Joint-Space Control, eq. 2, written with this sign; Mathiassen,
Motion control: centralized control, eq. 8.114 in task space).
"""
from __future__ import annotations

import numpy as np

from .._checks import as_gain, as_vector

JOINT = ("q", "v", "q_ref", "v_ref", "a_ref")
TASK = ("x", "xdot", "x_ref", "xdot_ref", "xddot_ref")


def errors(y, yd, y_ref, yd_ref, names=JOINT, size=None):
    """(e, e') = (y_ref - y, yd_ref - yd), checked; ``names`` name the arguments in errors."""
    y = as_vector(y, names[0], size)
    n = y.size
    return (as_vector(y_ref, names[2], n) - y, as_vector(yd_ref, names[3], n) - as_vector(yd, names[1], n))


def desired_acceleration(y, yd, y_ref, yd_ref, ydd_ref, Kp, Kd, names=JOINT, size=None, gains=("Kp", "Kd")):
    """a_des = ydd_ref + Kd e' + Kp e."""
    e, de = errors(y, yd, y_ref, yd_ref, names, size)
    n = e.size
    return as_vector(ydd_ref, names[4], n) + as_gain(Kp, gains[0], n) @ e + as_gain(Kd, gains[1], n) @ de


def diagonal_gain(K, name, n):
    """``as_gain``, kept as its diagonal vector when the matrix is diagonal (so K e is K * e)."""
    K = as_gain(K, name, n)
    d = np.diag(K).copy()
    return d if np.array_equal(K, np.diag(d)) else K
