"""The global map's assignment worked out by hand (issue 19, item 7: mutants of
``global_assign`` must die by a behaviour test, not only by the comparison with the twin).

The kernel is called directly, on a 5 × 5 grid at 0.2 m whose cell ``(row, col)`` has its
centre at ``(x0 + col·r, y0 + row·r)`` with ``x0 = 1.0``, ``y0 = 2.0``; ceiling threshold 1.0 m,
ceiling height 2.0 m. Layers are int16 millimetres, −32768 for never observed."""

import numpy as np
import pytest

from baywindow.grids import _kernels as K

U = -32768


def grids():
    return (np.full((5, 5), U, np.int16), np.full((5, 5), U, np.int16),
            np.zeros((5, 5), np.uint16))


def assign(points, floor, ceiling, stamp, overwrite=False, stamp_value=7):
    pts = np.asarray(points, dtype=np.float64)
    return K.global_assign(pts, len(pts), floor, ceiling, stamp, 1.0, 2.0, 0.2, 1.0, 2.0,
                           overwrite, stamp_value)


def test_the_largest_height_of_a_cell_wins():
    floor, ceiling, stamp = grids()
    n = assign([[1.4, 2.2, 0.3], [1.45, 2.25, 0.5], [1.35, 2.15, 0.1]], floor, ceiling, stamp)
    assert n == 3
    assert floor[1, 2] == 500
    assert np.count_nonzero(floor != U) == 1 and np.all(ceiling == U)


@pytest.mark.parametrize(("x", "y", "cell"), [(1.0 + 0.7 * 0.2, 2.0, (0, 1)),
                                              (1.0 + 0.3 * 0.2, 2.0, (0, 0)),
                                              (1.0, 2.0 + 0.7 * 0.2, (1, 0)),
                                              (1.0 + 3.49 * 0.2, 2.0 + 2.51 * 0.2, (3, 3))])
def test_a_point_goes_to_the_cell_of_the_nearest_centre(x, y, cell):
    floor, ceiling, stamp = grids()
    assign([[x, y, 0.25]], floor, ceiling, stamp)
    assert np.argwhere(floor != U).tolist() == [list(cell)]
    assert floor[cell] == 250


@pytest.mark.parametrize("seed", range(3))
def test_the_map_puts_each_point_in_the_cell_of_its_nearest_centre(seed):
    """The tiled map the Mapper writes (``GlobalElevationMap.assign_points``): points at random
    offsets within random cells, some across tile edges and on both sides of the origin, each
    in its own cell: each reading lands in the cell whose centre (``(j·r, i·r)``) is nearest,
    with its height, and nowhere else."""
    from baywindow.config import GlobalMapConfig
    from baywindow.grids.global_map import GlobalElevationMap

    rng = np.random.default_rng(seed)
    g = GlobalElevationMap(GlobalMapConfig())
    r = g.resolution
    flat = rng.choice(120 * 120, size=40, replace=False)
    cells = np.column_stack([flat // 120 - 60, flat % 120 - 60])  # (i, j)
    off = rng.uniform(-0.45, 0.45, size=(40, 2))
    x = (cells[:, 1] + off[:, 0]) * r
    y = (cells[:, 0] + off[:, 1]) * r
    z = rng.uniform(0.2, 0.8, 40)
    g.assign_points(np.column_stack([x, y, z]))
    box = g.extent
    floor = g.layer("floor_mm", box)
    assert np.count_nonzero(floor != U) == 40
    for (i, j), h in zip(cells, z, strict=True):
        assert floor[i - box.row0, j - box.col0] == round(h * 1000.0), (i, j)


def test_points_off_the_grid_are_not_assigned():
    floor, ceiling, stamp = grids()
    n = assign([[1.0 - 0.11, 2.0, 0.2], [1.0 + 4.51 * 0.2, 2.0, 0.2], [np.nan, 2.0, 0.2]],
               floor, ceiling, stamp)
    assert n == 0 and np.all(floor == U) and not stamp.any()


def test_the_ceiling_holds_the_clearance_below_the_ceiling():
    floor, ceiling, stamp = grids()
    assign([[1.2, 2.2, 1.3], [1.2, 2.2, 1.6], [1.2, 2.2, 0.4]], floor, ceiling, stamp)
    assert ceiling[1, 1] == 700  # 2.0 − 1.3: the lowest ceiling reading gives the largest value
    assert floor[1, 1] == 400


def test_overwrite_forgets_what_a_reached_cell_held():
    floor, ceiling, stamp = grids()
    assign([[1.2, 2.2, 0.8], [1.6, 2.6, 0.9]], floor, ceiling, stamp)
    assign([[1.2, 2.2, 0.3]], floor, ceiling, stamp, overwrite=False)
    assert floor[1, 1] == 800  # without overwrite the largest stays
    assign([[1.2, 2.2, 0.3]], floor, ceiling, stamp, overwrite=True)
    assert floor[1, 1] == 300  # the newer belief replaces it
    assert floor[3, 3] == 900  # a cell it did not reach keeps what it held


def test_the_cells_reached_take_the_stamp():
    floor, ceiling, stamp = grids()
    assign([[1.2, 2.2, 0.8]], floor, ceiling, stamp, stamp_value=11)
    assign([[1.6, 2.6, 1.5]], floor, ceiling, stamp, stamp_value=12)
    assert stamp[1, 1] == 11 and stamp[3, 3] == 12
    assert np.count_nonzero(stamp) == 2
