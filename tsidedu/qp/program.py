"""The ID program's constraints in quadprog's form, built once, refilled for every state.

Del Prete, *Joint-Space Control*, eqs. (7)-(15), with tau = M a + h eliminated: every limit
is a row of C^T a (=, >=) b (:mod:`tsidedu.qp.limits`), and stacking the rows gives

    C^T = [ P M ]  torque and current rows (P a signed selection of the rows of M)
          [ S   ]  velocity and position rows (S a signed selection of the unit rows)

    b   = c - Z z,   z = (h, v, q)

with P, S, c, Z constant.  The first ``meq`` rows are the equalities (pinned joints):
[pinned a_j, pinned tau_j | torque inequalities, a_j inequalities].  Per state two
products refill C^T and b in place (:meth:`Program.update`).
"""
from __future__ import annotations

import numpy as np

from .limits import position_rows, torque_rows, velocity_rows

__all__ = ["Program"]

_smallest = np.minimum.reduce          # the ufunc method: ndarray.min adds a Python-level wrapper
_dot, _negative, _subtract = np.dot, np.negative, np.subtract


class Program:
    """C^T a (=, >=) b of the limits ``lim`` (a :class:`tsidedu.qp.limits.Limits`) for n joints.

    ``CT`` (m x n), ``C`` (its transpose, quadprog's argument, a view), ``b``: the arrays
    :meth:`update` refills; ``labels[r]`` and ``joints[r]`` say which bounds row r is.
    """

    def __init__(self, lim):
        n, dt = lim.n, lim.dt
        tau, acc = torque_rows(lim), velocity_rows(lim) + position_rows(lim)
        rows = ([r for r in acc if r.equality] + [r for r in tau if r.equality]
                + [r for r in tau if not r.equality] + [r for r in acc if not r.equality])
        self.n, self.dt, self.m = n, dt, len(rows)
        self.meq = sum(r.equality for r in rows)
        self.needs_v = lim.has("v") or lim.has("q")
        self.needs_q = lim.has("q")
        self.labels = [r.labels for r in rows]
        self.joints = np.array([r.joint for r in rows], dtype=int)
        first = next((i for i, r in enumerate(rows) if r.torque), 0)          # torque rows are contiguous
        self.k = k = len(tau)
        width = n * (1 + self.needs_v + self.needs_q)                         # z = (h, v, q) as needed
        self.CT, self.b, self.c = np.zeros((self.m, n)), np.zeros(self.m), np.array([r.c for r in rows])
        self.P, self.Z = np.zeros((k, n)), np.zeros((self.m, width))
        for i, r in enumerate(rows):
            if r.torque:
                self.P[i - first, r.joint] = r.sign
            else:
                self.CT[i, r.joint] = r.sign
            for block, coef in enumerate((r.z_h, r.z_v, r.z_q)[: width // n]):
                self.Z[i, block * n + r.joint] = coef
        self._CT_tau = self.CT[first: first + k]
        self._z = np.zeros(width) if self.needs_v else None
        self.C = self.CT.T                    # quadprog's C (F-ordered view)
        self.qp_C, self.qp_b = (self.C, self.b) if self.m else (None, None)    # quadprog: None if m = 0
        self._slack = np.zeros(self.m)
        # the common program, both torque bounds on every joint and nothing else: C^T = [M; -M],
        # b = [lo - h; h - hi], filled by four ufunc calls instead of two products
        self._mirror = self.m == self.k == 2 * n and np.array_equal(self.P, np.vstack([np.eye(n), -np.eye(n)]))
        if self._mirror:
            self._halves = (self.CT[:n], self.CT[n:], self.b[:n], self.b[n:], self.c[:n], -self.c[n:])

    def update(self, M, h, v, q):
        """Fill C^T = [P M; S] and b = c - Z (h, v, q) in place (unchecked: numpy raises on bad shapes)."""
        if self._mirror:                      # slice assignment and positional ``out``: numpy's fastest calls
            top, bottom, b_lo, b_hi, lo, hi = self._halves
            top[...] = M
            _negative(M, bottom)
            _subtract(lo, h, b_lo)
            _subtract(h, hi, b_hi)
            return
        if self.k:
            _dot(self.P, M, self._CT_tau)
        if self.m:
            z, n = self._z, self.n
            if z is None:
                z = h
            else:
                z[:n], z[n: 2 * n] = h, v
                if self.needs_q:
                    z[2 * n:] = q
            _dot(self.Z, z, self.b)
            _subtract(self.c, self.b, self.b)

    def admits(self, a):
        """True if ``a`` meets every limit as filled by :meth:`update` (exactly on the equalities)."""
        s = self._slack
        if s.size:
            _dot(self.CT, a, s)
            _subtract(s, self.b, s)
            return _smallest(s) >= 0.0 and not (self.meq and s[: self.meq].any())
        return True

    def finite(self):
        return bool(np.isfinite(self.b).all() and np.isfinite(self.CT).all())

    def kinds(self):
        """The kinds of limit ("tau", "i", "v", "q") with at least one finite bound."""
        return sorted({name[:-4] for labels in self.labels for name in labels})
