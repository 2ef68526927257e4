"""Visualisation for the course: meshcat viewers, matplotlib plots, notebook sliders.

* :func:`viewer` -- the 2R (links, joints, tip) or the UR5 (its meshes) in meshcat, on one
  server per kernel bound to 127.0.0.1 (:mod:`tsidedu.viz.server`); a :class:`NullViewer`
  that starts nothing when grading (``NBGRADER_EXECUTION``) or headless (``TSIDEDU_HEADLESS=1``).
* ``plot_*`` -- tracking errors, torques against limits, step responses (:mod:`tsidedu.viz.plots`);
  :func:`use_style` ("projector") draws them for a lecture hall (1920 x 1080 px, text >= 24 px).
* :func:`gain_sliders` -- ipywidgets sliders that re-simulate and replay (:mod:`tsidedu.viz.widgets`).

The arm geometry and the server-less :class:`RecordingWindow` live in :mod:`tsidedu.viz.scene`.
"""
from .meshcat_viewer import CAMERA_PRESETS, NullViewer, Viewer, viewer
from .plots import (
    plot_cartesian_error,
    plot_step_response,
    plot_torques,
    plot_tracking,
    plot_tracking_error,
    use_style,
)
from .scene import RecordingWindow
from .server import close_servers, get_server, headless
from .widgets import gain_sliders

__all__ = ["viewer", "Viewer", "NullViewer", "RecordingWindow", "CAMERA_PRESETS", "headless",
           "get_server", "close_servers", "plot_tracking_error", "plot_cartesian_error",
           "plot_torques", "plot_tracking", "plot_step_response", "use_style", "gain_sliders"]
