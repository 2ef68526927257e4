"""Contact environments of the force-control lectures, behind one protocol.

An environment acts on the robot's tip position ``p = robot.fk(q)`` (its first ``dim``
coordinates) and velocity ``p'``: ``force(p, pdot)`` is the force it exerts *on the
tip*, zero out of contact and never pulling. :func:`tsidedu.sim.simulate` adds its
joint torque J^T f (``environment=``). The environments are a stiff spring with an
optional damper (Module 7, force control: f = K_e (x_e - x) along the normal): a wall, a
disc, and a wall with a slot (the peg-in-hole task). :class:`MassSpringContact` is Module 7's
mass on a spring that it touches only after an approach.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ._checks import as_array, as_finite_scalar, as_positive, as_vector
from .plants import MassSpring

__all__ = ["Environment", "SpringWall", "SpringDisc", "SpringSlot", "MassSpringContact"]


@runtime_checkable
class Environment(Protocol):
    """What the simulator needs of an environment: its dimension and its force on the tip."""

    dim: int

    def force(self, p, pdot=None):
        """Force on the tip at position ``p`` moving at ``pdot`` (float arrays of ``dim``)."""
        ...


def _spring(depth, normal, pdot, stiffness, damping):
    """max(0, K_e d - D_e n . p') n for a penetration d > 0, else 0."""
    if depth <= 0.0:
        return np.zeros_like(normal)
    push = stiffness * depth - (0.0 if pdot is None else damping * float(normal @ pdot))
    return max(push, 0.0) * normal


class SpringWall:
    """A unilateral spring(-damper) plane (a line in 2-D).

    The wall passes through ``point`` with outward unit ``normal`` (pointing to free
    space). When the tip p penetrates by d = n . (point - p) > 0 it pushes back with
    f = max(0, K_e d - D_e n . p') n.

    >>> wall = SpringWall(point=[1.0, 0.0], normal=[-1.0, 0.0], stiffness=1e4)
    >>> wall.force(np.array([1.01, 0.3]), np.zeros(2))
    array([-100.,    0.])
    """

    def __init__(self, point, normal, stiffness, damping=0.0):
        self.point = as_vector(point, "point")
        n = as_vector(normal, "normal", self.point.size)
        norm = np.linalg.norm(n)
        if norm == 0.0:
            raise ValueError("normal must be a non-zero vector")
        self.normal = n / norm
        self.dim = self.point.size
        self.stiffness = as_positive(stiffness, "stiffness")
        self.damping = as_positive(damping, "damping", strict=False)

    def __repr__(self):
        return (f"SpringWall(point={self.point.tolist()}, normal={self.normal.tolist()}, "
                f"stiffness={self.stiffness}, damping={self.damping})")

    def penetration(self, p):
        """Depth of the tip behind the wall (> 0 in contact). Unchecked: ``p`` a float array of ``dim``."""
        return float(self.normal @ (self.point - p))

    def force(self, p, pdot=None):
        """Force on the tip (zero out of contact, never pulling); ``pdot=None``: no damping force.

        Unchecked (the simulator calls it every step): float arrays of ``dim`` entries.
        """
        return _spring(self.penetration(p), self.normal, pdot, self.stiffness, self.damping)


class SpringDisc:
    """A round part with a stiff rim: the tip inside the disc is pushed out along the radius.

    Penetration d = radius - |p - centre|, normal u = (p - centre) / |p - centre|,
    f = max(0, K_e d - D_e u . p') u (the disc of the hybrid force/position lecture,
    where the constraint frame turns with the contact point).

    >>> disc = SpringDisc(centre=[0.0, 0.0], radius=1.0, stiffness=1e3)
    >>> disc.force(np.array([0.0, 0.99]))
    array([ 0., 10.])
    """

    def __init__(self, centre, radius, stiffness, damping=0.0):
        self.centre = as_vector(centre, "centre")
        self.dim = self.centre.size
        self.radius = as_positive(radius, "radius")
        self.stiffness = as_positive(stiffness, "stiffness")
        self.damping = as_positive(damping, "damping", strict=False)

    def __repr__(self):
        return (f"SpringDisc(centre={self.centre.tolist()}, radius={self.radius}, "
                f"stiffness={self.stiffness}, damping={self.damping})")

    def normal(self, p):
        """Outward unit normal of the rim at the tip position ``p`` (unchecked)."""
        d = p - self.centre
        return d / np.linalg.norm(d)

    def penetration(self, p):
        """Depth of the tip inside the rim (> 0 in contact). Unchecked: ``p`` a float array of ``dim``."""
        return float(self.radius - np.linalg.norm(p - self.centre))

    def force(self, p, pdot=None):
        """Force of the rim on the tip (zero out of contact, never pulling); ``pdot=None``: no damping force.

        Unchecked (the simulator calls it every step): float arrays of ``dim`` entries.
        """
        p = np.asarray(p, dtype=float)
        depth = self.penetration(p)
        if depth <= 0.0:
            return np.zeros(self.dim)
        return _spring(depth, self.normal(p), pdot, self.stiffness, self.damping)


class SpringSlot:
    """A 2-D wall with a slot: the peg-in-hole task of Module 7 (Fig. 27), the peg's tip a point.

    The wall's free face is the line x = ``x_s`` (the part fills x > x_s, outward normal
    (-1, 0)); the slot is the strip |y - ``y_hole``| < ``width``/2 from the face down to its
    bottom x = x_s + ``depth``. A tip inside the material is pushed out through the nearest
    free boundary (the face, a side of the slot, or its bottom) with f = K_e d n, d the
    depth to that boundary, n its outward normal (no damping, no friction).

    >>> slot = SpringSlot(x_s=1.0, y_hole=0.0, width=0.004, depth=0.02, stiffness=1e4)
    >>> slot.force(np.array([1.001, 0.1])), slot.force(np.array([1.01, 0.0])), slot.force(np.array([1.021, 0.0]))
    (array([-10.,   0.]), array([0., 0.]), array([-10.,   0.]))
    """

    dim = 2

    def __init__(self, x_s, y_hole, width, depth, stiffness):
        self.x_s, self.y_hole = as_finite_scalar(x_s, "x_s"), as_finite_scalar(y_hole, "y_hole")
        self.width, self.depth = as_positive(width, "width"), as_positive(depth, "depth")
        self.stiffness = as_positive(stiffness, "stiffness")

    def __repr__(self):
        return (f"SpringSlot(x_s={self.x_s}, y_hole={self.y_hole}, width={self.width}, depth={self.depth}, "
                f"stiffness={self.stiffness})")

    @property
    def bottom(self):
        """x of the slot's bottom (m)."""
        return self.x_s + self.depth

    def force(self, p, pdot=None):
        """Force of the part on the tip at ``p`` (zero in free space and inside the slot); ``pdot`` unused.

        Unchecked (the simulator calls it every step): a float array of 2 entries.
        """
        x, y = float(p[0]), float(p[1])
        into_face = x - self.x_s
        if into_face <= 0.0:
            return np.zeros(2)
        off = y - self.y_hole
        side = abs(off) - 0.5 * self.width
        below = x - self.bottom
        if side < 0.0:                                       # in the slot's strip
            return np.zeros(2) if below < 0.0 else np.array([-self.stiffness * below, 0.0])
        exits = [(into_face, np.array([-1.0, 0.0]))]         # out through the face, or into the slot:
        if below < 0.0:                                      # through its side
            exits.append((side, np.array([0.0, -np.sign(off)])))
        else:                                                # through its bottom corner
            corner = np.hypot(side, below)
            exits.append((corner, -np.array([below, np.sign(off) * side]) / corner))
        depth, normal = min(exits, key=lambda e: e[0])
        return self.stiffness * depth * normal


class MassSpringContact(MassSpring):
    """Module 7's mass m on an environment spring K_e that it touches only at x >= 0:

        f = m x'' + K_e max(x, 0) + f_dist,        f_e = K_e max(x, 0)

    a start at x < 0 is an approach in free space (zero force until contact), as a force
    loop meets its surface; otherwise :class:`~tsidedu.plants.MassSpring`.

    >>> plant = MassSpringContact(m=2.0, K_e=1000.0)
    >>> plant.forward_dynamics([-0.01], [0.0], [30.0]), plant.force([-0.01, 0.02])
    (array([15.]), array([ 0., 20.]))
    """

    def __repr__(self):
        return f"MassSpringContact(m={self.m}, K_e={self.K_e})"

    def aba(self, q, v, tau):
        """x'' = (f - K_e max(x, 0)) / m, unchecked: the simulator's per-step call (float arrays of 1)."""
        return (tau - self.K_e * np.maximum(q, 0.0)) / self.m

    def force(self, q):
        """Force on the environment f_e = K_e max(x, 0) (N), vectorised over an array of positions."""
        return self.K_e * np.maximum(as_array(q, "q"), 0.0)
