"""Judges of lecture 02's tests (Module 7, lecture 2, "PID control" and "Digital control"): the closed loops of
the geared link J thdd + F thd = K Va + Td, each a transfer function of python-control."""
from __future__ import annotations

import control


def final_error(J, F, K, n, Kp, Kd, Tl):
    """theta_d - theta at t -> inf under the load Tl: the DC gain from T_d = n Tl to theta of the PD loop.

    theta_d = 0, Va = -(Kp + Kd s) theta: theta / T_d = P / (1 + P K (Kp + Kd s)), P = 1 / (J s^2 + F s).
    """
    s = control.tf("s")
    return -float(control.dcgain(control.feedback(control.tf([1.0], [J, F, 0.0]), K * (Kp + Kd * s)))) * n * Tl
