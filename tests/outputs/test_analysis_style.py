"""Maps are drawn north up, east right, with the grid's (0, 0) cell in the south-east corner."""

from __future__ import annotations

import io

import numpy as np
from matplotlib.colors import Normalize, to_rgb
from matplotlib.figure import Figure
from PIL import Image

from auvsampler.analysis.style import (
    LAND_COLOUR,
    draw_map,
    extent_km,
    temperature_cmap,
    temperature_norm,
    to_image,
)
from auvsampler.grid import MissionGrid


def test_image_pixels_sit_at_their_cells_positions():
    grid = MissionGrid(63.9, 8.6, 4, 3, 250.0)
    arr = np.arange(12.0).reshape(4, 3)
    image = to_image(arr)
    assert image.shape == (3, 4)
    west, _, south, _ = extent_km(grid)
    size_km = 0.25
    for ix in range(4):
        for iy in range(3):
            e_m, n_m = grid.cell_east_north_m(ix, iy)
            col = int((e_m / 1000.0 - west) // size_km)
            row = int((n_m / 1000.0 - south) // size_km)  # origin="lower": row 0 is south
            assert image[row, col] == arr[ix, iy]


def _render(grid: MissionGrid, values=None) -> np.ndarray:
    fig = Figure(figsize=(4, 3), dpi=50)
    ax = fig.add_axes((0, 0, 1, 1))
    draw_map(ax, grid, values, cmap=temperature_cmap(), norm=Normalize(0, 1), labels=False)
    ax.set_axis_off()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return np.asarray(Image.open(buf).convert("RGB"), float) / 255.0


def test_south_east_land_cell_is_drawn_bottom_right():
    land = np.zeros((4, 3), bool)
    land[0, 0] = True  # ix=0 is the east edge, iy=0 the south edge
    pixels = _render(MissionGrid(63.9, 8.6, 4, 3, 250.0, land))
    h, w, _ = pixels.shape
    grey = np.array(to_rgb(LAND_COLOUR))
    assert np.allclose(pixels[int(h * 0.9), int(w * 0.9)], grey, atol=0.02)  # bottom right
    for y, x in ((0.1, 0.1), (0.1, 0.9), (0.9, 0.1)):
        assert not np.allclose(pixels[int(h * y), int(w * x)], grey, atol=0.05)


def test_warm_north_west_cell_is_drawn_top_left():
    grid = MissionGrid(63.9, 8.6, 4, 3, 250.0)
    values = np.zeros((4, 3))
    values[3, 2] = 1.0  # ix = nx-1 is the west edge, iy = ny-1 the north edge
    pixels = _render(grid, values)
    h, w, _ = pixels.shape
    hot = np.array(temperature_cmap()(1.0)[:3])
    cold = np.array(temperature_cmap()(0.0)[:3])
    assert np.allclose(pixels[int(h * 0.1), int(w * 0.1)], hot, atol=0.02)
    assert np.allclose(pixels[int(h * 0.9), int(w * 0.9)], cold, atol=0.02)


def test_temperature_norm_spans_all_fields():
    norm = temperature_norm(np.array([[7.0, np.nan]]), None, np.array([6.5, 7.2]))
    assert (norm.vmin, norm.vmax) == (6.5, 7.2)
