"""Contact environments of the force-control lectures, behind one protocol.

An environment acts on the robot's tip position ``p = robot.fk(q)`` (its first ``dim``
coordinates) and velocity ``p'``: ``force(p, pdot)`` is the force it exerts *on the
tip*, zero out of contact and never pulling. :func:`tsidedu.sim.simulate` adds its
joint torque J^T f (``environment=``). Both environments are a stiff spring with an
optional damper (Module 7, force control: f = K_e (x_e - x) along the normal).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from ._checks import as_positive, as_vector

__all__ = ["Environment", "SpringWall", "SpringDisc"]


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
