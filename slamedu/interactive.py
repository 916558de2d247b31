"""Sliders for the lessons: ipywidgets in a live notebook, nothing on the static site.

``sliders(draw, noise=(0.0, 0.5, 0.1))`` shows one slider per keyword and redraws
``draw(**values)`` whenever one moves. It returns ``None`` (so the cell shows nothing) when

- the lesson is being rendered for the site (``SLAMEDU_STATIC=1``, set by the docs build,
  which keeps the lesson's static figure instead), or
- ipywidgets is not installed (``make lab`` installs it; the lesson runs without it and
  says how to get the sliders).

A range is ``(low, high, default)`` (a float slider; an int slider when all three are
ints) or ``(low, high, default, step)``.
"""
from __future__ import annotations

import os


def widgets_available() -> bool:
    """True in a live notebook that has ipywidgets; False on the site build or without ipywidgets."""
    if os.environ.get("SLAMEDU_STATIC") == "1":
        return False
    try:
        import ipywidgets  # noqa: F401
    except ImportError:
        return False
    return True


def _slider(widgets, name: str, spec):
    if not (isinstance(spec, tuple) and len(spec) in (3, 4)):
        raise ValueError(f"{name}: a slider range is (low, high, default) or (low, high, default, step), got {spec!r}")
    low, high, default = spec[:3]
    if not low <= default <= high:
        raise ValueError(f"{name}: default {default} is outside [{low}, {high}]")
    integer = all(isinstance(v, int) and not isinstance(v, bool) for v in spec)
    step = spec[3] if len(spec) == 4 else (1 if integer else (high - low) / 50)
    kind = widgets.IntSlider if integer else widgets.FloatSlider
    return kind(value=default, min=low, max=high, step=step, description=name.replace("_", " "),
                continuous_update=False, style={"description_width": "initial"})


def sliders(draw, **ranges):
    """ipywidgets sliders that call ``draw(**values)``; ``None`` where widgets cannot show (see the module)."""
    if not callable(draw):
        raise TypeError(f"draw: expected a function, got {type(draw).__name__}")
    if not ranges:
        raise ValueError("ranges: name at least one slider, e.g. noise=(0.0, 0.5, 0.1)")
    if os.environ.get("SLAMEDU_STATIC") == "1":
        return None
    try:
        import ipywidgets as widgets
    except ImportError:
        print("(sliders: install ipywidgets, e.g. `make lab` or `pip install ipywidgets`, to change these values "
              "live; the figure above shows the defaults)")
        return None
    controls = {name: _slider(widgets, name, spec) for name, spec in ranges.items()}
    return widgets.interactive(draw, **controls)


__all__ = ["sliders", "widgets_available"]
