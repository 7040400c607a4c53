"""``baywindow batch --foxglove``: the merged map served to Foxglove as the recordings' maps
arrive, and after the run until interrupted; ``map_recordings(on_merge=…)`` underneath.

Three short recordings, each placed in ``map`` by its ``/tf`` ``map → odom`` far from the
others, are written with rosbags' writer (as in test_batch.py). The served grids are read by
the WebSocket client of test_live_view.py (the test's own, ``websockets``), decoded with
``protobuf`` from the advertised schema, and compared with the merged map the run wrote; the
robots' paths are compared with the poses the recordings hold."""

import asyncio
import dataclasses
import signal
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("distributed")
pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

from baywindow import Config, Pose2D
from baywindow.batch import Recording, map_recordings, merge_results
from baywindow.io import load_map
from baywindow.io.bag import write_bag
from baywindow.sim.scene import closed_room
from baywindow.sim.simulator import URG04LX, Path, Simulation
from test_live_view import follow_live_view, grid_cells, message_class, watch

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})
T0 = 1.7e9 + 55.5


def fleet(d, places, seconds=1.5):
    """One recording a place (``map → odom`` from its first scan on); returns the recordings
    and each one's map poses after its first and its last scan (ground truth: the place
    composed with the odometry the bag holds)."""
    recs, truth = [], []
    for k, place in enumerate(places):
        start = T0 + 1000.0 * k
        path = Path([("forward", 0.3), ("turn", 0.6 * (-1) ** k)], speed=0.3, wait=0.2)
        sim = Simulation(closed_room(), CFG, path, sensor=URG04LX(noise=0.01), seed=k + 2)
        fr = [(dataclasses.replace(f.scan, stamp=f.scan.stamp + start), f.motor_angles,
               f.odom_first, f.odom_last) for f in sim.frames(seconds)]
        bag = write_bag(d / f"robot{k}", fr, map_from_odom=[(start, place)])
        recs.append(Recording(str(bag)))
        truth.append((place.compose(fr[0][3]), place.compose(fr[-1][3])))
    return recs, truth


def test_on_merge_sees_the_merged_map_grow_one_recording_at_a_time(tmp_path):
    from distributed import Client, LocalCluster

    places = [Pose2D(0.0, 0.0, 0.0), Pose2D(30.0, -4.0, 2.0), Pose2D(-12.0, 25.0, -1.0)]
    recs, truth = fleet(tmp_path, places)
    seen = []

    def on_merge(gmap, merged):
        seen.append((gmap, list(merged)))

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"}
                      ) as lc, Client(lc) as client:
        res = map_recordings(recs, CFG, client=client, on_merge=on_merge)
    assert not res.skipped, res.lines()
    assert [len(m) for _g, m in seen] == [1, 2, 3]
    for k, (gmap, merged) in enumerate(seen):
        # the map so far is the merge of the recordings that had arrived, nothing else
        assert gmap.get_state() == merge_results(merged).get_state()
        if k:
            assert [id(x) for x in merged[:-1]] == [id(x) for x in seen[k - 1][1]]
            assert (gmap.occupancy() != -1).sum() > (seen[k - 1][0].occupancy() != -1).sum()
    assert seen[-1][0].get_state() == res.global_map.get_state()
    # each recording's path in map: from its first scan's pose to its last one's
    for r, (first, last) in zip(res.results, truth, strict=True):
        assert r.path.shape[1] == 3 and len(r.path) >= 2
        np.testing.assert_allclose(r.path[0], [first.x, first.y, first.yaw], atol=1e-9)
        np.testing.assert_allclose(r.path[-1], [last.x, last.y, last.yaw], atol=1e-9)
        step = np.hypot(*np.diff(r.path[:-1, :2], axis=0).T)
        turn = np.abs(np.angle(np.exp(1j * np.diff(r.path[:-1, 2]))))
        assert ((step >= 0.1 - 1e-9) | (turn >= np.radians(5.0) - 1e-9)).all()


def test_batch_foxglove_serves_the_merged_map_and_the_paths_until_interrupted(tmp_path):
    places = [Pose2D(0.0, 0.0, 0.3), Pose2D(-25.0, 8.0, -2.5), Pose2D(14.0, 31.0, 1.2)]
    recs, truth = fleet(tmp_path, places)
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "baywindow.cli", "batch", *(r.path for r in recs), "--config",
         str(cfg), "--out", str(out), "--workers", "1", "--no-progress", "--foxglove",
         "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # hang guards, not timings: a loaded CI machine
        port, finished, waiter, log = follow_live_view(proc, 180)
        # a viewer connected from the start: it sees merged maps while the batch runs (all
        # of them, or, on a machine where the batch outruns it, at least the final one)
        _info, channel, during = asyncio.run(watch(port, "/map/occupancy", finished, 180.0))
        waiter.join(180)
        assert finished.is_set(), "".join(log)
        assert channel["schemaName"] == "foxglove.Grid" and during, "".join(log)
        Grid = message_class(channel["schema"], "foxglove.Grid")
        g = load_map(out / "global_map.npz")
        occ = g.occupancy(g.extent)
        known = [(grid_cells(Grid.FromString(m), "occupancy") != -1).sum() for _t, m in during]
        assert known == sorted(known) and known[-1] == (occ != -1).sum()
        # a viewer that connects after the run gets the final merged map at once
        _info, channel, late = asyncio.run(watch(port, "/map/occupancy", None, 30.0))
        assert late
        grid = Grid.FromString(late[0][1])
        np.testing.assert_array_equal(grid_cells(grid, "occupancy"), occ)
        r, box = g.resolution, g.extent
        assert grid.frame_id == "map"
        assert grid.pose.position.x == pytest.approx(box.x0 - r / 2)
        assert grid.pose.position.y == pytest.approx(box.y0 - r / 2)
        assert (occ == 100).sum() > 30 and (occ == 0).sum() > 100
        _info, channel, floors = asyncio.run(watch(port, "/map/floor", None, 30.0))
        floor = grid_cells(Grid.FromString(floors[0][1]), "floor")
        np.testing.assert_array_equal(floor, g.layer("floor", box))
        # the robots' paths: a line each, its arrow at the robot's last pose in map
        _info, channel, paths = asyncio.run(watch(port, "/paths", None, 30.0))
        assert channel["schemaName"] == "foxglove.SceneUpdate" and paths
        scene = message_class(channel["schema"], "foxglove.SceneUpdate").FromString(
            paths[0][1])
        by_id = {e.id: e for e in scene.entities}
        assert set(by_id) == {f"path-robot{k}" for k in range(3)}
        for k, (first, last) in enumerate(truth):
            e = by_id[f"path-robot{k}"]
            assert e.frame_id == "map"
            pts = e.lines[0].points
            assert (pts[0].x, pts[0].y) == pytest.approx((first.x, first.y))
            assert (pts[-1].x, pts[-1].y) == pytest.approx((last.x, last.y))
            a = e.arrows[0].pose
            assert (a.position.x, a.position.y) == pytest.approx((last.x, last.y))
            yaw = 2 * np.arctan2(a.orientation.z, a.orientation.w)
            assert np.angle(np.exp(1j * (yaw - last.yaw))) == pytest.approx(0.0, abs=1e-6)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=180) == 0, "".join(log)
        assert "merged 3 of 3 recordings" in proc.stdout.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
