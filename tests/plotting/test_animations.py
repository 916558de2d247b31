"""The animations (slamedu.plotting.animation) and the lessons' sliders (slamedu.interactive)."""
import sys
import types

import numpy as np
import pytest

import slamedu as se
from slamedu import interactive
from slamedu.plotting import animation as animations


@pytest.fixture(scope="module")
def tiny():
    world = se.scenarios.circuit(30, 8, seed=3)
    return world, se.simulate(world, seed=3)


def _frames(html):
    import re

    return len(re.findall(r'frames\[\d+\] = "data:image/', html))


def _assert_offline_player(html, alt):
    assert "https://" not in html and "http://" not in html and "font-awesome" not in html
    assert 'class="fa' not in html, "a Font Awesome icon is left: it would be an empty button offline"
    for control in ("play_animation()", "pause_animation()", "next_frame()", "previous_frame()"):
        assert control in html, control
    assert f'alt="{alt}"' in html and 'class="off-glb"' in html
    assert html.startswith('<div class="slamedu-animation">')


def test_ekf_animation_steps_through_the_run(tiny):
    world, data = tiny
    est = se.EKFSLAM(world.model(), record_map_at=range(data.n_steps), progress=False).run(data)
    animation = animations.ekf_animation(est, data, max_frames=6, title="EKF test")
    html = animations.to_html(animation)
    _assert_offline_player(html, "EKF test")
    assert "data:image/jpeg;base64," in html
    assert _frames(html) == 6
    assert len(html) < 1_000_000, len(html)


def test_ekf_animation_needs_the_recorded_maps(tiny):
    world, data = tiny
    est = se.EKFSLAM(world.model(), record_map_at=[0, 5], progress=False).run(data)
    with pytest.raises(ValueError, match="record_map_at"):
        animations.ekf_animation(est, data, max_frames=6)
    with pytest.raises(ValueError, match="max_frames"):
        animations.ekf_animation(est, data, max_frames=1)


def test_particle_animation(tiny):
    world, data = tiny
    est = se.FastSLAM(world.model(), n_particles=20, record_particles_at=range(data.n_steps), seed=0,
                      progress=False).run(data)
    html = animations.to_html(animations.particle_animation(est, data, max_frames=4), alt='cloud "A" & <B>')
    _assert_offline_player(html, "cloud &quot;A&quot; &amp; &lt;B>")
    with pytest.raises(ValueError, match="record_particles_at"):
        animations.particle_animation(se.FastSLAM(world.model(), n_particles=20, seed=0, progress=False).run(data),
                                      data)


def test_variational_animation_follows_the_iterations(tiny):
    world, data = tiny
    model = world.model(matched=True)
    snapshots = animations.variational_snapshots(
        lambda k: se.VariationalSmoother(model, family="structured", max_iterations=k, seed=0, progress=False),
        data, [1, 2, 4])
    assert [k for k, _ in snapshots] == [1, 2, 4]
    assert [est.info["iterations"] for _, est in snapshots] == [1, 2, 4] or snapshots[-1][1].info["converged"]
    elbos = [est.info["elbo"] for _, est in snapshots]
    assert elbos[-1] > elbos[0], elbos  # the fit climbs
    html = animations.to_html(animations.variational_animation(snapshots, data, title="VI test"))
    _assert_offline_player(html, "VI test")
    with pytest.raises(ValueError, match="snapshots"):
        animations.variational_animation(snapshots[:1], data)


def test_show_returns_notebook_html(tiny):
    pytest.importorskip("IPython")
    world, data = tiny
    est = se.EKFSLAM(world.model(), record_map_at=range(data.n_steps), progress=False).run(data)
    shown = animations.show(animations.ekf_animation(est, data, max_frames=3))
    assert "slamedu-animation" in shown._repr_html_()


# --------------------------------------------------------------------------- sliders


class _FakeWidgets(types.ModuleType):
    """Enough of ipywidgets to see what sliders() builds (ipywidgets is an optional `lab` extra)."""

    def __init__(self):
        super().__init__("ipywidgets")
        self.made = []

    def _make(self, kind, **kw):
        self.made.append((kind, kw))
        return (kind, kw)

    def IntSlider(self, **kw):  # noqa: N802 - ipywidgets' names
        return self._make("int", **kw)

    def FloatSlider(self, **kw):  # noqa: N802
        return self._make("float", **kw)

    def interactive(self, function, **controls):
        return ("interactive", function, controls)


def test_sliders_stay_off_the_static_site(monkeypatch):
    monkeypatch.setenv("SLAMEDU_STATIC", "1")
    monkeypatch.setitem(sys.modules, "ipywidgets", _FakeWidgets())
    assert interactive.sliders(lambda n=1: None, n=(1, 10, 2)) is None
    assert not interactive.widgets_available()


def test_sliders_without_ipywidgets_say_how_to_get_them(monkeypatch, capsys):
    monkeypatch.delenv("SLAMEDU_STATIC", raising=False)
    monkeypatch.setitem(sys.modules, "ipywidgets", None)  # import fails as if not installed
    assert interactive.sliders(lambda n=1: None, n=(1, 10, 2)) is None
    assert "ipywidgets" in capsys.readouterr().out
    assert not interactive.widgets_available()


def test_sliders_with_ipywidgets(monkeypatch):
    monkeypatch.delenv("SLAMEDU_STATIC", raising=False)
    fake = _FakeWidgets()
    monkeypatch.setitem(sys.modules, "ipywidgets", fake)
    draw = lambda n_particles=200, motion_sd=0.1: None  # noqa: E731
    kind, function, controls = interactive.sliders(draw, n_particles=(10, 1000, 200, 10), motion_sd=(0.0, 0.5, 0.1))
    assert kind == "interactive" and function is draw
    assert controls["n_particles"] == ("int", {"value": 200, "min": 10, "max": 1000, "step": 10,
                                               "description": "n particles", "continuous_update": False,
                                               "style": {"description_width": "initial"}})
    assert controls["motion_sd"][0] == "float" and np.isclose(controls["motion_sd"][1]["step"], 0.01)
    assert interactive.widgets_available()


def test_slider_ranges_are_checked(monkeypatch):
    monkeypatch.delenv("SLAMEDU_STATIC", raising=False)
    monkeypatch.setitem(sys.modules, "ipywidgets", _FakeWidgets())
    with pytest.raises(ValueError, match="n_particles"):
        interactive.sliders(lambda n_particles=1: None, n_particles=(10, 100, 500))
    with pytest.raises(ValueError, match="noise"):
        interactive.sliders(lambda noise=1: None, noise=0.5)
    with pytest.raises(TypeError, match="draw"):
        interactive.sliders("not a function", n=(1, 2, 1))
