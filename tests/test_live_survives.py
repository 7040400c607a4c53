"""A live run that ends early or badly keeps what it mapped, and a recorded run replays to the
same maps (`baywindow run --checkpoint`, `--record`, Ctrl-C / SIGTERM, a device failing
mid-run; docs/hardware.md, "When a run ends early")."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("canopen")
pytest.importorskip("serial")

from baywindow import Config, Mapper, Pose2D, cli
from baywindow.io import load_map, maps_equal
from baywindow.live import EmulatedRig, LiveStats, run_live
from baywindow.sim import closed_room

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})


def _known(g) -> int:
    """The global map's cells known to the occupancy grid (free or occupied)."""
    return int((g.occupancy() != -1).sum())


def _drive(t: float) -> Pose2D:
    """A robot that drives an arc in the closed room: forward at 0.25 m/s, turning 0.2 rad/s,
    starting at an offset that is no cell centre."""
    yaw = 0.3 + 0.2 * t
    return Pose2D(-0.63 + 1.25 * (math.sin(yaw) - math.sin(0.3)),
                  -0.41 - 1.25 * (math.cos(yaw) - math.cos(0.3)), yaw)


@contextlib.contextmanager
def _rig_and_motor(cfg: Config, name: str, trajectory=None):
    import canopen

    from baywindow.hw.epos2 import Epos2
    from baywindow.hw.hokuyo import Hokuyo
    from baywindow.motion.sweep import sweep_limits

    lo, hi = (math.degrees(v) for v in sweep_limits(cfg))
    with EmulatedRig(closed_room(), cfg, channel=f"{name}-{os.getpid()}",
                     trajectory=trajectory) as rig:
        net = canopen.Network()
        net.connect(interface="virtual", channel=rig.channel)
        try:
            motor = Epos2(net, rig.node_id, limits_deg=(lo, hi))
            motor.enable()
            with Hokuyo(rig.url) as urg:
                yield rig, motor, urg
        finally:
            net.disconnect()


def _odometry(trajectory):
    """The odometry on the scans' (host) clock: the trajectory from the first scan on."""
    first: list[float] = []

    def odom(t: float) -> Pose2D:
        if not first:
            first.append(t)
        return trajectory(t - first[0])
    return odom


def test_a_recorded_drive_replays_to_the_same_maps_bit_for_bit(tmp_path):
    pytest.importorskip("rosbags")
    from baywindow.io.bag import BagRecorder

    with _rig_and_motor(CFG, "record", _drive) as (rig, motor, urg), \
            BagRecorder(tmp_path / "bag", storage="mcap") as rec:
        mapper, stats = run_live(urg, motor, CFG, duration=6.0, odometry=_odometry(_drive),
                                 after_scan=rig.scan_done, recorder=rec)
    assert rec.frames == stats.scans == mapper.scans > 50
    assert math.hypot(mapper.pose.x - _drive(0).x, mapper.pose.y - _drive(0).y) > 1.0
    CFG.to_yaml(tmp_path / "config.yaml")
    assert cli.main(["replay", str(tmp_path / "bag"), "--config", str(tmp_path / "config.yaml"),
                     "--out", str(tmp_path / "replay"), "--no-progress"]) == 0
    replayed = load_map(tmp_path / "replay" / "global_map.npz")
    assert _known(replayed) > 200
    assert maps_equal(replayed, mapper.global_map)
    assert maps_equal(load_map(tmp_path / "replay" / "local_map.npz"), mapper.local)


def test_without_a_recorder_the_same_drive_maps_within_float_rounding_of_it(tmp_path):
    """Recording changes what is mapped only by the messages' rounding: the occupancy of the
    two runs agrees in all but a handful of cells."""
    pytest.importorskip("rosbags")
    from baywindow.io.bag import BagRecorder

    grids = []
    for rec in (None, tmp_path / "bag"):
        with _rig_and_motor(CFG, "compare", _drive) as (rig, motor, urg), \
                (BagRecorder(rec) if rec else contextlib.nullcontext()) as r:
            mapper, _ = run_live(urg, motor, CFG, duration=4.0, odometry=_odometry(_drive),
                                 after_scan=rig.scan_done, recorder=r)
        grids.append(mapper.global_map)
    box = grids[0].extent
    a, b = (g.occupancy(box=box) for g in grids)
    assert (a == 0).sum() > 200
    assert np.mean(a != b) < 0.01


def test_a_run_that_fails_mid_way_leaves_the_scans_it_mapped_in_the_callers_mapper():
    from baywindow.hw.contracts import MotorFault

    mapper, stats = Mapper(CFG), LiveStats()
    with _rig_and_motor(CFG, "fault") as (rig, motor, urg):
        def after_scan():
            if stats.scans == 12:
                rig.drive.inject_fault(0x8611)
            rig.scan_done()

        with pytest.raises(MotorFault):
            run_live(urg, motor, CFG, duration=10.0, after_scan=after_scan, mapper=mapper,
                     stats=stats)
    assert 12 <= mapper.scans == stats.scans < 30
    mapper.integrate()
    assert _known(mapper.global_map) > 100


def test_should_stop_ends_the_run_after_the_scan_and_integrates():
    with _rig_and_motor(CFG, "stop") as (rig, motor, urg):
        stats = LiveStats()
        mapper, _ = run_live(urg, motor, CFG, duration=60.0, after_scan=rig.scan_done,
                             stats=stats, should_stop=lambda: stats.scans >= 7)
    assert mapper.scans == stats.scans == 7
    assert mapper._last_integration == mapper._last_stamp  # the run's last integration


def test_a_mapper_of_another_configuration_is_refused():
    with _rig_and_motor(CFG, "other") as (_rig, motor, urg), \
            pytest.raises(ValueError, match="configuration"):
        run_live(urg, motor, CFG, duration=1.0, mapper=Mapper(Config()))


def test_the_cli_writes_the_maps_when_the_sensor_fails_mid_run(tmp_path, monkeypatch, capsys):
    from baywindow.hw.hokuyo import HokuyoDisconnected

    real = cli._scan_source

    @contextlib.contextmanager
    def failing(url):
        with real(url) as urg:
            class Source:
                def scans(self):
                    for k, scan in enumerate(urg.scans()):
                        if k == 25:
                            raise HokuyoDisconnected(f"{url}: the device is gone")
                        yield scan
            yield Source()

    monkeypatch.setattr(cli, "_scan_source", failing)
    written = []
    real_write = cli._write_outputs

    def write_outputs(mapper, *args, **kwargs):
        written.append((mapper._last_integration, mapper._last_stamp))
        return real_write(mapper, *args, **kwargs)

    monkeypatch.setattr(cli, "_write_outputs", write_outputs)
    rc = cli.main(["run", "--emulate", "--duration", "30", "--out", str(tmp_path / "out"),
                   "--no-progress"])
    out, err = capsys.readouterr()
    assert rc == 2
    assert "the device is gone" in err and "25 scans mapped before it" in err
    assert "Traceback" not in err
    assert "stopped by the failure below after 25 scans" in out
    g = load_map(tmp_path / "out" / "global_map.npz")
    assert _known(g) > 100
    assert (tmp_path / "out" / "occupancy.yaml").exists()
    # the window's last readings were folded in: the maps hold the last scan mapped
    (integrated, last), = written
    assert integrated == last


def test_checkpoints_are_written_while_the_run_maps(tmp_path, capsys):
    rc = cli.main(["run", "--emulate", "--duration", "3", "--checkpoint", "0.5",
                   "--out", str(tmp_path / "out"), "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0
    n = int(out.split(" checkpoints")[0].rsplit("; ", 1)[1])
    assert 4 <= n <= 6  # 3 s of scans, one every 0.5 s after the first (or skipped if busy)


def test_the_cli_refuses_a_record_folder_that_exists_and_a_negative_checkpoint(tmp_path,
                                                                              capsys):
    (tmp_path / "bag").mkdir()
    assert cli.main(["run", "--emulate", "--record", str(tmp_path / "bag"),
                     "--out", str(tmp_path / "o")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["run", "--emulate", "--checkpoint", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "--checkpoint -1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before anything was made


def _baywindow() -> list[str]:
    return [sys.executable, "-c", "import sys; from baywindow.cli import main; "
            "sys.exit(main(sys.argv[1:]))"]


def _start_long_run(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, Path]:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*_baywindow(), "run", "--emulate", "--duration", "3600",
                             "--checkpoint", "1", "--out", str(out), "--no-progress", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    deadline = time.monotonic() + 120.0
    while not (out / "global_map.npz").exists():  # the first checkpoint: mapping runs
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"no checkpoint: {proc.communicate()}")
        time.sleep(0.1)
    return proc, out


@pytest.mark.parametrize("sig, name", [(signal.SIGINT, "Ctrl-C"), (signal.SIGTERM, "SIGTERM")])
def test_a_signal_stops_the_run_and_the_maps_are_written(tmp_path, sig, name):
    pytest.importorskip("rosbags")
    proc, out = _start_long_run(tmp_path, "--record", str(tmp_path / "bag"))
    checkpoint = load_map(out / "global_map.npz")  # a whole file, while the run writes
    assert _known(checkpoint) > 0
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert f"{name}: stopping after this scan" in stderr
    assert f"stopped by {name} after" in stdout
    assert "Traceback" not in stderr
    scans = int(stdout.split(f"stopped by {name} after ")[1].split()[0])
    final = load_map(out / "global_map.npz")
    assert _known(final) >= _known(checkpoint)
    assert (out / "occupancy.pgm").exists() and (out / "local_map.npz").exists()
    assert not list(out.glob("*.tmp*"))
    assert f"recorded {scans} scans" in stdout
    assert (tmp_path / "bag" / "metadata.yaml").exists()  # the bag was finished


def test_a_second_signal_aborts_with_the_global_map_saved(tmp_path):
    proc, out = _start_long_run(tmp_path)
    proc.send_signal(signal.SIGINT)  # two kinds: two signals of one kind may arrive as one
    proc.send_signal(signal.SIGTERM)
    _stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "aborted: only the global map was written" in stderr and "global_map.npz" in stderr
    assert _known(load_map(out / "global_map.npz")) > 0  # whole: saved between two scans
    assert not (out / "occupancy.pgm").exists()
    assert not list(out.glob("*.tmp"))


def test_a_checkpoint_that_cannot_be_written_is_said_once_and_the_run_goes_on(tmp_path,
                                                                              capsys):
    out = tmp_path / "out"
    (out / "global_map.npz").mkdir(parents=True)  # the checkpoint's place is taken
    rc = cli.main(["run", "--emulate", "--duration", "4", "--checkpoint", "0.5",
                   "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert err.count("baywindow: checkpoint") == 1 and "mapping goes on" in err
    last = err.splitlines()[-1]  # the end's own write says it, and what was lost
    assert rc == 2 and "could not all be written" in last and "is a folder" in last, last
    # the one file in the way costs only itself: the others are written, whole
    assert (out / "occupancy.pgm").is_file() and (out / "config.yaml").is_file()
    load_map(out / "local_map.npz")  # whole


def test_a_second_signal_inside_the_mappers_call_aborts_only_after_it(monkeypatch):
    """The abort never cuts a Mapper call in two (its maps must stay whole to be saved): a
    second signal that comes while ``process`` runs takes effect when it has returned."""
    from baywindow.mapper import Mapper as Base

    stop = cli._StopRequest()
    mapper = cli._guarded_mapper(CFG, stop)
    done = []

    def process(self, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # the first: stop after this scan
        time.sleep(0.05)
        os.kill(os.getpid(), signal.SIGTERM)  # the second, mid-call
        time.sleep(0.05)
        done.append(stop.deferred)  # the call went on to its end
        return 0

    monkeypatch.setattr(Base, "process", process)
    with stop.installed(), pytest.raises(KeyboardInterrupt):
        mapper.process(None, (0.0, 0.0), Pose2D(), Pose2D())
    assert done == [True] and stop.signal_name == "Ctrl-C"
    stop.busy = False
    with stop.installed(), pytest.raises(KeyboardInterrupt):  # between calls: at once
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(1.0)


def test_a_recording_that_fails_stops_the_recording_not_the_run(tmp_path, monkeypatch, capsys):
    pytest.importorskip("rosbags")
    from baywindow.io.bag import BagRecorder

    real = BagRecorder.write
    calls = []

    def write(self, *args):
        calls.append(1)
        if len(calls) == 20:
            raise OSError(28, "No space left on device")
        return real(self, *args)

    monkeypatch.setattr(BagRecorder, "write", write)
    rc = cli.main(["run", "--emulate", "--duration", "4", "--out", str(tmp_path / "out"),
                   "--record", str(tmp_path / "bag"), "--no-progress"])
    out, err = capsys.readouterr()
    assert rc == 2, err  # asked for, not done: said at the end, after the maps
    assert err.count("the recording stops here, the mapping goes on") == 1
    assert "recorded 19 scans" in out and "before the recording failed" in out
    assert "41 scans" in out  # all of them mapped
    assert "the recording stopped after 19 scans" in err.splitlines()[-1]
    assert _known(load_map(tmp_path / "out" / "global_map.npz")) > 100
