"""Interactive pages of episodes and recordings: one self-contained HTML file (``spinback view``).

A page holds a 3D view (drag to turn, scroll to zoom) above a top view (x against y) and a side
view (z against y) of the same layers: the table and the net; for an episode the camera's
frames, the serve's flight with its bounce, the ball at the hitting plane, the racket normal,
the return, its landing point and the target; for a recording the samples, the samples
fitted, the predicted flight, and the predicted and recorded bounce and hitting-plane ball.
Several episodes share one page: a menu shows one at a time. Clicking a legend entry hides a
layer in all three views.

This module is the only place plotly is imported (inside the functions: the ``[viewer]``
extra). plotly.js is written into the page, so it opens without a network. Colours are those
of the env's pictures (:mod:`spinback.env.render`), Okabe-Ito's colour-blind-safe palette.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from spinback._util.io import atomic_write_text
from spinback.env.render import EpisodeScene
from spinback.experiments.recording_scene import RecordingScene
from spinback.physics import Table

if TYPE_CHECKING:  # only for annotations: nothing of plotly loads at import
    import plotly.graph_objects as go

__all__ = [
    "COLOURS",
    "check_plotly",
    "episodes_figure",
    "recording_figure",
    "write_html",
]

FloatArray = NDArray[np.float64]

#: Layer → colour (Okabe-Ito, as the env's pictures).
COLOURS = {
    "table": "#56B4E9",
    "lines": "#000000",
    "incoming": "#0072B2",
    "frames": "#000000",
    "bounce": "#E69F00",
    "hit": "#CC79A7",
    "normal": "#D55E00",
    "return": "#009E73",
    "target": "#D55E00",
    "landing": "#009E73",
    "prediction": "#D55E00",
}
_NORMAL_LENGTH = 0.25  # m, drawn length of the racket normal
# The 3D view draws its markers as font glyphs, and a browser without the glyph of "x" or
# "cross" shows a box: they are drawn open-square/open-diamond there (the 2D views keep them).
_SYMBOLS_3D = {"x": "square-open", "cross": "diamond-open"}
_TABLE_FILL = "rgba(86, 180, 233, 0.25)"  # the table colour, translucent
_HINT = "install the [viewer] extra: pip install 'spinback[viewer]' (plotly)"


@dataclass(frozen=True)
class _Layer:
    """One thing drawn in the three views: a line or markers through (K, 3) points."""

    name: str
    colour: str
    points: FloatArray
    mode: str = "lines"  # "lines" or "markers"
    symbol: str = "circle"
    size: float = 4.0
    width: float = 3.0
    dash: str = "solid"
    hover: Sequence[str] | None = None
    fill: bool = False  # a closed outline filled in the table's colour


def check_plotly() -> None:
    """Raise a ValueError naming the ``[viewer]`` extra when plotly is not installed."""
    _plotly()


def _plotly() -> Any:
    try:
        import plotly.graph_objects as go
    except ImportError as exc:
        raise ValueError(f"spinback view needs plotly: {_HINT} ({exc})") from exc
    return go


def _point(name: str, colour: str, p: Any, symbol: str, size: float = 7.0) -> _Layer:
    return _Layer(
        name, colour, np.asarray(p, dtype=np.float64).reshape(1, 3), "markers", symbol, size
    )


def _episode_layers(scene: EpisodeScene) -> list[_Layer]:
    c = COLOURS
    k = len(scene.observed)
    layers = [
        _Layer("incoming flight", c["incoming"], scene.incoming),
        _Layer(
            "camera frames",
            c["frames"],
            scene.observed,
            "markers",
            size=2.5,
            hover=[f"frame {i + 1} of {k}" for i in range(k)],
        ),
        _point("bounce", c["bounce"], scene.bounce, "circle"),
        _point("hit point", c["hit"], scene.hit, "diamond"),
    ]
    if scene.normal is not None:
        tip = scene.hit + _NORMAL_LENGTH * np.asarray(scene.normal)
        layers.append(_Layer("racket normal", c["normal"], np.vstack([scene.hit, tip]), width=6))
    if scene.outgoing is not None:
        layers.append(_Layer("return flight", c["return"], scene.outgoing))
    layers.append(_point("target", c["target"], [*scene.target, 0.0], "x", 8))
    if scene.landing is not None:
        layers.append(_point("landing", c["landing"], [*scene.landing, 0.0], "square"))
    return layers


def _recording_layers(scene: RecordingScene) -> list[_Layer]:
    c = COLOURS
    t0 = float(scene.t[0])
    layers = [
        _Layer(
            "recorded samples (truth)",
            c["incoming"],
            scene.samples,
            "markers",
            size=2.5,
            hover=[f"t = {ti - t0:.4f} s" for ti in scene.t],
        ),
        _Layer("samples fitted", c["frames"], scene.fitted, "markers", size=4),
        _Layer(
            "predicted flight",
            c["prediction"],
            scene.predicted,
            dash="dash",
            hover=[f"t = {ti - t0:.4f} s" for ti in scene.predicted_t],
        ),
    ]
    if scene.bounce_recorded is not None:
        layers.append(_point("recorded bounce", c["bounce"], scene.bounce_recorded, "circle"))
    if scene.bounce_predicted is not None:
        layers.append(_point("predicted bounce", c["prediction"], scene.bounce_predicted, "x"))
    if scene.hit_recorded is not None:
        layers.append(_point("recorded hit plane", c["hit"], scene.hit_recorded, "diamond"))
    if scene.hit_predicted is not None:
        layers.append(_point("predicted hit plane", c["prediction"], scene.hit_predicted, "cross"))
    return layers


def _table_layers(table: Table) -> list[_Layer]:
    hw, hl = table.width / 2, table.length / 2
    edge = np.array([[-hw, -hl, 0], [hw, -hl, 0], [hw, hl, 0], [-hw, hl, 0], [-hw, -hl, 0]])
    post = hw + table.net_overhang
    net = np.array(
        [[-post, 0, 0], [-post, 0, table.net_top], [post, 0, table.net_top], [post, 0, 0]]
    )
    centre = np.array([[0.0, -hl, 0.0], [0.0, hl, 0.0]])
    return [
        _Layer("table", COLOURS["lines"], edge, width=2, fill=True),
        _Layer("centre line", COLOURS["lines"], centre, width=1),
        _Layer("net", COLOURS["lines"], net, width=3),
    ]


# The three views: 3D, top (x against y), side (z against y); rows/cols of the subplot grid.
_VIEWS = (("3d", 1, 1), ("top", 2, 1), ("side", 2, 2))


def _hover(layer: _Layer, axes: str) -> str:
    """The hover template: the layer's own text (if any), its name, the coordinates."""
    text = "%{text}<br>" if layer.hover is not None else ""
    coords = ", ".join(f"{a} %{{{v}:.3f}}" for a, v in zip(axes, "xyz", strict=False))
    return f"{text}{layer.name}<br>{coords} m<extra></extra>"


def _traces(go: Any, layer: _Layer, group: str, visible: bool, legend: bool) -> list[Any]:
    """The layer's trace in each view (the 3D one carries the legend entry)."""
    p = layer.points
    common: dict[str, Any] = {
        "name": layer.name,
        "legendgroup": group,
        "visible": visible,
        "mode": layer.mode,
        "text": list(layer.hover) if layer.hover is not None else None,
    }
    line = {"color": layer.colour, "dash": layer.dash}
    out = []
    for view, _row, _col in _VIEWS:
        if view == "3d":
            out.append(
                go.Scatter3d(
                    x=p[:, 0],
                    y=p[:, 1],
                    z=p[:, 2],
                    line={**line, "width": layer.width},
                    marker={
                        "color": layer.colour,
                        "size": layer.size,
                        "symbol": _SYMBOLS_3D.get(layer.symbol, layer.symbol),
                    },
                    showlegend=legend,
                    hovertemplate=_hover(layer, "xyz"),
                    **common,
                )
            )
            continue
        # The 2D views put y (along the table) across: x (top) or z (side) up.
        up = 0 if view == "top" else 2
        fill = {"fill": "toself", "fillcolor": _TABLE_FILL} if layer.fill and view == "top" else {}
        out.append(
            go.Scatter(
                **fill,
                x=p[:, 1],
                y=p[:, up],
                line={**line, "width": max(1.0, layer.width / 2)},
                marker={"color": layer.colour, "size": layer.size + 2, "symbol": layer.symbol},
                showlegend=False,
                hovertemplate=_hover(layer, "yx" if view == "top" else "yz"),
                **common,
            )
        )
    return out


def _figure(go: Any, title: str) -> Any:
    from plotly.subplots import make_subplots

    fig = make_subplots(
        rows=2,
        cols=2,
        specs=[[{"type": "scene", "colspan": 2}, None], [{"type": "xy"}, {"type": "xy"}]],
        row_heights=[0.64, 0.36],
        vertical_spacing=0.06,
        horizontal_spacing=0.07,
        subplot_titles=("", "top view", "side view"),
    )
    fig.update_layout(
        title={"text": title, "x": 0.01, "font": {"size": 14}},
        template="plotly_white",
        height=900,
        margin={"l": 40, "r": 20, "t": 70, "b": 40},
        legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.8)"},
        scene={
            "xaxis": {"title": {"text": "x, m"}, "range": [-1.2, 1.2]},
            "yaxis": {"title": {"text": "y, m"}, "range": [-2.0, 2.0]},
            "zaxis": {"title": {"text": "z, m"}, "range": [-0.1, 0.9]},
            # Equal metres on every axis: the flights keep their true shape.
            "aspectmode": "manual",
            "aspectratio": {"x": 2.4 / 2.0, "y": 4.0 / 2.0, "z": 1.0 / 2.0},
            "camera": {"eye": {"x": -1.6, "y": -1.2, "z": 0.7}},
        },
    )
    fig.update_xaxes(title_text="y, m", row=2)
    fig.update_yaxes(title_text="x, m", row=2, col=1, scaleanchor="x", scaleratio=1)
    fig.update_yaxes(title_text="z, m", row=2, col=2)
    return fig


def _add_table(go: Any, fig: Any, table: Table) -> None:
    """The table's lines in every view, its surface in the 3D view."""
    hw, hl = table.width / 2, table.length / 2
    surface = go.Mesh3d(
        x=[-hw, hw, hw, -hw],
        y=[-hl, -hl, hl, hl],
        z=[0.0, 0.0, 0.0, 0.0],
        i=[0, 0],
        j=[1, 2],
        k=[2, 3],
        color=COLOURS["table"],
        opacity=0.3,
        hoverinfo="skip",
        name="table surface",
        showlegend=False,
    )
    fig.add_trace(surface, row=1, col=1)
    for layer in _table_layers(table):
        _add(fig, _traces(go, layer, layer.name, True, layer.name == "net"))


def _add(fig: Any, traces: list[Any]) -> None:
    for trace, (_view, row, col) in zip(traces, _VIEWS, strict=True):
        fig.add_trace(trace, row=row, col=col)


def episodes_figure(
    scenes: Sequence[EpisodeScene], labels: Sequence[str], title: str = "episodes"
) -> go.Figure:
    """One page of several episodes, one shown at a time (a menu picks it).

    Args:
        scenes: the episodes' scenes.
        labels: one menu entry per scene (e.g. ``episode 17 · net``).
        title: the page's heading; each episode's caption follows it.
    """
    if not scenes or len(scenes) != len(labels):
        raise ValueError(f"need one label per scene and at least one, got {len(labels)}")
    go = _plotly()
    fig = _figure(go, f"{title}<br><sup>{scenes[0].caption}</sup>")
    _add_table(go, fig, scenes[0].table)
    fixed = len(fig.data)
    owner: list[int] = []
    for k, scene in enumerate(scenes):
        for layer in _episode_layers(scene):
            _add(fig, _traces(go, layer, layer.name, k == 0, True))
            owner.extend([k] * len(_VIEWS))
    buttons = []
    for k, (scene, label) in enumerate(zip(scenes, labels, strict=True)):
        visible = [True] * fixed + [o == k for o in owner]
        heading = f"{title}<br><sup>{scene.caption}</sup>"
        buttons.append(
            {
                "label": label,
                "method": "update",
                "args": [{"visible": visible}, {"title.text": heading}],
            }
        )
    if len(scenes) > 1:
        fig.update_layout(
            updatemenus=[
                {
                    "buttons": buttons,
                    "direction": "down",
                    "x": 0.5,
                    "xanchor": "center",
                    "y": 1.05,
                    "yanchor": "bottom",
                    "showactive": True,
                }
            ]
        )
    return fig


def recording_figure(scene: RecordingScene, title: str = "recording") -> go.Figure:
    """One page of a recording, its prediction and the truth."""
    go = _plotly()
    fig = _figure(go, f"{title}<br><sup>{scene.caption}</sup>")
    _add_table(go, fig, scene.table)
    for layer in _recording_layers(scene):
        _add(fig, _traces(go, layer, layer.name, True, True))
    plane = np.array([[-0.9, scene.hit_plane, 0.0], [0.9, scene.hit_plane, 0.0]])
    _add(
        fig,
        _traces(
            go,
            _Layer("hitting plane", COLOURS["hit"], plane, width=1, dash="dot"),
            "plane",
            True,
            True,
        ),
    )
    return fig


def write_html(figure: go.Figure, path: str | Path) -> Path:
    """Write ``figure`` as one self-contained HTML file (plotly.js inside; no network needed).

    Returns:
        The path written.
    """
    html = figure.to_html(include_plotlyjs=True, full_html=True, config={"displaylogo": False})
    path = Path(path)
    atomic_write_text(path, html)
    return path
