"""Outsider round on the live mapping path with odometry streamed over UDP.

Written from the user docs only (README, docs/odometry.md, docs/hardware.md,
docs/getting-started.md, docs/troubleshooting.md, ``baywindow run --help``). The sender here is
our own, written from docs/odometry.md's description of the stream (``t x y yaw`` text lines in
UDP datagrams); it uses none of baywindow's UDP code.

Two harnesses:

* ``baywindow run --emulate --odometry udp://…`` (the CLI, as the docs show it): the emulated
  robot is ray-cast from the pose the stream gives, so the stream *is* the robot's path and the
  map must show the scene's solids where they are.
* the documented library API (``EmulatedRig(trajectory=…)``, ``Hokuyo``, ``Epos2``,
  ``open_odometry``, ``run_live``), with the rig ray-casting from the *true* path while the
  odometry comes from our sender, as on a real robot: a stream that lies about the time (clock
  offsets, a stopped sender, a late start, a gap) then shows in the map as it would on a robot.

Truth: ``closed_room().occupancy`` at the global map's cell centres (20 cm). A live occupied
cell farther than one cell (8-neighbourhood) from every true solid cell is a *ghost*: smear.
The simulator's own ``Mapper`` run of the same drive gives the reference for the ghost rate
(0 on the drives below) and the map's agreement.

Tests marked ``(was a BUG)`` failed when written; session 15 fixed what they found (a scan
without a pose is not mapped, a stream on another clock is re-timed, each said once).

Runs are real time (the loop waits for the stream). Scenarios of the selected tests run two at
a time in threads (the session's first use starts them). The whole file: about 3 minutes.
"""

from __future__ import annotations

import math
import os
import random
import socket
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np
import pytest
from scipy import ndimage

from baywindow import Config, Mapper, Pose2D
from baywindow.sim import URG04LX, Path, Simulation, closed_room

pytest.importorskip("canopen")

SCENE = closed_room()
RES = 0.2
MOVING = Config.from_dict({"sensor": {"mount_z": 0.4}, "global_map": {"integrate_every": 0.0}})
GM = MOVING.global_map
# cell centres over the room and a metre around it (the room's faces lie on cell centres)
XS = np.round(np.arange(-4.2, 6.21, RES), 6)
YS = np.round(np.arange(-5.0, 5.01, RES), 6)
TRUTH = SCENE.occupancy(XS, YS, RES, GM.ceiling_threshold, GM.obstacle_threshold)
NEAR = ndimage.binary_dilation(TRUTH, structure=np.ones((3, 3), bool))  # within one cell

# drives (the room is x −3…5, y −4…4; the robot starts standing for a second)
STRAIGHT = Path([("forward", 3.0)], start=Pose2D(-2.0, -1.0, 0.0), speed=0.5, wait=1.0)
TURNING = Path([("forward", 1.0), ("turn", math.pi / 2), ("forward", 1.0)],
               start=Pose2D(-1.0, -2.0, 0.0), speed=0.5, turn_rate=0.5, wait=0.5)
WEST = Path([("forward", 2.0)], start=Pose2D(3.0, -1.0, math.pi), speed=0.4, wait=0.5)


def path_pose(path: Path) -> Callable[[float], tuple[float, float, float]]:
    def pose(t: float) -> tuple[float, float, float]:
        x, y, yaw = path.pose(np.array([t]))[0]
        return float(x), float(y), float(yaw)
    return pose


def circle_pose(t: float) -> tuple[float, float, float]:
    """A circle of 1 m radius at 0.5 rad/s around (0.5, 0): the yaw passes +π at t ≈ 2.3 s
    (sent wrapped to (−π, π], as every odometry source does)."""
    yaw0, w, r = 2.0, 0.5, 1.0
    yaw = yaw0 + w * t
    x, y = 0.5 + r * math.sin(yaw), 0.0 - r * math.cos(yaw)
    return x, y, math.atan2(math.sin(yaw), math.cos(yaw))


def circle_unwrapped(t: float) -> tuple[float, float, float]:
    """The same circle with the yaw not wrapped (2 … 6 rad over 8 s): the rig's truth."""
    x, y, _ = circle_pose(t)
    return x, y, 2.0 + 0.5 * t


# ---------------------------------------------------------------------------------------------
# our sender, from docs/odometry.md


@dataclass
class Sender:
    """Streams ``t x y yaw`` lines over UDP in real time, with the quirks real senders have.

    ``pose(s)`` is the robot's pose at ``s`` seconds after the sender started (or, when
    ``t_zero`` is set by the harness, after that host time). The sample's ``t`` is ``s``
    (``clock="run"``) or the host clock ``time.time()`` (``clock="host"``), plus ``offset``.
    """

    pose: Callable[[float], tuple[float, float, float]]
    rate: float = 50.0
    clock: str = "run"
    offset: float = 0.0
    per_datagram: int = 1
    drop: float = 0.0
    reorder: bool = False
    duplicate: bool = False
    eol: str = "\n"
    trailing: str = ""
    pairs_per_line: bool = False
    comment: bool = False
    garbage: tuple[str, ...] = ()
    yaw_scale: float = 1.0
    yaw_noise: float = 0.0
    start_delay: float = 0.0
    stop_at: float | None = None
    gap: tuple[float, float] | None = None
    ahead: float | None = None  # send the whole stream at once, up to this stream time
    seed: int = 0
    # filled in while sending
    delivered: int = 0  # sample lines in datagrams that were sent (not dropped)
    distinct: int = 0  # of them, distinct times
    bad_sent: int = 0  # garbage lines in datagrams that were sent
    datagrams: int = 0
    follow_t_zero: bool = False
    t_zero: float | None = None  # host time the poses' clock starts (None: not yet)
    _times: set = field(default_factory=set)

    def lines_at(self, s: float, rng: random.Random) -> list[str]:
        x, y, yaw = self.pose(s)
        yaw = yaw + rng.gauss(0.0, self.yaw_noise) if self.yaw_noise else yaw
        if self.yaw_noise:
            yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        t = (s if self.clock == "run" else time.time()) + self.offset
        line = f"{t:.6f} {x:.6f} {y:.6f} {yaw * self.yaw_scale:.6f}"
        out = [line]
        if self.duplicate:  # the same time again, a slightly different pose: dropped
            out.append(f"{t:.6f} {x + 0.05:.6f} {y:.6f} {yaw * self.yaw_scale:.6f}")
        return out

    def run(self, port: int, stop: threading.Event) -> None:
        rng = random.Random(self.seed)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        start = time.time()
        held: bytes | None = None
        batch: list[str] = []
        batch_samples: list[str] = []
        k = 0
        try:
            while not stop.is_set():
                s_nom = k / self.rate
                if self.ahead is not None:
                    if s_nom > self.ahead:
                        break
                else:
                    delay = start + s_nom - time.time()
                    if delay > 0:
                        time.sleep(delay)
                    if s_nom > 60.0:
                        break
                k += 1
                if s_nom < self.start_delay:
                    continue
                if self.stop_at is not None and s_nom >= self.stop_at:
                    break
                if self.gap and self.gap[0] <= s_nom < self.gap[1]:
                    continue
                s = s_nom
                if self.follow_t_zero:  # the library harness: the truth's clock
                    s = 0.0 if self.t_zero is None else time.time() - self.t_zero
                samples = self.lines_at(max(s, 0.0), rng)
                batch_samples += samples
                batch += samples
                if self.comment and k % 7 == 0:
                    batch.append("# odometry from wheel encoders")
                for g in self.garbage:
                    if k % 10 == 0:
                        batch.append(g)
                if len(batch_samples) < self.per_datagram * (2 if self.duplicate else 1):
                    continue
                if self.pairs_per_line:  # two samples on one line
                    text = " ".join(batch) + self.eol
                else:
                    text = "".join(line + self.trailing + self.eol for line in batch)
                data = text.encode()
                n_samples, n_bad = len(batch_samples), len(batch) - len(batch_samples)
                n_bad -= sum(line.startswith("#") or not line.strip() for line in batch
                             if line not in batch_samples)
                times = [line.split()[0] for line in batch_samples]
                batch, batch_samples = [], []
                if rng.random() < self.drop:
                    continue
                if self.reorder and held is None:
                    held = data
                    pending = (n_samples, n_bad, times)
                    continue
                sock.sendto(data, ("127.0.0.1", port))
                self._count(n_samples, n_bad, times)
                if held is not None:  # the earlier datagram after the later one
                    sock.sendto(held, ("127.0.0.1", port))
                    self._count(*pending)
                    held = None
                if self.ahead is not None:
                    time.sleep(0.0005)
        finally:
            sock.close()

    def _count(self, n_samples: int, n_bad: int, times: list[str]) -> None:
        self.datagrams += 1
        self.delivered += n_samples
        self.bad_sent += n_bad
        self._times.update(times)
        self.distinct = len(self._times)


def free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


# ---------------------------------------------------------------------------------------------
# the harnesses


@dataclass
class Outcome:
    rc: int
    out: str
    err: str
    occ_at: Callable[[np.ndarray], np.ndarray] | None
    sender: Sender | None
    wall: float = 0.0
    extra: dict = field(default_factory=dict)

    def grid(self) -> np.ndarray:
        pts = np.array([(x, y) for y in YS for x in XS])
        return self.occ_at(pts).reshape(len(YS), len(XS))

    def ghosts(self) -> tuple[int, int]:
        """(occupied cells farther than a cell from every solid, occupied cells)."""
        occ = self.grid() == 100
        return int((occ & ~NEAR).sum()), int(occ.sum())

    def ghost_fraction(self) -> float:
        g, n = self.ghosts()
        return g / max(n, 1)


def run_cli(sender: Sender | None, *, duration: float, query: str = "",
            url: str | None = None, tmp: FsPath, args: tuple[str, ...] = ()) -> Outcome:
    """``baywindow run --emulate --odometry URL`` with our sender started once it listens."""
    port = free_port()
    url = url or f"udp://127.0.0.1:{port}{query}"
    env = {**os.environ, "BAYWINDOW_TRACEBACK": ""}
    env.pop("BAYWINDOW_TRACEBACK")
    t0 = time.time()
    proc = subprocess.Popen(
        [sys.executable, "-m", "baywindow.cli", "run", "--emulate", "--odometry", url,
         "--duration", str(duration), "--integrate-every", "0", "--no-progress", "--out",
         str(tmp), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    err_lines: list[str] = []
    assert proc.stderr is not None
    for line in proc.stderr:
        err_lines.append(line)
        if "listening on" in line:
            break
    drain = threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True)
    drain.start()
    stop = threading.Event()
    thread = None
    if sender is not None and any("listening on" in e for e in err_lines):
        thread = threading.Thread(target=sender.run, args=(port, stop), daemon=True)
        thread.start()
    assert proc.stdout is not None
    out = proc.stdout.read()  # stderr is the drain's alone (communicate would read it too)
    proc.wait(timeout=120)
    proc.stdout.close()
    stop.set()
    if thread:
        thread.join(timeout=5)
    drain.join(timeout=5)
    proc.stderr.close()
    occ_at = None
    if (tmp / "global_map.npz").exists():
        from baywindow.io import load_map

        occ_at = load_map(tmp / "global_map.npz").occupancy_at
    return Outcome(proc.returncode, out, "".join(err_lines), occ_at, sender, time.time() - t0)


LIB_LOCK = threading.Lock()


def run_lib(*args, **kwargs) -> Outcome:
    """One library run at a time: ``warnings.catch_warnings`` is process-wide, the pool's
    other worker runs a CLI subprocess meanwhile."""
    with LIB_LOCK:
        return _run_lib(*args, **kwargs)


def _run_lib(sender: Sender, truth: Callable[[float], tuple[float, float, float]], *,
             duration: float, clock: str, wait: float = 0.5) -> Outcome:
    """The library API with the rig ray-casting from the *true* path and the odometry from
    our sender, paced in real time (scan k no earlier than 0.1·k s after the first), as a
    real sensor would be. The sender's poses are the truth at host time − (the first scan's
    stamp), once the first scan is in (the drives start standing)."""
    import warnings

    import canopen

    from baywindow.hw.epos2 import Epos2
    from baywindow.hw.hokuyo import Hokuyo
    from baywindow.live import EmulatedRig, open_odometry, run_live
    from baywindow.motion.sweep import sweep_limits

    odo = open_odometry(f"udp://127.0.0.1:0?clock={clock}&wait={wait}")
    rig = EmulatedRig(SCENE, MOVING, channel=f"outsider-{uuid.uuid4().hex[:8]}",
                      trajectory=lambda t: Pose2D(*truth(max(t, 0.0))))
    net = canopen.Network()
    net.connect(interface="virtual", channel=rig.channel)
    stop = threading.Event()
    sender.t_zero, sender.follow_t_zero = None, True
    port = odo.address[1]
    paced = {"k": 0, "t0": None}
    stamps: list[float] = []

    def after_scan() -> None:
        if paced["t0"] is None:
            paced["t0"] = time.time()
        paced["k"] += 1
        delay = paced["t0"] + 0.1 * paced["k"] - time.time()
        if delay > 0:
            time.sleep(delay)
        rig.scan_done()

    def on_scan(mapper, scan, angles) -> None:
        stamps.append(scan.stamp - time.time())

    def odometry(t: float):
        # the first query is the first scan's first beam (host clock): the truth's t = 0.
        # (Taken here, not in on_scan: since session 15 a scan without a pose is not mapped
        # and on_scan is not called for it)
        if sender.t_zero is None:
            sender.t_zero = t
        return odo(t)

    thread = threading.Thread(target=sender.run, args=(port, stop), daemon=True)
    t0 = time.time()
    # only baywindow's warnings are kept (catch_warnings is process-wide: see run_lib)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            lo, hi = (math.degrees(v) for v in sweep_limits(MOVING))
            motor = Epos2(net, rig.node_id, limits_deg=(lo, hi))
            motor.enable()
            thread.start()
            with Hokuyo(rig.url) as urg:
                mapper, stats = run_live(urg, motor, MOVING, duration=duration,
                                         odometry=odometry, after_scan=after_scan,
                                         on_scan=on_scan)
            motor.disable()
        finally:
            stop.set()
            net.disconnect()
            rig.close()
            odo.close()
            thread.join(timeout=5)
    mapper.integrate()
    summary = odo.summary()
    msgs = [f"{w.category.__name__}: {w.message}" for w in caught
            if w.category.__module__.startswith("baywindow")
            or "baywindow" in (w.filename or "")]
    # what the stream said, whichever thread's warnings filter caught it (catch_warnings is
    # process-wide, and pytest's own per-test one runs meanwhile in the main thread)
    msgs += [f"OdometryWarning: {m}" for m in odo.warnings
             if not any(m in x for x in msgs)]
    return Outcome(0, summary + "\n", "\n".join(msgs), mapper.global_map.occupancy_at, sender,
                   time.time() - t0, {"stats": stats, "stamp_lead": stamps, "odo": odo})


def sim_reference(path: Path, duration: float):
    """The simulator's own run of the same drive through the library's Mapper."""
    sim = Simulation(SCENE, MOVING, path, sensor=URG04LX(noise=0.01))
    m = Mapper(MOVING)
    for f in sim.frames(duration + 0.1):
        m.process(f.scan, (f.motor_angles[0], f.motor_angles[-1]), f.odom_first, f.odom_last)
    m.integrate()
    return Outcome(0, "", "", m.global_map.occupancy_at, None)


# ---------------------------------------------------------------------------------------------
# scenarios: name → thunk(tmp) → Outcome; run two at a time, those of the selected tests only

D = 7.0  # seconds of scans in most runs

SCENARIOS: dict[str, Callable[[FsPath], Outcome]] = {
    "clean_straight": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), rate=50), duration=D,
                                          tmp=tmp),
    "clean_turn_20hz": lambda tmp: run_cli(Sender(path_pose(TURNING), rate=20), duration=D,
                                           tmp=tmp),
    "loss30": lambda tmp: run_cli(Sender(path_pose(TURNING), drop=0.3), duration=D, tmp=tmp),
    "burst10": lambda tmp: run_cli(Sender(path_pose(TURNING), per_datagram=10), duration=D,
                                   tmp=tmp),
    "reorder": lambda tmp: run_cli(Sender(path_pose(TURNING), reorder=True), duration=D,
                                   tmp=tmp),
    "duplicate": lambda tmp: run_cli(Sender(path_pose(TURNING), duplicate=True), duration=D,
                                     tmp=tmp),
    "crlf_trailing": lambda tmp: run_cli(Sender(path_pose(TURNING), eol="\r\n",
                                                trailing="  \t", per_datagram=3),
                                         duration=D, tmp=tmp),
    "pairs_per_line": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), per_datagram=2,
                                                 pairs_per_line=True, ahead=D + 1.0),
                                          duration=3.0, query="?wait=1", tmp=tmp),
    "comments_garbage": lambda tmp: run_cli(
        Sender(path_pose(STRAIGHT), comment=True, ahead=D + 1.0, per_datagram=5,
               garbage=("hello", "1.0 2.0 3.0", "nan nan nan nan", "1 2 3 4 5", "")),
        duration=D, query="?wait=2", tmp=tmp),
    "degrees": lambda tmp: run_cli(Sender(path_pose(TURNING), yaw_scale=180 / math.pi),
                                   duration=D, tmp=tmp),
    "circle": lambda tmp: run_cli(Sender(circle_pose), duration=8.0, tmp=tmp),
    "quaternion_west": lambda tmp: run_cli(Sender(path_pose(WEST), yaw_noise=0.002),
                                           duration=6.0, tmp=tmp),
    "late_start_cli": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), start_delay=2.0),
                                          duration=D, tmp=tmp),
    "cli_host_clock": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), clock="host"),
                                          duration=D, query="?clock=host", tmp=tmp),
    "cli_host_time_as_run": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), clock="host"),
                                                duration=5.0, tmp=tmp),
    "dup_count": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), duplicate=True,
                                            ahead=D + 1.0, per_datagram=4),
                                     duration=D, query="?wait=2", tmp=tmp),
    "reorder_count": lambda tmp: run_cli(Sender(path_pose(STRAIGHT), reorder=True,
                                                ahead=D + 1.0, per_datagram=3, drop=0.2),
                                         duration=D, query="?wait=2", tmp=tmp),
    "lib_loss30": lambda tmp: run_lib(Sender(path_pose(TURNING), clock="host", drop=0.3),
                                      path_pose(TURNING), duration=D, clock="host"),
    "lib_burst10": lambda tmp: run_lib(Sender(path_pose(TURNING), clock="host",
                                              per_datagram=10),
                                       path_pose(TURNING), duration=D, clock="host"),
    "lib_reorder": lambda tmp: run_lib(Sender(path_pose(TURNING), clock="host", reorder=True),
                                       path_pose(TURNING), duration=D, clock="host"),
    "lib_circle": lambda tmp: run_lib(Sender(circle_pose, clock="host"), circle_unwrapped,
                                      duration=8.0, clock="host"),
    "lib_quaternion_west": lambda tmp: run_lib(Sender(path_pose(WEST), clock="host",
                                                      yaw_noise=0.002),
                                               path_pose(WEST), duration=6.0, clock="host"),
    "lib_clean_host": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host"),
                                          path_pose(STRAIGHT), duration=D, clock="host"),
    "lib_ahead_0.5": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                                offset=0.5), path_pose(STRAIGHT),
                                         duration=D, clock="host"),
    "lib_behind_0.5": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                                 offset=-0.5), path_pose(STRAIGHT),
                                          duration=D, clock="host"),
    "lib_ahead_5": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host", offset=5.0),
                                       path_pose(STRAIGHT), duration=D, clock="host"),
    "lib_behind_5": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                               offset=-5.0), path_pose(STRAIGHT),
                                        duration=D, clock="host"),
    "lib_run_time_as_host": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="run"),
                                                path_pose(STRAIGHT), duration=5.0,
                                                clock="host"),
    "lib_stop_midrun": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                                  stop_at=3.5), path_pose(STRAIGHT),
                                           duration=D, clock="host"),
    "lib_late_start": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                                 start_delay=2.0), path_pose(STRAIGHT),
                                          duration=D, clock="host"),
    "lib_gap_1s": lambda tmp: run_lib(Sender(path_pose(STRAIGHT), clock="host",
                                             gap=(3.0, 4.0)), path_pose(STRAIGHT),
                                      duration=D, clock="host"),
}

# which scenarios each test reads (so that a -k selection runs only those)
USES: dict[str, tuple[str, ...]] = {}


def uses(*names: str):
    def mark(fn):
        USES[fn.__name__] = names
        return fn
    return mark


@pytest.fixture(scope="module")
def runs(request, tmp_path_factory):
    wanted: list[str] = []
    for item in request.session.items:
        for name in USES.get(getattr(item, "originalname", item.name), ()):
            if name not in wanted:
                wanted.append(name)
    # interleave CLI and library runs: library runs take LIB_LOCK one at a time
    lib = [n for n in wanted if n.startswith("lib_")]
    cli = [n for n in wanted if not n.startswith("lib_")]
    wanted = ([n for pair in zip(cli, lib, strict=False) for n in pair] + cli[len(lib):]
              + lib[len(cli):])
    pool = ThreadPoolExecutor(max_workers=2)
    futures: dict[str, Future] = {
        name: pool.submit(SCENARIOS[name], tmp_path_factory.mktemp(name.replace(".", "_")))
        for name in wanted}
    yield {name: f for name, f in futures.items()}
    pool.shutdown(wait=True)


def get(runs, name: str) -> Outcome:
    return runs[name].result(timeout=300)


def summary_counts(out: str) -> dict[str, int]:
    """The numbers of the end-of-run line ``odometry: N samples, …``."""
    import re

    line = next(x for x in out.splitlines() if x.startswith("odometry:"))
    got = {"samples": int(re.search(r"(\d+) samples", line).group(1))}
    for key, pat in (("late", r"(\d+) queries after"), ("early", r"(\d+) before the first"),
                     ("bad", r"(\d+) lines")):
        m = re.search(pat, line)
        got[key] = int(m.group(1)) if m else 0
    got["line"] = line
    return got


# ---------------------------------------------------------------------------------------------
# tests


def assert_clean_map(o: Outcome, *, min_occupied: int = 25, max_ghosts: float = 0.05) -> None:
    assert o.rc == 0, o.err
    assert "Traceback" not in o.err
    g, n = o.ghosts()
    assert n >= min_occupied, f"only {n} occupied cells"
    assert g / n <= max_ghosts, f"{g} of {n} occupied cells are more than a cell from any solid"


def assert_keeps_up(o: Outcome) -> None:
    """The live loop stayed within a second of the sensor (a library run's mapped scans)."""
    lag = -min(o.extra["stamp_lead"])
    assert lag < 1.0, f"the loop fell {lag:.1f} s behind the sensor"


def agreement(o: Outcome, ref: Outcome) -> tuple[float, float, float]:
    """(agreement on cells both know, occupied IoU there, the reference's occupied cells
    that ``o`` has occupied within a cell). The last is coverage more than error: the live
    run's stream starts a few tenths of a second before its first scan and the sweep's phase
    differs, so each map sees cells the other does not (0.87 straight, 0.58 turning)."""
    a, b = o.grid(), ref.grid()
    both = (a >= 0) & (b >= 0)
    oa, ob = (a == 100) & both, (b == 100) & both
    near_a = ndimage.binary_dilation(a == 100, structure=np.ones((3, 3), bool))
    return (float((a[both] == b[both]).mean()), float((oa & ob).sum() / max((oa | ob).sum(), 1)),
            float((near_a & (b == 100)).sum() / max((b == 100).sum(), 1)))


# --- a clean stream ---------------------------------------------------------------------------


@uses("clean_straight")
def test_clean_50hz_straight_drive_maps_like_the_simulator(runs):
    """docs/odometry.md: 20–50 Hz, the map shows what a robot driving that path sees."""
    o = get(runs, "clean_straight")
    assert_clean_map(o, max_ghosts=0.0)
    agree, iou, recall = agreement(o, sim_reference(STRAIGHT, D))
    assert agree >= 0.9 and iou >= 0.7 and recall >= 0.5, (agree, iou, recall)
    # the east wall (x = 5.0) is 7 m from the start, beyond the URG's 5.6 m: seen only by a
    # robot that drove
    east = np.array([(5.0, y) for y in np.arange(-2.0, 0.01, 0.2)])
    seen = o.occ_at(east)
    assert (seen == 100).sum() >= 3 and (seen == 0).sum() == 0, seen
    assert "warning" not in o.err
    c = summary_counts(o.out)
    assert c["late"] == 0 and c["bad"] == 0 and c["samples"] <= o.sender.delivered


@uses("clean_turn_20hz")
def test_clean_20hz_drive_with_a_quarter_turn(runs):
    o = get(runs, "clean_turn_20hz")
    assert_clean_map(o, max_ghosts=0.0)
    agree, iou, recall = agreement(o, sim_reference(TURNING, D))
    assert agree >= 0.9 and iou >= 0.6 and recall >= 0.5, (agree, iou, recall)
    assert summary_counts(o.out)["late"] == 0


@uses("lib_clean_host")
def test_library_api_clean_host_clock_stream_maps_the_true_drive(runs):
    """run_live + open_odometry(clock=host), the rig driving the true path: the harness's
    own baseline for the clock tests below."""
    o = get(runs, "lib_clean_host")
    assert_clean_map(o, max_ghosts=0.0)
    assert o.err == ""  # no warning
    agree, iou, recall = agreement(o, sim_reference(STRAIGHT, D))
    assert agree >= 0.9 and iou >= 0.7 and recall >= 0.5, (agree, iou, recall)


# --- what senders do ----------------------------------------------------------------------------


@uses("loss30", "lib_loss30")
def test_30_percent_datagrams_lost(runs):
    for name in ("loss30", "lib_loss30"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.03)
        c = summary_counts(o.out)
        assert c["samples"] <= o.sender.delivered and c["late"] <= 2, (name, c)


@uses("burst10", "lib_burst10")
def test_bursts_of_10_samples_per_datagram(runs):
    for name in ("burst10", "lib_burst10"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.03)
        assert summary_counts(o.out)["late"] <= 2, name


@uses("reorder", "lib_reorder")
def test_out_of_order_datagrams(runs):
    for name in ("reorder", "lib_reorder"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.03)
        assert summary_counts(o.out)["late"] <= 2, name


@uses("reorder_count")
def test_out_of_order_and_lost_datagrams_are_all_counted(runs):
    """The whole stream sent ahead (so every datagram arrives before the run ends)."""
    o = get(runs, "reorder_count")
    assert_clean_map(o, max_ghosts=0.0)
    c = summary_counts(o.out)
    assert c["samples"] == o.sender.delivered and c["bad"] == 0 and c["late"] == 0, c["line"]


@uses("duplicate")
def test_duplicate_times_are_dropped_and_do_not_jitter_the_map(runs):
    o = get(runs, "duplicate")  # each time twice, the second 5 cm off: it is dropped
    assert_clean_map(o, max_ghosts=0.0)
    c = summary_counts(o.out)
    assert c["samples"] <= o.sender.distinct, c["line"]


@uses("dup_count")
def test_duplicate_times_are_not_counted_as_samples(runs):
    """docs/odometry.md: "a repeated time is dropped"; the line counts samples received."""
    o = get(runs, "dup_count")
    c = summary_counts(o.out)
    assert o.sender.delivered == 2 * o.sender.distinct
    assert c["samples"] == o.sender.distinct, c["line"]
    assert c["bad"] == 0


@uses("crlf_trailing")
def test_crlf_line_ends_and_trailing_whitespace(runs):
    o = get(runs, "crlf_trailing")
    assert_clean_map(o, max_ghosts=0.0)
    c = summary_counts(o.out)
    assert c["bad"] == 0 and c["late"] == 0, c["line"]


@uses("pairs_per_line")
def test_two_samples_on_one_line_are_counted_as_bad_lines(runs):
    """Several samples on one line are not "four numbers": the docs say such lines are counted
    and skipped. Observed: all 200 lines counted, no sample used, the run maps a robot
    standing at the origin (the end-of-run line says so); nothing is said during the run."""
    o = get(runs, "pairs_per_line")
    assert o.rc == 0 and "Traceback" not in o.err
    c = summary_counts(o.out)
    assert c["samples"] == 0 and c["bad"] == o.sender.datagrams, c["line"]


@uses("comments_garbage")
def test_comments_blank_and_garbage_lines_are_counted_and_reported(runs):
    """`#` comments and blank lines skipped; 'hello', three numbers, five numbers and
    'nan nan nan nan' counted; the stream sent ahead so that the counts are exact."""
    o = get(runs, "comments_garbage")
    assert_clean_map(o, max_ghosts=0.0)
    c = summary_counts(o.out)
    assert c["samples"] == o.sender.delivered and c["bad"] == o.sender.bad_sent, (
        c["line"], o.sender.delivered, o.sender.bad_sent)
    assert "lines that were not 't x y yaw' skipped" in c["line"]


# --- yaw ---------------------------------------------------------------------------------------


@uses("degrees")
def test_yaw_in_degrees_warns(runs):
    o = get(runs, "degrees")
    assert o.rc == 0
    assert "baywindow: warning:" in o.err and "degrees" in o.err, o.err
    assert o.err.count("warning") == 1  # once, not once per sample


@uses("circle", "lib_circle")
def test_yaw_wrapping_at_pi_on_a_circle_does_not_spin_the_map(runs):
    """A 1 m circle at 0.5 rad/s, yaw sent wrapped to (−π, π]: it passes ±π after 2.3 s.
    CLI: the emulated robot drives the stream; library: the rig drives the unwrapped truth."""
    for name in ("circle", "lib_circle"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.03)
        assert summary_counts(o.out)["late"] <= 2


@uses("quaternion_west", "lib_quaternion_west")
def test_quaternion_yaw_with_noise_facing_west(runs):
    """Facing −x the quaternion's yaw flips between +π and −π from sample to sample
    (σ = 2 mrad): the interpolation must take the short arc every time."""
    for name in ("quaternion_west", "lib_quaternion_west"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.03)


# --- a stream that starts late, stops or pauses ---------------------------------------------------


@uses("late_start_cli")
def test_cli_sender_starting_2s_late_is_reported(runs):
    """Observed with --emulate: the first query waits `wait`, then no query waits until a
    sample arrives, so the emulated clock races ahead of the stream (7 s of scans in about
    2 s); when the sender starts, every later beam is past its newest sample. The map is
    that of a robot that stood at the origin and then jumped (consistent, no ghosts, since
    the rig drives the same poses), and the end-of-run line counted nearly every query held.
    Since session 15 the scans without a pose are not mapped, and the warning says so."""
    o = get(runs, "late_start_cli")
    assert o.rc == 0
    c = summary_counts(o.out)
    # since session 15: the beams before the first sample have no pose, their scans are not
    # mapped, and it is said while the run goes on
    assert c["early"] > 0, c["line"]
    assert "not mapped" in o.out and "no sample yet" in o.err, (o.out, o.err)


@uses("lib_late_start")
def test_library_sender_starting_2s_late_does_not_map_scans_at_the_origin(runs):
    # (was a BUG) until the first sample arrives, each scan waits `wait` and is then mapped at the
    # origin (0, 0, 0), a pose the robot never had: the room's walls are drawn shifted by
    # the robot's true start (−2, −1) — ghost cells, and no warning during the run (only the
    # end-of-run counts). Expected: no map from scans without odometry (or at least a warning
    # when the run maps at the origin because no sample came).
    o = get(runs, "lib_late_start")
    assert "no sample yet" in o.err, "no warning while scans were mapped without odometry"
    assert_clean_map(o, max_ghosts=0.0)


@uses("lib_stop_midrun")
def test_library_sender_stopping_while_the_robot_drives(runs):
    # (was a BUG) the sender stops at 3.5 s while the robot drives on; the loop holds the last pose
    # (as docs/odometry.md says) and keeps folding scans taken 0.5 m … 1.5 m further on into
    # the map at that pose: a third of the occupied cells are ghosts, and nothing is said
    # until the end-of-run line ('… queries after the newest sample (pose held)').
    # Expected: the map must not silently smear: a warning when the stream goes stale, and
    # no scans integrated at a held pose once it is stale.
    o = get(runs, "lib_stop_midrun")
    c = summary_counts(o.out)
    assert c["late"] > 0, c["line"]  # documented: counted
    assert "newest sample is" in o.err, "no warning when the odometry stream stopped"
    # (fixed in session 15: the scans after the stream went silent are not mapped, so only
    # the first half of the drive is in the map: fewer occupied cells than a whole run's)
    assert "stream silent: not mapped" in o.out and o.extra["stats"].skipped > 20, o.out
    assert_clean_map(o, min_occupied=10, max_ghosts=0.03)


@uses("lib_gap_1s")
def test_library_1s_gap_in_the_stream(runs):
    """Observed: the beams in the gap wait `wait` (0.5 s) and then hold; the loop is behind
    the stream by about `wait` anyway, so the gap costs a few held queries and no ghost."""
    o = get(runs, "lib_gap_1s")
    assert_clean_map(o, max_ghosts=0.03)
    c = summary_counts(o.out)
    assert 0 < c["late"] < 60, c["line"]


# --- clocks --------------------------------------------------------------------------------------


@uses("lib_ahead_0.5", "lib_behind_0.5")
def test_host_clock_half_a_second_off(runs):
    """A robot computer 0.5 s ahead or behind (no NTP). Observed when written: at 0.5 m/s
    the map lagged or led 25 cm, a cell: a few ghost cells (2/57 ahead, 4/61 behind), no
    warning. Since session 15 a stream 0.5 s ahead is re-timed (and warned about); one 0.5 s
    behind is re-timed only if even its least delayed sample is more than max(wait, hold) =
    0.5 s behind, which is borderline here: either way the map stays within the bound."""
    for name in ("lib_ahead_0.5", "lib_behind_0.5"):
        o = get(runs, name)
        assert_clean_map(o, max_ghosts=0.10)


@uses("lib_ahead_5")
def test_host_clock_5s_ahead_is_warned(runs):
    # (was a BUG) a sender whose clock is 5 s ahead of the host: every sample arrives stamped 5 s in
    # the future, which the receiver can see on each datagram. Nothing is said; the first 5 s
    # of beams are 'before the first' sample (held at the first pose), then the map lags the
    # robot by 5 s (2.5 m at 0.5 m/s): ~40 % of the occupied cells are ghosts.
    # Expected: a warning naming the clock offset (docs/odometry.md: clock=host needs the
    # clocks synchronised), not a silently smeared map.
    o = get(runs, "lib_ahead_5")
    assert "ahead of the host clock" in o.err, f"no warning; summary: {o.out.strip()}"
    assert_clean_map(o, max_ghosts=0.10)


@uses("lib_behind_5")
def test_host_clock_5s_behind_is_warned_and_the_loop_keeps_up(runs):
    # (was a BUG) a sender 5 s behind: every beam is newer than every sample, so each query waits
    # `wait` for one and then holds the newest pose (5 s old). No warning; ~25 % ghosts; and
    # the loop falls seconds behind the sensor (it waits on almost every scan: the scans of
    # a real URG would pile up). Expected: a warning naming the clock offset.
    o = get(runs, "lib_behind_5")
    assert "behind the host clock" in o.err, f"no warning; summary: {o.out.strip()}"
    assert_keeps_up(o)
    assert_clean_map(o, max_ghosts=0.10)


@uses("cli_host_clock")
def test_cli_emulate_with_clock_host_drives_the_emulated_robot(runs):
    # (was a BUG) `baywindow run --emulate --odometry udp://…?clock=host` with a correct sender
    # (t = time.time()): the emulated robot is given `odometry.pose(t)` with t in run seconds
    # (0, 0.1, …), which lies before every host-clock sample, so the rig holds the first pose
    # (the robot stands) while the mapper moves the window with the real poses; the end line
    # says '… before the first' for every rig query, and ~30 % of the occupied cells are
    # ghosts. Expected: either the emulated robot drives the stream on the host clock too, or
    # the combination is refused with a clear message. Fixed on branch outsider-live: `run`
    # refuses --emulate with clock=host, exit 2, one line naming the run clock.
    o = get(runs, "cli_host_clock")
    if o.rc == 2:
        assert "clock" in o.err and "Traceback" not in o.err, o.err
    else:
        assert o.ghosts()[0] == 0, (o.ghosts(), o.out)


@uses("cli_host_time_as_run")
def test_cli_host_time_sent_with_clock_run_is_named(runs):
    # (was a BUG) sending host time (t ≈ 1.7e9) to `--emulate` (clock=run: seconds since the first
    # scan): every query is 'before the first' sample, the robot is held at the first pose
    # for the whole run and the map is that of a robot standing. The mistake, a stream
    # 1.7e9 s away from the run clock, is not named; only '206 before the first' hints.
    # Expected (troubleshooting.md names exactly this mix-up): a warning saying the samples'
    # times look like the host clock and clock=host is needed (or the run clock is).
    o = get(runs, "cli_host_time_as_run")
    assert o.rc == 0
    assert "clock" in o.err.replace("(run clock)", ""), o.err


@uses("lib_run_time_as_host")
def test_library_run_time_sent_with_clock_host_is_named(runs):
    # (was a BUG) sending seconds since start (t ≈ 0 … 5) with clock=host: every beam (t ≈ 1.7e9)
    # is after every sample; each waits `wait` and holds the newest pose. Nothing names the
    # mistake; the loop falls ~3.5 s behind the sensor. Expected: a warning that the samples'
    # times are nowhere near the host clock (clock=run?).
    o = get(runs, "lib_run_time_as_host")
    assert "seconds since the sender started" in o.err, f"no warning; summary: {o.out.strip()}"
    assert_keeps_up(o)


# --- bad URLs ------------------------------------------------------------------------------------


def _busy_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s, f"udp://127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.parametrize("kind", ["nonsense", "no_port", "bad_port", "port_in_use", "tcp",
                                  "unknown_host", "bad_clock", "bad_wait"])
def test_bad_odometry_url_is_one_clear_line(kind, tmp_path):
    held = None
    url = {"nonsense": "udp://nonsense", "no_port": "udp://127.0.0.1",
           "bad_port": "udp://127.0.0.1:99999", "tcp": "tcp://127.0.0.1:5601",
           "unknown_host": "udp://no-such-host.invalid:5601",
           "bad_clock": "udp://127.0.0.1:0?clock=gps", "bad_wait": "udp://127.0.0.1:0?wait=x"
           }.get(kind)
    if kind == "port_in_use":
        held, url = _busy_udp_port()
    try:
        res = subprocess.run([sys.executable, "-m", "baywindow.cli", "run", "--emulate",
                              "--odometry", url, "--duration", "1", "--no-progress", "--out",
                              str(tmp_path)], capture_output=True, text=True, timeout=60)
    finally:
        if held:
            held.close()
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr
    lines = [x for x in res.stderr.splitlines() if x.strip()]
    assert 1 <= len(lines) <= 2, res.stderr
    assert "odometry" in res.stderr or url in res.stderr, res.stderr
    assert not (tmp_path / "global_map.npz").exists()
