"""The limits of the ID program as rows of quadprog's C^T a >= b, one function per kind.

Del Prete, *Joint-Space Control*, eqs. (10)-(15), with the torque eliminated (tau = M a + h)
so that every limit is linear in the acceleration a, as lecture 07 builds them:

=========  ==========================================  =====================================
kind       limit                                        row r: s f_r(a) >= s bound
=========  ==========================================  =====================================
torque     tau_min <= M a + h <= tau_max   (10)         f = M_j a + h_j
current    i_min <= k_tau (M a + h) <= i_max (11)-(12)  the torque bound i / k_tau
velocity   v_min <= v + dt a <= v_max    (13)-(14)      f = a_j, bound (v_b - v_j) / dt
position   q_min <= q + dt v + dt^2/2 a <= q_max (15)   f = a_j, bound 2 (q_b - q_j - dt v_j) / dt^2
=========  ==========================================  =====================================

s = +1 for a lower bound, -1 for an upper one.  A row's right-hand side is affine in the
state, b_r = c_r - Z_r z with z = (h, v, q) stacked: each :class:`Row` holds c_r and its
coefficients on h_j, v_j, q_j.  A lower bound equal to its upper one (a passive joint,
tau_min = tau_max = 0; a locked joint) is one equality row, never two opposite inequalities
(:mod:`tsidedu.qp`).  Torque and current bounds act on the same tau_j: per joint and side the
tighter is kept (:func:`torque_bounds`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._checks import as_bound, as_positive, as_vector

__all__ = ["BOUNDS", "Row", "Limits", "limits", "torque_bounds", "current_bounds", "torque_rows",
           "velocity_rows", "position_rows"]

#: the bounds of Del Prete, Joint-Space Control, eqs. (10)-(15)
BOUNDS = ("tau_min", "tau_max", "i_min", "i_max", "v_min", "v_max", "q_min", "q_max")


class Row(NamedTuple):
    """One limit on joint ``joint``: ``sign * f(a) >= c - z_h h_j - z_v v_j - z_q q_j``.

    ``torque``: f = M_j a + h_j (its part h_j moves to the right, z_h = sign), else f = a_j;
    ``equality``: the row holds with =; ``labels``: the bounds (names of ``BOUNDS``) it is.
    """

    labels: tuple
    joint: int
    sign: float
    torque: bool
    c: float
    z_h: float = 0.0
    z_v: float = 0.0
    z_q: float = 0.0
    equality: bool = False


class Limits(NamedTuple):
    """The checked bounds (all eight names, n-vectors, +-inf for none), ``k_tau`` and ``dt``."""

    n: int
    bounds: dict
    k_tau: np.ndarray | None
    dt: float | None

    def has(self, kind):
        lo, hi = self.bounds[f"{kind}_min"], self.bounds[f"{kind}_max"]
        return bool(np.isfinite(lo).any() or np.isfinite(hi).any())


def limits(n, bounds, k_tau=None, dt=None):
    """Check the bounds of an n-joint program (``{name: scalar, n-vector or None}``), k_tau and dt."""
    lim = {name: as_bound(bounds.get(name), name, n, name[-3:]) for name in BOUNDS}
    for kind in ("tau", "i", "v", "q"):
        lo, hi = lim[f"{kind}_min"], lim[f"{kind}_max"]
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            j = bad[0]
            raise ValueError(f"{kind}_min must be <= {kind}_max, got {kind}_min[{j}]={lo[j]} > "
                             f"{kind}_max[{j}]={hi[j]}")
    out = Limits(n, lim, None, None)
    if out.has("i"):
        if k_tau is None:
            raise ValueError("k_tau (current per torque, i = k_tau tau, Del Prete, Joint-Space Control, "
                             "eq. (11)) is required with i_min/i_max")
        k_tau = as_vector(np.full(n, k_tau) if np.ndim(k_tau) == 0 else k_tau, "k_tau", n)
        if np.any(k_tau <= 0.0):
            raise ValueError(f"k_tau must be > 0 on every joint, got {k_tau}")
    if out.has("v") or out.has("q"):
        if dt is None:
            raise ValueError("dt (the control period) is required with velocity or position limits")
        dt = as_positive(dt, "dt")
    return Limits(n, lim, k_tau if out.has("i") else None, dt)


def current_bounds(i_min, i_max, k_tau):
    """The torque bounds i_min / k_tau <= tau <= i_max / k_tau of the currents (eqs. (11)-(12))."""
    if k_tau is None:
        return i_min, i_max                  # +-inf: no bound
    return i_min / k_tau, i_max / k_tau


def torque_bounds(lim):
    """Per joint and side, the tighter of the torque and current bounds on tau_j, and its names.

    Returns ``(lo, lo_names, hi, hi_names)``; ``names[j]`` lists the bounds that equal the
    kept value (both on a tie).
    """
    b = lim.bounds
    cur_lo, cur_hi = current_bounds(b["i_min"], b["i_max"], lim.k_tau)
    out = []
    for tau, cur, side, tighter in ((b["tau_min"], cur_lo, "min", np.maximum),
                                    (b["tau_max"], cur_hi, "max", np.minimum)):
        value = tighter(tau, cur)
        names = [tuple(name for name, x in ((f"tau_{side}", tau[j]), (f"i_{side}", cur[j])) if x == value[j])
                 for j in range(tau.size)]
        out += [value, names]
    return tuple(out)


def _sided(lo, hi, lo_names, hi_names, row):
    """Rows of lo <= f_j <= hi per joint: an equality where lo == hi, else one row per finite side.

    ``row(labels, j, sign, value, equality)`` makes the row of one bound.
    """
    pin = np.isfinite(lo) & (lo == hi)
    rows = [row(lo_names[j] + hi_names[j], j, 1.0, lo[j], True) for j in np.flatnonzero(pin)]
    for sign, value, names in ((1.0, lo, lo_names), (-1.0, hi, hi_names)):
        rows += [row(names[j], j, sign, value[j], False) for j in np.flatnonzero(np.isfinite(value) & ~pin)]
    return rows


def torque_rows(lim):
    """tau_min <= M a + h <= tau_max (eq. (10)), with the current bounds folded in (eqs. (11)-(12)).

    Row: s M_j a >= s tau_b - s h_j.
    """
    lo, lo_names, hi, hi_names = torque_bounds(lim)
    return _sided(lo, hi, lo_names, hi_names,
                  lambda labels, j, s, value, eq: Row(labels, int(j), s, True, s * value, z_h=s, equality=eq))


def _names(kind, side, n):
    return [(f"{kind}_{side}",)] * n


def velocity_rows(lim):
    """v_min <= v + dt a <= v_max (eqs. (13)-(14)).  Row: s a_j >= s v_b / dt - s v_j / dt."""
    b, n, dt = lim.bounds, lim.n, lim.dt
    return _sided(b["v_min"], b["v_max"], _names("v", "min", n), _names("v", "max", n),
                  lambda labels, j, s, value, eq: Row(labels, int(j), s, False,
                                                      s * value / dt, z_v=s / dt, equality=eq))


def position_rows(lim):
    """q_min <= q + dt v + dt^2/2 a <= q_max, the naive position limits (eq. (15)).

    Row: s a_j >= 2 s q_b / dt^2 - 2 s q_j / dt^2 - 2 s v_j / dt.
    """
    b, n, dt = lim.bounds, lim.n, lim.dt
    return _sided(b["q_min"], b["q_max"], _names("q", "min", n), _names("q", "max", n),
                  lambda labels, j, s, value, eq: Row(labels, int(j), s, False,
                                                      2.0 * s * value / dt**2, z_v=2.0 * s / dt,
                                                      z_q=2.0 * s / dt**2, equality=eq))
