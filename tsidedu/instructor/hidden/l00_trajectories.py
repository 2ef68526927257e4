"""Hidden-test helpers of lecture 00 (Module 7, lecture 1): random lines inside the 2R's workspace."""
from __future__ import annotations

import numpy as np


def random_line(rng):
    """Two points 0.4 to 1.8 m from the base, at least 0.2 m apart, the line between them 0.4 m or more from it."""
    while True:
        pA, pB = (r * np.array([np.cos(a), np.sin(a)]) for r, a in rng.uniform([0.4, -np.pi], [1.8, np.pi], (2, 2)))
        s = np.clip(-pA @ (pB - pA) / ((pB - pA) @ (pB - pA)), 0.0, 1.0)
        if np.linalg.norm(pA + s * (pB - pA)) >= 0.4 and np.linalg.norm(pB - pA) > 0.2:
            return pA, pB
