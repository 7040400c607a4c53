"""Reading the unbounded global map at positions, for the tests."""

from baywindow.grids.tiles import CellBox


def occ_at(g, x, y):
    """The occupancy (−1/0/100) of the global map ``g`` at ``map`` position ``(x, y)``."""
    return int(g.occupancy_at([[x, y]])[0])


def layer_at(g, name, x, y):
    """Layer ``name`` of the global map ``g`` in the cell holding ``(x, y)``."""
    i, j = g.cell_of(x, y)
    return g.layer(name, CellBox(i, j, 1, 1, g.resolution))[0, 0]
