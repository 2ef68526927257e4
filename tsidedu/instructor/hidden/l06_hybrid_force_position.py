"""Judges only lecture 06's hidden tests use: random impedance stiffnesses (Hogan's impedance, K symmetric
positive definite along random axes)."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def spd_stiffness(rng, m):
    """K = Q diag(k) Q^T with stiffnesses 200..5000 N/m along random axes (m = 2 or 3)."""
    Q = Rotation.random(random_state=rng).as_matrix()[:m, :m]
    Q, _ = np.linalg.qr(Q)
    return Q @ np.diag(rng.uniform(200.0, 5000.0, m)) @ Q.T
