"""tsidedu.response against python-control simulations and closed forms (Module 7, lecture 2)."""
import doctest

import control
import numpy as np
import pytest

from tsidedu import response
from tsidedu.response import (
    overshoot,
    pd_gains,
    peak_time,
    rise_time,
    settling_time,
    step_metrics,
    step_response,
    zeta_from_overshoot,
)

ZETAS = [0.2, 0.5, 0.7, 1.0, 2.0]
WNS = [1.0, 5.0]
N = 100_001  # samples of the simulated step: time tolerances below are 2 dt


def second_order(zeta, wn):
    return control.tf([wn**2], [1.0, 2.0 * zeta * wn, wn**2])


def simulated_step(zeta, wn):
    """control.step_response on a grid twice as long as the exact 2 % settling time."""
    t = np.linspace(0.0, 2.0 * settling_time(zeta, wn, exact=True), N)
    return t, control.step_response(second_order(zeta, wn), t).outputs


def test_doctests():
    assert doctest.testmod(response, raise_on_error=False).failed == 0


@pytest.mark.parametrize("wn", WNS)
@pytest.mark.parametrize("zeta", ZETAS)
def test_formulas_match_step_info_of_simulation(zeta, wn):
    t, y = simulated_step(zeta, wn)
    info = control.step_info(y, timepts=t, final_output=1.0)
    dt = t[1] - t[0]
    # step_info reports grid times (first sample past each crossing): within 2 dt
    assert info["Overshoot"] == pytest.approx(100.0 * overshoot(zeta), abs=1e-4)
    assert info["RiseTime"] == pytest.approx(rise_time(zeta, wn), abs=2 * dt)
    assert info["SettlingTime"] == pytest.approx(settling_time(zeta, wn, exact=True), abs=2 * dt)
    if zeta < 1.0:
        assert info["PeakTime"] == pytest.approx(peak_time(zeta, wn), abs=2 * dt)
    else:
        assert peak_time(zeta, wn) == np.inf


@pytest.mark.parametrize("tol", [0.02, 0.05])
def test_settling_time_other_threshold_matches_step_info(tol):
    t, y = simulated_step(0.3, 2.0)
    info = control.step_info(y, timepts=t, final_output=1.0, SettlingTimeThreshold=tol)
    assert info["SettlingTime"] == pytest.approx(settling_time(0.3, 2.0, tol, exact=True),
                                                 abs=2 * (t[1] - t[0]))


@pytest.mark.parametrize("zeta", [0.9999, 0.99999, 0.999992, 0.999995, 0.9999999, 1.0 - 1e-12])
def test_exact_settling_time_just_below_critical_damping(zeta):
    """The overshoot underflows near zeta = 1 (exp(-zeta pi / sqrt(1 - zeta^2)) = 0 for 1 - zeta < 8e-6):
    the settling time is then the rise's, equal to step_info's on a simulation and close to zeta = 1's."""
    wn = 2.0
    t = np.linspace(0.0, 2.0 * settling_time(1.0, wn, exact=True), N)
    info = control.step_info(control.step_response(second_order(zeta, wn), t).outputs, timepts=t, final_output=1.0)
    got = settling_time(zeta, wn, exact=True)
    assert got > 0.0
    assert info["SettlingTime"] == pytest.approx(got, abs=2 * (t[1] - t[0]))
    assert got == pytest.approx(settling_time(1.0, wn, exact=True), rel=1e-2)


def test_step_metrics_is_step_info():
    t, y = simulated_step(0.4, 3.0)
    for kw in ({}, {"yfinal": 1.0, "SettlingTimeThreshold": 0.05, "RiseTimeLimits": (0.05, 0.95)}):
        ref = control.step_info(y, T=t, **kw)
        got = step_metrics(t, y, **kw)
        assert got.keys() == ref.keys()
        assert got == pytest.approx(ref, rel=1e-15)


@pytest.mark.parametrize("zeta", [0.0, 0.2, 0.5, 0.7, 1.0, 1.0 + 1e-9, 2.0, 10.0])
def test_step_response_matches_control(zeta):
    t = np.linspace(0.0, 30.0, 3001)
    ref = control.step_response(second_order(zeta, 2.0), t).outputs
    np.testing.assert_allclose(step_response(zeta, 2.0, t), ref, atol=1e-9)


def test_overshoot_and_zeta_from_overshoot_invert():
    zeta = np.linspace(0.01, 0.99, 50)
    np.testing.assert_allclose(zeta_from_overshoot(overshoot(zeta)), zeta, rtol=1e-12)
    Mp = np.array([1e-6, 0.05, 0.3, 0.9])
    np.testing.assert_allclose(overshoot(zeta_from_overshoot(Mp)), Mp, rtol=1e-12)


def test_overshoot_values():
    # slide: e^{-zeta pi / sqrt(1 - zeta^2)}; zeta = 0 -> 100 %, zeta >= 1 -> no overshoot
    assert overshoot(0.5) == pytest.approx(np.exp(-np.pi * 0.5 / np.sqrt(0.75)))
    np.testing.assert_array_equal(overshoot([0.0, 1.0, 3.0]), [1.0, 0.0, 0.0])


def test_settling_approximation_within_half_period_of_exact():
    # last peak above tol lies at k pi/w_d <= -ln(tol)/(zeta w_n) < (k+1) pi/w_d
    zeta = np.linspace(0.02, 0.95, 40)
    wn = 3.0
    for tol in (0.02, 0.05):
        gap = np.abs(settling_time(zeta, wn, tol, exact=True) - settling_time(zeta, wn, tol))
        assert np.all(gap < peak_time(zeta, wn))


@pytest.mark.parametrize("tol, slide", [(0.02, 4.0), (0.05, 3.0)])
def test_slide_settling_rule_for_small_damping(tol, slide):
    # t_s ~ 4/(zeta w_n) (2 %), 3/(zeta w_n) (5 %). Exact is within pi/w_d of -ln(tol)/(zeta w_n),
    # so |slide/(zeta w_n) - exact| / (slide/(zeta w_n)) <= (pi zeta/sqrt(1-zeta^2) + |slide + ln tol|)/slide
    # (-> 1-2 % as zeta -> 0; about 10 % at zeta = 0.1 for 2 %)
    zeta = np.linspace(0.01, 0.3, 30)
    approx = slide / (zeta * 2.0)
    bound = (np.pi * zeta / np.sqrt(1 - zeta**2) + abs(slide + np.log(tol))) / slide
    assert np.all(np.abs(approx - settling_time(zeta, 2.0, tol, exact=True)) / approx <= bound)
    assert abs(approx[0] / settling_time(0.01, 2.0, tol, exact=True) - 1) < 0.03


def test_rise_time_0_100_closed_form():
    zeta = np.array([0.0, 0.3, 0.6, 0.9])
    wd = 2.0 * np.sqrt(1.0 - zeta**2)
    np.testing.assert_allclose(rise_time(zeta, 2.0, limits=(0, 1)), (np.pi - np.arccos(zeta)) / wd,
                               rtol=1e-10)
    np.testing.assert_array_equal(rise_time([1.0, 2.0], 2.0, limits=(0, 1)), [np.inf, np.inf])


def test_vectorised_over_zeta_and_wn():
    zeta, wn = np.array([0.3, 0.8, 1.5]), np.array([[1.0], [4.0]])
    for f in (peak_time, settling_time, rise_time):
        got = f(zeta, wn)
        assert got.shape == (2, 3)
        assert got[1, 2] == f(1.5, 4.0)
    assert settling_time(zeta, wn, exact=True)[0, 1] == settling_time(0.8, 1.0, exact=True)


@pytest.mark.parametrize("wn, zeta, J, K, F", [(4.0, 1.0, 1.0, 1.0, 0.0), (10.0, 0.7, 0.3, 2.0, 0.5),
                                               (2.0, 0.2, 1.0, 1.0, 1.0)])
def test_pd_gains_place_the_poles(wn, zeta, J, K, F):
    Kp, Kd = pd_gains(wn, zeta, J=J, K=K, F=F)
    plant = control.tf([K], [J, F, 0.0])                   # K / (J s^2 + F s)
    inner = control.feedback(plant, control.tf([Kd, 0.0], [1.0]))   # u = ... - Kd thd
    wn_cl, zeta_cl, _ = control.damp(control.feedback(Kp * inner, 1), doprint=False)
    np.testing.assert_allclose(wn_cl, wn, rtol=1e-10)
    np.testing.assert_allclose(zeta_cl, zeta, rtol=1e-10)


def test_pd_gains_slide_critical_damping():
    Kp, Kd = pd_gains(wn=np.array([1.0, 3.0]), zeta=1.0)   # slide: Kv = 2 sqrt(Kp)
    np.testing.assert_allclose(Kd, 2.0 * np.sqrt(Kp))


@pytest.mark.parametrize("call, name", [
    (lambda: overshoot(-0.1), "zeta"),
    (lambda: overshoot("a"), "zeta"),
    (lambda: zeta_from_overshoot(0.0), "Mp"),
    (lambda: zeta_from_overshoot(1.0), "Mp"),
    (lambda: peak_time(0.5, 0.0), "wn"),
    (lambda: settling_time(-1.0, 1.0), "zeta"),
    (lambda: settling_time(0.5, 1.0, tol=0.0), "tol"),
    (lambda: rise_time(0.5, -1.0), "wn"),
    (lambda: rise_time(0.5, 1.0, limits=(0.9, 0.1)), "limits"),
    (lambda: step_response(0.5, 1.0, [0.0, 2.0, 1.0]), "t"),
    (lambda: step_response(0.5, 1.0, [-1.0, 1.0]), "t"),
    (lambda: pd_gains(0.0, 0.5), "wn"),
    (lambda: pd_gains(1.0, 0.5, J=-1.0), "J"),
    (lambda: step_metrics([0.0, 1.0, 1.0], [0.0, 1.0, 1.0]), "t"),
    (lambda: step_metrics([0.0, 1.0, 2.0], [0.0, 1.0]), "y"),
    (lambda: step_metrics([0.0, 1.0], [0.0, 1.0], RiseTimeLimits=(0.9, 0.1)), "RiseTimeLimits"),
    (lambda: step_metrics([0.0, 1.0], [0.0, 1.0], SettlingTimeThreshold=2.0), "SettlingTimeThreshold"),
])
def test_bad_input_names_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        call()
