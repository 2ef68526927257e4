"""matplotlib helpers in one style: tracking errors, torques against limits, step responses.

Each helper draws one row of axes per joint (or coordinate) into a new figure, or
into ``fig`` (a Figure or a SubFigure, to compose a dashboard), and returns the
Figure. ``logs`` is one simulation log (``t``, ``q``, ``tau``) or a dict
``{label: log}`` to compare controllers; the legend gives each one's peak value.
With no display (or when grading) the non-interactive Agg backend is used, so
nothing ever blocks; in a notebook the inline backend shows the figures.
"""
from __future__ import annotations

import os
import sys

import matplotlib
import numpy as np

from .._checks import as_array, as_robot, as_vector
from .server import headless

__all__ = ["plot_tracking_error", "plot_cartesian_error", "plot_torques", "plot_tracking",
           "plot_step_response", "STYLE"]

#: rcParams shared by every helper
STYLE = {"axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False,
         "font.size": 9, "axes.titlesize": 10, "legend.fontsize": 7, "lines.linewidth": 1.4,
         "figure.dpi": 100, "savefig.dpi": 120, "savefig.bbox": "tight"}
LIMIT_COLOR = "#d62728"
_LINESTYLES = ("-", "--", "-.", ":")


def _use_agg_without_display():
    """Agg when grading/headless or when no display exists (never inside a Jupyter kernel)."""
    if "ipykernel" in sys.modules:
        return
    no_display = sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                          or os.environ.get("WAYLAND_DISPLAY"))
    if headless() or no_display:
        matplotlib.use("Agg", force=True)


_use_agg_without_display()
import matplotlib.pyplot as plt  # noqa: E402  (after the backend choice)


def _as_logs(logs, field):
    """{label: log}, each log with ``t`` and ``field`` ("q" or "tau") holding one row per time."""
    if isinstance(logs, dict):
        if not logs:
            raise ValueError("logs must not be an empty dict")
        logs = dict(logs)
    else:
        logs = {"": logs}
    for label, log in logs.items():
        name = f"logs[{label!r}]" if label else "logs"
        if not (hasattr(log, "t") and hasattr(log, field)):
            raise ValueError(f"{name} must be a simulation log with t and {field} (tsidedu.sim.simulate), "
                             f"got {type(log).__name__}")
        shape = np.shape(getattr(log, field))
        if len(shape) != 2 or shape[0] != len(log.t):
            raise ValueError(f"{name}.{field} must have one row per time of {name}.t ({len(log.t)}), "
                             f"got shape {shape}")
    return logs


def _reference(ref, t, name, width):
    """``ref`` sampled at ``t``: an (N, width) array, or a trajectory ``ref(t) -> (q, qd, qdd)``."""
    values = as_array(ref(t)[0] if callable(ref) else ref, name)
    if values.size != len(t) * width:
        raise ValueError(f"{name} must give {len(t)} finite rows of {width} values, got shape {values.shape}")
    return values.reshape(len(t), width)


def _margins(fig, top=0.5):
    """Fixed margins in inches (faster than constrained layout, the same for every panel)."""
    w, h = fig.bbox.width / fig.dpi, fig.bbox.height / fig.dpi
    return {"left": 0.85 / w, "right": 1.0 - 0.15 / w, "top": 1.0 - top / h, "bottom": 0.45 / h,
            "hspace": 0.35}


def _rows(fig, n, title, xlabel="t [s]"):
    if fig is not None and not isinstance(fig, matplotlib.figure.FigureBase):
        raise ValueError(f"fig must be None, a matplotlib Figure or SubFigure, got {type(fig).__name__}")
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(6.4, 1.2 + 1.5 * n)) if fig is None else fig
        axes = fig.subplots(n, 1, sharex=True, squeeze=False, gridspec_kw=_margins(fig))[:, 0]
    fig.suptitle(title)
    axes[-1].set_xlabel(xlabel)
    return fig, axes


def _draw_series(fig, series, names, unit, title):
    """One axes per column of the series; a line per label, peak |value| in the legend."""
    n = next(iter(series.values()))[1].shape[1]
    fig, axes = _rows(fig, n, title)
    with plt.rc_context(STYLE):
        for k, (label, (t, y)) in enumerate(series.items()):
            style = _LINESTYLES[k % len(_LINESTYLES)]
            for j, ax in enumerate(axes):
                peak = np.abs(y[:, j]).max()
                ax.plot(t, y[:, j], style, color=f"C{k}", label=f"{label + ': ' if label else ''}max {peak:.3g} {unit}")
        for j, ax in enumerate(axes):
            ax.set_ylabel(f"{names[j]} [{unit}]")
            ax.legend(loc="best", framealpha=0.6)
    return fig.figure


def plot_tracking_error(logs, q_ref, fig=None, title="Joint tracking error"):
    """Joint errors e = q - q_ref per joint (seed 003, "Error in theta_1, theta_2").

    >>> from types import SimpleNamespace
    >>> log = SimpleNamespace(t=np.linspace(0, 1, 11), q=np.zeros((11, 2)))
    >>> fig = plot_tracking_error(log, np.full((11, 2), 0.01))
    >>> len(fig.axes), fig.axes[0].get_legend().get_texts()[0].get_text()
    (2, 'max 0.01 rad')
    """
    series = {}
    for label, log in _as_logs(logs, "q").items():
        q = np.asarray(log.q, dtype=float)
        series[label] = (log.t, q - _reference(q_ref, log.t, "q_ref", q.shape[1]))
    n = next(iter(series.values()))[1].shape[1]
    return _draw_series(fig, series, [f"e{j + 1}" for j in range(n)], "rad", title)


def plot_cartesian_error(logs, p_ref, robot, fig=None, title="Tip tracking error"):
    """Tip position error p - p_ref per coordinate, p = robot.fk(q) (seed 003, "Error in x, y").

    >>> from types import SimpleNamespace
    >>> from tsidedu.robots import Planar2R
    >>> log = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.zeros((2, 2)))
    >>> fig = plot_cartesian_error(log, np.array([[2.0, 0.0], [1.99, 0.0]]), Planar2R())
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['x [m]', 'y [m]']
    """
    as_robot(robot, needs=("fk",))
    series = {}
    for label, log in _as_logs(logs, "q").items():
        p = np.array([robot.fk(q) for q in np.asarray(log.q, dtype=float)])
        series[label] = (log.t, p - _reference(p_ref, log.t, "p_ref", p.shape[1]))
    return _draw_series(fig, series, "xyz", "m", title)


def _limits(tau_max, n):
    """``tau_max`` as n bounds >= 0 (inf allowed: that joint is unlimited)."""
    try:
        limits = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,))
    except (TypeError, ValueError):
        raise ValueError(f"tau_max must be a number or {n} numbers, got {tau_max!r}") from None
    if np.isnan(limits).any() or (limits < 0).any():
        raise ValueError(f"tau_max must be >= 0 (inf for no limit), got {limits}")
    return limits


def plot_torques(logs, tau_max=None, fig=None, title="Joint torques"):
    """Joint torques, the region beyond +-tau_max shaded (seed 000, torque limits; seed 003 torque plots).

    ``tau_max`` is a scalar or one bound per joint (inf: no shading for that joint).

    >>> from types import SimpleNamespace
    >>> log = SimpleNamespace(t=np.array([0.0, 1.0]), tau=np.array([[10.0, 1.0], [-30.0, 2.0]]))
    >>> fig = plot_torques(log, tau_max=[20.0, np.inf])
    >>> [len([p for p in ax.patches if p.get_gid() == "torque-limit"]) for ax in fig.axes]
    [2, 0]
    """
    logs = _as_logs(logs, "tau")
    series = {label: (log.t, np.asarray(log.tau, dtype=float)) for label, log in logs.items()}
    n = next(iter(series.values()))[1].shape[1]
    fig = _draw_series(fig, series, [f"tau{j + 1}" for j in range(n)], "N m", title)
    if tau_max is None:
        return fig
    for j, (ax, limit) in enumerate(zip(fig.axes[-n:], _limits(tau_max, n))):
        if not np.isfinite(limit):
            continue
        peak = max(limit, max(np.abs(y[:, j]).max() for _, y in series.values()))
        top = 1.25 * peak
        for lo, hi in ((limit, top), (-top, -limit)):
            ax.axhspan(lo, hi, color=LIMIT_COLOR, alpha=0.12, gid="torque-limit", lw=0)
        ax.axhline(limit, color=LIMIT_COLOR, lw=0.8, ls="--")
        ax.axhline(-limit, color=LIMIT_COLOR, lw=0.8, ls="--", label=f"limit ±{limit:.3g}")
        ax.set_ylim(-top, top)
        ax.legend(loc="upper right")
    return fig


def plot_tracking(logs, q_ref, p_ref, robot, tau_max=None, title=None):
    """Joint errors, tip errors and torques side by side (the three panels of the seed 003 2R study).

    >>> from types import SimpleNamespace
    >>> from tsidedu.robots import Planar2R
    >>> log = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.zeros((2, 2)), tau=np.ones((2, 2)))
    >>> fig = plot_tracking(log, np.zeros((2, 2)), np.array([[2.0, 0.0], [2.0, 0.0]]), Planar2R())
    >>> [sub.get_suptitle() for sub in fig.subfigs[1].subfigs], len(fig.axes)
    (['Joint tracking error', 'Tip tracking error', 'Joint torques'], 6)
    """
    n = as_robot(robot, needs=("nv", "fk")).nv
    with plt.rc_context(STYLE):
        fig = plt.figure(figsize=(15.0, 1.6 + 1.5 * n))
    head = 0.35 if title else 0.0
    banner, body = fig.subfigures(2, 1, height_ratios=[head, fig.get_figheight() - head])
    if title:
        banner.suptitle(title, fontweight="bold", y=0.5, va="center")
    left, middle, right = body.subfigures(1, 3)
    plot_tracking_error(logs, q_ref, fig=left)
    plot_cartesian_error(logs, p_ref, robot, fig=middle)
    plot_torques(logs, tau_max, fig=right)
    return fig


def plot_step_response(t, y, yfinal=None, tol=0.02, fig=None, title="Step response"):
    """Step response with its metrics annotated: rise time, peak and overshoot, settling time
    and the +-tol band, from :func:`tsidedu.response.step_metrics` (``control.step_info`` keys;
    seed 003, second-order specifications).

    Returns the Figure; its axes carry the metrics dict as ``ax.step_metrics``.

    >>> t = np.linspace(0, 10, 1001)
    >>> fig = plot_step_response(t, 1 - np.exp(-t) * np.cos(2 * t))
    >>> "Overshoot" in fig.axes[0].step_metrics
    True
    """
    from ..response import _as_fraction, step_metrics

    t, y, tol = as_vector(t, "t"), as_vector(y, "y"), _as_fraction(tol, "tol")
    m = step_metrics(t, y, yfinal=yfinal, SettlingTimeThreshold=tol)
    final = m["SteadyStateValue"]
    fig, (ax,) = _rows(fig, 1, title)
    with plt.rc_context(STYLE):
        ax.plot(t, y, color="C0", label="y(t)")
        ax.axhline(final, color="k", lw=0.8, ls="--", label=f"final value {final:.3g}")
        ax.axhspan(final * (1 - tol), final * (1 + tol), color="C2", alpha=0.15, gid="settling-band",
                   label=f"±{100 * tol:g} % band")
        ax.plot([m["PeakTime"]], [m["Peak"]], "o", color="C3", gid="peak")
        ax.axvline(m["SettlingTime"], color="C2", lw=0.8, ls=":", gid="settling-time")
        text = (f"rise time {m['RiseTime']:.3g} s\npeak {m['Peak']:.3g} at {m['PeakTime']:.3g} s\n"
                f"overshoot {m['Overshoot']:.1f} %\nsettling ({100 * tol:g} %) {m['SettlingTime']:.3g} s")
        ax.text(0.98, 0.05, text, transform=ax.transAxes, ha="right", va="bottom", gid="step-metrics",
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8})
        ax.set_ylabel("y")
        ax.legend(loc="upper right")
    ax.step_metrics = m
    return fig.figure
