"""Files in and out: lossless map files, map-server pairs, point clouds, ROS bags."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from baywindow import (
    Config,
    GlobalElevationMap,
    LocalMapConfig,
    Mapper,
    OmniMap,
    Pose2D,
    SlidingBayWindowMap,
)
from baywindow.io import (
    MapFileError,
    MapServerError,
    export_map_server,
    load_map,
    map_points,
    maps_equal,
    read_map_server,
    save_map,
    write_map_server,
    write_pcd,
    write_ply,
)
from baywindow.io.bag import BagError, BagReport, read_bag, ros_roundtrip, write_bag
from baywindow.sim import URG04LX, Path, Simulation, closed_room
from baywindow.synthetic import sequential_cloud

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})


def filled_maps():
    cloud = sequential_cloud(20_000)
    bay = SlidingBayWindowMap(LocalMapConfig(compensation="shift"))
    bay.insert(cloud, stamp=3.2)
    bay.move(Pose2D(0.07, 0.01, 0.04))  # leaves shift state behind
    omni = OmniMap(CFG.local_map, CFG.global_map)
    omni.insert(cloud, Pose2D(0.3, -0.2, 0.5))
    omni.move_to(Pose2D(0.77, 0.31, 0.5))
    g = GlobalElevationMap(CFG.global_map)
    b2 = SlidingBayWindowMap(CFG.local_map, floor_max_z=0.1)
    b2.insert(cloud, stamp=2.0)
    assert b2.floor_reach.any()
    g.integrate(b2, Pose2D(0.5, 0.5, 0.3), stamp=7.0)
    return [bay, omni, g, b2]


def with_version(good, path, version):
    """A copy of the map file ``good`` at ``path`` that claims format ``version``."""
    with np.load(good) as npz:
        data = dict(npz)
    meta = json.loads(str(data.pop("meta")))
    meta["version"] = version
    np.savez(path, meta=np.array(json.dumps(meta)), **data)
    return path


@pytest.mark.parametrize("index", [0, 1, 2, 3])
def test_map_files_round_trip_bit_for_bit(tmp_path, index):
    m = filled_maps()[index]
    path = save_map(m, tmp_path / "m.npz")
    back = load_map(path)
    assert maps_equal(m, back)
    assert not list(tmp_path.glob("*.tmp"))


def test_bad_map_files_say_what_is_wrong(tmp_path):
    g = filled_maps()[2]
    good = save_map(g, tmp_path / "good.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(MapFileError, match=r"cut\.npz: not a readable map file"):
        load_map(cut)
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, a=np.zeros(3))
    with pytest.raises(MapFileError, match=r"foreign\.npz: not a baywindow map file"):
        load_map(foreign)
    old = with_version(good, tmp_path / "old.npz", 99)
    with pytest.raises(MapFileError, match=r"old\.npz: format version 99"):
        load_map(old)
    with pytest.raises(MapFileError, match="no such file"):
        load_map(tmp_path / "nope.npz")


def test_saving_never_leaves_a_half_written_file(tmp_path, monkeypatch):
    g = filled_maps()[2]
    path = save_map(g, tmp_path / "g.npz")
    before = path.read_bytes()

    def broken(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", broken)
    with pytest.raises(OSError, match="disk full"):
        save_map(g, path)
    assert path.read_bytes() == before and not list(tmp_path.glob("*.tmp"))


def test_map_server_pair_round_trip(tmp_path):
    g = filled_maps()[2]
    occ = g.occupancy()
    box = g.extent
    pgm, yml = write_map_server(occ, g.resolution, (g.x0 - 0.1, g.y0 - 0.1), tmp_path / "map")
    meta = yaml.safe_load(yml.read_text())  # a plain YAML parser reads the thresholds
    assert meta["occupied_thresh"] == 0.65 and meta["free_thresh"] == 0.1
    assert meta["free_thresh"] < (255 - 205) / 255 < meta["occupied_thresh"]  # 205 unknown
    assert meta["negate"] == 0 and meta["mode"] == "trinary" and meta["image"] == "map.pgm"
    assert meta["origin"] == pytest.approx([box.x0 - 0.1, box.y0 - 0.1, 0.0])
    # the image: row 0 is the top, free 254, occupied 0, unknown 205
    raw = pgm.read_bytes()
    header = f"P5\n{box.cols} {box.rows}\n255\n".encode()
    img = np.frombuffer(raw[len(header):], np.uint8).reshape(box.rows, box.cols)
    assert raw.startswith(header)
    expect = np.where(occ == 0, 254, np.where(occ == 100, 0, 205))[::-1]
    assert np.array_equal(img, expect)
    back = read_map_server(yml, CFG.global_map)
    assert np.array_equal(back.occupancy(box), occ)  # (a ceiling-only cell is unknown there)
    # the map's own export (band by band) writes the same pair
    pgm2, yml2 = export_map_server(g, tmp_path / "own")
    assert pgm2.read_bytes() == raw
    assert yaml.safe_load(yml2.read_text())["origin"] == pytest.approx(meta["origin"])


def test_bad_map_server_files(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.2\norigin: [0, 0, 0]\n")
    with pytest.raises(MapServerError, match=r"m\.pgm: cannot read"):
        read_map_server(tmp_path / "m.yaml")
    (tmp_path / "m.pgm").write_bytes(b"P2\n2 2\n255\n0 0 0 0\n")
    with pytest.raises(MapServerError, match="not a binary PGM"):
        read_map_server(tmp_path / "m.yaml")
    (tmp_path / "m.pgm").write_bytes(b"P5\n3 3\n255\n" + bytes(9))
    with pytest.raises(MapServerError, match=r"not on the corner of a 0\.2 m cell"):
        read_map_server(tmp_path / "m.yaml")


def _read_pcd(path):
    raw = path.read_bytes()
    head, body = raw.split(b"DATA binary\n", 1)
    fields = next(ln.split()[1:] for ln in head.decode().splitlines() if ln.startswith("FIELDS"))
    n = int(next(ln.split()[1] for ln in head.decode().splitlines() if ln.startswith("POINTS")))
    return fields, np.frombuffer(body, dtype="<f4").reshape(n, len(fields))


def test_point_clouds_read_back(tmp_path):
    for m in filled_maps():
        pts, vals = map_points(m)
        assert len(pts) > 0
        pcd = write_pcd(tmp_path / "c.pcd", pts, vals)
        fields, data = _read_pcd(pcd)
        assert fields == ["x", "y", "z", "elevation"]
        assert np.allclose(data[:, :3], pts, atol=1e-5) and np.allclose(data[:, 3], vals,
                                                                         atol=1e-5)
        ply = write_ply(tmp_path / "c.ply", pts, vals)
        raw = ply.read_bytes()
        head, body = raw.split(b"end_header\n", 1)
        assert b"format binary_little_endian 1.0" in head
        assert f"element vertex {len(pts)}".encode() in head
        data = np.frombuffer(body, dtype="<f4").reshape(-1, 4)  # independent of our writer
        assert np.allclose(data[:, :3], pts, atol=1e-5)


# ----------------------------------------------------------------- ROS bags
def simulated_frames(seconds=4.0):
    path = Path([("forward", 0.4), ("turn", 0.6)], speed=0.3, turn_rate=0.5, wait=0.5)
    sim = Simulation(closed_room(), CFG, path, sensor=URG04LX(noise=0.01), seed=3)
    return [(f.scan, f.motor_angles, f.odom_first, f.odom_last) for f in sim.frames(seconds)]


def direct_run(frames):
    """The simulated run mapped directly, with what the messages carry."""
    m = Mapper(CFG)
    for scan, motor, o0, o1 in frames:
        s, _, _, p0, p1 = ros_roundtrip(scan, o0, o1)
        m.process(s, (float(motor[0]), float(motor[-1])), p0, p1)
    m.integrate()
    return m


@pytest.mark.parametrize("ros1", [False, True])
@pytest.mark.parametrize("on_tf", [False, True])
def test_replay_gives_the_same_global_map(tmp_path, ros1, on_tf):
    frames = simulated_frames()
    bag = write_bag(tmp_path / ("run.bag" if ros1 else "run"), frames, ros1=ros1,
                    odometry_on_tf=on_tf)
    report = BagReport(str(bag))
    m = Mapper(CFG)
    for scan, motor, o0, o1 in read_bag(bag, report=report):
        m.process(scan, motor, o0, o1)
    m.integrate()
    assert report.scans == len(frames) and report.backwards == 0 and not report.gaps
    assert report.odometry_from == ("/tf (odom → base_link)" if on_tf else "/odom")
    ref = direct_run(frames)
    assert np.array_equal(m.global_map.floor_mm, ref.global_map.floor_mm)
    assert np.array_equal(m.global_map.ceiling_mm, ref.global_map.ceiling_mm)
    assert maps_equal(m.local, ref.local)


def test_backwards_stamps_and_gaps_are_reported(tmp_path):
    frames = simulated_frames(2.0)
    frames = frames[:5] + frames[8:]           # a gap of 0.3 s
    frames.insert(3, frames[1])                # a scan from the past
    bag = write_bag(tmp_path / "odd", frames)
    report = BagReport(str(bag))
    n = sum(1 for _ in read_bag(bag, report=report))
    assert report.backwards == 1 and n == len(frames) - 1
    assert len(report.gaps) == 1 and report.gaps[0][1] == pytest.approx(0.4)
    assert any("backwards" in ln for ln in report.lines())


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "baywindow.cli", *args], capture_output=True,
                          text=True, check=False)


def test_bad_bags_exit_2_with_one_line(tmp_path):
    frames = simulated_frames(1.0)
    good = write_bag(tmp_path / "good.bag", frames, ros1=True)
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[:200])
    wrong = write_bag(tmp_path / "wrong", frames, scan_topic="/points", joint_topic="/scan")
    empty = write_bag(tmp_path / "empty", [])
    for bag, why in ((cut, "cannot open the bag"), (tmp_path / "missing", "cannot open"),
                     (wrong, "topic /scan is sensor_msgs/msg/JointState"),
                     (empty, "no scans")):
        res = _cli("replay", str(bag), "--out", str(tmp_path / "o"), "--no-progress")
        assert res.returncode == 2, (bag, res.stderr)
        line = res.stderr.strip()
        assert "\n" not in line and str(bag) in line and why in line, line
    with pytest.raises(BagError, match="no scans"):
        list(read_bag(empty))


def test_record_and_replay_from_the_command_line(tmp_path):
    res = _cli("record", str(tmp_path / "nav"), "--scenario", "navigation", "--quick")
    assert res.returncode == 0, res.stderr
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    res = _cli("replay", str(tmp_path / "nav"), "--config", str(cfg), "--out",
               str(tmp_path / "out"), "--no-progress")
    assert res.returncode == 0, res.stderr
    assert "odometry from /odom" in res.stdout
    for name in ("occupancy.pgm", "occupancy.yaml", "global_map.npz", "local_map.npz",
                 "local.pcd", "local.ply", "global_floor.pcd", "global.png", "local.png"):
        assert (tmp_path / "out" / name).stat().st_size > 0, name
    g = load_map(tmp_path / "out" / "global_map.npz")
    assert (g.occupancy() == 100).any() and (g.occupancy() == 0).any()


def test_export_and_bad_map_files_from_the_command_line(tmp_path):
    g = filled_maps()[2]
    good = save_map(g, tmp_path / "g.npz")
    res = _cli("export", str(good), "--pcd", str(tmp_path / "g.pcd"), "--map-server",
               str(tmp_path / "g"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "g.pcd").stat().st_size > 0 and (tmp_path / "g.yaml").exists()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:100])
    newer = with_version(good, tmp_path / "newer.npz", 4)
    for bad, why in ((cut, "not a readable map file"), (newer, "format version 4")):
        res = _cli("export", str(bad), "--pcd", str(tmp_path / "x.pcd"))
        assert res.returncode == 2
        line = res.stderr.strip()
        assert "\n" not in line and str(bad) in line and why in line, line


@pytest.mark.parametrize("ros1", [False, True])
def test_baywindow_replay_gives_the_direct_runs_global_map(tmp_path, ros1):
    """A bag written with rosbags' own writer from a simulated run, replayed by the
    `baywindow replay` command: the global map it saves is the direct run's, bit for bit."""
    frames = simulated_frames()
    bag = write_bag(tmp_path / ("run.bag" if ros1 else "run"), frames, ros1=ros1)
    cfg = tmp_path / "c.yaml"
    CFG.to_yaml(cfg)
    res = _cli("replay", str(bag), "--config", str(cfg), "--out", str(tmp_path / "out"),
               "--no-progress")
    assert res.returncode == 0, res.stderr
    replayed = load_map(tmp_path / "out" / "global_map.npz")
    direct = direct_run(frames).global_map
    assert maps_equal(replayed, direct)
