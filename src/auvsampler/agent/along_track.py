"""A cell observation moved to its cell's centre along the gradient its vehicle measured.

A map holds the water at the cells' centres. A vehicle holding its depth along a line through
the centres averages about a hundred samples a cell, centred on the centre; a yo-yo crosses a
layer's band in a few metres, anywhere in the cell, and across a front (0.3 C per km) a
crossing 100 m from the centre is 0.03 C off it. The change is taken from the vehicle's own
last observation of the same layer: with ``p`` and ``v`` the mean position and value of the
samples of this observation, ``p0`` and ``v0`` those of the last one,

    value_at_centre = v + (v - v0) / |p - p0| * (centre - p) . (p - p0) / |p - p0|

the measured gradient along the track times the centre's distance ahead along it. An
observation is left as it is when the last one of its layer lies less than
:data:`MIN_SPACING_CELLS` or more than :data:`MAX_SPACING_CELLS` away, or was closed more than
:data:`MAX_GAP_S` before (a turn, a gap in the track, the first cell of a layer).

The prior's gradient would do the same without a second crossing where the forecast places its
fronts right; where it places them a kilometre or more off it moves the observations the wrong
way (see docs/benchmarks.md, "Observations moved to their cell's centre").
"""

from __future__ import annotations

import math

from auvsampler.grid import Cell

#: Nearest last observation of a layer a gradient is taken from, in cells (two crossings of
#: one pass through a cell are closer and mostly noise apart).
MIN_SPACING_CELLS = 0.3

#: Farthest last observation of a layer a gradient is taken from, in cells.
MAX_SPACING_CELLS = 2.0

#: Oldest last observation of a layer a gradient is taken from, in seconds.
MAX_GAP_S = 600.0


class AlongTrackShift:
    """One vehicle's observations moved to their cells' centres (see the module docstring);
    positions in cell units, cell ``(ix, iy)`` spanning ``[ix, ix + 1) x [iy, iy + 1)``."""

    def __init__(self) -> None:
        self._last: dict[int, tuple[float, float, float, float]] = {}
        """Per layer: the last observation's mean position, value (unshifted) and time."""

    def value_at_centre(self, cell: Cell, layer: int, x: float, y: float, value_c: float,
                        time_s: float) -> float:
        """The observation's value at the centre of ``cell`` (``x, y``: its samples' mean
        position); remembered as the layer's last."""
        last = self._last.get(layer)
        self._last[layer] = (x, y, value_c, time_s)
        if last is None or time_s - last[3] > MAX_GAP_S:
            return value_c
        dx, dy = x - last[0], y - last[1]
        spacing = math.hypot(dx, dy)
        if not MIN_SPACING_CELLS <= spacing <= MAX_SPACING_CELLS:
            return value_c
        gradient = (value_c - last[2]) / spacing  # C per cell along the track
        ahead = ((cell[0] + 0.5 - x) * dx + (cell[1] + 0.5 - y) * dy) / spacing
        return value_c + gradient * ahead
