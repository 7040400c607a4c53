"""Review 16: bugs an independent review found in the session's `baywindow run` changes
(Ctrl-C, SIGTERM, --checkpoint, --record), the manifest duplicate check and the Mapper guard,
each written as what docs/hardware.md (or the code's docstring) promises; every one failed
before its fix. The docstrings say what happened then."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("canopen")
pytest.importorskip("serial")

from baywindow import Config, Pose2D, cli

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})


def _run_script(tmp_path: Path, body: str, *argv: str, timeout: float = 240.0
                ) -> subprocess.CompletedProcess:
    """``body`` (it may patch baywindow.cli) then ``cli.main(argv)`` in a fresh process (a
    signal's default action or threads left running must not touch pytest's)."""
    script = tmp_path / "drive.py"
    script.write_text("import os, signal, sys, time\nfrom baywindow import cli\n"
                      + textwrap.dedent(body)
                      + "\nsys.exit(cli.main(sys.argv[1:]))\n")
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, str(script), *argv], capture_output=True,
                          text=True, timeout=timeout, env=env)


def _at_scan_20(action: str) -> str:
    """A script body for :func:`_run_script`: ``action`` (lines of code) runs as the run's
    20th scan is done, in the checkpoints' per-scan hook."""
    action = textwrap.indent(textwrap.dedent(action).strip("\n"), " " * 8)
    return ("calls = [0]\n"
            "real_after = cli._Checkpoints.after_scan\n"
            "def after_scan(self, mapper, stamp):\n"
            "    calls[0] += 1\n"
            "    if calls[0] == 20:\n"
            f"{action}\n"
            "    return real_after(self, mapper, stamp)\n"
            "cli._Checkpoints.after_scan = after_scan\n")


# --------------------------------------------------------------------------------------------
# 1. the signal handlers are gone before the recorder closes and the final files are written


def test_review16_a_second_signal_during_the_final_writes_aborts_with_the_global_map(tmp_path):
    """docs/hardware.md: "A second signal aborts: the global map alone is saved to
    OUT/global_map.npz ..., exit code 130". `_StopRequest.installed()` is left as soon as
    run_live returns, so a SIGTERM that comes while the maps are written (seconds, for a
    building) meets SIGTERM's default action: the process dies (-15), no global map saved."""
    out = tmp_path / "out"
    body = _at_scan_20("""
        os.kill(os.getpid(), signal.SIGINT)   # the first: stop after this scan
    """) + textwrap.dedent("""
    real_write = cli._write_outputs
    def write_outputs(*a, **k):
        os.kill(os.getpid(), signal.SIGTERM)      # the second, as the maps are written
        time.sleep(0.5)
        return real_write(*a, **k)
    cli._write_outputs = write_outputs
    """)
    r = _run_script(tmp_path, body, "run", "--emulate", "--duration", "inf", "--checkpoint",
                    "0", "--out", str(out), "--no-progress")
    assert "Ctrl-C: stopping after this scan" in r.stderr, r.stderr
    assert r.returncode == 130, (r.returncode, r.stderr[-500:])
    assert (out / "global_map.npz").exists()


def test_review16_a_ctrl_c_while_the_recorder_closes_leaves_the_bag_finished(tmp_path):
    """docs/hardware.md: "The bag is finished (its metadata.yaml written) however the run
    ends, short of a kill -9 or a power cut". `recorder.close()` runs in _run_mapping's
    `finally`, after the handlers were restored: a Ctrl-C then (the second of an impatient
    user, or the first) raises KeyboardInterrupt inside it, and the bag has no
    metadata.yaml (and the network, the rig and the odometry are not closed either)."""
    pytest.importorskip("rosbags")
    bag = tmp_path / "bag"
    body = """
    from baywindow.io import bag as bagmod
    real_close = bagmod.BagRecorder.close
    def close(self):
        if self._writer is not None:
            os.kill(os.getpid(), signal.SIGINT)   # a Ctrl-C as the bag is being finished
            time.sleep(0.2)
        return real_close(self)
    bagmod.BagRecorder.close = close
    """
    r = _run_script(tmp_path, body, "run", "--emulate", "--duration", "2", "--record",
                    str(bag), "--out", str(tmp_path / "out"), "--no-progress")
    assert bag.exists(), r.stderr
    assert (bag / "metadata.yaml").exists(), (r.returncode, r.stderr[-400:])


# --------------------------------------------------------------------------------------------
# 2. a recorder that fails (its disk full: the bag is what fills it) loses the run's maps


def test_review16_a_recorder_write_failing_mid_run_keeps_the_maps(tmp_path, capsys,
                                                                  monkeypatch):
    """A device failure mid-run writes the maps of the scans mapped before it (exit 2); a
    `--record` bag whose disk fills (an hours-long bag is what fills it; the maps may go to
    another disk, and are a few MB) raises an OSError out of run_live that is not a hardware
    error: it is re-raised, `_write_outputs` never runs, and the run's maps are lost (only
    a checkpoint, if any, is left) — the line does not even say so."""
    pytest.importorskip("rosbags")
    from baywindow.io.bag import BagRecorder

    real = BagRecorder.write

    def write(self, *a, **k):
        if self.frames == 20:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(BagRecorder, "write", write)
    out = tmp_path / "out"
    rc = cli.main(["run", "--emulate", "--duration", "10", "--checkpoint", "0", "--record",
                   str(tmp_path / "bag"), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert (out / "global_map.npz").exists(), f"the maps of 20 scans were lost: {err}"


def test_review16_a_recorder_close_failing_keeps_the_maps(tmp_path):
    """The same at the end: `recorder.close()` (it writes the MCAP summary and the
    metadata.yaml) is the first thing of the `finally`; if it raises (a full disk), the
    network, rig and odometry are not closed and the maps are never written."""
    pytest.importorskip("rosbags")
    body = """
    import errno
    from baywindow.io import bag as bagmod
    def close(self):
        if self._writer is not None:
            self._writer = None
            raise OSError(errno.ENOSPC, "No space left on device")
    bagmod.BagRecorder.close = close
    """
    out = tmp_path / "out"
    r = _run_script(tmp_path, body, "run", "--emulate", "--duration", "2", "--checkpoint",
                    "0", "--record", str(tmp_path / "bag"), "--out", str(out),
                    "--no-progress")
    assert (out / "global_map.npz").exists(), (r.returncode, r.stderr[-400:])


# --------------------------------------------------------------------------------------------
# 3. the abort's save does not make a removed output folder again


def test_review16_an_abort_after_the_output_folder_was_removed_saves_the_global_map(tmp_path,
                                                                            capsys,
                                                                            monkeypatch):
    """docs/hardware.md: a removed output folder "is made again" (the end's writes and the
    checkpoints do), and a second signal saves the global map (exit 130). `_abort_note`'s
    save does not make the folder: it raises FileNotFoundError from inside the
    KeyboardInterrupt handler, the abort's note is not said, the exit code is 2 and the
    global map is lost."""
    import shutil

    out = tmp_path / "out"
    calls = [0]
    real_after = cli._Checkpoints.after_scan

    def after_scan(self, mapper, stamp):
        calls[0] += 1
        if calls[0] == 20:
            shutil.rmtree(out)  # a clean-up, a re-plugged stick
            os.kill(os.getpid(), signal.SIGINT)  # stop
            os.kill(os.getpid(), signal.SIGTERM)  # and abort (between two Mapper calls)
        return real_after(self, mapper, stamp)

    monkeypatch.setattr(cli._Checkpoints, "after_scan", after_scan)
    rc = cli.main(["run", "--emulate", "--duration", "inf", "--checkpoint", "0", "--out",
                   str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 130, err
    assert "aborted: only the global map was written" in err, err
    assert (out / "global_map.npz").exists()


# --------------------------------------------------------------------------------------------
# 4. the guard's busy flag is cleared by the nested integrate() inside process()


def test_review16_the_guard_stays_on_inside_process_after_its_nested_integrate():
    """`_guarded_mapper`: `process` and `integrate` are both guarded, and `process` calls
    `self.integrate()` (the guarded one): its `finally` sets `busy = False` while the outer
    `process` is still running. With a map_pose that re-anchors (`_set_map_from_odom` calls
    integrate(), then clears the window and maps the scan), the rest of that process() runs
    unguarded: a second signal there raises KeyboardInterrupt mid-call. `baywindow run`
    passes no map_pose today, so this is latent (and at the end of process only
    `return written` is left)."""
    import numpy as np

    from baywindow.scan import LaserScan

    stop = cli._StopRequest()
    mapper = cli._guarded_mapper(CFG, stop)
    n = 683
    scan = LaserScan(stamp=0.0, angle_min=-2.0, angle_increment=4.0 / (n - 1),
                     time_increment=0.1 / 1024, scan_time=0.1, range_min=0.02,
                     range_max=5.6, ranges=np.full(n, 2.0))
    mapper.process(scan, (0.0, 0.0), Pose2D(), Pose2D())
    seen = []
    local = mapper.local
    real_clear = local.clear

    def clear(*a, **k):
        seen.append(stop.busy)  # inside process(), after the re-anchor's integrate()
        return real_clear(*a, **k)

    local.clear = clear
    scan2 = LaserScan(stamp=0.1, angle_min=-2.0, angle_increment=4.0 / (n - 1),
                      time_increment=0.1 / 1024, scan_time=0.1, range_min=0.02,
                      range_max=5.6, ranges=np.full(n, 2.0))
    mapper.process(scan2, (0.0, 0.0), Pose2D(), Pose2D(), map_pose=Pose2D(5.0, 0.0, 0.0))
    assert seen, "no re-anchor happened: the test did not reach the nested integrate"
    assert seen == [True], "the guard was off inside process()"


# --------------------------------------------------------------------------------------------
# 5. the manifest's duplicate check keys on the path alone


def test_review16_one_bag_listed_twice_with_other_topics_is_two_recordings(tmp_path):
    """`load_manifest` refuses a recording "listed twice" by its real path alone; one bag of
    a robot with two swept lasers (two scan topics, two joints) is two recordings, and is
    refused now (it was mapped as two until this session)."""
    from baywindow.batch import load_manifest

    (tmp_path / "two_lasers.bag").write_bytes(b"")
    man = tmp_path / "manifest.yaml"
    man.write_text(textwrap.dedent("""\
        recordings:
          - path: two_lasers.bag
            topics: {scan: /front/scan, joints: /front/joint_states}
            joint: front_motor
          - path: two_lasers.bag
            topics: {scan: /rear/scan, joints: /rear/joint_states}
            joint: rear_motor
        """))
    recs = load_manifest(man)
    assert [r.scan_topic for r in recs] == ["/front/scan", "/rear/scan"]


# --------------------------------------------------------------------------------------------
# 6. with --foxglove, the SIGTERM that ends the run does not end the process


def test_review16_sigterm_ends_a_foxglove_run_and_the_process(tmp_path):
    """docs/hardware.md: SIGTERM (`systemctl stop`) ends the run, the maps are written and
    "the exit code is 0 ... systemd counts 0 as a clean stop". With `--foxglove`,
    `_serve_final` then serves the final maps "until interrupted" — by another signal, which
    systemd never sends: the unit hangs for TimeoutStopSec (90 s) and is SIGKILLed."""
    pytest.importorskip("foxglove")
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    body = _at_scan_20("""
        os.kill(os.getpid(), signal.SIGTERM)   # systemctl stop
    """)
    try:
        r = _run_script(tmp_path, body, "run", "--emulate", "--duration", "inf",
                        "--checkpoint", "0", "--foxglove", "--port", str(port), "--out",
                        str(tmp_path / "out"), "--no-progress", timeout=45.0)
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode() if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        pytest.fail(f"still running 45 s after its SIGTERM: {err[-300:]}")
    assert r.returncode == 0, r.stderr[-300:]


# --------------------------------------------------------------------------------------------
# 7. small ones


def test_review16_a_failure_before_the_first_scan_writes_nothing(tmp_path, monkeypatch,
                                                                 capsys):
    """docs/hardware.md: "A failure before the first scan writes nothing." It writes
    OUT/config.yaml (before the devices open) and, with --record, an empty bag folder —
    which then refuses the same command run again ("--record ...: exists already")."""
    pytest.importorskip("rosbags")
    import contextlib

    from baywindow.hw.hokuyo import HokuyoDisconnected

    @contextlib.contextmanager
    def failing(url):
        class Source:
            def scans(self):
                raise HokuyoDisconnected(f"{url}: the device is gone")
                yield
        yield Source()

    monkeypatch.setattr(cli, "_scan_source", failing)
    out, bag = tmp_path / "out", tmp_path / "bag"
    argv = ["run", "--emulate", "--duration", "5", "--record", str(bag), "--out", str(out),
            "--no-progress"]
    assert cli.main(argv) == 2
    assert "the device is gone" in capsys.readouterr().err
    left = sorted(p.name for p in out.iterdir()) if out.exists() else []
    assert not bag.exists() and left == [], (bag.exists(), left)


def test_review16_ctrl_c_with_stderr_a_closed_pipe_keeps_the_maps(tmp_path):
    """`baywindow run --duration inf 2>&1 | tee run.log`, then Ctrl-C: the terminal sends
    SIGINT to tee as well, which dies, so the handler's "stopping after this scan" print
    raises BrokenPipeError — from inside the signal handler, i.e. wherever the main thread
    was (in the loop, or inside the Mapper's call). It escapes run_live, is re-raised (not a
    hardware error), and main() returns 0 for a BrokenPipeError: exit 0, and none of the
    maps written (the docs: Ctrl-C writes the same files as a finished run)."""
    out = tmp_path / "out"
    body = _at_scan_20("""
        r, w = os.pipe()
        os.close(r)            # tee is gone: the pipe has no reader
        os.dup2(w, 1)
        os.dup2(w, 2)
        os.kill(os.getpid(), signal.SIGINT)
    """)
    r = _run_script(tmp_path, body, "run", "--emulate", "--duration", "inf", "--checkpoint",
                    "0", "--out", str(out), "--no-progress")
    assert (out / "global_map.npz").exists(), (r.returncode, sorted(os.listdir(out)))
