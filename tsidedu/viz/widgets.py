"""Notebook sliders for live demos: change a gain, re-simulate, replay.

>>> panel = gain_sliders(lambda wn, zeta: {"wn": wn, "zeta": zeta}, wn=(10.0, 1.0, 50.0), zeta=(1.0, 0.1, 2.0))
>>> panel.sliders["wn"].value = 20.0          # what dragging the slider does
>>> panel.log
{'wn': 20.0, 'zeta': 1.0}
"""
from __future__ import annotations

import numpy as np

from .server import headless

__all__ = ["gain_sliders", "GainSliders", "DEFAULT_RANGES"]

#: (value, min, max, step) of the default sliders
DEFAULT_RANGES = {"wn": (20.0, 1.0, 100.0, 1.0), "zeta": (1.0, 0.1, 3.0, 0.05),
                  "model_error": (0.0, -50.0, 50.0, 1.0), "tau_limit": (500.0, 10.0, 1000.0, 10.0)}
LABELS = {"wn": "ω_n [rad/s]", "zeta": "ζ [–]", "model_error": "model error [%]", "tau_limit": "τ max [N m]",
          "tau_scale": "torque scale [–]", "Kp": "Kp [N m/rad]", "Kd": "Kd [N m s/rad]"}
#: layout of the panel: sliders in a column beside the plots (and a viewer), <= 800 px tall
SLIDER_WIDTH, LABEL_WIDTH, PANEL_HEIGHT, VIEW_HEIGHT = "360px", "130px", "780px", 340


class GainSliders:
    """Sliders bound to ``simulate_fn(**values) -> log``; each change re-simulates, then
    ``viewer.play(log)`` and ``plot_fn(log)`` (a Figure shown below the sliders).

    ``sliders`` maps names to ipywidgets ``FloatSlider`` (``continuous_update=False``: one
    re-simulation when a slider is released, not one per drag step); ``labels`` maps names
    to the text shown, with units (``{"F_d": "F_d [N]"}``; default :data:`LABELS`, else the name);
    ``log`` is the last result, ``widget`` the ``HBox`` shown in the notebook -- the sliders
    in a column beside the plots, with the live 3-D view under them, at most 800 px tall
    (the object displays as it).
    A failing simulation (unstable gains, bad value) shows its message instead of raising.
    The first simulation runs at construction, except when grading or headless: then no
    ipywidget is created at all (widget comm traffic can stall nbclient, jupyter/nbclient#312),
    the sliders are plain :class:`Setting` values and the panel displays as a line saying so.
    """

    def __init__(self, simulate_fn, viewer=None, plot_fn=None, labels=None, **ranges):
        if not callable(simulate_fn):
            raise ValueError(f"simulate_fn must be callable (**values) -> log, got {type(simulate_fn).__name__}")
        if plot_fn is not None and not callable(plot_fn):
            raise ValueError(f"plot_fn must be None or callable log -> Figure, got {type(plot_fn).__name__}")
        if viewer is not None and not callable(getattr(viewer, "play", None)):
            raise ValueError(f"viewer must be None or a viewer with play(log) (tsidedu.viz.viewer), "
                             f"got {type(viewer).__name__}")
        ranges = {k: v for k, v in (ranges or DEFAULT_RANGES).items() if v is not None}
        if not ranges:
            raise ValueError("give at least one slider range, e.g. wn=(20, 1, 100)")
        if labels is not None and not (isinstance(labels, dict) and all(isinstance(v, str) for v in labels.values())):
            raise ValueError(f"labels must be None or a dict name -> text, got {labels!r}")
        self.simulate_fn, self.viewer, self.plot_fn = simulate_fn, viewer, plot_fn
        self.labels = {name: {**LABELS, **(labels or {})}.get(name, name) for name in ranges}
        self.log = None
        self.error = None
        self.live = not headless()
        if not self.live:           # grading / headless: no widgets, nothing simulated until a value is set
            self.sliders = {name: Setting(*_spec(name, spec)[:3], on_change=self.update)
                            for name, spec in ranges.items()}
            self.status = self.output = self.widget = None
            return
        import ipywidgets as w

        self.sliders = {name: self._slider(w, self.labels[name], name, spec) for name, spec in ranges.items()}
        self.status = w.HTML(layout=w.Layout(width=SLIDER_WIDTH))
        self.output = w.Output(layout=w.Layout(flex="1 1 auto", max_height=PANEL_HEIGHT, overflow="auto"))
        column = [*self.sliders.values(), self.status]
        if getattr(viewer, "url", None):            # the live 3-D view under the sliders, shown only there
            column.append(w.HTML(viewer._repr_html_(height=VIEW_HEIGHT)))
            viewer.in_panel = True
        controls = w.VBox(column, layout=w.Layout(width=SLIDER_WIDTH, flex="0 0 auto"))
        self.widget = w.HBox([controls, self.output], layout=w.Layout(max_height=PANEL_HEIGHT,
                                                                        align_items="flex-start"))
        for slider in self.sliders.values():
            slider.observe(lambda change: self.update(), names="value")
        self.update()

    @staticmethod
    def _slider(w, label, name, spec):
        value, lo, hi, step = _spec(name, spec)
        return w.FloatSlider(value=value, min=lo, max=hi, step=step, description=label,
                             continuous_update=False, readout_format=".3g",
                             style={"description_width": LABEL_WIDTH}, layout=w.Layout(width=SLIDER_WIDTH))

    @property
    def values(self):
        return {name: slider.value for name, slider in self.sliders.items()}

    def update(self):
        """Re-simulate with the current slider values, replay, redraw."""
        try:
            self.log = self.simulate_fn(**self.values)
            self.error = None
        except Exception as exc:  # shown to the lecturer, the panel stays usable
            self.error = exc
            if self.live:
                self.status.value = f"<b style='color:#d62728'>simulation failed:</b> {exc}"
            return
        if not self.live:
            return
        self.status.value = ", ".join(f"{self.labels[k]} = {v:.4g}" for k, v in self.values.items())
        if self.viewer is not None:
            self.viewer.play(self.log, wait=False)
        if self.plot_fn is not None:
            self._draw()

    def _draw(self):
        import matplotlib.pyplot as plt
        from IPython.display import display

        self.output.clear_output(wait=True)
        with self.output:
            fig = self.plot_fn(self.log)
            display(fig)
            plt.close(fig)

    def _repr_mimebundle_(self, **kwargs):
        if not self.live:
            names = ", ".join(self.labels[k] for k in self.sliders)
            return {"text/plain": f"[sliders {names}: live in JupyterLab, not shown while grading or headless]"}
        return self.widget._repr_mimebundle_(**kwargs)


class Setting:
    """A slider's value without a widget (grading/headless): setting ``value`` re-simulates."""

    def __init__(self, value, min, max, on_change):
        self.min, self.max, self._on_change = min, max, on_change
        self._value = value

    @property
    def value(self):
        return self._value

    @value.setter
    def value(self, new):
        self._value = float(new)
        self._on_change()


def _spec(name, spec):
    """(value, min, max, step) from a ``(value, min, max[, step])`` range, checked."""
    try:
        spec = tuple(float(x) for x in spec)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (value, min, max[, step]) numbers, got {spec!r}") from None
    if len(spec) not in (3, 4) or not np.isfinite(spec).all() or not spec[1] <= spec[0] <= spec[2]:
        raise ValueError(f"{name} must be (value, min, max[, step]) with min <= value <= max, got {spec}")
    value, lo, hi = spec[:3]
    step = spec[3] if len(spec) == 4 else (hi - lo) / 100.0
    return value, lo, hi, step


def gain_sliders(simulate_fn, viewer=None, plot_fn=None, labels=None, **ranges):
    """Sliders for ω_n, ζ, model error and torque limit (or any keyword of ``simulate_fn``) that
    re-simulate and replay on change (Module 7: gains from ω_n and ζ, Kp = ω_n², Kd = 2 ζ ω_n).

    ``ranges`` maps each keyword of ``simulate_fn`` to ``(value, min, max[, step])``
    (default :data:`DEFAULT_RANGES`) and ``labels`` names to the text shown, with units (default
    :data:`LABELS`); returns a :class:`GainSliders`, which displays as its widget.
    """
    return GainSliders(simulate_fn, viewer, plot_fn, labels, **ranges)
