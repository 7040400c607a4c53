"""Batch mapping on Dask (baywindow.batch, `baywindow batch`): four short recordings written by
rosbags' own writers (ROS 1, ROS 2 sqlite3, ROS 2 MCAP) in one map frame, mapped on a
LocalCluster and merged, against the recordings replayed one after another into one map."""

import dataclasses
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("distributed")

from baywindow import Config, Mapper, Pose2D
from baywindow.batch import (
    ManifestError,
    Recording,
    load_manifest,
    map_recording,
    map_recordings,
    merge_results,
)
from baywindow.io import load_map
from baywindow.io.bag import decode_message, read_bag, write_bag
from baywindow.sim.scene import closed_room
from baywindow.sim.simulator import URG04LX, Path, Simulation

CFG = Config()
#: Unix time of the first recording; the others start 50 min apart (their stamps wrap)
T0 = 1.7e9 + 123.4
#: Where each recording's odometry origin lies in map: far apart, so that no cell is shared
PLACES = [Pose2D(0.0, 0.0, 0.0), Pose2D(45.0, 6.0, 1.0), Pose2D(-38.0, -30.0, -2.0),
          Pose2D(9.0, -47.0, 3.0)]


def frames(seed, start, seconds=2.5, cfg=CFG):
    path = Path([("forward", 0.4), ("turn", 0.7 * (-1) ** seed)], speed=0.3, wait=0.3)
    sim = Simulation(closed_room(), cfg, path, sensor=URG04LX(noise=0.01), seed=seed)
    return [(dataclasses.replace(f.scan, stamp=f.scan.stamp + start), f.motor_angles,
             f.odom_first, f.odom_last) for f in sim.frames(seconds)]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """Four recordings: (ROS 1, map → odom on /tf), (ROS 2 sqlite3, odometry only: an initial
    pose), (ROS 2 MCAP, odometry and map → odom on /tf, the first transform 1 s after the
    first scan), (ROS 2 MCAP, odometry only: an initial pose)."""
    d = tmp_path_factory.mktemp("fleet")
    recs = []
    for k in range(4):
        start = T0 + k * 3000.0
        fr = frames(k, start)
        if k == 0:
            bag = write_bag(d / "a.bag", fr, ros1=True, map_from_odom=[(start, PLACES[0])])
            recs.append(Recording(str(bag)))
        elif k == 1:
            bag = write_bag(d / "b", fr, storage="sqlite3")
            recs.append(Recording(str(bag), initial_pose=PLACES[1]))
        elif k == 2:
            bag = write_bag(d / "c", fr, storage="mcap", odometry_on_tf=True,
                            map_from_odom=[(start + 1.0, PLACES[2])])
            recs.append(Recording(str(bag)))
        else:
            bag = write_bag(d / "d", fr, storage="mcap", scan_topic="/front/scan")
            recs.append(Recording(str(bag), initial_pose=PLACES[3], scan_topic="/front/scan"))
    return d, recs


def one_after_another(recs):
    """The replay path (read_bag's frames into Mapper.process, as `baywindow replay` does),
    the recordings in time order, each with its own Mapper and all into one global map; an
    initial pose sets the first scan's map pose, and the first map → odom places the scans
    before it."""
    shared = None
    for rec in recs:
        m = Mapper(CFG)
        if shared is not None:
            m.global_map = shared
        fr = list(read_bag(rec.path, scan_topic=rec.scan_topic, map_poses=True))
        first = next((k for k, f in enumerate(fr) if f[4] is not None), None)
        for k, (scan, motor, o0, o1, mp) in enumerate(fr):
            if k == 0 and rec.initial_pose is not None and mp is None:
                mp = rec.initial_pose
            elif rec.initial_pose is None and first is not None and k < first:
                transform = fr[first][4].compose(fr[first][3].inverse())
                mp = transform.compose(o1)
            m.process(scan, motor, o0, o1, map_pose=mp)
        m.integrate()
        shared = m.global_map
    return shared


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"}
                      ) as lc, Client(lc) as client:
        yield client


def test_four_recordings_on_two_workers_merge_to_the_one_after_another_map(fleet, cluster):
    _, recs = fleet
    res = map_recordings(recs, CFG, client=cluster)
    assert not res.skipped, res.lines()
    assert [r.placed_by for r in res.results] == ["/tf map → odom", "initial pose",
                                                  "/tf map → odom", "initial pose"]
    ref = one_after_another(recs)
    assert res.global_map.get_state() == ref.get_state()
    # every recording in its own place: known cells near each place, none elsewhere
    pts = res.global_map.to_points()[:, :2]
    dist = np.stack([np.hypot(pts[:, 0] - p.x, pts[:, 1] - p.y) for p in PLACES])
    assert (dist.min(axis=0) < 8.0).all()
    assert ((dist < 8.0).sum(axis=1) > 50).all()
    # another order, one worker, and a loop on this process: the same map bit for bit
    again = map_recordings(recs[::-1][1:] + recs[-1:], CFG, workers=1)
    assert again.global_map.get_state() == ref.get_state()
    local = merge_results(map_recording(r, CFG) for r in (recs[2], recs[0], recs[3], recs[1]))
    assert local.get_state() == ref.get_state()



def test_where_two_recordings_saw_the_same_cells_the_later_ones_floor_wins(cluster, tmp_path):
    """Two robots in the same room, 3 000 s apart, one turning left and one right, the sensor
    45 cm up (docs/batch.md: where several recordings saw the same cells, the newest floor
    wins): on the cluster the merge puts each map's stamps on one time base from its
    recording's last scan — a cell the first robot saw only at its first scan is older than
    the second robot's — and every cell both maps know takes the later one's floor; the
    merged map is the one merge_results makes on this process."""
    from baywindow import GlobalElevationMap
    from baywindow.sim.experiments import office_robot_config

    cfg = office_robot_config()
    recs = []
    for k, start in enumerate((T0, T0 + 3000.0)):
        bag = write_bag(tmp_path / f"same{k}.bag", frames(k, start, cfg=cfg), ros1=True,
                        map_from_odom=[(start, Pose2D(0.5, -0.2, 0.1))])
        recs.append(Recording(str(bag)))
    res = map_recordings(recs, cfg, client=cluster)
    assert not res.skipped, res.lines()
    maps = [GlobalElevationMap.from_state(r.state) for r in res.results]
    assert res.results[0].end < res.results[1].end
    box = res.global_map.extent
    known = [m.layer("floor_mm", box) != -32768 for m in maps]
    both = known[0] & known[1]
    assert both.sum() >= 0.5 * min(k.sum() for k in known), [int(k.sum()) for k in known]
    merged = res.global_map.layer("floor_mm", box)
    later = maps[1].layer("floor_mm", box)
    assert np.array_equal(merged[both], later[both])
    local = merge_results(map_recording(r, cfg) for r in recs[::-1])
    assert res.global_map.get_state() == local.get_state()


def test_a_truncated_recording_is_skipped_by_name_and_the_others_merge(fleet, tmp_path):
    _, recs = fleet
    cut = tmp_path / "c"
    shutil.copytree(recs[2].path, cut)
    mcap = next(cut.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[: mcap.stat().st_size // 2])
    manifest = tmp_path / "fleet.yaml"
    manifest.write_text("recordings:\n"
                        f"  - path: {recs[1].path}\n"
                        f"    initial_pose: [{PLACES[1].x}, {PLACES[1].y}, {PLACES[1].yaw!r}]\n"
                        f"  - path: {recs[3].path}\n"
                        f"    initial_pose: [{PLACES[3].x}, {PLACES[3].y}, {PLACES[3].yaw!r}]\n"
                        "    topics: {scan: /front/scan}\n")
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "baywindow.cli", "batch", recs[0].path,
                          str(cut), "--manifest", str(manifest), "--config", str(cfg),
                          "--out", str(out), "--workers", "2", "--no-progress"],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 3, res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    skipped = [ln for ln in res.stdout.splitlines() if ln.startswith("skipped")]
    assert len(skipped) == 1 and str(cut) in skipped[0] and "cannot open" in skipped[0]
    assert "merged 3 of 4 recordings" in res.stdout
    merged = load_map(out / "global_map.npz")
    ref = one_after_another([recs[0], recs[1], recs[3]])
    assert merged.get_state() == ref.get_state()
    for name in ("occupancy.pgm", "occupancy.yaml", "global_floor.pcd", "global.png"):
        assert (out / name).stat().st_size > 0, name


def test_an_odometry_only_recording_without_an_initial_pose_is_not_placed(fleet):
    _, recs = fleet
    res = map_recording(Recording(recs[1].path), CFG)
    assert not res.ok and res.state is None
    assert "cannot place it in map" in res.error and "initial_pose" in res.error
    assert recs[1].path in res.error and "\n" not in res.error


def test_a_manifest_lists_recordings_and_names_what_is_wrong(tmp_path):
    (tmp_path / "m.yaml").write_text(
        "recordings:\n  - path: robot1/run.mcap\n    initial_pose: [1.5, -2, 0.25]\n"
        "    topics: {scan: /front/scan, odom: /wheel/odom}\n    joint: tilt\n"
        "    base_frame: base_footprint\n"
        "  - /abs/amcl.bag\n  - path: r3\n    standing: true\n")
    recs = load_manifest(tmp_path / "m.yaml")
    assert recs[0] == Recording(str(tmp_path / "robot1" / "run.mcap"), Pose2D(1.5, -2.0, 0.25),
                                scan_topic="/front/scan", odom_topic="/wheel/odom",
                                joint_name="tilt", base_frame="base_footprint")
    assert recs[1] == Recording("/abs/amcl.bag") and recs[2].standing
    for text, why in (("recordings:\n  - path: a\n    pose: [1, 2, 3]\n", "unknown key 'pose'"),
                      ("recordings:\n  - path: a\n    initial_pose: [1, 2]\n", "initial_pose"),
                      ("recordings:\n  - path: a\n    topics: {laser: /s}\n", "'laser'"),
                      ("recordings:\n  - initial_pose: [0, 0, 0]\n", "'path' is missing"),
                      ("recordings:\n  - path: a\n    base_frame: 3\n", "base_frame = 3"),
                      ("robots: []\n", "one key 'recordings'"), ("[1, 2\n", "cannot read"),
                      # the same recording twice, however written (the batch outsider round:
                      # it was mapped twice, "merged 2 of 2")
                      ("recordings:\n  - a.bag\n  - path: ./a.bag\n", "is recording 1 again")):
        (tmp_path / "bad.yaml").write_text(text)
        with pytest.raises(ManifestError, match=r"bad\.yaml") as exc:
            load_manifest(tmp_path / "bad.yaml")
        assert why in str(exc.value), str(exc.value)


def test_a_scheduler_address_that_refuses_is_said_at_once(fleet, tmp_path, capsys):
    import socket

    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(ConnectionRefusedError, match=f"127.0.0.1:{port} refused"):
        map_recordings([fleet[1][0]], scheduler=f"tcp://127.0.0.1:{port}")
    from baywindow import cli

    assert cli.main(["batch", fleet[1][0].path, "--scheduler", f"127.0.0.1:{port}",
                     "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "cannot reach it" in err and "refused" in err
    assert "timed out" not in err.lower()  # Dask alone retries it for 30 s and says so


@pytest.mark.parametrize("ros1", [False, True])
def test_the_fast_decoders_read_what_rosbags_reads(tmp_path, ros1):
    """Every message of a bag (odometry on /odom and on /tf, a map → odom, other joints and
    frame ids of every length, so that CDR's alignment varies), decoded from its bytes and by
    rosbags' own deserialiser."""
    from rosbags.highlevel import AnyReader

    fr = frames(5, 1.7e9, seconds=0.5)
    for on_tf, name in ((False, "a"), (True, "b")):
        bag = write_bag(tmp_path / (name + (".bag" if ros1 else "")), fr, ros1=ros1,
                        odometry_on_tf=on_tf, other_joints=("w", "wheel_left_joint_x"),
                        map_from_odom=[(1.7e9 + 0.2, Pose2D(1.0, 2.0, 0.3))])
        kinds = {"/scan": "scan", "/joint_states": "joints", "/odom": "odom", "/tf": "tf"}
        with AnyReader([bag]) as reader:
            n = 0
            for conn, _, raw in reader.messages():
                fast = decode_message(raw, kinds[conn.topic], ros1)
                slow = decode_message(raw[:0], kinds[conn.topic], ros1,
                                      lambda _b, r=raw, t=conn.msgtype: reader.deserialize(r, t))
                assert len(fast) == len(slow)
                for a, b in zip(fast, slow, strict=True):
                    if isinstance(a, np.ndarray):
                        assert a.dtype == b.dtype and np.array_equal(a, b)
                    else:
                        assert a == b
                n += 1
            assert n > 3 * len(fr)
    with pytest.raises(ValueError, match="does not decode"):
        decode_message(b"\x00\x01\x00\x00\x01", "scan", False)


def test_mcap_and_sqlite3_storage_replay_alike(fleet, tmp_path):
    fr = frames(1, 1.7e9, seconds=1.0)
    a = list(read_bag(write_bag(tmp_path / "s", fr, storage="sqlite3")))
    b = list(read_bag(write_bag(tmp_path / "m", fr, storage="mcap")))
    bare = list(read_bag(next((tmp_path / "m").glob("*.mcap"))))  # the storage file alone
    assert len(a) == len(b) == len(bare) == len(fr)
    for (sa, ma, p0a, p1a), (sb, mb, p0b, p1b) in zip(a, b, strict=True):
        assert np.array_equal(sa.ranges, sb.ranges) and sa.stamp == sb.stamp
        assert ma == mb and p0a == p0b and p1a == p1b
    assert all(np.array_equal(x[0].ranges, y[0].ranges) and x[1:] == y[1:]
               for x, y in zip(b, bare, strict=True))
    assert math.isclose(a[0][0].stamp, 1.7e9)


def test_the_command_uses_a_running_scheduler(fleet, cluster, tmp_path, capsys):
    """`baywindow batch --scheduler ADDRESS` on the module's cluster: the two recordings placed
    by their /tf, merged as one after another; the cluster is left running."""
    from baywindow.cli import main

    _, recs = fleet
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    address = cluster.scheduler.address
    code = main(["batch", recs[2].path, recs[0].path, "--config", str(cfg), "--out",
                 str(tmp_path / "out"), "--scheduler", address, "--no-progress"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "merged 2 of 2 recordings" in out and "skipped" not in out
    ref = one_after_another([recs[0], recs[2]])
    assert load_map(tmp_path / "out" / "global_map.npz").get_state() == ref.get_state()
    assert cluster.submit(sum, [1, 2]).result() == 3  # still running
    code = main(["batch", recs[0].path, "--workers", "2", "--scheduler", address])
    err = capsys.readouterr().err
    assert code == 2 and "not both" in err and err.count("\n") == 1
