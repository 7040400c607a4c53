"""The bench command's plumbing (its timings are measured, never asserted)."""

import builtins

import numpy as np

from baywindow import bench
from baywindow.grids import _kernels as K


def test_reference_is_found_from_the_source_tree():
    ref = bench.load_reference()
    assert ref is not None and hasattr(ref, "bay_insert_vectorised")


def test_vectorised_reference_insert_agrees_with_the_kernel():
    from baywindow import LocalMapConfig, SlidingBayWindowMap
    from baywindow.synthetic import sequential_cloud

    bay = SlidingBayWindowMap(LocalMapConfig(merge_within=0.0))  # the reference's rule
    pts = sequential_cloud(20_000, noise=0.01)
    bay.insert(pts)
    elev = bench.load_reference().bay_insert_vectorised(bay, pts)
    same = np.isfinite(elev) == np.isfinite(bay.elevation_layer)
    assert same.all()  # the same cells; values may differ only where two readings tie
    close = np.isclose(elev, bay.elevation_layer, atol=1e-6, equal_nan=True)
    assert close.mean() > 0.99


def test_octomap_rows_skip_cleanly_without_octomap(monkeypatch):
    real = builtins.__import__

    def no_octomap(name, *args, **kwargs):
        if name == "octomap":
            raise ImportError("no octomap here")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_octomap)
    rows = bench.octomap_rows(quick=True)
    assert len(rows) == 1 and "skipped" in rows[0].note


def test_table_formats_every_column():
    rows = [bench.Row("insert", 0.1, 1.2e-5, 5.6e7, 12.0, "3× faster", "31.7 KB", "note")]
    text = bench.table(rows)
    assert "| insert (note) | 10 cm | 12.0 µs | 56.0 M/s | 12× | 3× faster | 31.7 KB |" in text


def test_neighbour_filter_keeps_the_first_point():
    pts = np.array([[1.0, 0.0, 0.0], [1.01, 0.0, 0.0], [2.0, 0.0, 0.0]])
    keep = np.empty(3, dtype=np.int64)
    assert K.neighbour_filter(pts, 0.05, 30.0, keep) == (2, 0, 0)
    assert keep[:2].tolist() == [0, 2]


def test_stream_row_feeds_both_maps_the_same_scans():
    """The per-scan comparison gives OctoMap every scan in ``map`` with its sensor origin, and
    the bay window the same scan in ``base_link``: a stand-in OcTree records what it got."""
    stream = bench.reconstruction_stream()[:5]

    class Tree:
        def __init__(self, res):
            self.res, self.got = res, []

        def insertPointCloud(self, pts, origin):
            self.got.append((pts.copy(), origin.copy()))

        def memoryUsage(self):
            return 1234

    trees = []

    class Octomap:
        @staticmethod
        def OcTree(res):
            trees.append(Tree(res))
            return trees[-1]

    row, t_oct, mem = bench._stream_row(Octomap, "reconstruction stream", stream, 0.1)
    n = sum(len(p) for _, p, _, _ in stream)
    assert row.operation == f"insert the reconstruction stream ({n} points, 5 scans)"
    assert row.seconds > 0 and row.rate == n / row.seconds and t_oct > 0 and mem == 1234
    assert [t.res for t in trees] == [0.1] and len(trees[0].got) == 5
    for (pts, origin), (_, p_base, p_map, o) in zip(trees[0].got, stream, strict=True):
        assert np.array_equal(pts, p_map) and np.array_equal(origin, o)
        assert p_base.shape == p_map.shape
