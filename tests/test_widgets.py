"""navbook.widgets: live sliders in Jupyter, a kernel-free animation in the built book."""

from __future__ import annotations

import base64
import re

import numpy as np
import pytest

from navbook import widgets
from navbook.widgets import Slider, frame_parameters, interact_figure, step_player


def _recorder():
    calls = []

    def draw(ax, **params):
        calls.append(dict(params))
        ax.plot([0, 1], [0, params.get("k", 1.0)])
        ax.set_title(repr(params))

    return draw, calls


def _frames(html: str) -> list[bytes]:
    """The PNG frames embedded by ``to_jshtml`` (``frames[i] = "data:image/png;base64,..."``)."""
    found = re.findall(r'frames\[(\d+)\] = "data:image/png;base64,([^"]*)"', html)
    assert [int(i) for i, _ in found] == list(range(len(found)))
    return [base64.b64decode(b.replace("\\\n", "")) for _, b in found]


def test_is_static_reads_the_environment(monkeypatch):
    monkeypatch.delenv(widgets.STATIC_ENV, raising=False)
    assert not widgets.is_static()
    for value, expected in [("1", True), ("yes", True), ("0", False), ("", False)]:
        monkeypatch.setenv(widgets.STATIC_ENV, value)
        assert widgets.is_static() is expected


def test_slider_specs():
    s = Slider.from_spec("k", [1, 2, 3, 4])
    assert s.values == (1, 2, 3, 4) and s.value == 2 and s.description == "k"
    s = Slider.from_spec("k", np.array([0.1, 0.2, 0.3]))
    assert s.values == (0.1, 0.2, 0.3) and isinstance(s.values[0], float) and s.value == 0.2
    s = Slider.from_spec("k", {"values": [1, 2], "value": 1, "description": "gain"})
    assert (s.value, s.description) == (1, "gain")
    for bad in ([], "abc", 3.0, {"value": 1}, {"values": [1, 2], "value": 5},
                {"values": [1], "colour": "red"}):
        with pytest.raises(ValueError, match="slider 'k'"):
            Slider.from_spec("k", bad)


def test_frame_parameters_sweep_and_grid():
    a = Slider("a", (1, 2, 3), 2)
    b = Slider("b", ("x", "y"), "x")
    sweep = frame_parameters([a, b])
    assert sweep == [{"a": 1, "b": "x"}, {"a": 2, "b": "x"}, {"a": 3, "b": "x"},
                     {"a": 2, "b": "y"}]          # (a=2, b=x) appears once
    grid = frame_parameters([a, b], "grid")
    assert len(grid) == 6 and {(f["a"], f["b"]) for f in grid} == {
        (i, j) for i in (1, 2, 3) for j in "xy"}
    with pytest.raises(ValueError, match="mode"):
        frame_parameters([a], "random")


def test_static_rendering_draws_every_frame_offline():
    draw, calls = _recorder()
    view = interact_figure(draw, k=[0.5, 1.0, 2.0], static=True)
    html = view.data
    frames = _frames(html)
    assert len(frames) == 3
    assert all(f.startswith(b"\x89PNG") for f in frames)
    assert len(set(frames)) == 3, "each frame must show its own parameter value"
    # every parameter value was drawn (frame 0 is drawn twice: once to set up the figure)
    assert {c["k"] for c in calls} == {0.5, 1.0, 2.0}
    # no network: no CDN stylesheet, no icon font classes left
    assert "http" not in html and "font-awesome" not in html and 'class="fa ' not in html
    assert 'class="anim-slider"' in html


def test_static_rendering_with_explicit_frames_and_layout():
    seen = []

    def draw(axes, k):
        seen.append((np.shape(axes), k))
        for ax in np.ravel(axes):
            ax.plot([0, k])

    view = interact_figure(draw, ncols=2, static=True,
                           static_frames=[{"k": 3}, {"k": 1}], k=[1, 2, 3])
    assert len(_frames(view.data)) == 2
    assert {k for _, k in seen} == {1, 3} and all(shape == (2,) for shape, _ in seen)
    with pytest.raises(ValueError, match="static_frames"):
        interact_figure(draw, static=True, static_frames=[{"j": 1}], k=[1, 2])


def test_static_is_the_default_when_the_book_is_built(monkeypatch):
    draw, _ = _recorder()
    monkeypatch.setenv(widgets.STATIC_ENV, "1")
    from IPython.display import HTML

    assert isinstance(interact_figure(draw, k=[1.0, 2.0]), HTML)


def test_live_rendering_has_one_slider_per_parameter_and_redraws(monkeypatch):
    import ipywidgets

    monkeypatch.delenv(widgets.STATIC_ENV, raising=False)
    draw, calls = _recorder()
    box = interact_figure(draw, k=[0.5, 1.0, 2.0], c={"values": ["r", "b"], "value": "b"})
    assert isinstance(box, ipywidgets.VBox)
    sliders = [w for w in box.children if isinstance(w, ipywidgets.SelectionSlider)]
    assert [s.description for s in sliders] == ["k", "c"]
    assert sliders[0].options == (("0.5", 0.5), ("1", 1.0), ("2", 2.0))
    assert (sliders[0].value, sliders[1].value) == (1.0, "b")
    assert calls[-1] == {"k": 1.0, "c": "b"}      # drawn once at start with the start values
    sliders[0].value = 2.0                         # moving a slider redraws with the new value
    assert calls[-1] == {"k": 2.0, "c": "b"}
    assert isinstance(box.children[-1], ipywidgets.Output)


def test_step_player_shows_every_step_in_static_mode():
    seen = []

    def draw(ax, step):
        seen.append(step)
        ax.set_title(f"step {step}")

    view = step_player(draw, [1, 10, 20, 30], static=True)
    assert len(_frames(view.data)) == 4
    assert set(seen) == {1, 10, 20, 30}
    with pytest.raises(ValueError, match="at least one step"):
        step_player(draw, [])


def test_needs_a_slider():
    with pytest.raises(ValueError, match="at least one slider"):
        interact_figure(lambda ax: None)


def test_offline_jshtml_replaces_icons():
    html = ('<link rel="stylesheet"\nhref="https://maxcdn.bootstrapcdn.com/font-awesome/4.4.0/'
            'css/font-awesome.min.css">\n<button><i class="fa fa-play"></i></button>'
            '<button><i class="fa fa-play fa-flip-horizontal"></i></button>')
    out = widgets.offline_jshtml(html)
    assert "http" not in out and "<i " not in out
    assert "\u25b6" in out and "\u25c0" in out


def test_static_player_is_labelled_with_the_parameters_of_every_frame():
    draw, _ = _recorder()
    html = interact_figure(draw, static=True, k=[0.5, 2.0], c=["a"]).data
    caption = re.search(r'<div class="navbook-frame-label" id="(navbook_label_(anim[0-9a-f]{32}))"'
                        r'[^>]*>([^<]*)</div>', html)
    assert caption, "no caption above the player"
    assert caption.group(3) == "frame 1/2: k = 0.5, c = a"
    # the script that follows the slider knows every frame's label, in frame order
    labels = re.search(r"var labels = (\[[^\]]*\]);", html).group(1)
    import json

    assert json.loads(labels) == ["k = 0.5, c = a", "k = 2, c = a"]
    name = caption.group(2)
    assert f'window["{name}"]' in html and f"{name} = new Animation(" in html
    assert len(_frames(html)) == 2


def test_label_player_escapes_and_leaves_other_html_alone():
    assert widgets.label_player("<p>no player</p>", ["x"]) == "<p>no player</p>"
    html = widgets.render_animation(lambda ax, k=1: ax.plot([0, 1], [0, k]), [{"k": 1}],
                                    labels=["a </script> & <b>"], dpi=20)
    assert "a &lt;/script&gt; &amp; &lt;b&gt;" in html
    assert "a <\\/script>" in html and html.count("</script>") == html.count("<script")


def test_stills_draws_one_panel_per_parameter_set():
    draw, calls = _recorder()
    fig = widgets.stills(draw, [{"k": 1.0}, {"k": 2.0}, {"k": 3.0}], ncols=2)
    assert calls == [{"k": 1.0}, {"k": 2.0}, {"k": 3.0}]
    axes = fig.get_axes()
    assert len(axes) == 4 and not axes[3].axison
    assert [a.get_lines()[0].get_ydata()[1] for a in axes[:3]] == [1.0, 2.0, 3.0]
    with pytest.raises(ValueError):
        widgets.stills(draw, [])
    assert widgets.frame_label({"kl": 5e-05, "kr": 0.001}) == "kl = 5e-05, kr = 0.001"
