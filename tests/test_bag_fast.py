"""The replay's fast paths (issue 14's throughput): the MCAP messages read straight from the
file against rosbags' reader, the CDR decoders written out against the generic ones on real
and damaged messages, and the one-pass beam ends against two conversions."""

import dataclasses
import math
import random
import struct

import numpy as np
import pytest

from baywindow import Config, LaserScan, Pose2D, scan_to_points
from baywindow.scan import beam_end_range, scan_points_and_ends
from baywindow.sim.scene import closed_room
from baywindow.sim.simulator import URG04LX, Path, Simulation

CFG = Config.from_dict({"sensor": {"mount_x": 0.05, "mount_z": 0.35}})


def _frames(seed, seconds=1.5, start=1.7e9):
    path = Path([("forward", 0.3), ("turn", 0.5 * (-1) ** seed)], speed=0.3, wait=0.2)
    sim = Simulation(closed_room(), CFG, path, sensor=URG04LX(noise=0.01), seed=seed)
    return [(dataclasses.replace(f.scan, stamp=f.scan.stamp + start), f.motor_angles,
             f.odom_first, f.odom_last) for f in sim.frames(seconds)]


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    pytest.importorskip("rosbags")
    from baywindow.io.bag import write_bag

    d = tmp_path_factory.mktemp("fast")
    out = []
    for seed in range(3):
        kw = {"odometry_on_tf": seed == 1, "other_joints": ("wheel_l",) * (seed == 2),
              "map_from_odom": [(1.7e9 + 0.5, Pose2D(1.0, -2.0, 0.3))] if seed else ()}
        out.append(write_bag(d / f"m{seed}", _frames(seed), storage="mcap", **kw))
    return out


def _rosbags_messages(bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        want = [c for c in reader.connections]
        return [(c.topic, ns, bytes(raw)) for c, ns, raw in reader.messages(connections=want)]


def test_mcap_messages_are_rosbags_messages(bags):
    """The same (topic, bytes) in the same order, for every topic and a subset of them."""
    from baywindow.io.bag import _mcap_messages

    for bag in bags:
        ref = _rosbags_messages(bag)
        topics = {t for t, _ns, _r in ref}
        assert {"/scan", "/joint_states"} <= topics and ("/tf" in topics) == (bag != bags[0])
        got = _mcap_messages(bag, topics)
        assert got is not None and [(t, ns, bytes(r)) for t, ns, r in got] == ref
        some = {"/scan", "/tf"}
        assert [(t, ns, bytes(r)) for t, ns, r in _mcap_messages(bag, some)] == [
            m for m in ref if m[0] in some]
        # the storage file alone, as replay takes a bare .mcap too
        alone = _mcap_messages(next(bag.glob("*.mcap")), topics)
        assert [(t, ns, bytes(r)) for t, ns, r in alone] == ref


def _replay(bag):
    """What replay makes of a bag: its frames as bytes and reprs, or the BagError's text."""
    from baywindow.io.bag import BagError, read_bag

    try:
        return [(f[0].ranges.tobytes(), repr(dataclasses.replace(f[0], ranges=np.zeros(1))),
                 repr(f[1:])) for f in read_bag(bag, map_poses=True)]
    except BagError as exc:
        return str(exc)


def test_damaged_mcap_replays_as_through_rosbags(bags, tmp_path, monkeypatch):
    """A bag with a byte changed (in a record's header or a message) or cut short replays
    with the fast path as it does through rosbags' reader alone: the same frames, or the
    same BagError naming the bag."""
    from baywindow.io import bag as B

    name = next(bags[1].glob("*.mcap")).name
    src = (bags[1] / name).read_bytes()
    rng = random.Random(7)
    damaged = []
    for k in range(8):
        b = bytearray(src)
        if k < 6:
            b[rng.randrange(8, len(b) - 8)] ^= 1 << rng.randrange(8)
        else:
            b = b[:rng.randrange(len(b) // 4, len(b))]
        d = tmp_path / f"bad{k}"
        d.mkdir()
        (d / "metadata.yaml").write_bytes((bags[1] / "metadata.yaml").read_bytes())
        (d / name).write_bytes(bytes(b))
        damaged.append(d)
    fast = [_replay(d) for d in damaged]
    monkeypatch.setattr(B, "_mcap_messages", lambda *_a: None)
    slow = [_replay(d) for d in damaged]
    assert fast == slow
    assert any(isinstance(r, str) and "bad" in r for r in slow)  # some damage was found


def test_cdr_decoders_are_the_generic_ones(bags):
    """Every message of the bags, whole and damaged (cut, padded, a byte changed): the written
    out CDR decoders return what the generic ones return, or fail where they fail."""
    from baywindow.io import bag as B

    kinds = {"/scan": "scan", "/joint_states": "joints", "/odom": "odom", "/tf": "tf"}
    rng = random.Random(3)

    def outcome(f, raw, kind):
        try:
            r = f(raw)
        except (B._Mismatch, struct.error, ValueError, UnicodeDecodeError):
            return "fails"
        return (r[0], r[1].tobytes(), r[2:]) if kind == "scan" else r

    seen = set()
    for bag in bags:
        for topic, _ns, raw in _rosbags_messages(bag):
            kind = kinds[topic]
            seen.add(kind)
            cases = [raw, raw[:-1], raw[:-5], raw + b"\0", raw + b"\0" * 4, raw[:len(raw) // 2]]
            for _ in range(3):
                b = bytearray(raw)
                b[rng.randrange(len(b))] = rng.randrange(256)
                cases.append(bytes(b))
            for c in cases:
                assert (outcome(B._FAST_CDR[kind], c, kind)
                        == outcome(lambda r, k=kind: B._FAST[k](r, False), c, kind))
            assert outcome(B._FAST_CDR[kind], raw, kind) != "fails"
    assert seen == set(kinds.values())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_one_pass_beam_ends_are_two_conversions(seed):
    """The points and beam ends of one pass are bit for bit the points of scan_to_points and
    of it again on the scan with every beam without echo (0 or inf) set to the far range."""
    rng = np.random.default_rng(seed)
    n = 682
    ranges = rng.uniform(0.1, 5.0, n)
    ranges[rng.random(n) < 0.15] = 0.0
    ranges[rng.random(n) < 0.05] = np.inf
    ranges[rng.random(n) < 0.05] = np.nan
    ranges[rng.random(n) < 0.05] = 0.01  # an error code, below range_min: no beam end
    ranges[rng.random(n) < 0.03] = 7.0  # beyond range_max: no beam end either
    scan = LaserScan(ranges=ranges.astype(np.float32 if seed == 1 else np.float64),
                     angle_min=-2.086, angle_increment=2 * math.pi / 1024,
                     time_increment=9.77e-5, range_min=0.02, range_max=5.6, stamp=3.0)
    for horizontal in (False, True):
        sensor = dataclasses.replace(CFG.sensor, mounting="horizontal" if horizontal
                                     else "vertical", mount_y=-0.02 * seed)
        mount = np.array([sensor.mount_x, sensor.mount_y, sensor.mount_z])
        per_beam = rng.uniform(-1.0, 1.0, n)
        for motor in ((0.2, 0.9), (per_beam, None)):
            pts, beams = scan_to_points(scan, sensor, *[m for m in motor if m is not None],
                                        return_beams=True)
            rr = np.asarray(scan.ranges, dtype=np.float64).copy()
            rr[(rr == 0.0) | (rr == np.inf)] = beam_end_range(scan)
            far = dataclasses.replace(scan, ranges=rr)
            ref_ends, ref_eb = scan_to_points(far, sensor, *[m for m in motor if m is not None],
                                              return_beams=True)
            ends, eb, sel = scan_points_and_ends(scan, mount, horizontal, *motor)
            assert sel is not None
            assert ends.tobytes() == ref_ends.tobytes() and np.array_equal(eb, ref_eb)
            assert ends[sel].tobytes() == pts.tobytes() and np.array_equal(eb[sel], beams)
    # a scan whose range_min is 0 (a range 0 may be a reading) is refused, not guessed
    zero = dataclasses.replace(scan, range_min=0.0)
    assert beam_end_range(zero) is None
    with pytest.raises(ValueError, match="range_min"):
        scan_points_and_ends(zero, np.zeros(3), False, 0.0)
