"""Motion compensation of the bay window: invariants over random static scenes and motions,
and the kernels against the numpy reference."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

import reference as ref
from baywindow import LocalMapConfig, Pose2D, SlidingBayWindowMap
from baywindow.grids import _bay_kernels as BK
from baywindow.grids.bay_window import LOCAL_STAMP_TICK
from conftest import float_tol

LAYERS = ("elevation_layer", "res_col", "res_row", "flags", "stamp")


def scene(seed: int, n_planes: int = 2, n_boxes: int = 2) -> np.ndarray:
    """Points on random vertical planes and on the faces of random boxes inside the window,
    sampled at 2 cm (denser than any cell), in random order."""
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n_planes):
        az = rng.uniform(-1.1, 1.1)
        dist = rng.uniform(2.0, 5.0)
        facing = az + rng.uniform(-0.6, 0.6)
        centre = dist * np.array([math.cos(az), math.sin(az)])
        along = np.array([-math.sin(facing), math.cos(facing)])
        s, z = np.meshgrid(np.arange(-1.5, 1.5, 0.02), np.arange(-0.4, 2.4, 0.04))
        xy = centre + s.reshape(-1, 1) * along
        pts.append(np.column_stack([xy, z.ravel()]))
    for _ in range(n_boxes):
        c = rng.uniform([1.5, -2.5], [4.0, 2.5])
        half = rng.uniform(0.1, 0.5, 2)
        top = rng.uniform(0.3, 1.8)
        t, z = np.meshgrid(np.linspace(-1, 1, 40), np.arange(0.0, top, 0.04))
        t, z = t.ravel(), z.ravel()
        for sx, sy, tx, ty in ((1, 0, 0, 1), (-1, 0, 0, 1), (0, 1, 1, 0), (0, -1, 1, 0)):
            face = c + np.column_stack([sx * half[0] + tx * t * half[0],
                                        sy * half[1] + ty * t * half[1]])
            pts.append(np.column_stack([face, z]))
    pts = np.concatenate(pts)
    return pts[rng.permutation(len(pts))]


def tagged(cfg: LocalMapConfig, seed: int) -> tuple[SlidingBayWindowMap, np.ndarray]:
    """A window holding a random scene, every read cell stamped with its own identifier.
    Returns the map and the readings by identifier."""
    bay = SlidingBayWindowMap(cfg)
    # an int64 stamp layer with its epoch at 0 s carries the identifiers through the moves
    # (the kernels take a stamp layer of any integer dtype; the map's own holds 256 ticks)
    bay.stamp = bay.stamp.astype(np.int64)
    bay.stamp_epoch = 0.0
    bay.insert(scene(seed))
    i, k, j = np.nonzero(bay.read_mask())
    pts = bay.to_points()
    # a reading near a hinge is stored in two panes (equal up to float32 rounding): both
    # copies get the same identifier
    ids = np.arange(len(pts))
    for a, b in sorted(cKDTree(pts).query_pairs(1e-5)):
        ids[b] = ids[a]
    _, first, ids = np.unique(ids, return_index=True, return_inverse=True)
    bay.stamp[i, k, j] = ids.ravel()
    return bay, pts[first]


def snapshot(bay):
    return [getattr(bay, name).copy() for name in LAYERS]


def ids_and_points(bay):
    pts, secs = bay.to_points(return_stamps=True)
    return np.rint(secs / LOCAL_STAMP_TICK).astype(np.int64), pts


seeds = st.integers(0, 2**32 - 1)
small_motion = st.builds(Pose2D, st.floats(-0.3, 0.3), st.floats(-0.3, 0.3),
                         st.floats(-0.2, 0.2))
# closest wins only (merge_within 0): every reading is then one input point, and a reading
# near a hinge is the same point in both panes, so positions can be checked by identity.
# Averaging is the insert's business (test_bay_window); the moves treat a mean as a reading.
CONFIGS = {
    "repair": LocalMapConfig(merge_within=0.0),
    "plain": LocalMapConfig(gap_repair=False, merge_within=0.0),
    "no_residuals": LocalMapConfig(error_compensation=False, merge_within=0.0),
    "shift": LocalMapConfig(compensation="shift", merge_within=0.0),
    "fine": LocalMapConfig(map_resolution=0.05, map_angle=0.4, merge_within=0.0),
}


# ----------------------------------------------------------------- every method
@pytest.mark.parametrize("name", CONFIGS)
@given(seed=seeds)
def test_identity_motion_changes_nothing(name, seed):
    """No motion is no change; and a translation too small to move any reading out of its
    cell (a micrometre) runs the kernels and gives the same layers back, to the rounding of
    the residuals. (A micro-radian turn is left out: the random scenes hold box edges whose
    readings sit on a column edge in every row, and such a turn tips them into the next column,
    where a closer reading wins — correct, but not "nothing changes".)"""
    bay, _ = tagged(CONFIGS[name], seed)
    before = snapshot(bay)
    bay.move(Pose2D())
    assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(before, snapshot(bay),
                                                                    strict=True))
    assert bay.last_move.method == "none"
    if not bay.has_residuals:
        return  # without residuals a hinge reading's two copies are two points: they compete
    for tiny in (Pose2D(1e-6, 0.0, 0.0), Pose2D(0.0, -1e-6, 0.0)):
        bay.move(tiny)
        assert bay.last_move.method == bay.config.compensation
        assert bay.last_move.left == 0 and bay.last_move.merged == 0
        bay.move(tiny.inverse())
        after = snapshot(bay)
        assert np.array_equal(after[3], before[3])  # flags: every cell as it was
        assert np.array_equal(after[4], before[4])  # each reading in its own cell
        read = (before[3] & 1) > 0
        # float precision of the layers (a hinge reading comes back from the other pane's
        # float32 copy), as in test_motion_then_inverse_gives_back_the_cells
        assert np.all(np.abs(after[0][read] - before[0][read])
                      <= 1e-4 * bay.resolution + 1e-6 * np.abs(before[0][read]))
        diff = after[1][read].astype(int) - before[1][read]
        assert np.max(np.abs(diff), initial=0) <= 2
        assert np.array_equal(after[2], before[2])


@pytest.mark.parametrize("name", CONFIGS)
@given(seed=seeds, motions=st.lists(small_motion, min_size=1, max_size=6))
def test_layers_stay_finite_and_in_range(name, seed, motions):
    bay, _ = tagged(CONFIGS[name], seed)
    for m in motions:
        bay.move(m)
        filled = bay.filled_mask()
        assert np.all(np.isfinite(bay.elevation_layer[filled]))
        assert np.all(np.isnan(bay.elevation_layer[~filled]))
        if bay.has_residuals:
            assert np.all(np.abs(bay.layer("res_col")) <= bay.resolution / 2)
            assert np.all(np.abs(bay.layer("res_row")) <= bay.resolution / 2)
        assert not np.any((bay.flags & 1) & (bay.flags & 2))  # never both read and derived
        pts = bay.to_points(include_derived=True)
        assert np.all(np.isfinite(pts))


# ----------------------------------------------------------------- transform
@pytest.mark.parametrize("name", ["repair", "plain", "fine"])
@given(seed=seeds, delta=small_motion)
def test_every_kept_reading_is_where_the_motion_says(name, seed, delta):
    bay, readings = tagged(CONFIGS[name], seed)
    n_before = len(np.unique(bay.stamp[bay.read_mask()]))
    stats = bay.move(delta)
    ids, pts = ids_and_points(bay)
    truth = delta.inverse_transform_points(readings)[ids]
    assert np.all(np.abs(pts - truth) <= float_tol(bay.resolution, truth))
    # the stored cell is the reading's own (its home, or the column beside it when hosted)
    names = ("right", "front", "left")
    for (i, k, j), p in zip(zip(*np.nonzero(bay.read_mask()), strict=True), pts, strict=True):
        f = bay.flags[i, k, j]
        home = j - int(f & 4 > 0) + int(f & 8 > 0)
        if (names[k], i, home) not in bay.cells_of(p):  # only a float32 hair from an edge
            tc = bay._project(k, p[0], p[1]) / bay.resolution + 0.5 * (bay.cols - 1)
            tv = (p[2] - bay.config.map_elevation) / bay.resolution + 0.5 * (bay.rows - 1)
            assert abs(tc - home) <= 0.5 + 1e-4 and abs(tv - i) <= 0.5 + 1e-4
    if stats.method != "none":
        assert stats.readings == n_before
        assert len(np.unique(ids)) == stats.readings - stats.left - stats.merged


@pytest.mark.parametrize("name", ["repair", "plain", "fine"])
@given(seed=seeds, delta=small_motion)
def test_motion_then_inverse_gives_back_the_cells(name, seed, delta):
    bay, _ = tagged(CONFIGS[name], seed)
    before = snapshot(bay)
    read0 = bay.read_mask().copy()
    forward = bay.move(delta)
    back = bay.move(delta.inverse())
    assert back.left == 0 and back.merged == 0
    read1 = bay.read_mask()
    ids0, ids1 = before[4], bay.stamp
    kept = set(ids1[read1].tolist())
    lost = set(ids0[read0].tolist()) - kept
    # the only readings missing are those the forward move lost from the window ...
    assert len(lost) == forward.left + forward.merged
    # ... no read cell appears where the original window had none ...
    assert not np.any(read1 & ~read0)
    # ... and every read cell holds its original reading, value for value, unless that one was
    # lost (then a reading that had lost the cell to it, at a hinge, may hold it now) or the
    # two were a tie within the float32 storage (elevations a micrometre apart: which one wins
    # cannot survive the rounding of the layers)
    same = read1 & (ids0 == ids1)
    changed = read1 & (ids0 != ids1)
    near_tie = np.abs(before[0] - bay.elevation_layer) <= 2e-6 * (1 + np.abs(before[0]))
    assert all(i in lost or tie for i, tie in zip(ids0[changed].tolist(),
                                                   near_tie[changed].tolist(), strict=True))
    e0, e1 = before[0][same], bay.elevation_layer[same]
    # float precision of the layers: a few int16 residual steps (r/65534), through the motion
    assert np.all(np.abs(e1 - e0) <= 1e-4 * bay.resolution + 1e-6 * np.abs(e0))
    if bay.has_residuals:
        for layer in (1, 2):
            diff = before[layer][same].astype(int) - getattr(bay, LAYERS[layer])[same]
            assert np.max(np.abs(diff), initial=0) <= 2
    # the cells of lost readings are empty or derived — never holding something made up
    assert len(lost) == 0 or np.sum(read0 & ~read1) <= 2 * len(lost)


@given(seed=seeds, a=small_motion, b=small_motion)
def test_two_motions_equal_their_composition(seed, a, b):
    cfg = CONFIGS["repair"]
    one, _ = tagged(cfg, seed)
    two, _ = tagged(cfg, seed)
    one.move(a)
    one.move(b)
    two.move(a.compose(b))
    ids1, p1 = ids_and_points(one)
    ids2, p2 = ids_and_points(two)
    common = np.intersect1d(ids1, ids2)
    for i in common:
        d = np.linalg.norm(p1[ids1 == i][0] - p2[ids2 == i][0])
        assert d <= 0.5 * cfg.map_resolution
    # the two runs may lose different readings to merges, but they share most of them
    assert len(common) > 0 or len(ids2) == 0


@given(seed=seeds, delta=small_motion)
def test_derived_cells_never_stand_away_from_readings(seed, delta):
    bay, _ = tagged(CONFIGS["repair"], seed)
    bay.move(delta)
    derived = bay.to_points(include_derived=True)
    readings = bay.to_points()
    only = derived[~np.isin(np.arange(len(derived)), [])]
    mask = (bay.flags & 2).astype(bool)
    i, k, j = np.nonzero(bay.filled_mask())
    is_derived = mask[i, k, j]
    if not is_derived.any():
        return
    for p in only[is_derived]:
        nearest = np.min(np.linalg.norm(readings - p, axis=1))
        assert nearest <= math.sqrt(2.0) * bay.resolution + 1e-9


@pytest.mark.twin
@given(seed=seeds, delta=small_motion)
def test_plain_transform_matches_reference(seed, delta):
    bay, _ = tagged(CONFIGS["plain"], seed)
    elev, flags, stamp, _ = ref.bay_move_plain(bay, delta.x, delta.y, delta.yaw)
    bay.move(delta)
    assert np.array_equal(bay.flags & 3, flags)
    read = flags > 0
    assert np.allclose(bay.elevation_layer[read], elev[read], rtol=1e-6, atol=1e-6)
    assert np.array_equal(bay.stamp[read], stamp[read])


def test_gap_repair_closes_the_empty_column():
    """The dissertation's problem by hand: a wall 1 cm in front of the front pane, one reading
    per column at alternating offsets of ±0.45 cell. A 0.5-cell shift along the wall sends
    neighbouring readings to the same cell and leaves the next one empty."""
    r = 0.1
    cols = np.arange(5, 26)
    offs = np.where(cols % 2 == 0, -0.45, 0.45)
    y = (cols - 15 + offs) * r
    wall = np.column_stack([np.full(len(y), 3.99), y * 3.99 / 4.0, np.full(len(y), 1.0)])
    for repair, expect_gap in ((False, True), (True, False)):
        bay = SlidingBayWindowMap(LocalMapConfig(gap_repair=repair))
        for p in wall:  # one insert per point: no neighbour filter between them
            bay.insert(p[None, :])
        assert bay.filled_mask("front")[15, 5:26].all()
        bay.move(Pose2D(0.0, 0.05 * 3.99 / 4.0, 0.0))  # half a cell along the wall
        row = bay.filled_mask("front")[15, 5:25]
        assert (not row.all()) == expect_gap
        if repair:
            assert bay.last_move.hosted + bay.last_move.derived > 0


# ----------------------------------------------------------------- shift
@pytest.mark.twin
@given(seed=seeds, k=st.integers(-6, 6), split=st.booleans())
def test_shift_rotation_moves_cells_exactly_k_columns(seed, k, split):
    bay, _ = tagged(CONFIGS["shift"], seed)
    step = bay.step_angle
    expected = ref.shift_strip(bay, -k)
    strip_before = bay.strip("stamp").copy()
    read_before = (bay.strip("flags") & 1).astype(bool)
    if split:  # the same rotation in two moves: nothing is lost in between
        bay.move(Pose2D(0.0, 0.0, 0.3 * k * step))
        bay.move(Pose2D(0.0, 0.0, 0.7 * k * step))
    else:
        bay.move(Pose2D(0.0, 0.0, k * step))
    flags = bay.strip("flags") & 1
    stamps = bay.strip("stamp")
    n = 3 * bay.cols
    for s in range(n):
        t = s - k
        if 0 <= t < n:
            assert flags[:, t].tolist() == read_before[:, s].astype(np.uint8).tolist()
            assert np.array_equal(stamps[:, t][flags[:, t] > 0],
                                  strip_before[:, s][read_before[:, s]])
    assert np.array_equal(bay.flags & 3, expected[1])
    # the twin works the elevation out from the geometry: equal to the float32 rounding
    assert np.array_equal(np.isnan(bay.elevation_layer), np.isnan(expected[0]))
    filled = ~np.isnan(expected[0])
    assert np.allclose(bay.elevation_layer[filled], expected[0][filled], rtol=2e-7, atol=1e-6)


def test_shift_translation_changes_elevation_by_the_normal_component():
    bay = SlidingBayWindowMap(CONFIGS["shift"])
    bay.insert(np.array([[3.0, 0.0, 1.0]]))
    bay.move(Pose2D(0.25, 0.0, 0.0))  # forward: the obstacle is 0.25 m closer
    assert bay.elevation("front")[15, 15] == pytest.approx(1.25)
    assert bay.last_move.method == "shift"


def test_shift_vectors_by_hand():
    bay = SlidingBayWindowMap(LocalMapConfig())
    c = 3 * bay.cols // 2
    assert bay.step_angle == pytest.approx(2 * math.atan(0.05 / 4.0))
    assert bay.cvec[c] == pytest.approx(0.0)
    assert bay.cvec[2 * bay.cols - 1] == pytest.approx(math.hypot(4.0, 1.5) - 4.0)
    # the front pane's last column: its edges at y = 1.45 and 1.55, 4 m ahead
    assert bay.phi[2 * bay.cols - 1] == pytest.approx(math.atan(1.55 / 4) - math.atan(1.45 / 4))
    assert np.all(bay.phi > 0) and np.allclose(bay.phi, bay.phi[::-1])
    assert np.allclose(bay.cvec, bay.cvec[::-1])


def test_move_rejects_bad_input():
    bay = SlidingBayWindowMap(LocalMapConfig())
    with pytest.raises(TypeError, match="Pose2D"):
        bay.move((0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="finite"):
        bay.move(Pose2D(float("inf"), 0.0, 0.0))


def test_kernel_shift_counts_what_falls_off():
    bay = SlidingBayWindowMap(CONFIGS["shift"])
    bay.insert(np.array([[2.42284, -1.61209, 1.0]]))  # right pane, column 18
    fa, fb = bay.shift_factors()[0]
    dropped = BK.bay_shift(bay.elevation_layer, bay.res_col, bay.res_row, True, bay.flags,
                           bay.stamp, -19, fa, fb)
    assert dropped == 1 and bay.read_count == 0


def test_rotation_experiment_meets_its_targets():
    """The dissertation's rotation test (90° left in place, odometry at 10 Hz) on the closed
    room, a shorter cloud than benchmarks/compensation.py: transform with error correction
    keeps positions to float precision (RMS < 0.1 resolution) and leaves no empty column;
    without gap repair the empty columns of the dissertation appear."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from baywindow.synthetic import compact_room, sequential_cloud
    from compensation import rotation_experiment

    cloud = sequential_cloud(150_000, noise=0.0, room=compact_room())
    best = rotation_experiment("repair", "transform", True, True, cloud=cloud)
    assert best.rms_res < 0.1
    assert best.empty_columns == 0
    assert best.kept > 0.5
    plain = rotation_experiment("no repair", "transform", False, False, cloud=cloud)
    assert plain.rms_res > best.rms_res and plain.empty_columns > 0
    shift = rotation_experiment("shift", "shift", True, False, cloud=cloud)
    # the approximation the dissertation found too coarse, against exact re-projection after
    # 63 whole-column steps: measured 7.40 RMS, 10.3 max (equation 2 as the window had it:
    # 8.57 / 11.5; no correction 12.2 / 18.8; per-step bounds in test_shift_projection)
    assert shift.rms_res <= 7.5 and shift.max_res <= 10.5
    assert shift.rms_res > 10 * best.rms_res


def test_a_move_carries_the_averaging_counts():
    """An averaged cell moves as one reading and keeps its count (transform and shift)."""
    for method in ("transform", "shift"):
        bay = SlidingBayWindowMap(LocalMapConfig(compensation=method))
        for dz in (0.0, 0.02, -0.02):
            bay.insert(np.array([[3.0, 0.0, 1.0 + dz], [3.2, 0.6, 0.5 + dz]]))
        counts = sorted((bay.flags[bay.read_mask()] >> 4).tolist())
        assert counts == [2, 2]
        bay.move(Pose2D(0.05, 0.0, 0.0))
        assert sorted((bay.flags[bay.read_mask()] >> 4).tolist()) == [2, 2], method


@settings(max_examples=15, deadline=None)
@given(seed=seeds, a=small_motion, b=small_motion)
def test_a_move_depends_on_the_window_not_on_its_last_move(seed, a, b):
    """The transform keeps its working arrays from move to move: nothing the last move left in
    them may reach the next. A window moved by ``a``, set back, then moved by ``b`` must end
    exactly as a fresh window moved by ``b``."""
    assume(a != Pose2D())  # a null motion moves nothing
    cfg = CONFIGS["repair"]
    used, fresh = SlidingBayWindowMap(cfg), SlidingBayWindowMap(cfg)
    used.insert(scene(seed))
    fresh.insert(scene(seed))
    start = snapshot(used)
    assert used.workspace_nbytes == 0
    used.move(a)
    work = used._work
    assert used.workspace_nbytes > 0
    for name, layer in zip(LAYERS, start, strict=True):
        getattr(used, name)[...] = layer
    used.move(b)
    fresh.move(b)
    assert used._work is work  # kept, not made again
    assert used.last_move == fresh.last_move
    for x, y in zip(snapshot(used), snapshot(fresh), strict=True):
        assert np.array_equal(x, y, equal_nan=True)


# ----------------------------------------------------------------- planar motion kernels
@settings(max_examples=40, deadline=None)
@given(seeds, small_motion, st.integers(0, 60))
def test_rigid_inverse_puts_static_points_where_the_moved_robot_sees_them(seed, delta, n):
    """Ground truth: the new base_link is the old one moved by ``delta``, so mapping a moved
    point back through ``delta`` gives the old point; rows past ``n`` and z are untouched."""
    from baywindow.motion.planar import rigid_inverse_2d

    pts = np.random.default_rng(seed).uniform(-6.0, 6.0, (60, 3))
    got = pts.copy()
    rigid_inverse_2d(got, n, delta.x, delta.y, delta.yaw)
    assert np.allclose(delta.transform_points(got[:n]), pts[:n], rtol=0, atol=1e-12)
    assert np.array_equal(got[n:], pts[n:]) and np.array_equal(got[:, 2], pts[:, 2])
    twin = ref.rigid_inverse_2d(pts[:n], delta.x, delta.y, delta.yaw)
    assert np.allclose(got[:n], twin, rtol=0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(seeds, small_motion, st.integers(2, 700))
def test_deskew_carries_each_beam_by_its_share_of_the_scan_motion(seed, rel, n_beams):
    """Each beam's point goes from the base_link of its own time to the last beam's: beam
    ``b`` stood at the fraction ``1 − b/(n − 1)`` of the first beam's pose ``rel`` in the last
    beam's frame (a Pose2D, the library's independent transform); the last beam stays."""
    from baywindow import mapper
    from baywindow.motion import planar

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-6.0, 6.0, (80, 3))
    beams = np.sort(rng.integers(0, n_beams, 80))
    beams[-1] = n_beams - 1
    got = pts.copy()
    planar.deskew(got, beams, n_beams, rel.x, rel.y, rel.yaw)
    for m in range(len(pts)):
        f = 1.0 - beams[m] / (n_beams - 1)
        at_beam = Pose2D(f * rel.x, f * rel.y, f * rel.yaw)
        assert np.allclose(got[m], at_beam.transform_points(pts[m:m + 1])[0], rtol=0,
                           atol=1e-12)
    assert np.array_equal(got[-1], pts[-1])
    assert np.allclose(got, ref.deskew(pts, beams, n_beams, rel.x, rel.y, rel.yaw), rtol=0,
                       atol=1e-12)
    assert mapper._deskew is planar.deskew  # the Mapper de-skews with this one kernel


# ----------------------------------------------------------------- poses and values on a track
def test_a_turn_through_pi_is_interpolated_through_pi_not_back_through_zero():
    from baywindow.motion import interpolate_pose, pose_on_track

    a, b = Pose2D(0.0, 0.0, 3.0), Pose2D(1.0, 0.0, -3.0)  # 0.283 rad apart across ±π
    gap = 2.0 * math.pi - 6.0
    assert abs(interpolate_pose(0.5, 0.0, a, 1.0, b).yaw) == pytest.approx(math.pi)
    assert interpolate_pose(0.25, 0.0, a, 1.0, b).yaw == pytest.approx(3.0 + 0.25 * gap)
    assert interpolate_pose(0.75, 0.0, a, 1.0, b).yaw == pytest.approx(-3.0 - 0.25 * gap)
    track_t, track = [0.0, 1.0, 2.0], [a, b, Pose2D(2.0, 0.0, -2.9)]
    p = pose_on_track(0.25, track_t, track)
    assert (p.x, p.yaw) == pytest.approx((0.25, 3.0 + 0.25 * gap))
    assert pose_on_track(1.5, track_t, track).yaw == pytest.approx(-2.95)
    assert pose_on_track(1.0 + 4e-7, track_t, track) is b  # a sample within 1 µs as it is


sample_times = st.lists(st.integers(0, 10_000), min_size=1, max_size=12, unique=True)


@settings(max_examples=60, deadline=None)
@given(sample_times, st.floats(-1.0, 101.0), st.floats(-9.0, 9.0))
def test_a_value_on_a_track_is_numpys_interpolation_with_exact_samples(ts, t, v0):
    """The motor angle a bag replay takes (``value_on_track``): what ``np.interp`` gives
    (ends held, linear between, not wrapped: a joint turns past ±π), a sample within 1 µs
    of ``t`` bit for bit."""
    from baywindow.motion import value_on_track

    times = np.sort(np.asarray(ts)) * 0.01  # seconds, samples at least 10 ms apart
    vals = v0 + np.cumsum(np.linspace(0.7, 1.3, len(times)))  # a joint turning past ±π
    got = value_on_track(t, times, vals)
    near = np.flatnonzero(np.abs(times - t) < 1e-6)  # a sample that close is taken as it is
    want = vals[near[0]] if near.size else np.interp(t, times, vals)
    assert got == pytest.approx(float(want), rel=1e-12, abs=1e-12)
    k = len(times) // 2
    assert value_on_track(float(times[k]) + 5e-7, times, vals) == vals[k]
    with pytest.raises(ValueError, match="must be finite"):
        value_on_track(math.nan, times, vals)
    with pytest.raises(ValueError, match="times and"):
        value_on_track(t, times, vals[:-1])


def test_a_bag_replay_of_a_turn_through_pi_gives_back_the_messages_poses(tmp_path):
    """A robot turning through yaw ±π, recorded and replayed: every frame's motor angles and
    odometry come back as the messages carry them (``ros_roundtrip``), bit for bit, and the
    poses between two samples of the replayed track follow the turn through ±π."""
    pytest.importorskip("rosbags")
    from baywindow import Config
    from baywindow.io.bag import read_bag, ros_roundtrip, write_bag
    from baywindow.motion import pose_on_track
    from baywindow.sim import URG04LX, Path, Simulation, closed_room

    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}})
    path = Path([("turn", 3.6)], turn_rate=1.5, start=Pose2D(0.0, 0.0, 0.5))
    sim = Simulation(closed_room(), cfg, path, sensor=URG04LX(), seed=2)
    frames = [(f.scan, f.motor_angles, f.odom_first, f.odom_last) for f in sim.frames(2.4)]
    bag = write_bag(tmp_path / "turn", frames)
    replayed = list(read_bag(bag))
    assert len(replayed) == len(frames)
    times, track = [], []
    for (scan, motor, o0, o1), (s2, m2, p0, p1) in zip(frames, replayed, strict=True):
        s, t0, t1, q0, q1 = ros_roundtrip(scan, o0, o1)
        assert np.array_equal(s2.ranges, s.ranges)
        assert m2 == (float(motor[0]), float(motor[-1]))
        assert (p0, p1) == (q0, q1)
        times += [t0, t1]
        track += [p0, p1]
    yaws = np.array([math.remainder(p.yaw, 2.0 * math.pi) for p in track])
    cross = np.flatnonzero(np.diff(np.sign(yaws)) < 0)  # from +π to −π
    assert len(cross) == 1
    k = int(cross[0])
    mid = pose_on_track(0.5 * (times[k] + times[k + 1]), times, track)
    step = (yaws[k + 1] - yaws[k]) % (2.0 * math.pi)  # the short way round, turning left
    assert step < 0.5
    assert abs(math.remainder(mid.yaw - (yaws[k] + 0.5 * step), 2.0 * math.pi)) < 1e-9
