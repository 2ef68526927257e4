"""matplotlib helpers in one style: tracking errors, torques against limits, step responses.

Each helper draws one row of axes per joint (or coordinate) into a new figure, or
into ``fig`` (a Figure or a SubFigure, to compose a dashboard), and returns the
Figure. ``logs`` is one simulation log (``t``, ``q``, ``tau``) or a dict
``{label: log}`` to compare controllers, in matplotlib's colours C0, C1, ... (the
meshcat recordings use the same ones); a figure has ONE legend, below its axes.
Two styles (:func:`use_style`): "notebook" (the default), a notebook column of 7.5 in,
text >= 10 pt at 100 dpi, as tall as its rows need; "projector", for a lecture hall: a
16:9 figure of 1920 x 1080 px that a 1080p projector shows unscaled, text >= 24 px and
lines >= 2 px at that size, laid out by matplotlib's constrained layout (no label cut off).
A panel whose values are at the noise floor (below 1e-3 of the figure's signal scale, or
1e-6 in its unit) is not autoscaled to the noise: its y-range is the floor and it says "≈ 0".
With no display (or when grading) the non-interactive Agg backend is used, so
nothing ever blocks; in a notebook the inline backend shows the figures.
"""
from __future__ import annotations

import os
import sys
from dataclasses import dataclass

import matplotlib
import numpy as np

from .._checks import as_array, as_fraction, as_robot, as_vector
from .server import headless

__all__ = ["plot_tracking_error", "plot_cartesian_error", "plot_torques", "plot_tracking",
           "plot_step_response", "STYLES", "use_style"]


@dataclass(frozen=True)
class PlotStyle:
    """rcParams of every helper and the figure size: ``height`` None grows with the rows
    (fixed margins, fast), a number fixes the figure (constrained layout fits the rows in)."""

    rc: dict
    width: float                        # [in]
    height: float | None = None         # [in]

    @property
    def legend_row(self):
        """Height [in] of a legend row (0.27 in at 10 pt)."""
        return 1.95 * self.rc["legend.fontsize"] / 72


_COMMON = {"axes.grid": True, "grid.alpha": 0.3, "axes.spines.top": False, "axes.spines.right": False}
#: the styles :func:`use_style` switches between
STYLES = {
    "notebook": PlotStyle(_COMMON | {
        "font.size": 10, "axes.titlesize": 11, "axes.labelsize": 10, "xtick.labelsize": 10,
        "ytick.labelsize": 10, "legend.fontsize": 10, "figure.titlesize": 11, "lines.linewidth": 1.4,
        "figure.dpi": 100, "savefig.dpi": 100, "savefig.bbox": "tight"}, width=7.5),
    "projector": PlotStyle(_COMMON | {        # at 150 dpi: 12 pt = 25 px, lines 2 pt = 4.2 px, limits 2.5 px
        "font.size": 12, "axes.titlesize": 13, "axes.labelsize": 12, "xtick.labelsize": 12,
        "ytick.labelsize": 12, "legend.fontsize": 12, "figure.titlesize": 14, "lines.linewidth": 2.0,
        "axes.linewidth": 1.2, "xtick.major.width": 1.2, "ytick.major.width": 1.2, "grid.linewidth": 1.0,
        "figure.dpi": 150, "savefig.dpi": 150, "savefig.bbox": "standard"}, width=12.8, height=7.2),
}
_current = ["notebook"]


class use_style:
    """Draw the following plots in style ``name`` of :data:`STYLES` ("notebook", "projector");
    as a context manager the previous style comes back at the end of the block.

    >>> with use_style("projector"):
    ...     fig = plot_step_response(np.linspace(0, 5, 51), 1 - np.exp(-np.linspace(0, 5, 51)))
    >>> fig.get_size_inches() * fig.dpi
    array([1920., 1080.])
    >>> _style() is STYLES["notebook"]
    True
    """

    def __init__(self, name):
        if not isinstance(name, str) or name not in STYLES:
            raise ValueError(f"name must be a style of {sorted(STYLES)}, got {name!r}")
        self.previous = _current[0]
        _current[0] = name

    def __enter__(self):
        return STYLES[_current[0]]

    def __exit__(self, *exc):
        _current[0] = self.previous


def _style():
    return STYLES[_current[0]]


def _thin():
    """Width [pt] of reference lines (limits, final values): 0.6 of a data line."""
    return 0.6 * _style().rc["lines.linewidth"]

#: smallest y half-range [unit] of a panel; below it a panel shows the floor and says "≈ 0"
NOISE_FLOOR = 1e-6
#: a panel whose peak is below this share of the figure's largest peak is at the noise floor
NOISE_SHARE = 1e-3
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


def _margins(fig, top=0.5, bottom=0.5):
    """Fixed margins in inches (faster than constrained layout, the same for every panel)."""
    w, h = fig.bbox.width / fig.dpi, fig.bbox.height / fig.dpi
    return {"left": 0.9 / w, "right": 1.0 - 0.15 / w, "top": 1.0 - top / h, "bottom": bottom / h,
            "hspace": 0.4}


def _legend_rows(entries):
    return -(-entries // 2)


def _figure(style, height):
    """A new figure of the ``style``: its fixed size in constrained layout, else ``height`` [in]."""
    if style.height is None:
        return plt.figure(figsize=(style.width, height))
    return plt.figure(figsize=(style.width, style.height), layout="constrained")


def _rows(fig, n, title, xlabel="t [s]", entries=0):
    """``n`` stacked axes in ``fig`` (a new figure with room below for a legend of ``entries``)."""
    if fig is not None and not isinstance(fig, matplotlib.figure.FigureBase):
        raise ValueError(f"fig must be None, a matplotlib Figure or SubFigure, got {type(fig).__name__}")
    style = _style()
    legend = style.legend_row * _legend_rows(entries) if fig is None else 0.0
    with plt.rc_context(style.rc):
        fig = _figure(style, 1.2 + 1.4 * n + legend) if fig is None else fig
        fixed = fig.figure.get_layout_engine() is None
        axes = fig.subplots(n, 1, sharex=True, squeeze=False,
                            gridspec_kw=_margins(fig, bottom=0.5 + legend) if fixed else None)[:, 0]
    fig.suptitle(title)
    axes[-1].set_xlabel(xlabel)
    return fig, axes


def _draw_series(fig, series, names, unit, title, extra_entries=0):
    """One axes per column of the series (its ``names`` on the rows, the ``unit`` in the title),
    a line per label; noise-floor panels held at the floor; one legend for a figure of its
    own (in a given ``fig`` the caller places it)."""
    n = next(iter(series.values()))[1].shape[1]
    own = fig is None
    entries = (len(series) + extra_entries) if any(series) else extra_entries
    fig, axes = _rows(fig, n, f"{title} [{unit}]", entries=entries)    # the unit once, rows stay short
    peaks = np.array([[np.abs(y[:, j]).max() for j in range(n)] for _, y in series.values()])
    floor = max(NOISE_SHARE * peaks.max(), NOISE_FLOOR)
    with plt.rc_context(_style().rc):
        for k, (label, (t, y)) in enumerate(series.items()):
            style = _LINESTYLES[k % len(_LINESTYLES)]
            for j, ax in enumerate(axes):
                ax.plot(t, y[:, j], style, color=f"C{k}", label=label or None)
        for j, ax in enumerate(axes):
            ax.set_ylabel(names[j])
            if peaks[:, j].max() < floor:
                ax.set_ylim(-floor, floor)
                ax.text(0.02, 0.9, f"≈ 0 (|max| {peaks[:, j].max():.1g} {unit})", transform=ax.transAxes,
                        va="top", gid="noise-floor", fontsize=_style().rc["font.size"])
    if own:
        _shared_legend(fig)
    return fig.figure


def _shared_legend(fig, into=None):
    """One legend at the bottom of ``into`` (default ``fig``) for all the axes of the figure
    ``fig``: an entry per distinct label."""
    handles = {}
    for ax in fig.get_axes():
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
    into = fig if into is None else into
    for old in list(into.legends):
        old.remove()
    if handles:
        outside = into is fig.figure and fig.get_layout_engine() is not None     # constrained: room made
        with plt.rc_context(_style().rc):
            into.legend(handles.values(), handles.keys(), ncol=min(len(handles), 2), frameon=False,
                        **({"loc": "outside lower center"} if outside else
                           {"loc": "lower center", "bbox_to_anchor": (0.5, 0.0)}))


def plot_tracking_error(logs, q_ref, fig=None, title="Joint tracking error e = q_ref − q"):
    """Joint errors e = q_ref - q per joint, reference minus actual as in the control laws
    (Module 7, the 2R simulation study: "Error in theta_1, theta_2").

    >>> from types import SimpleNamespace
    >>> log = SimpleNamespace(t=np.linspace(0, 1, 11), q=np.zeros((11, 2)))
    >>> fig = plot_tracking_error({"hold": log}, np.full((11, 2), 0.01))
    >>> len(fig.axes), [text.get_text() for text in fig.legends[0].get_texts()]
    (2, ['hold'])
    """
    series = {}
    for label, log in _as_logs(logs, "q").items():
        q = np.asarray(log.q, dtype=float)
        series[label] = (log.t, _reference(q_ref, log.t, "q_ref", q.shape[1]) - q)
    n = next(iter(series.values()))[1].shape[1]
    return _draw_series(fig, series, [f"e{j + 1}" for j in range(n)], "rad", title)


def plot_cartesian_error(logs, p_ref, robot, fig=None, title="Tip tracking error e = p_ref − p"):
    """Tip position error e_x = p_ref - p per coordinate, p = robot.fk(q), reference minus actual
    (Module 7: "Error in x, y").

    >>> from types import SimpleNamespace
    >>> from tsidedu.robots import Planar2R
    >>> log = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.zeros((2, 2)))
    >>> fig = plot_cartesian_error(log, np.array([[2.0, 0.0], [1.99, 0.0]]), Planar2R())
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['ex', 'ey']
    """
    as_robot(robot, needs=("fk",))
    series = {}
    for label, log in _as_logs(logs, "q").items():
        p = np.array([robot.fk(q) for q in np.asarray(log.q, dtype=float)])
        series[label] = (log.t, _reference(p_ref, log.t, "p_ref", p.shape[1]) - p)
    return _draw_series(fig, series, ["ex", "ey", "ez"], "m", title)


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
    """Joint torques, the region beyond +-tau_max shaded (Del Prete, Joint-Space Control: torque
    limits; the torque plots of Module 7).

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
    own = fig is None
    fig = _draw_series(fig, series, [f"tau{j + 1}" for j in range(n)], "N m", title,
                       extra_entries=int(tau_max is not None))
    if tau_max is None:
        return fig
    with plt.rc_context(_style().rc):
        for j, (ax, limit) in enumerate(zip(fig.axes[-n:], _limits(tau_max, n))):
            if np.isfinite(limit):
                _draw_limit(ax, limit, max(np.abs(y[:, j]).max() for _, y in series.values()))
    if own:
        _shared_legend(fig)
    return fig


def _draw_limit(ax, limit, peak):
    """The region beyond +-``limit`` shaded, its border dashed and its value written."""
    top = 1.25 * max(limit, peak)
    for lo, hi in ((limit, top), (-top, -limit)):
        ax.axhspan(lo, hi, color=LIMIT_COLOR, alpha=0.12, gid="torque-limit", lw=0)
    ax.axhline(limit, color=LIMIT_COLOR, lw=_thin(), ls="--")
    ax.axhline(-limit, color=LIMIT_COLOR, lw=_thin(), ls="--", label="torque limit")
    ax.text(0.98, 0.95, f"±{limit:.3g} N m", transform=ax.transAxes, ha="right", va="top",
            color=LIMIT_COLOR, gid="limit-value")
    ax.set_ylim(-top, top)


def plot_tracking(logs, q_ref, p_ref, robot, tau_max=None, title=None):
    """Joint errors, tip errors and torques side by side (the three panels of the Module 7 2R study).

    >>> from types import SimpleNamespace
    >>> from tsidedu.robots import Planar2R
    >>> log = SimpleNamespace(t=np.array([0.0, 1.0]), q=np.zeros((2, 2)), tau=np.ones((2, 2)))
    >>> fig = plot_tracking(log, np.zeros((2, 2)), np.array([[2.0, 0.0], [2.0, 0.0]]), Planar2R())
    >>> [sub.get_suptitle() for sub in fig.subfigs[1].subfigs], len(fig.get_axes())
    (['Joint error q_ref − q [rad]', 'Tip error p_ref − p [m]', 'Joint torques [N m]'], 6)
    """
    n = as_robot(robot, needs=("nv", "fk")).nv
    entries = (len(logs) if isinstance(logs, dict) else 0) + int(tau_max is not None)
    style = _style()
    foot = style.legend_row * (_legend_rows(entries) + 0.4)
    head = 4.0 * style.rc["figure.titlesize"] / 72 if title else 0.0      # two lines of title
    body_height = 1.6 + 1.15 * n if style.height is None else style.height - head - foot
    with plt.rc_context(style.rc):
        fig = _figure(style, head + body_height + foot)
    banner, body, footer = fig.subfigures(3, 1, height_ratios=[head, body_height, foot])
    if title:
        banner.text(0.5, 0.5, _wrap(title, int(style.width * 72 / (0.6 * style.rc["figure.titlesize"]))),
                    ha="center", va="center", fontweight="bold",
                    fontsize=style.rc["figure.titlesize"], transform=banner.transSubfigure)
    left, middle, right = body.subfigures(1, 3)
    plot_tracking_error(logs, q_ref, fig=left, title="Joint error q_ref − q")
    plot_cartesian_error(logs, p_ref, robot, fig=middle, title="Tip error p_ref − p")
    plot_torques(logs, tau_max, fig=right, title="Joint torques")
    _shared_legend(fig, into=footer)
    return fig


def _wrap(text, width=80):
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def plot_step_response(t, y, yfinal=None, tol=0.02, fig=None, title="Step response"):
    """Step response with its metrics annotated: rise time, peak and overshoot, settling time
    and the +-tol band, from :func:`tsidedu.response.step_metrics` (``control.step_info`` keys;
    Module 7, second-order specifications).

    Returns the Figure; its axes carry the metrics dict as ``ax.step_metrics``.

    >>> t = np.linspace(0, 10, 1001)
    >>> fig = plot_step_response(t, 1 - np.exp(-t) * np.cos(2 * t))
    >>> "Overshoot" in fig.axes[0].step_metrics
    True
    """
    from ..response import step_metrics

    t, y, tol = as_vector(t, "t"), as_vector(y, "y"), as_fraction(tol, "tol")
    m = step_metrics(t, y, yfinal=yfinal, SettlingTimeThreshold=tol)
    final = m["SteadyStateValue"]
    fig, (ax,) = _rows(fig, 1, title)
    with plt.rc_context(_style().rc):
        ax.plot(t, y, color="C0", label="y(t)")
        ax.axhline(final, color="k", lw=_thin(), ls="--", label=f"final value {final:.3g}")
        ax.axhspan(final * (1 - tol), final * (1 + tol), color="C2", alpha=0.15, gid="settling-band",
                   label=f"±{100 * tol:g} % band")
        ax.plot([m["PeakTime"]], [m["Peak"]], "o", color="C3", gid="peak")
        ax.axvline(m["SettlingTime"], color="C2", lw=_thin(), ls=":", gid="settling-time")
        text = (f"rise time {m['RiseTime']:.3g} s\npeak {m['Peak']:.3g} at {m['PeakTime']:.3g} s\n"
                f"overshoot {m['Overshoot']:.1f} %\nsettling ({100 * tol:g} %) {m['SettlingTime']:.3g} s")
        ax.text(0.98, 0.05, text, transform=ax.transAxes, ha="right", va="bottom", gid="step-metrics",
                bbox={"boxstyle": "round", "fc": "white", "alpha": 0.8})
        ax.set_ylabel("y")
        ax.legend(loc="upper right")
    ax.step_metrics = m
    return fig.figure
