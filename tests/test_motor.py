"""tsidedu.motor: single link + DC motor of Module 7, lecture 2, against hand calculations."""
import dataclasses
import doctest

import control
import numpy as np
import pytest
from scipy.linalg import expm

from tsidedu import motor
from tsidedu.motor import DCMotorLink

# Worked number set (motor side, n = theta_l / theta_m = 0.01):
#   J = Jm + n^2 Jl = 2e-4 + 1e-4 * 1.0           = 3.0e-4 kg m^2
#   f = fm + n^2 fl = 1e-4 + 1e-4 * 0.5           = 1.5e-4 N m s
#   F = f + Kt Kg / Ra = 1.5e-4 + 0.05 * 0.05 / 2  = 1.4e-3 N m s
#   K = Kt / Ra = 0.05 / 2                         = 0.025 N m / V
#   K0 = K / F = 17.857 rad/s/V, tau_m = J / F = 0.21429 s
PARAMS = dict(Jm=2e-4, fm=1e-4, Jl=1.0, fl=0.5, n=0.01, Kt=0.05, Kg=0.05, Ra=2.0)
J, f, F, K = 3.0e-4, 1.5e-4, 1.4e-3, 0.025
LA = 2e-3  # tau_e = La / Ra = 1 ms << tau_m


@pytest.fixture
def m():
    return DCMotorLink(**PARAMS)


@pytest.fixture
def mL():
    return DCMotorLink(**PARAMS, La=LA)


def test_doctests():
    assert doctest.testmod(motor, raise_on_error=False).failed == 0


def test_eq8_coefficients(m):
    assert (m.J, m.f, m.F, m.K) == pytest.approx((J, f, F, K), rel=1e-12)
    assert m.K0 == pytest.approx(K / F)
    assert m.disturbance_torque(3.0) == pytest.approx(0.03)          # Td = n Tl


def test_transfer_functions_dc_gain_and_time_constant(m):
    # Omega/Va = K/(Js+F): dc gain K/F, pole -F/J; Omega/Td = 1/(Js+F): dc gain 1/F
    assert m.speed_tf().dcgain() == pytest.approx(K / F)
    assert m.speed_tf().poles() == pytest.approx([-F / J])
    assert m.disturbance_tf().dcgain() == pytest.approx(1.0 / F)
    # theta/Va = K/(s(Js+F)): poles 0 and -F/J, velocity constant lim s G = K/F
    assert sorted(m.position_tf().poles().real) == pytest.approx([-F / J, 0.0])
    assert (control.tf([1.0, 0.0], [1.0]) * m.position_tf()).minreal().dcgain() == pytest.approx(K / F)


def test_inductance_keeps_dc_gains_and_adds_fast_pole(mL):
    # (Js + f)(tau_e s + 1) + Kt Kg/Ra: Vieta -> product of poles F/(J tau_e), sum -(1/tau_e + f/J)
    tau_e = LA / PARAMS["Ra"]
    p = mL.speed_tf().poles()
    assert np.prod(p).real == pytest.approx(F / (J * tau_e))
    assert np.sum(p).real == pytest.approx(-(1 / tau_e + f / J))
    assert mL.speed_tf().dcgain() == pytest.approx(K / F)
    assert mL.disturbance_tf().dcgain() == pytest.approx(1.0 / F)


@pytest.mark.parametrize("La", [0.0, LA])
def test_transfer_functions_agree_with_state_space(La):
    m = DCMotorLink(**PARAMS, La=La)
    w = np.logspace(-1, 4, 30)
    G = control.ss2tf(m.state_space())          # outputs (theta, omega), inputs (Va, Td)
    for (i, j), tf in {(1, 0): m.speed_tf(), (1, 1): m.disturbance_tf(), (0, 0): m.position_tf()}.items():
        np.testing.assert_allclose(G[i, j](1j * w), tf(1j * w), rtol=1e-8)


def test_state_space_with_vanishing_inductance_approaches_la0(m):
    w = np.logspace(-1, 2, 20)
    t = np.linspace(0.0, 1.0, 1001)
    ref = m.state_space()
    ref_step = control.step_response(ref, t, input_indices=[0]).outputs[1, 0]
    errs = []
    for La in (1e-3, 1e-4, 1e-5):
        sys = DCMotorLink(**PARAMS, La=La).state_space()
        assert sys.nstates == 3 and ref.nstates == 2
        fr_err = np.abs(sys(1j * w)[1, 0] - ref(1j * w)[1, 0]) / np.abs(ref(1j * w)[1, 0])
        step = control.step_response(sys, t, input_indices=[0]).outputs[1, 0]
        errs.append((fr_err.max(), np.abs(step - ref_step).max() / ref_step[-1]))
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) < 0)     # monotone in La
    assert np.all(errs[-1] < 1e-3)               # error ~ tau_e / tau_m = 2.3e-5 at La = 1e-5


@pytest.mark.parametrize("La", [0.0, LA])
def test_zoh_discretisation_matches_augmented_expm(La):
    m, Ts = DCMotorLink(**PARAMS, La=La), 1e-3
    sys, d = m.state_space(), m.discretize(Ts)
    nx, nu = sys.nstates, sys.ninputs
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:] = sys.A, sys.B
    E = expm(M * Ts)
    assert d.dt == Ts
    np.testing.assert_allclose(d.A, E[:nx, :nx], atol=1e-10, rtol=0)
    np.testing.assert_allclose(d.B, E[:nx, nx:], atol=1e-10, rtol=0)
    np.testing.assert_array_equal(d.C, sys.C)


def test_zoh_step_equals_continuous_step_at_samples(m):
    # a step is held exactly by a ZOH: discrete and continuous responses coincide at kTs
    Ts, k = 5e-3, np.arange(200)
    yd = control.step_response(m.discretize(Ts), k * Ts, input_indices=[0]).outputs[1, 0]
    yc = control.step_response(m.state_space(), k * Ts, input_indices=[0]).outputs[1, 0]
    np.testing.assert_allclose(yd, yc, atol=1e-9)


@pytest.mark.parametrize("La", [0.0, LA])
def test_simulate_step_voltage_reaches_dc_gain(La):
    m, Va, Td = DCMotorLink(**PARAMS, La=La), 6.0, -2e-3
    t = np.linspace(0.0, 20 * J / F, 4001)          # 20 mechanical time constants
    r = m.simulate(t, Va=Va)
    assert r.omega[-1] == pytest.approx(K / F * Va, rel=1e-6)
    # first-order rise: Omega(tau_m) = (1 - 1/e) K0 Va (La = 0; La > 0 lags by ~tau_e)
    i = np.searchsorted(t, J / F)
    assert r.omega[i] == pytest.approx((1 - np.exp(-1)) * K / F * Va, rel=2e-2 if La else 1e-3)
    # steady current balances friction: Kt i = f Omega; theta grows with slope Omega
    assert r.current[-1] == pytest.approx(f * r.omega[-1] / PARAMS["Kt"], rel=1e-5)
    assert np.gradient(r.theta, t)[-1] == pytest.approx(r.omega[-1], rel=1e-6)
    # disturbance alone: Omega -> Td / F
    assert m.simulate(t, Va=0.0, Td=Td).omega[-1] == pytest.approx(Td / F, rel=1e-6)


def test_simulate_initial_state_decays(m):
    t = np.linspace(0.0, 0.5, 501)
    r = m.simulate(t, Va=np.zeros_like(t), x0=[0.1, 2.0])
    np.testing.assert_allclose(r.omega, 2.0 * np.exp(-F / J * t), rtol=1e-6)
    assert r.theta[0] == 0.1


def test_closed_loop_speed_tf_and_steady_state(m):
    Kp = 2.0
    T = m.closed_loop_speed_tf(Kp)            # slide: (K Kp / J) / (s + (F + K Kp) / J)
    assert T.poles().real == pytest.approx([-(F + K * Kp) / J])
    K0 = K / F
    assert T.dcgain() == pytest.approx(K0 * Kp / (1 + K0 * Kp))
    # Omega = K0 Kp/(1 + K0 Kp) Omega_d + K0/(1 + K0 Kp) Td/K, against the closed loop of python-control
    Od, Td = 3.0, 1e-3
    dist = m.disturbance_tf() * control.feedback(1, Kp * m.speed_tf())   # G_d / (1 + Kp G_v)
    assert m.steady_state_speed(Od, Kp, Td) == pytest.approx(T.dcgain() * Od + dist.dcgain() * Td)
    # open loop Va = Kp Omega_d
    open_loop = (Kp * m.speed_tf()).dcgain() * Od + m.disturbance_tf().dcgain() * Td
    assert m.steady_state_speed(Od, Kp, Td, feedback=False) == pytest.approx(open_loop)


def test_closed_loop_position_tf_is_slide_second_order(m):
    Kp = 0.5
    wn, zeta, _ = control.damp(m.closed_loop_position_tf(Kp), doprint=False)
    assert wn == pytest.approx(np.sqrt(K * Kp / J))            # w_n^2 = K Kp / J
    assert zeta == pytest.approx(F / (2 * np.sqrt(J * K * Kp)))  # zeta = F / (2 sqrt(J K Kp))
    # PD, slide: (K Kp + s K Kd) / (J s^2 + (F + K Kd) s + K Kp)
    Kd = 0.01
    ref = control.tf([K * Kd, K * Kp], [J, F + K * Kd, K * Kp])
    w = np.logspace(-1, 3, 20)
    np.testing.assert_allclose(m.closed_loop_position_tf(Kp, Kd)(1j * w), ref(1j * w), rtol=1e-10)


def test_sensitivity_is_dc_of_python_control_sensitivity(m):
    Kp = 2.0
    S = control.feedback(1, Kp * m.speed_tf())      # 1 / (1 + L(s))
    assert m.sensitivity(Kp) == pytest.approx(S.dcgain())


@pytest.mark.parametrize("change", [dict(Kt=0.05 * 1.01), dict(Ra=2.0 * 0.99), dict(fm=1.2e-4),
                                    dict(Jm=4e-4), dict(Jl=1.5)])
def test_sensitivity_predicts_closed_loop_change(m, change):
    """A finite change of K0 = K/F moves the closed-loop speed by S dK0/K0 (J does not enter)."""
    Kp, Od = 2.0, 1.0
    m2 = dataclasses.replace(m, **change)
    rel_K0 = m2.K0 / m.K0 - 1.0
    before, after = (control.dcgain(x.closed_loop_speed_tf(Kp)) * Od for x in (m, m2))
    rel_out = after / before - 1.0
    # to first order rel_out = S rel_K0; exactly S' rel_K0 with S' = 1/(1 + K0' Kp)
    assert rel_out == pytest.approx(m.sensitivity(Kp) * rel_K0, rel=2e-2, abs=1e-15)
    assert rel_out == pytest.approx(m2.sensitivity(Kp) * rel_K0, rel=1e-9, abs=1e-15)
    assert abs(rel_out) < abs(rel_K0) or rel_K0 == 0.0     # feedback reduces the change


@pytest.mark.parametrize("name, value", [("Jm", -1e-4), ("fm", -1.0), ("Jl", -1.0), ("fl", -0.1),
                                         ("n", 0.0), ("n", -0.01), ("Kt", 0.0), ("Kg", -0.05),
                                         ("Ra", 0.0), ("Ra", -1.0), ("La", -1e-3), ("Jm", np.nan)])
def test_bad_parameters_name_the_argument(name, value):
    with pytest.raises(ValueError, match=rf"^{name} "):
        DCMotorLink(**{**PARAMS, name: value})


def test_zero_inertia_rejected():
    with pytest.raises(ValueError, match="Jm and Jl"):
        DCMotorLink(**{**PARAMS, "Jm": 0.0, "Jl": 0.0})


@pytest.mark.parametrize("call, name", [
    (lambda m: m.discretize(0.0), "Ts"),
    (lambda m: m.simulate([0.0, 0.2, 0.1], Va=1.0), "t"),
    (lambda m: m.simulate([0.0, 0.1, 0.3], Va=1.0), "t"),
    (lambda m: m.simulate(np.linspace(0, 1, 5), Va=[1.0, 2.0]), "Va"),
    (lambda m: m.simulate(np.linspace(0, 1, 5), Va=1.0, Td=np.ones(4)), "Td"),
    (lambda m: m.simulate(np.linspace(0, 1, 5), Va=1.0, x0=[0, 0, 0]), "x0"),
    (lambda m: m.closed_loop_speed_tf(0.0), "Kp"),
    (lambda m: m.closed_loop_position_tf(1.0, Kd=-1.0), "Kd"),
    (lambda m: m.steady_state_speed(np.nan, 1.0), "Omega_d"),
    (lambda m: m.sensitivity(-1.0), "Kp"),
])
def test_bad_method_inputs_name_the_argument(m, call, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        call(m)
