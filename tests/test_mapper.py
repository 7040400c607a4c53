"""Pose corrections (issue 13): a ``map → odom`` jump in the middle of a run leaves no smear —
the cells mapped after it agree with the ground truth as well as those mapped before."""

import math

import numpy as np
import pytest

from baywindow import Mapper, Pose2D
from baywindow.grids._common import stamp_ticks
from baywindow.grids.tiles import CellBox
from baywindow.sim.experiments import office_robot_config
from baywindow.sim.scene import Scene, _walls
from baywindow.sim.simulator import URG04LX, Path, Simulation

#: The slip: the odometry jumps by this, in the robot's frame, at T_JUMP (0.5 m, 10°).
JUMP = Pose2D(0.3, 0.4, math.radians(10.0))
T_JUMP = 12.0


def _room(seed):
    rng = np.random.default_rng(seed)
    ox, oy = rng.uniform(0.0, 0.1, 2)
    boxes = _walls(-1.5 + ox, -3.0 + oy, 9.0 + ox, 3.0 + oy, 2.4)
    for x, y, w, d, h in ((2.0, 1.6, 0.8, 0.6, 0.74), (4.5, -2.2, 0.6, 0.6, 0.45),
                          (6.0, 1.0, 1.2, 0.7, 0.9), (3.2, -0.9, 0.3, 0.3, 1.2),
                          (7.5, -1.5, 0.5, 1.0, 0.6), (1.0, -2.0, 0.4, 0.4, 0.3)):
        boxes.append((x + ox, y + oy, 0.0, x + ox + w, y + oy + d, h))
    return Scene(np.array(boxes), name="room"), (ox, oy)


def _iou(occ, box, scene, cfg, cells):
    """Occupancy IoU as the navigation score has it, over ``cells`` (a mask) of ``occ``."""
    xs = box.x0 + np.arange(box.cols) * box.resolution
    ys = box.y0 + np.arange(box.rows) * box.resolution
    g = cfg.global_map
    any_part = scene.occupancy(xs, ys, box.resolution, g.ceiling_threshold,
                               g.obstacle_threshold)
    centre = scene.occupancy(xs, ys, box.resolution, g.ceiling_threshold,
                             g.obstacle_threshold, centre_only=True)
    known = (occ >= 0) & cells
    mapped = occ == 100
    union = ((mapped | centre) & known).sum()
    return float(((mapped & any_part) & known).sum() / union)


def _run(seed, mode):
    """mode: "corrected" (the localiser's map pose with every scan after the jump),
    "ignored" (no correction), "no reanchor" (corrected, the window kept across the jump),
    "no jump" (the same run without the slip)."""
    scene, _ = _room(seed)
    cfg = office_robot_config()
    path = Path([("forward", 4.0), ("turn", math.pi / 2), ("forward", 1.5)], speed=0.3,
                wait=2.0)
    sim = Simulation(scene, cfg, path, sensor=URG04LX(noise=0.01), seed=seed)
    mapper = Mapper(cfg)
    if mode == "no reanchor":
        mapper.reanchor_distance = math.inf
        mapper.reanchor_angle = math.inf
    box = CellBox.around(-2.0, -3.5, 9.5, 3.5, cfg.global_map.map_resolution)
    before = None
    slip = None
    for f in sim.frames(path.duration + 1.0):
        odom_first, odom_last = f.odom_first, f.odom_last
        map_pose = None
        if f.scan.stamp >= T_JUMP:
            if slip is None:
                before = mapper.global_map.occupancy(box)
                p = f.true_last
                slip = p.compose(JUMP).compose(p.inverse())  # the odometry jumps by JUMP
            if mode != "no jump":
                odom_first, odom_last = slip.compose(odom_first), slip.compose(odom_last)
            if mode in ("corrected", "no reanchor"):
                map_pose = f.true_last
        mapper.process(f.scan, f.motor_angles, odom_first, odom_last, map_pose=map_pose)
    mapper.integrate()
    g = mapper.global_map
    after = g.occupancy(box)
    later = g.layer("stamp", box) >= stamp_ticks(T_JUMP + 0.5)
    return mapper, scene, cfg, box, before, after, later


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_correction_mid_run_leaves_no_smear(seed):
    """A 0.5 m, 10° odometry slip at 12 s, corrected by the localiser's map pose from then on:
    the cells mapped after the jump score the IoU against the ground truth that the very same
    cells score in the same run without the slip (within 0.02), and as well as the cells
    mapped before it where the scene allows (measured, seeds 0–3: before 0.787, 0.811, 0.869,
    0.862; after, corrected 0.810, 0.754, 0.967, 0.947; the same cells without the slip 0.810,
    0.759, 0.967, 0.940 — seed 1's second half is the harder part of its room, slip or not).
    Ignoring the correction maps the rest displaced (IoU ≈ 0.15–0.23). Correcting without
    re-anchoring the window smeared what it held across the jump (0.68–0.88) until the window
    forgot what its scans show gone (issue 12): the smear is now repaired within the run
    (seeds 0–2: 0.823, 0.738, 0.949 against 0.822, 0.738, 0.949 re-anchored), so re-anchoring
    must only do no worse."""
    mapper, scene, cfg, box, before, after, later = _run(seed, "corrected")
    assert mapper.reanchors == 1
    _, _, _, _, _, after_ref, _ = _run(seed, "no jump")
    ones = np.ones(box.shape, dtype=bool)
    iou_before = _iou(before, box, scene, cfg, ones)
    iou_after = _iou(after, box, scene, cfg, later)
    iou_ref = _iou(after_ref, box, scene, cfg, later)
    assert later.sum() > 300 and (before >= 0).sum() > 300
    assert abs(iou_after - iou_ref) <= 0.02, (iou_after, iou_ref)
    assert iou_after >= min(iou_before, iou_ref) - 0.02, (iou_before, iou_after, iou_ref)
    _, _, _, _, _, smeared, _ = _run(seed, "no reanchor")
    assert iou_after >= _iou(smeared, box, scene, cfg, later) - 0.01


def test_without_the_correction_the_map_after_the_jump_is_wrong():
    """The control: the same slip with the correction ignored maps the rest of the run
    displaced — the test above can fail."""
    _, scene, cfg, box, before, after, later = _run(0, "ignored")
    iou_before = _iou(before, box, scene, cfg, np.ones(box.shape, dtype=bool))
    iou_after = _iou(after, box, scene, cfg, later)
    assert iou_after < iou_before - 0.1, (iou_before, iou_after)


def test_small_corrections_keep_the_window_and_big_ones_reanchor_it():
    cfg = office_robot_config()
    scene, _ = _room(0)
    sim = Simulation(scene, cfg, Path([("forward", 0.5)], speed=0.3), seed=0)
    mapper = Mapper(cfg)
    frames = list(sim.frames(3.0))
    for f in frames[:-1]:
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    held = mapper.local.read_count
    assert held > 0
    p = mapper.map_pose
    assert mapper.correct(p.compose(Pose2D(0.05, 0.0, 0.0))) is False  # 5 cm: kept
    assert mapper.local.read_count == held and mapper.reanchors == 0
    assert mapper.map_pose.x == pytest.approx(p.compose(Pose2D(0.05, 0.0, 0.0)).x)
    assert mapper.correct(mapper.map_pose.compose(Pose2D(0.0, 0.0, 0.1))) is True  # 5.7°
    assert mapper.local.read_count == 0 and mapper.reanchors == 1
    with pytest.raises(ValueError, match="before the first scan"):
        Mapper(cfg).correct(Pose2D())


def test_a_bags_map_to_odom_on_tf_corrects_the_replay(tmp_path):
    """The same slip recorded into a ROS 2 bag, the localiser's correction as ``map → odom``
    on ``/tf``: the replay re-anchors once and maps the rest of the run as the direct run
    without the slip does (the cells after the jump within 0.02 IoU); the same bag without the
    transform maps the rest displaced."""
    pytest.importorskip("rosbags")
    from baywindow.io.bag import BagReport, read_bag, write_bag

    scene, _ = _room(0)
    cfg = office_robot_config()
    path = Path([("forward", 4.0), ("turn", math.pi / 2), ("forward", 1.5)], speed=0.3,
                wait=2.0)
    sim = Simulation(scene, cfg, path, sensor=URG04LX(noise=0.01), seed=0)
    frames, slip, t_fix = [], None, None
    for f in sim.frames(path.duration + 1.0):
        o0, o1 = f.odom_first, f.odom_last
        if f.scan.stamp >= T_JUMP:
            if slip is None:
                p = f.true_last
                slip, t_fix = p.compose(JUMP).compose(p.inverse()), f.scan.stamp
            o0, o1 = slip.compose(o0), slip.compose(o1)
        frames.append((f.scan, f.motor_angles, o0, o1))
    box = CellBox.around(-2.0, -3.5, 9.5, 3.5, cfg.global_map.map_resolution)

    def replay(bag):
        report = BagReport(str(bag))
        m = Mapper(cfg)
        for scan, motor, o0, o1, map_pose in read_bag(bag, report=report, map_poses=True):
            m.process(scan, motor, o0, o1, map_pose=map_pose)
        m.integrate()
        return m, report

    fixed, rep = replay(write_bag(tmp_path / "fixed", frames,
                                  map_from_odom=[(t_fix, slip.inverse())]))
    assert rep.corrections == 1 and fixed.reanchors == 1
    assert any("map → odom" in line for line in rep.lines())
    plain, rep0 = replay(write_bag(tmp_path / "plain", frames))
    assert rep0.corrections == 0 and plain.reanchors == 0
    _, _, _, _, _, ref, later = _run(0, "no jump")
    iou_ref = _iou(ref, box, scene, cfg, later)
    g_fixed = fixed.global_map.occupancy(box)
    later_fixed = fixed.global_map.layer("stamp", box) >= stamp_ticks(T_JUMP + 0.5)
    assert abs(_iou(g_fixed, box, scene, cfg, later_fixed) - iou_ref) <= 0.02
    g_plain = plain.global_map.occupancy(box)
    later_plain = plain.global_map.layer("stamp", box) >= stamp_ticks(T_JUMP + 0.5)
    assert _iou(g_plain, box, scene, cfg, later_plain) < iou_ref - 0.1
