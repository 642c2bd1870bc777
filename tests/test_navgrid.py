"""The navigable-floor grid: section filling, clearance and geodesic distances."""

import numpy as np
import pytest

from midbench.envs.navgrid import CELL, _fill_closed_sections, _rasterize_segments


def _square(x0, y0, x1, y1):
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)


def test_fill_is_even_odd_per_group():
    origin, shape = np.array([0.0, 0.0]), (40, 40)
    outer, inner = _square(0.5, 0.5, 3.5, 3.5), _square(1.5, 1.5, 2.5, 2.5)
    ring = _fill_closed_sections(np.concatenate([outer, inner]), np.zeros(8, int), origin, shape)
    assert ring[10, 10] and not ring[20, 20] and not ring[2, 2]
    # the same two squares as two solids: both filled
    both = _fill_closed_sections(np.concatenate([outer, inner]), np.repeat([0, 1], 4), origin, shape)
    assert both[20, 20] and both[10, 10]
    assert both.sum() == pytest.approx((3.0 / CELL) ** 2, rel=0.05)


def test_outline_marks_only_the_cells_it_crosses():
    mask = _rasterize_segments(_square(0.55, 0.55, 2.55, 2.55), np.array([0.0, 0.0]), (30, 30))
    assert mask[5, 15] and mask[15, 5] and not mask[15, 15]


def test_geodesic_distance_goes_around_walls(make_env):
    env = make_env("MidPlan-v0")
    grid = env.unwrapped.sim.navgrid
    rows, cols = np.nonzero(grid.fits)
    goal = grid.cell_centers(rows[0], cols[0])
    field = grid.distance_field(grid.disk_mask(goal, 0.3))
    centers = grid.cell_centers(*np.nonzero(grid.fits))
    straight = np.linalg.norm(centers - goal, axis=1) - 0.3
    assert np.isfinite(field[grid.fits]).all()  # one connected component
    assert (field[grid.fits] >= straight - 2 * CELL).all()  # never shorter than the straight line
    assert (field[grid.fits] > 1.5 * straight + 1).any()  # walls make some paths much longer
    assert np.isinf(field[~grid.fits]).all()
