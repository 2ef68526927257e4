"""Judges of lecture 02's tests (Module 7, lecture 2, "PID control" and "Digital control"): the closed loops of
the geared link J thdd + F thd = K Va + Td, each a transfer function of python-control."""
from __future__ import annotations

import math

import control
import numpy as np

from tsidedu.response import pd_gains


def final_error(J, F, K, n, Kp, Kd, Tl):
    """theta_d - theta at t -> inf under the load Tl: the DC gain from T_d = n Tl to theta of the PD loop.

    theta_d = 0, Va = -(Kp + Kd s) theta: theta / T_d = P / (1 + P K (Kp + Kd s)), P = 1 / (J s^2 + F s).
    """
    s = control.tf("s")
    return -float(control.dcgain(control.feedback(control.tf([1.0], [J, F, 0.0]), K * (Kp + Kd * s)))) * n * Tl


def check_critical_gain(critical_integral_gain, J, F, K, Kp, Kd, margin=0.005):
    """The PID loop J s^3 + (F + K Kd) s^2 + K Kp s + K Ki (eq. (2.12)) is stable just below the answer's Ki*
    and unstable just above."""
    where = f"at J={J:.4g}, F={F:.4g}, K={K:.4g}, Kp={Kp:.4g}, Kd={Kd:.4g}"
    Ki = float(critical_integral_gain(J, F, K, Kp, Kd))
    if not (math.isfinite(Ki) and Ki > 0):
        raise AssertionError(f"Ki* must be a positive finite number, got {Ki} {where}")
    for factor, must_be_stable in [(1 - margin, True), (1 + margin, False)]:
        poles = np.roots([J, F + K * Kd, K * Kp, K * factor * Ki])
        stable = bool(np.all(poles.real < 0))
        if stable != must_be_stable:
            raise AssertionError(
                f"with Ki = {factor:g} x your Ki* = {factor * Ki:.4g} the closed loop is "
                f"{'stable' if stable else 'unstable'} (largest pole real part {max(poles.real):.3g}) {where}: "
                f"expected {'stable' if must_be_stable else 'unstable'}")


def check_sampling_time(max_sampling_time, J, F, K, Kp, Kd, margin=0.005):
    """ZOH plant K/(s(Js+F)) with D(z) = Kp + Kd (1 - 1/z)/Ts: stable just below the answer's Ts*, unstable above."""
    where = f"at J={J:.4g}, F={F:.4g}, K={K:.4g}, Kp={Kp:.4g}, Kd={Kd:.4g}"
    Ts_star = float(max_sampling_time(J, F, K, Kp, Kd))
    if not (math.isfinite(Ts_star) and Ts_star > 0):
        raise AssertionError(f"Ts* must be a positive finite time, got {Ts_star} s {where}")
    for factor, must_be_stable in [(1 - margin, True), (1 + margin, False)]:
        Ts = factor * Ts_star
        Gd = control.c2d(control.tf([K], [J, F, 0.0]), Ts, "zoh")
        D = control.tf([Kp + Kd / Ts, -Kd / Ts], [1.0, 0.0], Ts)
        radius = float(np.max(np.abs(control.feedback(D * Gd, 1).poles())))
        if (radius < 1.0) != must_be_stable:
            raise AssertionError(
                f"with Ts = {factor:g} x your Ts* = {Ts:.4g} s the largest closed-loop |z| is {radius:.4f} {where}: "
                f"expected the loop to be {'stable (< 1)' if must_be_stable else 'unstable (> 1)'}")


def check_sampled_design(max_sampling_time, J, F, K, wn, zeta, margin=0.005):
    """:func:`check_sampling_time` for the PD of eq. (2.10) placing (wn, zeta) on this plant."""
    check_sampling_time(max_sampling_time, J, F, K, *pd_gains(wn, zeta, J=J, K=K, F=F), margin=margin)


def simulated_jump(Kp, Kd, Ts, bits):
    """|V_2 - V_1| of the controller (2.20), V(z) = -(Kp + Kd (1 - 1/z) / Ts) theta_m(z), when theta_m steps by one
    count 2 pi / 2^bits at the third sample (``control.forced_response``)."""
    controller = -control.tf([Kp + Kd / Ts, -Kd / Ts], [1.0, 0.0], Ts)
    t = Ts * np.arange(6)
    theta_m = 2 * np.pi / 2**int(bits) * (np.arange(6) >= 2)
    V = control.forced_response(controller, T=t, U=theta_m).outputs
    return abs(float(V[2] - V[1]))
