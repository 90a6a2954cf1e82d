"""``model.png`` of the FMUs (FMI 2.0, 2.1: the icon a tool shows), drawn at build time.

Shapes only (no text: glyph rendering depends on the FreeType build), drawn with
matplotlib's Agg renderer into a 128 x 128 pixel PNG without metadata (no software or date
chunk), so the same matplotlib gives the same bytes. The controller is a car keeping its
lane on a curve under a safe band; the plant a single-track (bicycle) model with a steered
front wheel.
"""

from __future__ import annotations

import io

import numpy as np

SIZE_PX = 128
DPI = 64


def _controller(ax) -> None:
    s = np.linspace(0.0, 1.0, 60)
    centre_x = 0.5 + 0.28 * s ** 2                       # a lane bending to the right
    for offset, style, colour in ((-0.22, "-", "#ffffff"), (0.22, "-", "#ffffff"),
                                  (0.0, (0, (2, 2)), "#f2c200")):
        ax.plot(centre_x + offset, s, linestyle=style, color=colour, linewidth=2.2)
    ax.fill_betweenx(s, centre_x - 0.1, centre_x + 0.1, color="#3fae49", alpha=0.45,
                     linewidth=0)                          # the barrier's safe band
    car = np.array([[-0.06, -0.1], [0.06, -0.1], [0.06, 0.1], [-0.06, 0.1]])
    ax.fill(0.5 + car[:, 0], 0.3 + car[:, 1], color="#1f5aa6")
    ax.annotate("", xy=(0.62, 0.6), xytext=(0.5, 0.4),
                arrowprops={"arrowstyle": "-|>", "color": "#e8590c", "linewidth": 2.5})


def _plant(ax) -> None:
    ax.plot([0.5, 0.5], [0.2, 0.8], color="#303030", linewidth=3)     # the body axis
    for y, angle in ((0.22, 0.0), (0.78, 0.35)):                     # rear, front (steered)
        c, sn = np.cos(angle), np.sin(angle)
        half = np.array([[-0.035, -0.11], [0.035, -0.11], [0.035, 0.11], [-0.035, 0.11]])
        rot = half @ np.array([[c, sn], [-sn, c]])
        ax.fill(0.5 + rot[:, 0], y + rot[:, 1], color="#1f5aa6")
    ax.add_patch(_circle((0.5, 0.46), 0.045, "#e8590c"))              # centre of gravity
    ax.annotate("", xy=(0.76, 0.66), xytext=(0.5, 0.46),             # its velocity
                arrowprops={"arrowstyle": "-|>", "color": "#3fae49", "linewidth": 2.5})


def _circle(xy, r, colour):
    from matplotlib.patches import Circle
    return Circle(xy, r, color=colour)


DRAW = {"LaneKeepingController": _controller, "BicyclePlant": _plant}


def model_icon(model_identifier: str) -> bytes:
    """The PNG bytes of the model's icon (a plain square for a model without a drawing)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(SIZE_PX / DPI, SIZE_PX / DPI), dpi=DPI)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.0)
    ax.set_axis_off()
    fig.patch.set_facecolor("#8a8f94" if model_identifier == "LaneKeepingController"
                            else "#dfe3e6")
    draw = DRAW.get(model_identifier)
    if draw is not None:
        draw(ax)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    return buf.getvalue()
