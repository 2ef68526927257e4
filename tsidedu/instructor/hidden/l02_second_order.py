"""Hidden-test helpers of lecture 02 (Module 7, lecture 2): random specifications and damping ratios within the
ranges the exercises state."""
from __future__ import annotations

from tsidedu.response import settling_time, zeta_from_overshoot


def random_specification(rng):
    """Exercise 4's (Mp, ts, J, K, F): F at most 30 % of the damping 2 zeta wn J the specification needs."""
    spec = dict(Mp=rng.uniform(0.01, 0.25), ts=rng.uniform(0.02, 2.0), J=rng.uniform(1e-5, 1.0),
                K=rng.uniform(0.01, 10.0))
    zeta = zeta_from_overshoot(spec["Mp"])
    wn = settling_time(zeta, 1.0, 0.02, exact=True) / spec["ts"]
    return dict(spec, F=rng.uniform(0.0, 0.3) * 2 * zeta * wn * spec["J"])


def random_zeta(rng):
    """A damping ratio in [0.2, 0.9] or [1.1, 2] (under- or overdamped)."""
    return float(rng.choice([rng.uniform(0.2, 0.9), rng.uniform(1.1, 2.0)]))
