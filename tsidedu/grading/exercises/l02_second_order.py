"""Judges of lecture 02's tests (Module 7, lecture 2, "PID control" and "Digital control"): the closed loops of
the geared link J thdd + F thd = K Va + Td, each a transfer function of python-control or the closed-form step
response of the package."""
from __future__ import annotations

import math

import control
import numpy as np

from tsidedu.grading.checks import check_value, substituted
from tsidedu.response import pd_gains, settling_time, step_metrics, step_response, zeta_from_overshoot
from tsidedu.trajectory import cubic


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


def voltage_budget(Mp, ts, J, K):
    """Vmax 25 % above the smallest Kp meeting the specification at the zeta of eq. (2.7) (exercise 4's budget)."""
    wn = settling_time(zeta_from_overshoot(Mp), 1.0, 0.02, exact=True) / ts
    return 1.25 * J * wn**2 / K


def check_pd_design(gains, Mp, ts, Vmax, J, K, F):
    """The unit step response of K Kp / (J s^2 + (F + K Kd) s + K Kp) with the answer's (Kp, Kd) overshoots by at most
    100 Mp + 0.05 %, settles (2 %) by 1.005 ts, and 0 < Kp <= Vmax."""
    where = f"at Mp={Mp:.4g}, ts={ts:.4g} s, Vmax={Vmax:.4g} V/rad, J={J:.4g}, K={K:.4g}, F={F:.4g}"
    Kp, Kd = (float(x) for x in gains)
    said = f"your Kp = {Kp:.4g} V/rad, Kd = {Kd:.4g} V·s/rad"
    if not (math.isfinite(Kp) and math.isfinite(Kd) and 0.0 < Kp and Kd >= 0.0):
        raise AssertionError(f"the gains must be finite with Kp > 0, Kd >= 0: {said} {where}")
    if Kp > Vmax * (1.0 + 1e-9):
        raise AssertionError(f"Kp exceeds the voltage budget Vmax = {Vmax:.4g} V/rad: {said} {where}")
    wn, zeta = math.sqrt(K * Kp / J), (F + K * Kd) / (2.0 * math.sqrt(J * K * Kp))      # the standard system (2.2)
    t = np.linspace(0.0, 4.0 * ts, 4001)
    info = step_metrics(t, step_response(zeta, wn, t), yfinal=1.0)
    if info["Overshoot"] > 100.0 * Mp + 0.05:
        raise AssertionError(f"the step response overshoots by {info['Overshoot']:.2f} %, the specification allows "
                             f"{100 * Mp:.2f} %: {said} {where}")
    if info["SettlingTime"] > 1.005 * ts:
        raise AssertionError(f"the step response settles (2 %) at {info['SettlingTime']:.4g} s, the specification "
                             f"asks {ts:.4g} s: {said} {where}")


#: exercises 2 and 3, which pd_design may reuse: exercise 4 is graded with the reference ones in their place
PD_DESIGN_REUSES = {"zeta_from_overshoot": zeta_from_overshoot, "settling_time": settling_time}


def check_pd_design_answer(pd_design, Mp, ts, J, K, F):
    """Exercise 4 on one specification, within the budget Vmax of :func:`voltage_budget`: the gains of ``pd_design``,
    run with the reference exercises 2 and 3 in place of the notebook's, pass :func:`check_pd_design`; then
    :func:`note_own_helpers`."""
    Vmax = voltage_budget(Mp, ts, J, K)
    with substituted(pd_design, PD_DESIGN_REUSES):
        gains = pd_design(Mp, ts, Vmax, J, K, F)
    check_pd_design(gains, Mp, ts, Vmax, J, K, F)
    note_own_helpers(pd_design, Mp, ts, Vmax, J, K, F)


def note_own_helpers(pd_design, Mp, ts, Vmax, J, K, F):
    """After a pass with the reference helpers: say so when the notebook's own exercises 2 and 3 break the design."""
    try:
        check_pd_design(pd_design(Mp, ts, Vmax, J, K, F), Mp, ts, Vmax, J, K, F)
    except Exception as exc:
        print(f"note: pd_design meets the specification with the reference zeta_from_overshoot and settling_time "
              f"but not with yours (exercises 2 and 3): {str(exc).splitlines()[0][:200]}")


def state_feedback_reference(J, F, K, wn, zeta):
    """Pole placement on (2.15) is the PD design (2.10): the 1 x 2 gain [Kp, Kd] of the package."""
    return np.array([pd_gains(wn, zeta, J=J, K=K, F=F)])


def check_set_point(modified_set_point, J, F, K, wn, zeta, theta_f, T, atol=1e-3):
    """The PD loop with the derivative on the measurement, driven by the answer's theta*, tracks the cubic 0 -> theta_f
    in T s within ``atol`` theta_f (python-control's forced response)."""
    Kp, Kd = pd_gains(wn, zeta, J=J, K=K, F=F)
    where = f"at J={J:.4g}, F={F:.4g}, K={K:.4g}, Kp={Kp:.4g}, Kd={Kd:.4g}, cubic 0 -> {theta_f:.4g} rad in {T:.4g} s"
    t = np.linspace(0.0, T, 2001)
    q, qd, qdd = cubic(0.0, theta_f, T)(t)
    star = np.asarray(modified_set_point(q.copy(), qd.copy(), qdd.copy(), J, F, K, Kp, Kd), dtype=float)
    if star.shape != t.shape:
        raise AssertionError(f"theta* must have the shape {t.shape} of theta_d, got {star.shape} {where}")
    loop = control.tf([K * Kp], [J, F + K * Kd, K * Kp])      # theta / theta*, derivative on the measurement
    theta = control.forced_response(loop, T=t, U=star).outputs
    check_value(np.abs(theta - q).max() / theta_f, 0.0, atol=atol,
                label=f"largest tracking error |theta - theta_d| / theta_f {where}:")
