"""Hidden-test helpers of lecture 03 (Module 7, lecture 6; Mathiassen, section 8.5.3): random 2R arms, moves and
the friction and load a robust controller does not model, within the ranges exercise 11 states."""
from __future__ import annotations

from tsidedu.robots import Planar2R


def random_arm(rng):
    """A 2R with m1, m2 in [5, 15] kg and a payload in [0, 3] kg."""
    return Planar2R(m1=rng.uniform(5, 15), m2=rng.uniform(5, 15), payload=rng.uniform(0, 3))


def random_move(rng):
    """(qa, qb, T): qa in [-1.5, 0.5] rad per joint, qb - qa in +-[0.5, 1.5] rad per joint, T in [0.4, 0.8] s."""
    qa = rng.uniform(-1.5, 0.5, 2)
    return qa, qa + rng.uniform(0.5, 1.5, 2) * rng.choice([-1.0, 1.0], 2), rng.uniform(0.4, 0.8)


def random_model_error(rng):
    """(f, d, f_max, d_max): bounds f_max in [2, 10] N·m·s/rad, d_max in [5, 20] N·m; friction f_i in
    [0, f_max], load |d_i| in [0.5, 1] d_max of either sign (so that w = 0 leaves a clear error)."""
    f_max, d_max = rng.uniform(2.0, 10.0), rng.uniform(5.0, 20.0)
    f = rng.uniform(0.0, f_max, 2)
    d = rng.uniform(0.5, 1.0, 2) * d_max * rng.choice([-1.0, 1.0], 2)
    return f, d, f_max, d_max
