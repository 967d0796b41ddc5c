"""Interactive figures that stay alive in the built book.

In Jupyter, :func:`interact_figure` shows sliders (ipywidgets) above a figure that is
redrawn whenever a slider moves. A built book has no kernel behind it, so a slider there
would be dead; when the environment variable ``NAVBOOK_STATIC`` is set (the book build
sets it, see ``chapters/_ext/navbook_book.py``, and so do the notebook tests, ``make
notebooks``) the same call instead precomputes a sequence of frames and returns them as a
self-contained JavaScript animation (``matplotlib.animation.FuncAnimation.to_jshtml``,
its CDN icon stylesheet removed) with its own play/step controls. Non-interactive runs
use the static form because a kernel client can block on widget messages.

The drawing function is the same in both modes::

    def draw(ax, kl=0.01):
        ax.plot(...)
        ax.set_title(f"kl = {kl}")

    interact_figure(draw, kl=[0.001, 0.01, 0.1])

This module has no counterpart in the original toolbox (whose demos were MATLAB figure
windows); it uses matplotlib's object-oriented API only and leaves no pyplot state behind.
"""

from __future__ import annotations

import html as _html
import io
import itertools
import json
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

__all__ = [
    "Slider",
    "frame_label",
    "frame_parameters",
    "interact_figure",
    "label_player",
    "is_static",
    "offline_jshtml",
    "render_animation",
    "step_player",
    "stills",
]

STATIC_ENV = "NAVBOOK_STATIC"
STATIC_DPI = 96.0      # static frames: a 7-inch figure fills the book's text column


def is_static() -> bool:
    """True when figures must work without a kernel (``NAVBOOK_STATIC`` set and not ``0``)."""
    return os.environ.get(STATIC_ENV, "") not in ("", "0", "false", "False")


@dataclass(frozen=True)
class Slider:
    """One parameter of an interactive figure: its name, its values and its start value.

    Parameters
    ----------
    name : str
        Keyword passed to the drawing function.
    values : tuple
        The values the slider can take, in order (at least one).
    value : object
        Start value; one of ``values``.
    description : str
        Label shown next to the slider (defaults to ``name``).
    """

    name: str
    values: tuple
    value: Any
    description: str = ""

    @classmethod
    def from_spec(cls, name: str, spec: Any) -> Slider:
        """Build a slider from a keyword of :func:`interact_figure`.

        ``spec`` is a ``Slider``; a sequence or 1-D array of values (start value: the
        middle one); or a dict ``{"values": seq, "value": v, "description": s}``.
        """
        if isinstance(spec, Slider):
            return spec
        value: Any = None
        description = name
        if isinstance(spec, Mapping):
            unknown = set(spec) - {"values", "value", "description"}
            if unknown or "values" not in spec:
                raise ValueError(
                    f"slider {name!r}: a dict spec needs 'values' and may have 'value', "
                    f"'description'; got keys {sorted(spec)}"
                )
            value = spec.get("value")
            description = spec.get("description", name)
            spec = spec["values"]
        if isinstance(spec, str) or not isinstance(spec, Sequence | np.ndarray):
            raise ValueError(
                f"slider {name!r}: expected a sequence of values, got {type(spec).__name__}"
            )
        values = tuple(v.item() if isinstance(v, np.generic) else v for v in spec)
        if not values:
            raise ValueError(f"slider {name!r}: needs at least one value")
        if value is None:
            value = values[(len(values) - 1) // 2]
        elif not any(_same(value, v) for v in values):
            raise ValueError(f"slider {name!r}: start value {value!r} is not one of its values")
        return cls(name=name, values=values, value=value, description=description)


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except (TypeError, ValueError):
        return a is b


def frame_parameters(
    sliders: Sequence[Slider], mode: str = "sweep"
) -> list[dict[str, Any]]:
    """The parameter sets the static rendering shows, one dict per frame.

    Parameters
    ----------
    sliders : sequence of Slider
    mode : {"sweep", "grid"}
        ``"sweep"``: every slider in turn runs through its values while the others stay
        at their start values (``sum(len(values))`` frames, fewer for duplicates);
        ``"grid"``: every combination (``prod(len(values))`` frames).

    Returns
    -------
    list of dict
        Keyword arguments for the drawing function, without repeated sets.
    """
    base = {s.name: s.value for s in sliders}
    if mode == "grid":
        names = [s.name for s in sliders]
        return [dict(zip(names, combo, strict=True))
                for combo in itertools.product(*(s.values for s in sliders))]
    if mode != "sweep":
        raise ValueError(f"mode must be 'sweep' or 'grid', got {mode!r}")
    frames: list[dict[str, Any]] = []
    for s in sliders:
        for v in s.values:
            params = {**base, s.name: v}
            if not any(all(_same(params[k], f[k]) for k in params) for f in frames):
                frames.append(params)
    if not frames:
        frames.append(base)
    return frames


def _new_figure(figsize: tuple[float, float], nrows: int, ncols: int,
                dpi: float) -> tuple[Figure, Any]:
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=True)
    return fig, axes


def _draw(fig: Figure, draw: Callable[..., Any], nrows: int, ncols: int,
          params: Mapping[str, Any]) -> None:
    fig.clear()
    axes = fig.subplots(nrows, ncols, squeeze=True)
    draw(axes, **params)


def render_animation(
    draw: Callable[..., Any],
    frames: Sequence[Mapping[str, Any]],
    *,
    figsize: tuple[float, float] = (7.0, 5.0),
    nrows: int = 1,
    ncols: int = 1,
    dpi: float = 96.0,
    interval: float = 600.0,
    default_mode: str = "once",
    labels: Sequence[str] | None = None,
) -> str:
    """Draw every frame and return a self-contained HTML/JavaScript player.

    Parameters
    ----------
    draw : callable
        ``draw(ax, **params)``; ``ax`` is one Axes (or an array of them when
        ``nrows * ncols > 1``), freshly created for every frame.
    frames : sequence of dict
        Keyword arguments for ``draw``, one dict per frame.
    figsize, dpi : figure size in inches and resolution of the frames.
    nrows, ncols : layout of the axes passed to ``draw``.
    interval : float
        Milliseconds between frames when playing.
    default_mode : {"once", "loop", "reflect"}
        What the player does at the last frame.
    labels : sequence of str, optional
        One caption per frame (e.g. ``"kl = 5e-05 m, kr = 5e-05 m"``), shown above the
        player and updated with its slider (:func:`label_player`); default
        :func:`frame_label` of every frame.

    Returns
    -------
    str
        HTML from ``FuncAnimation.to_jshtml``: the frames as embedded PNGs and a slider
        with play/step buttons, all without a kernel or any network access.
    """
    from matplotlib.animation import FuncAnimation

    if not frames:
        raise ValueError("render_animation needs at least one frame")
    frames = list(frames)
    fig, _ = _new_figure(figsize, nrows, ncols, dpi)

    def update(i: int) -> list:
        _draw(fig, draw, nrows, ncols, frames[i])
        return []

    update(0)
    anim = FuncAnimation(fig, update, frames=len(frames), interval=interval,
                         blit=False, repeat=False)
    # to_jshtml stores (not only shows) frames: every frame is drawn exactly once here.
    html = offline_jshtml(anim.to_jshtml(default_mode=default_mode))
    if labels is None:
        labels = [frame_label(f) for f in frames]
    return label_player(html, labels)


def frame_label(params: Mapping[str, Any]) -> str:
    """``"name = value, ..."`` of one frame's parameters (floats with 6 significant digits)."""
    return ", ".join(f"{k} = {_label(v)}" for k, v in params.items())


_ANIM_ID = re.compile(r"\b(anim[0-9a-f]{32}) = new Animation\(")


def label_player(html: str, labels: Sequence[str]) -> str:
    """Put a caption above a ``to_jshtml`` player that shows the current frame's label.

    The caption (``<div class="navbook-frame-label">``) starts with the first frame's
    label and follows the player's slider and buttons (the player's ``set_frame`` is
    wrapped), so a reader of the static page always sees which parameter values the
    frame shows.
    """
    m = _ANIM_ID.search(html)
    labels = [str(x) for x in labels]
    if m is None or not labels:
        return html
    name = m.group(1)
    div_id = f"navbook_label_{name}"
    js_labels = json.dumps(labels).replace("</", "<\\/")     # no "</script>" inside
    caption = (f'<div class="navbook-frame-label" id="{div_id}" style="font-family: '
               f'monospace; font-size: 0.95em; margin: 0.3em 0 0.2em 0;">'
               f"frame 1/{len(labels)}: {_html.escape(labels[0])}</div>\n")
    script = (
        "<script>\n(function() {\n"
        f"  var labels = {js_labels};\n"
        "  setTimeout(function() {\n"
        f"    var a = window[{json.dumps(name)}];\n"
        f"    var el = document.getElementById({json.dumps(div_id)});\n"
        "    if (!a || !el) { return; }\n"
        "    var orig = a.set_frame.bind(a);\n"
        "    a.set_frame = function(f) { orig(f); el.textContent = "
        "'frame ' + (f + 1) + '/' + labels.length + ': ' + labels[f]; };\n"
        "    a.set_frame(a.current_frame);\n"
        "  }, 0);\n})();\n</script>\n")
    return caption + html + script


def stills(
    draw: Callable[..., Any],
    frames: Sequence[Mapping[str, Any]],
    *,
    ncols: int = 2,
    size: tuple[float, float] = (5.0, 4.5),
    dpi: float | None = None,
) -> Figure:
    """A grid of still images, one per parameter set: ``draw(ax, **params)`` in each.

    For the combinations a text compares side by side (e.g. ``kl = kr`` against
    ``kl != kr``); every axes gets :func:`frame_label` of its parameters as title unless
    ``draw`` sets one.

    Parameters
    ----------
    draw : callable
        ``draw(ax, **params)``.
    frames : sequence of dict
    ncols : int
    size : (float, float)
        Size of one panel in inches.
    dpi : float, optional

    Returns
    -------
    Figure
        A pyplot-free figure (display it, or ``fig.savefig``).
    """
    frames = [dict(f) for f in frames]
    if not frames:
        raise ValueError("stills needs at least one parameter set")
    ncols = max(1, min(int(ncols), len(frames)))
    nrows = -(-len(frames) // ncols)
    fig = Figure(figsize=(size[0] * ncols, size[1] * nrows), dpi=dpi, layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for ax, params in zip(axes, frames, strict=False):
        draw(ax, **params)
        if not ax.get_title():
            ax.set_title(frame_label(params))
    for ax in axes[len(frames):]:
        ax.set_axis_off()
    return fig


# The player's buttons use Font Awesome icons from a CDN; the book must work offline,
# so the stylesheet link goes and every icon becomes a plain text glyph.
_CDN_LINK = re.compile(r'<link rel="stylesheet"\s+href="https?://[^"]*font-awesome[^"]*">\s*')
_ICON = re.compile(r'<i class="fa fa-([a-z-]+)(?: fa-flip-horizontal)?"></i>')
_GLYPHS = {
    "minus": "\u2212", "plus": "+", "fast-backward": "|\u25c0", "step-backward": "\u25c1",
    "play": "\u25b6", "pause": "\u275a\u275a", "step-forward": "\u25b7",
    "fast-forward": "\u25b6|",
}


def offline_jshtml(html: str) -> str:
    """Remove the Font Awesome CDN link from ``to_jshtml`` output; icons become glyphs.

    The reverse-play button (``fa-play fa-flip-horizontal``) becomes a left triangle.
    """
    html = _CDN_LINK.sub("", html)

    def glyph(m: re.Match) -> str:
        if "flip-horizontal" in m.group(0):
            return "<span>\u25c0</span>"
        return f"<span>{_GLYPHS.get(m.group(1), m.group(1))}</span>"

    return _ICON.sub(glyph, html)


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def interact_figure(
    draw: Callable[..., Any],
    *,
    figsize: tuple[float, float] = (7.0, 5.0),
    nrows: int = 1,
    ncols: int = 1,
    static: bool | None = None,
    static_frames: Sequence[Mapping[str, Any]] | str = "sweep",
    dpi: float | None = None,
    interval: float = 600.0,
    **sliders: Any,
):
    """A figure with sliders: live in Jupyter, a precomputed animation in the built book.

    Parameters
    ----------
    draw : callable
        ``draw(ax, **params)`` draws one state of the figure on fresh axes (one Axes, or
        an array of shape ``(nrows, ncols)`` squeezed as by ``Figure.subplots``).
    figsize : (float, float)
        Figure size in inches.
    nrows, ncols : int
        Layout of the axes passed to ``draw``.
    static : bool, optional
        Force the static (``True``) or live (``False``) rendering; default
        :func:`is_static`.
    static_frames : "sweep", "grid" or sequence of dict
        Which parameter sets the static animation shows (see :func:`frame_parameters`),
        or the list of them.
    dpi : float, optional
        Resolution (default 96 for static frames, the book column's scale; 100 live).
    interval : float
        Milliseconds between frames of the static animation.
    **sliders
        One keyword per parameter of ``draw``: a sequence of values, a
        ``{"values": ..., "value": ..., "description": ...}`` dict, or a :class:`Slider`.

    Returns
    -------
    ipywidgets.VBox or IPython.display.HTML
        Live: the sliders and an output area (display it, or let it be the cell's
        value). Static: the animation's HTML.

    Examples
    --------
    >>> def draw(ax, k=1.0):
    ...     ax.plot([0, 1], [0, k])
    >>> view = interact_figure(draw, k=[0.5, 1.0, 2.0], static=True)   # doctest: +SKIP
    """
    if not sliders:
        raise ValueError("interact_figure needs at least one slider keyword")
    specs = [Slider.from_spec(name, spec) for name, spec in sliders.items()]
    if static is None:
        static = is_static()
    if static:
        from IPython.display import HTML

        if isinstance(static_frames, str):
            frames = frame_parameters(specs, static_frames)
        else:
            frames = [dict(f) for f in static_frames]
            names = {s.name for s in specs}
            for f in frames:
                if set(f) != names:
                    raise ValueError(
                        f"static_frames entries must set exactly {sorted(names)}, got {sorted(f)}"
                    )
        html = render_animation(draw, frames, figsize=figsize, nrows=nrows, ncols=ncols,
                                dpi=STATIC_DPI if dpi is None else dpi, interval=interval)
        return HTML(html)
    return _live(draw, specs, figsize=figsize, nrows=nrows, ncols=ncols,
                 dpi=100.0 if dpi is None else dpi)


def _live(draw: Callable[..., Any], specs: Sequence[Slider], *, figsize, nrows, ncols, dpi):
    import ipywidgets as widgets
    from IPython.display import Image, display

    controls = {}
    for s in specs:
        options = [(_label(v), v) for v in s.values]
        index = next(i for i, v in enumerate(s.values) if _same(v, s.value))
        controls[s.name] = widgets.SelectionSlider(
            options=options, index=index, description=s.description,
            continuous_update=False, style={"description_width": "initial"},
            layout=widgets.Layout(width="32em"),
        )
    out = widgets.Output()
    fig, _ = _new_figure(figsize, nrows, ncols, dpi)

    def update(**params: Any) -> None:
        _draw(fig, draw, nrows, ncols, params)
        png = _png(fig)
        with out:
            out.clear_output(wait=True)
            display(Image(data=png, format="png"))

    widgets.interactive_output(update, controls)
    box = widgets.VBox([*controls.values(), out])
    box.navbook_update = update  # for tests and for redrawing by hand
    box.navbook_controls = controls
    return box


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def step_player(
    draw: Callable[..., Any],
    steps: Sequence[int],
    *,
    name: str = "step",
    value: int | None = None,
    **kwargs: Any,
):
    """Step through a sequence (e.g. the steps of a SLAM run) with one slider.

    ``draw(ax, step=k)`` draws state ``k``; ``steps`` lists the values the slider offers
    (the static book shows every one as a frame, so keep it to a few dozen). Other
    keywords go to :func:`interact_figure`.
    """
    steps = list(steps)
    if not steps:
        raise ValueError("step_player needs at least one step")
    spec = {"values": steps, "value": steps[-1] if value is None else value}
    return interact_figure(draw, static_frames=[{name: k} for k in steps],
                           **kwargs, **{name: spec})
