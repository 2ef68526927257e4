"""The result of an ID / TSID program: torque and acceleration now, the rest when asked.

The active set, the cost and the KKT residual (Del Prete, *Joint-Space Control*: the
optimality conditions of the program, see :mod:`tsidedu.qp`) are computed on first
access, so a control loop that only needs ``tau`` does not pay for them.
"""
from __future__ import annotations

import numpy as np

from .limits import BOUNDS

__all__ = ["IDQPResult"]


class IDQPResult:
    """Solution of the ID / TSID program.

    ``status`` is ``"optimal"`` or ``"infeasible"``; when infeasible ``tau``, ``dv``,
    ``cost`` and ``kkt_residual`` are None (never a made-up torque).  ``dv`` is the
    acceleration, ``cost`` the objective at the solution (to rounding), ``iterations``
    quadprog's count (1 when the unconstrained optimum met every limit: its first pass).
    ``active`` maps each name of ``BOUNDS`` ("tau_min", "tau_max", "i_min", ... "q_max")
    to a boolean array over the joints: True where that bound holds with equality as a
    constraint of the solution (in quadprog's final active set, or pinning the joint
    together with its opposite bound).  ``kkt_residual`` is defined in the module
    docstring.  ``active``, ``cost`` and ``kkt_residual`` are computed on first access (a
    control loop that only needs ``tau`` does not pay for them).
    """

    __slots__ = ("status", "tau", "dv", "_program", "_iact", "_iters", "_qp", "_f", "_offset",
                 "_active", "_cost", "_kkt", "__weakref__")

    def __init__(self, status, program, tau=None, dv=None, iters=0, iact=None, qp=None, f=None,
                 offset=None):
        self.status, self.tau, self.dv, self._program = status, tau, dv, program
        self._iters, self._iact = iters, iact       # quadprog's iterations; active columns, 1-based
        self._qp = qp                               # (G, g, C^T, b, lambda) as solved, or None
        self._f, self._offset = f, offset           # cost = 2 f + offset (offset None: g.g)
        self._active = self._cost = self._kkt = None

    def __repr__(self):
        pairs = [(name, int(j)) for name, on in self.active.items() for j in np.flatnonzero(on)]
        return (f"IDQPResult(status={self.status!r}, tau={self.tau!r}, dv={self.dv!r}, "
                f"cost={self.cost!r}, active={pairs}, kkt_residual={self.kkt_residual!r})")

    def _freeze(self):
        """Keep copies of the arrays a controller is about to overwrite (called by it)."""
        if self._qp is not None and (self._kkt is None or self._cost is None):
            self._qp = tuple(a.copy() for a in self._qp)
        if self._iact is not None and self._active is None:
            self._iact = self._iact.copy()

    @property
    def iterations(self):
        return int(self._iters)

    @property
    def active(self):
        if self._active is None:
            prog = self._program
            act = {name: np.zeros(prog.n, dtype=bool) for name in BOUNDS}
            if self.status == "optimal":
                cols = set(range(prog.meq)) | set(() if self._iact is None else self._iact - 1)
                for r in cols:
                    for name in prog.labels[r]:
                        act[name][prog.joints[r]] = True
            self._active = act
        return self._active

    @property
    def cost(self):
        if self._cost is None and self._qp is not None:
            g = self._qp[1]
            self._cost = max(0.0, 2.0 * self._f + (g @ g if self._offset is None else self._offset))
        return self._cost

    @property
    def kkt_residual(self):
        if self._kkt is None and self._qp is not None:
            G, g, CT, b, lam = self._qp
            meq, x = self._program.meq, self.dv
            stationarity = G @ x - g - CT.T @ lam
            slack = CT @ x - b
            self._kkt = float(max(np.abs(stationarity).max(initial=0.0), np.abs(slack[:meq]).max(initial=0.0),
                                  (-slack[meq:]).max(initial=0.0), (-lam[meq:]).max(initial=0.0),
                                  np.abs(lam[meq:] * slack[meq:]).max(initial=0.0)))
        return self._kkt
