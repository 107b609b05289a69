"""Draw a stored occupancy grid as a PNG (matplotlib's Agg canvas, no pyplot state).

The grid's array convention (:mod:`core.perception.grid`) is kept: row 0 is the
front edge and column 0 the left edge, so drawn as an image the robot faces up.
"""

from __future__ import annotations

import io
from collections.abc import Mapping

import numpy as np

PICTURE_PX = 480
"""Width and height of the picture, pixels."""
_DPI = 100

# (col0, row0, width, height) of each direction's half-grid in cell units (see quadrants()).
_QUADRANTS: dict[str, tuple[tuple[float, float, float, float], str]] = {
    "front": ((0, 0, 32, 16), "tab:blue"),
    "left": ((0, 0, 16, 32), "tab:orange"),
    "back": ((0, 16, 32, 16), "tab:green"),
    "right": ((16, 0, 16, 32), "tab:purple"),
}
# Where each direction's label is written (x, y in cell units) and its alignment.
_LABEL_AT: dict[str, tuple[float, float, str, str, float]] = {
    "front": (16, 0.6, "center", "top", 0),
    "back": (16, 31.4, "center", "bottom", 0),
    "left": (0.6, 16, "left", "center", 90),
    "right": (31.4, 16, "right", "center", -90),
}


def render_grid_png(
    logodds: np.ndarray,
    *,
    labels: Mapping[str, str | None],
    oracle_labels: Mapping[str, str | None],
) -> bytes:
    """A ``PICTURE_PX`` square PNG of a (32, 32) log-odds grid: white free, black occupied."""
    # Imported here: matplotlib takes most of a second to import and only this route needs it.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    probability = 1.0 / (1.0 + np.exp(-np.asarray(logodds, dtype=np.float64)))
    size_in = PICTURE_PX / _DPI
    figure = Figure(figsize=(size_in, size_in), dpi=_DPI)
    canvas = FigureCanvasAgg(figure)
    axes = figure.add_axes((0, 0, 1, 1))
    axes.imshow(1.0 - probability, cmap="gray", vmin=0.0, vmax=1.0, extent=(0, 32, 32, 0))
    axes.set_xlim(0, 32)
    axes.set_ylim(32, 0)
    axes.set_axis_off()
    inset = {"front": 0.15, "left": 0.35, "back": 0.55, "right": 0.75}
    for direction, ((col, row, width, height), colour) in _QUADRANTS.items():
        pad = inset[direction]  # so overlapping outlines stay visible side by side
        axes.add_patch(Rectangle((col + pad, row + pad), width - 2 * pad, height - 2 * pad,
                                 fill=False, edgecolor=colour, linewidth=1.5))  # fmt: skip
    for direction, (x, y, ha, va, rotation) in _LABEL_AT.items():
        label = labels.get(direction) or "?"
        oracle = oracle_labels.get(direction)
        text = label if oracle is None else f"{label} (oracle: {oracle})"
        axes.text(x, y, f"{direction}: {text}", ha=ha, va=va, rotation=rotation, fontsize=9,
                  color="white", bbox={"facecolor": _QUADRANTS[direction][1], "alpha": 0.8,
                                       "pad": 2, "edgecolor": "none"})  # fmt: skip
    # The robot at the centre, facing up (the front edge).
    axes.add_patch(Polygon([(16, 14.8), (15.2, 16.8), (16.8, 16.8)], color="red"))
    buffer = io.BytesIO()
    canvas.print_png(buffer)
    return buffer.getvalue()
