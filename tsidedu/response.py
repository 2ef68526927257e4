"""Step response of the standard second-order system (Module 7, lecture 2; MEE5114 Lecture 12).

``G(s) = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)`` is the closed loop of a link under
proportional position control (Module 7: ``w_n^2 = K Kp / J``, ``2 zeta w_n = F / J``).
Poles ``s_12 = -zeta w_n +- w_n sqrt(zeta^2 - 1)``; ``0 <= zeta < 1`` under-damped,
``zeta = 1`` critically damped, ``zeta > 1`` over-damped.

Scalar inputs give floats; array inputs broadcast and give arrays. Overshoots are
fractions here (``control.step_info`` reports ``Overshoot`` in percent).
"""
from __future__ import annotations

import control
import numpy as np
from scipy.optimize import brentq

from ._checks import as_finite_scalar, as_fraction, as_positive, as_vector

__all__ = ["overshoot", "zeta_from_overshoot", "peak_time", "settling_time", "rise_time",
           "step_response", "pd_gains", "step_metrics"]


def _as_array(x, name, strict):
    """``x`` as a finite float array with entries > 0 (``strict``) or >= 0."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or an array of numbers, got {x!r}") from exc
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0 if strict else a < 0.0):
        raise ValueError(f"{name} must be finite and {'> 0' if strict else '>= 0'}, got {a}")
    return a


def _zeta_wn(zeta, wn):
    """``zeta`` >= 0 and ``wn`` > 0 as arrays broadcast against each other."""
    zeta, wn = _as_array(zeta, "zeta", strict=False), _as_array(wn, "wn", strict=True)
    try:
        return np.broadcast_arrays(zeta, wn)
    except ValueError:
        raise ValueError(f"zeta and wn must be scalars or broadcast against each other, got shapes "
                         f"{zeta.shape} and {wn.shape}") from None


def _out(a):
    """A float for a 0-d result, the array otherwise."""
    a = np.asarray(a, dtype=float)
    return float(a) if a.ndim == 0 else a


def _as_time(t, min_size=1):
    t = as_vector(t, "t")
    if t.size < min_size or np.any(np.diff(t) <= 0.0):
        raise ValueError(f"t must be strictly increasing with at least {min_size} entries, got {t}")
    return t


def _as_limits(limits, name):
    try:
        lo, hi = (float(v) for v in limits)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a pair (low, high), got {limits!r}") from exc
    if not 0.0 <= lo < hi <= 1.0:
        raise ValueError(f"{name} must satisfy 0 <= low < high <= 1, got {limits!r}")
    return lo, hi


def overshoot(zeta):
    """Peak overshoot (fraction of the final value) ``e^{-zeta pi / sqrt(1 - zeta^2)}``, 0 for zeta >= 1.

    Module 7, lecture 2, "Peak overshoot is e^{-(xi/sqrt(1-xi^2)) pi}" (MEE5114 Lecture 12: percent
    overshoot ``100 e^{-zeta pi / sqrt(1 - zeta^2)}``).

    >>> round(overshoot(0.5), 4)
    0.163
    >>> overshoot([0.0, 1.0, 2.0])
    array([1., 0., 0.])
    """
    zeta = _as_array(zeta, "zeta", strict=False)
    with np.errstate(divide="ignore", invalid="ignore"):  # zeta >= 1 is masked below
        Mp = np.exp(-np.pi * zeta / np.sqrt(1.0 - zeta**2))
    return _out(np.where(zeta < 1.0, Mp, 0.0))


def zeta_from_overshoot(Mp):
    """Damping ratio giving the overshoot ``Mp`` in (0, 1): ``-ln Mp / sqrt(pi^2 + ln^2 Mp)``.

    Inverse of :func:`overshoot` (Module 7, lecture 2, peak overshoot formula solved for zeta).

    >>> round(zeta_from_overshoot(0.163), 3)
    0.5
    """
    Mp = _as_array(Mp, "Mp", strict=True)
    if np.any(Mp >= 1.0):
        raise ValueError(f"Mp must be in (0, 1), got {Mp}")
    lnM = np.log(Mp)
    return _out(-lnM / np.sqrt(np.pi**2 + lnM**2))


def peak_time(zeta, wn):
    """Time of the first (largest) peak ``t_p = pi / (w_n sqrt(1 - zeta^2))``; inf for zeta >= 1.

    MEE5114 Lecture 12, "Peak time T_p = pi / (w_n sqrt(1 - xi^2)) = pi / w_d".

    >>> round(peak_time(0.6, 1.0), 4)            # pi / 0.8
    3.927
    """
    zeta, wn = _zeta_wn(zeta, wn)
    wd = wn * np.sqrt(np.clip(1.0 - zeta**2, 0.0, None))
    with np.errstate(divide="ignore"):
        return _out(np.where(zeta < 1.0, np.pi / wd, np.inf))


def _decay_rate(zeta, wn):
    """Decay rate of the slowest mode: ``zeta w_n`` (zeta <= 1), ``w_n (zeta - sqrt(zeta^2 - 1))``."""
    slow = 1.0 / (zeta + np.sqrt(np.clip(zeta**2 - 1.0, 0.0, None)))  # = zeta - sqrt(zeta^2-1)
    return wn * np.where(zeta < 1.0, zeta, slow)


def step_response(zeta, wn, t):
    """Unit step response of ``w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)`` in closed form (Module 7).

    With ``w_d = w_n sqrt(1 - zeta^2)`` and poles ``s_1, s_2``:

    * ``zeta < 1``: ``1 - e^{-zeta w_n t} (cos w_d t + zeta / sqrt(1 - zeta^2) sin w_d t)``
    * ``zeta = 1``: ``1 - e^{-w_n t} (1 + w_n t)``
    * ``zeta > 1``: ``1 - (s_2 e^{s_1 t} - s_1 e^{s_2 t}) / (s_2 - s_1)`` (sum of two exponentials)

    ``zeta``, ``wn`` scalars; ``t`` strictly increasing, >= 0 (a single time is fine).

    >>> step_response(1.0, 1.0, [0.0, 1.0]).round(4)      # 1 - 2/e at t = 1
    array([0.    , 0.2642])
    """
    zeta = as_positive(zeta, "zeta", strict=False)
    wn = as_positive(wn, "wn")
    t = _as_time(t)
    if t[0] < 0.0:
        raise ValueError(f"t must be >= 0, got t[0] = {t[0]}")
    return _step(zeta, wn, t)


def _step(zeta, wn, t):
    """:func:`step_response` without input checks (used inside the root finders)."""
    if zeta < 1.0:
        r = np.sqrt(1.0 - zeta**2)
        wd = wn * r
        return 1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / r * np.sin(wd * t))
    if zeta == 1.0:
        return 1.0 - np.exp(-wn * t) * (1.0 + wn * t)
    s1, s2 = -wn * (zeta - np.sqrt(zeta**2 - 1.0)), -wn * (zeta + np.sqrt(zeta**2 - 1.0))
    return 1.0 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)


def _crossing(zeta, wn, level):
    """First time the step response reaches ``level`` in [0, 1]; inf if it never does."""
    if level == 0.0:
        return 0.0
    if zeta < 1.0:  # y rises monotonically up to the first peak 1 + overshoot >= 1
        hi = np.pi / (wn * np.sqrt(1.0 - zeta**2))
    elif level >= 1.0:  # monotone approach to 1 from below
        return np.inf
    else:
        hi = 1.0 / _decay_rate(zeta, wn)
        while _step(zeta, wn, hi) < level:
            hi *= 2.0
    return brentq(lambda s: _step(zeta, wn, s) - level, 0.0, hi, xtol=1e-14)


def _settling_exact(zeta, wn, tol):
    """Last time ``|y - 1| = tol`` (see :func:`settling_time`)."""
    if zeta == 0.0:
        return np.inf
    if zeta >= 1.0:  # y increases monotonically to 1
        return _crossing(zeta, wn, 1.0 - tol)
    # Extrema of y - 1 at t_k = k pi / w_d with |y - 1| = Mp^k: find the last k with Mp^k > tol,
    # then |y - 1| decreases from Mp^k to 0 on [t_k, ((k+1) pi - acos zeta) / w_d].  An overshoot
    # below tol (k = 0: the rise settles it) may underflow to 0 near zeta = 1 (log Mp = -inf).
    wd = wn * np.sqrt(1.0 - zeta**2)
    with np.errstate(divide="ignore"):
        k = max(np.ceil(np.log(tol) / np.log(overshoot(zeta))) - 1.0, 0.0)
    lo, hi = k * np.pi / wd, ((k + 1.0) * np.pi - np.arccos(zeta)) / wd
    return brentq(lambda s: abs(_step(zeta, wn, s) - 1.0) - tol, lo, hi, xtol=1e-14)


def settling_time(zeta, wn, tol=0.02, exact=False):
    """Time after which the unit step response stays within ``1 +- tol``.

    ``exact=False``: envelope approximation ``-ln(tol) / sigma``, ``sigma`` the decay rate of
    the slowest pole (``zeta w_n`` for zeta <= 1, ``w_n (zeta - sqrt(zeta^2 - 1))`` above).
    ``-ln 0.02 = 3.91`` and ``-ln 0.05 = 3.00``: the slides' ``t_s ~ 4/(zeta w_n)`` (2 %) and
    ``3/(zeta w_n)`` (5 %) (Module 7, lecture 2; MEE5114 Lecture 12). For zeta < 1 it is within a half
    period ``pi / w_d`` of the exact value.

    ``exact=True``: the last time ``|y(t) - 1| = tol``, by root finding on the analytic step
    response (valid for every zeta >= 0; this is what ``control.step_info`` samples).
    ``zeta = 0`` never settles: inf.

    >>> round(settling_time(0.5, 2.0), 3)                 # 3.91 / (0.5 * 2)
    3.912
    >>> round(settling_time(0.5, 2.0, exact=True), 3)
    4.038
    """
    zeta, wn = _zeta_wn(zeta, wn)
    tol = as_fraction(tol, "tol")
    if exact:
        return _out(np.vectorize(_settling_exact, otypes=[float])(zeta, wn, tol))
    with np.errstate(divide="ignore"):
        return _out(-np.log(tol) / _decay_rate(zeta, wn))


def rise_time(zeta, wn, limits=(0.1, 0.9)):
    """Time for the step response to go from ``limits[0]`` to ``limits[1]`` of the final value.

    First crossings of ``y(t) = limits[i]`` found by root finding on the analytic step response
    (Module 7, lecture 2; same definition as ``control.step_info(..., RiseTimeLimits=limits)``).
    ``limits=(0, 1)`` is the 0-100 % rise time of under-damped systems, ``(pi - acos zeta) / w_d``;
    for zeta >= 1 the response never reaches 1 and it returns inf.

    >>> round(rise_time(0.5, 1.0, limits=(0.0, 1.0)), 4)   # (pi - pi/3) / (sqrt(3)/2)
    2.4184
    >>> rise_time(1.0, 1.0, limits=(0.0, 1.0))
    inf
    """
    zeta, wn = _zeta_wn(zeta, wn)
    lo, hi = _as_limits(limits, "limits")
    crossing = np.vectorize(_crossing, otypes=[float])
    return _out(crossing(zeta, wn, hi) - crossing(zeta, wn, lo))


def pd_gains(wn, zeta, J=1.0, K=1.0, F=0.0):
    """PD gains placing the closed-loop poles of ``J thdd + F thd = K u``, ``u = Kp e - Kd thd``.

    Closed loop ``J s^2 + (F + K Kd) s + K Kp``, so ``w_n^2 = K Kp / J`` and
    ``2 zeta w_n = (F + K Kd) / J`` (Module 7, lecture 2, PD control):
    ``Kp = J w_n^2 / K``, ``Kd = (2 zeta w_n J - F) / K`` (``Kd < 0`` if ``F`` already damps
    more than asked). With ``J = K = 1``, ``F = 0`` and zeta = 1: the slide's K_v = 2 sqrt(Kp), our ``Kd``.

    >>> pd_gains(wn=4.0, zeta=1.0)
    (16.0, 8.0)
    """
    zeta_b, wn_b = _zeta_wn(zeta, wn)
    wn = _as_array(wn, "wn", True)
    J, K = as_positive(J, "J"), as_positive(K, "K")
    F = as_positive(F, "F", strict=False)
    return _out(J * wn**2 / K), _out((2.0 * zeta_b * wn_b * J - F) / K)


def step_metrics(t, y, yfinal=None, SettlingTimeThreshold=0.02, RiseTimeLimits=(0.1, 0.9)):
    """Step-response characteristics of sampled data: ``control.step_info(y, timepts=t, ...)``.

    Same keys as ``control.step_info``: ``RiseTime``, ``SettlingTime``, ``SettlingMin``,
    ``SettlingMax``, ``Overshoot`` and ``Undershoot`` (percent), ``Peak``, ``PeakTime``,
    ``SteadyStateValue``; ``yfinal`` defaults to ``y[-1]``. Times are grid values (resolution
    ``dt``); compare with :func:`overshoot`, :func:`peak_time`, :func:`rise_time`,
    :func:`settling_time` (Module 7, lecture 2).

    >>> t = np.linspace(0.0, 20.0, 20001)
    >>> m = step_metrics(t, step_response(0.5, 1.0, t), yfinal=1.0)
    >>> round(m["Overshoot"], 2), round(m["PeakTime"], 3)   # 100 * 0.163, pi / 0.866
    (16.3, 3.628)
    """
    t = _as_time(t, min_size=2)
    y = as_vector(y, "y")
    if y.shape != t.shape:
        raise ValueError(f"y must have one entry per time in t ({t.size}), got {y.size}")
    if yfinal is not None:
        yfinal = as_finite_scalar(yfinal, "yfinal")
    return control.step_info(
        y, timepts=t, final_output=yfinal,
        SettlingTimeThreshold=as_fraction(SettlingTimeThreshold, "SettlingTimeThreshold"),
        RiseTimeLimits=_as_limits(RiseTimeLimits, "RiseTimeLimits"))
