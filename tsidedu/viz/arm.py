"""The arm as a stick figure in a 2-D matplotlib plot (the x-y plane of the planar lectures)."""
from __future__ import annotations

import numpy as np

__all__ = ["draw_arm"]


def draw_arm(ax, robot, q, **style):
    """Plot the links of ``robot`` at configuration ``q`` on the axes ``ax``: base, joints, tip.

    The points are ``robot.joint_positions(q)`` projected on the x-y plane, joined by
    ``"o-"`` (circles at the joints); ``style`` goes to ``ax.plot`` (color, lw, alpha,
    label, ...). Returns the ``Line2D``.

    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> from tsidedu.robots import Planar2R
    >>> fig, ax = plt.subplots()
    >>> line = draw_arm(ax, Planar2R(), [0.0, np.pi / 2], color="0.5")
    >>> line.get_xydata().round(12) + 0.0
    array([[0., 0.],
           [1., 0.],
           [1., 1.]])
    >>> plt.close(fig)
    """
    if not hasattr(robot, "joint_positions"):
        raise ValueError(f"robot must be a robot model with joint_positions(q) (Planar2R, PinRobot), "
                         f"got {type(robot).__name__}")
    points = np.asarray(robot.joint_positions(q), dtype=float)
    (line,) = ax.plot(points[:, 0], points[:, 1], "o-", **style)
    return line
