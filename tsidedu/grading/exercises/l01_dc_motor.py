"""Judges of lecture 01's tests (Module 7, lecture 2, "Control of a single link"): references built on
:class:`tsidedu.motor.DCMotorLink` and closed-loop checks of a design, each taking the answer first."""
from __future__ import annotations

import control
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

from tsidedu.grading.checks import check_threshold, check_value
from tsidedu.motor import DCMotorLink


def _plant(J, F, K):
    """The motor of eq. (8) with these J, F, K (no gear, no back emf: F and K as given)."""
    return DCMotorLink(Jm=J, fm=F, Jl=0.0, fl=0.0, n=1.0, Kt=K, Kg=0.0, Ra=1.0)


def reference_J(Jm, Jl, n):
    """Reflected inertia J = Jm + n^2 Jl of the package's motor (eq. (7))."""
    return DCMotorLink(Jm=Jm, fm=0.0, Jl=Jl, fl=0.0, n=n, Kt=1.0, Kg=0.0, Ra=1.0).J


def link_acceleration(Jm, Jl, n):
    """theta_l'' per N·m of motor torque: the package's reflected inertia J, theta_l = n theta_m."""
    return n / reference_J(Jm, Jl, n)


def check_gear(best_gear_ratio, Jm, Jl, rtol=1e-6):
    """The answer's n gives the largest link acceleration (found by a bounded search over n)."""
    n = best_gear_ratio(Jm, Jl)
    assert np.ndim(n) == 0 and 0 < n <= 1, f"best_gear_ratio must return one number in (0, 1], got {n!r}"
    best = minimize_scalar(lambda m: -link_acceleration(Jm, Jl, m), bounds=(1e-6, 1.0), method="bounded",
                           options={"xatol": 1e-12})
    yours = link_acceleration(Jm, Jl, float(n))
    check_value(yours, max(-best.fun, yours), rtol=rtol, units="rad/s² per N·m",
                label=f"link acceleration with your n={float(n):.5g} (Jm={Jm:.3g}, Jl={Jl:.3g} kg·m²)")


def reference_JFK(*args):
    """(J, F, K) of eq. (8) for DCMotorLink(*args)."""
    m = DCMotorLink(*args)
    return m.J, m.F, m.K


def _plant_with_dc_gain(K0):
    return DCMotorLink(Jm=1.0, fm=1.0 / K0, Jl=0.0, fl=0.0, n=1.0, Kt=1.0, Kg=0.0, Ra=1.0)      # K/F = K0


def reference_gain(K0, Kp, feedback=True):
    """Steady-state Omega / Omega_d of the package's plant with DC gain K/F = K0."""
    return _plant_with_dc_gain(K0).steady_state_speed(Omega_d=1.0, Kp=Kp, feedback=feedback)


def check_robust(kp_for_robustness, K0, x, y, rtol=1e-6):
    """With the answer's Kp an x % increase of K0 raises the closed-loop steady speed by exactly y %."""
    Kp = kp_for_robustness(K0, x, y)
    assert np.ndim(Kp) == 0, f"kp_for_robustness must return one number, got {Kp!r}"
    assert Kp > 0, f"Kp must be > 0, got {Kp:.4g} V·s/rad at K0={K0:.4g}, x={x:.4g} %, y={y:.4g} %"
    nominal = _plant_with_dc_gain(K0).steady_state_speed(Omega_d=1.0, Kp=Kp)
    changed = _plant_with_dc_gain(K0 * (1.0 + x / 100.0)).steady_state_speed(Omega_d=1.0, Kp=Kp)
    check_value(100.0 * (changed / nominal - 1.0), y, rtol=rtol, units="%",
                label=f"speed change for a {x:g} % increase of K0={K0:g} with your Kp={Kp:.4g}")


def simulated_error(J, F, K, n, Kp, Omega_d, Tl):
    """Omega_d - Omega after 30 time constants of eq. (8) under Va = Kp (Omega_d - Omega), Td = n Tl."""
    tau = J / (F + K * Kp)
    sol = solve_ivp(lambda t, w: [(K * Kp * (Omega_d - w[0]) - F * w[0] + n * Tl) / J], (0.0, 30 * tau), [0.0],
                    method="LSODA", rtol=1e-11, atol=1e-12)
    return Omega_d - sol.y[0, -1]


def speed_loop_run(J, F, K, Kp, Omega_d, Td):
    """Eq. (8) under Va = Kp (Omega_d - Omega) from rest (``solve_ivp``): the step Omega_d at t = 0, the torque Td on
    the motor shaft from t1 = 20 J / (F + K Kp). Returns the measured 63.2 % time, the speed change Td causes and the
    largest |Va| of the step response (before the load)."""
    rate = (F + K * Kp) / J
    t1 = 20.0 / rate
    rhs = lambda t, w: [(K * Kp * (Omega_d - w[0]) - F * w[0] + (Td if t >= t1 else 0.0)) / J]    # noqa: E731
    first = solve_ivp(rhs, (0.0, t1), [0.0], method="LSODA", rtol=1e-9, atol=1e-12, dense_output=True)
    settled = first.y[0, -1]
    second = solve_ivp(rhs, (t1, 2.0 * t1), [settled], method="LSODA", rtol=1e-9, atol=1e-12)
    rise = brentq(lambda t: first.sol(t)[0] - (1.0 - np.exp(-1.0)) * settled, 0.0, t1, xtol=1e-14 * t1)
    return rise, abs(second.y[0, -1] - settled), float(np.max(np.abs(Kp * (Omega_d - first.y[0]))))


def smallest_gain(J, F, K, tau_max, Td, max_drop):
    """The smallest Kp whose closed speed loop (the package's plant) has tau <= tau_max and drops by <= max_drop
    under Td: each requirement's gain found by root finding on the package's pole and steady speed."""
    plant = _plant(J, F, K)
    tau = lambda Kp: -1.0 / plant.closed_loop_speed_tf(Kp).poles().real[0] - tau_max                 # noqa: E731
    drop = lambda Kp: abs(plant.steady_state_speed(Omega_d=0.0, Kp=Kp, Td=Td)) - max_drop           # noqa: E731
    top = 1e3 * (J / tau_max + abs(Td) / max_drop) / K
    return max(brentq(spec, 1e-12 * top, top, xtol=1e-14, rtol=1e-12) for spec in (tau, drop))


def check_speed_loop(speed_loop_gain, J, F, K, tau_max, Td, max_drop, Omega_d, V_max, rtol=1e-3, margin=0.02):
    """The answer's Kp meets tau <= tau_max, a drop <= max_drop under Td and |Va| <= V_max in a simulation, and
    a gain ``margin`` smaller misses one of the two specifications; None exactly when no P gain meets all three."""
    where = (f"(J={J:.3g} kg·m², F={F:.3g} N·m·s/rad, K={K:.3g} N·m/V, tau_max={tau_max:.4g} s, Td={Td:.3g} N·m, "
             f"max_drop={max_drop:.4g} rad/s, Omega_d={Omega_d:.4g} rad/s, V_max={V_max:.3g} V)")
    Kp = speed_loop_gain(J, F, K, tau_max, Td, max_drop, Omega_d, V_max)
    feasible = smallest_gain(J, F, K, tau_max, Td, max_drop) * abs(Omega_d) <= V_max
    if Kp is None:
        assert not feasible, f"you returned None, but a P gain meets both specifications within the supply {where}"
        return
    assert np.ndim(Kp) == 0 and np.isfinite(Kp) and Kp > 0, \
        f"speed_loop_gain must return one positive gain or None, got {Kp!r} {where}"
    Kp = float(Kp)
    rise, drop, volts = speed_loop_run(J, F, K, Kp, Omega_d, Td)
    assert rise <= tau_max * (1 + rtol), \
        f"with your Kp={Kp:.4g} V·s/rad the speed reaches 63.2 % after {rise:.4g} s, later than tau_max {where}"
    assert drop <= max_drop * (1 + rtol), f"with your Kp={Kp:.4g} V·s/rad the load changes the speed by {drop:.4g} " \
                                          f"rad/s, more than max_drop {where}"
    assert volts <= V_max * (1 + rtol), \
        f"your Kp={Kp:.4g} V·s/rad asks for {volts:.4g} V at the step, more than V_max {where}"
    softer = speed_loop_run(J, F, K, Kp / (1 + margin), Omega_d, Td)
    assert softer[0] > tau_max or softer[1] > max_drop, (
        f"Kp / {1 + margin:g} = {Kp / (1 + margin):.4g} V·s/rad still meets both specifications (63.2 % after "
        f"{softer[0]:.4g} s, speed change {softer[1]:.4g} rad/s): your gain is not the smallest {where}")


def reference_wn_zeta(J, F, K, Kp):
    """w_n and zeta read off the package's closed-loop denominator a2 s^2 + a1 s + a0."""
    a2, a1, a0 = _plant(J, F, K).closed_loop_position_tf(Kp).den[0][0]
    wn = np.sqrt(a0 / a2)
    return wn, a1 / a2 / (2.0 * wn)


def reference_zoh(A, B, Ts):
    """(Ad, Bd) of python-control's zero-order-hold discretisation."""
    d = control.c2d(control.ss(A, B, np.eye(A.shape[0]), 0.0), Ts, "zoh")
    return d.A, d.B


def motor_cases(motors, periods):
    """(A, B, Ts) argument sets of the motors' state-space models."""
    return [(m.state_space().A, m.state_space().B, Ts) for m, Ts in zip(motors, periods)]


def speed_current_block(m):
    """States (omega, i_a) of the motor's state matrix: the integrator theta dropped."""
    return m.state_space().A[1:, 1:]


def check_euler(euler_step_limit, m, margin=0.01):
    """I + A Ts is stable just below the answer's Ts* and unstable just above."""
    A = speed_current_block(m)
    Ts = euler_step_limit(A.copy())

    def euler_stable(step):
        radius = max(abs(np.linalg.eigvals(np.eye(2) + A * step)))
        return radius < 1, f"spectral radius of I + A Ts {radius:.5f}"

    check_threshold(Ts, euler_stable, margin=margin, label="Euler step limit Ts*", units="s", below="stable",
                    above="unstable", where=f"for La={m.La:.3g} H, Ra={m.Ra:.3g} ohm, J={m.J:.3g} kg·m²")


def loop_damping(m, Kp):
    """The smallest damping ratio of the package's closed P speed loop."""
    _, zetas, _ = control.damp(m.closed_loop_speed_tf(Kp), doprint=False)
    return float(np.min(zetas))


def check_damping(kp_for_damping, m, zeta, rtol=1e-4):
    """The closed speed loop with the answer's Kp has damping ratio zeta."""
    Kp = kp_for_damping(m.Jm, m.fm, m.Jl, m.fl, m.n, m.Kt, m.Kg, m.Ra, m.La, zeta)
    assert np.ndim(Kp) == 0 and Kp > 0, f"kp_for_damping must return one positive number, got {Kp!r}"
    check_value(loop_damping(m, float(Kp)), zeta, rtol=rtol,
                label=f"damping ratio of the speed loop with your Kp={float(Kp):.4g} V·s/rad (La={m.La:.3g} H)")
