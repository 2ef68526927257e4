"""Judges only lecture 06's hidden tests use: random impedance stiffnesses (Hogan's impedance, K symmetric
positive definite along random axes) and the peg-in-hole draws (Module 7, Fig. 27)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def spd_stiffness(rng, m):
    """K = Q diag(k) Q^T with stiffnesses 200..5000 N/m along random axes (m = 2 or 3)."""
    Q = Rotation.random(random_state=rng).as_matrix()[:m, :m]
    Q, _ = np.linalg.qr(Q)
    return Q @ np.diag(rng.uniform(200.0, 5000.0, m)) @ Q.T


def insert_case(rng, k):
    """(x_s, y_hole, hole_offset, start_offset, depth, F_c) of hidden peg run k: the slot 4-6 mm from the
    nominal y_hole, beyond it seen from the start (k = 0), before it (k = 1), either side (k >= 2)."""
    start = rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.02)
    side = (1.0, -1.0)[k] if k < 2 else rng.choice([-1.0, 1.0])
    hole = -np.sign(start) * side * rng.uniform(0.004, 0.006)
    return rng.uniform(1.15, 1.25), rng.uniform(-0.1, 0.1), hole, start, rng.uniform(0.01, 0.03), rng.uniform(8.0, 15.0)
