"""Plants that are not robot arms but simulate like one (``tsidedu.sim.simulate``)."""
from __future__ import annotations

import numpy as np

from ._checks import as_array, as_positive, as_vector

__all__ = ["MassSpring"]


class MassSpring:
    """A mass m pushing on an environment spring K_e (Module 7, force control of a single mass):

        f = m x'' + K_e x + f_dist,        f_e = K_e x  (force on the environment)

    Robot-like, so that :func:`tsidedu.sim.simulate` integrates it: q = [x], v = [x'],
    tau = [f]; pass ``disturbance=[-f_dist]``.

    >>> plant = MassSpring(m=2.0, K_e=1000.0)
    >>> plant.forward_dynamics([0.01], [0.0], [30.0])        # (30 - 1000 * 0.01) / 2
    array([10.])
    """

    nq = nv = 1

    def __init__(self, m, K_e):
        self.m, self.K_e = as_positive(m, "m"), as_positive(K_e, "K_e")
        self.tau_max, self.v_max = np.array([np.inf]), np.array([np.inf])
        self.q_min, self.q_max = np.array([-np.inf]), np.array([np.inf])

    def __repr__(self):
        return f"MassSpring(m={self.m}, K_e={self.K_e})"

    def aba(self, q, v, tau):
        """x'' = (f - K_e x) / m, unchecked: the simulator's per-step call (float arrays of 1)."""
        return (tau - self.K_e * q) / self.m

    def forward_dynamics(self, q, v, tau):
        """x'' = (f - K_e x) / m."""
        return self.aba(as_vector(q, "q", 1), as_vector(v, "v", 1), as_vector(tau, "tau", 1))

    def force(self, q):
        """Force on the environment f_e = K_e x (N), vectorised over an array of positions."""
        return self.K_e * as_array(q, "q")
