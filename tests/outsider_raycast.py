"""An outsider's own scene model, ray caster, drive and scorer for baywindow's maps.

Written from the docs only (README "Use" and "Frames", docs/design.md "Free space",
docs/getting-started.md, examples/config/office_robot.yaml); nothing from ``baywindow.sim`` and
nothing from the mapping implementation. Only the public API is used: ``Config``, ``Mapper``,
``LaserScan``, ``Pose2D`` and the global map's ``occupancy_at``.

Scene (world frame = ``odom`` = ``map``, metres, radians, z up, floor plane z = 0):

* a floor height field: flat 0 m, overridden by rotated rectangles (``Pit``: a hole / drop of a
  given depth with vertical walls; ``Ramp``: linear in the rectangle's local x);
* solids: rotated boxes with a bottom and a top (``Box``; a bottom above 0 is an overhang) and
  vertical cylinders (``Cyl``), either of them optionally moving (``Mover``: a person).

Sensor (URG-04LX as the docs describe it): 682 beams, 2π/1024 rad apart (0.352°), centred on
the laser's x axis, a beam every 0.1 s / 1024, a scan every 0.1 s, 1 % range noise, valid
0.02–5.6 m (no return: +inf). Mount: ``base_link → laser = T(mount) · Rz(motor) · Rx(−90°)``,
so a beam at scan angle ``a`` and motor angle ``m`` points along
``(cos a cos m, cos a sin m, −sin a)`` in ``base_link`` (a > 0 looks down). ``base_link`` is
``base_height`` above the floor. Motor in V_WINDOW: back and forth between ±66.1° (the docs'
figure for this window), at 360°/``turn_time``, with ``acceleration`` (°/s²) at each reversal.

Truth (docs/design.md: the obstacle band runs from ``obstacle_threshold`` above the floor to
``ceiling_threshold``; a floor more than ``drop_threshold`` below the floor's plane is a drop,
occupied): a cell is *occupied* if a solid whose vertical extent overlaps the band enters the
cell's square (exact: separating axes for boxes, distance for circles), *drop* if the floor in
the cell lies deeper than the drop threshold anywhere (sampled at 1 cm), *high* if the floor
lies above the obstacle threshold anywhere, *free* if none of that touches it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from baywindow import Config, LaserScan, Mapper, Pose2D

N_BEAMS = 682
ANG_INC = 2.0 * math.pi / 1024.0
ANG_MIN = -0.5 * (N_BEAMS - 1) * ANG_INC
SCAN_PERIOD = 0.1
TIME_INC = SCAN_PERIOD / 1024.0
RANGE_MIN, RANGE_MAX = 0.02, 5.6
NOISE = 0.01
SWEEP_DEG = 66.1
OFFICE_YAML = (__import__("pathlib").Path(__file__).resolve().parents[1]
               / "examples/config/office_robot.yaml")

# ----------------------------------------------------------------------------- scene


@dataclasses.dataclass
class Box:
    """A rotated box: centre (cx, cy), half sizes (hx, hy), yaw, z from z0 to z1."""
    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float
    z0: float
    z1: float
    name: str = "box"


@dataclasses.dataclass
class Cyl:
    """A vertical cylinder: centre (cx, cy), radius r, z from z0 to z1."""
    cx: float
    cy: float
    r: float
    z0: float
    z1: float
    name: str = "cyl"


@dataclasses.dataclass
class Pit:
    """A rotated rectangle whose floor lies ``depth`` below the plane (vertical walls)."""
    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float
    depth: float
    name: str = "pit"


@dataclasses.dataclass
class Ramp:
    """A rotated rectangle whose floor rises linearly from h0 (local x = −hx) to h1 (+hx)."""
    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float
    h0: float
    h1: float
    name: str = "ramp"


@dataclasses.dataclass
class Mover:
    """A cylinder (a person) moving from p0 to p1 between t0 and t1; absent outside [t0, t1]."""
    p0: tuple
    p1: tuple
    t0: float
    t1: float
    r: float = 0.25
    z1: float = 1.7
    name: str = "person"

    def at(self, t):
        if t < self.t0 or t > self.t1:
            return None
        f = (t - self.t0) / (self.t1 - self.t0)
        return Cyl(self.p0[0] + f * (self.p1[0] - self.p0[0]),
                   self.p0[1] + f * (self.p1[1] - self.p0[1]), self.r, 0.0, self.z1, self.name)


@dataclasses.dataclass
class Scene:
    solids: list
    floor: list = dataclasses.field(default_factory=list)
    movers: list = dataclasses.field(default_factory=list)

    def transformed(self, tx, ty, th):
        """The scene moved by the rigid transform (rotate by th about the origin, then shift)."""
        c, s = math.cos(th), math.sin(th)

        def mv(o):
            x, y = c * o.cx - s * o.cy + tx, s * o.cx + c * o.cy + ty
            kw = {"cx": x, "cy": y}
            if hasattr(o, "yaw"):
                kw["yaw"] = o.yaw + th
            return dataclasses.replace(o, **kw)

        def mp(p):
            return (c * p[0] - s * p[1] + tx, s * p[0] + c * p[1] + ty)

        return Scene([mv(o) for o in self.solids], [mv(o) for o in self.floor],
                     [dataclasses.replace(m, p0=mp(m.p0), p1=mp(m.p1)) for m in self.movers])

    def floor_height(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        h = np.zeros(np.broadcast(x, y).shape)
        for f in self.floor:
            c, s = math.cos(f.yaw), math.sin(f.yaw)
            dx, dy = x - f.cx, y - f.cy
            u, v = c * dx + s * dy, -s * dx + c * dy
            inside = (np.abs(u) <= f.hx) & (np.abs(v) <= f.hy)
            if isinstance(f, Pit):
                h = np.where(inside, -f.depth, h)
            else:
                hh = f.h0 + (f.h1 - f.h0) * (u + f.hx) / (2 * f.hx)
                h = np.where(inside, hh, h)
        return h


# ----------------------------------------------------------------------------- ray casting


def _hit_box(o, d, b: Box):
    """Entry distance of rays o + s·d into box b (inf where missed); o (3,), d (N, 3)."""
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    ox, oy = o[0] - b.cx, o[1] - b.cy
    lo = np.array([c * ox + s * oy, -s * ox + c * oy, o[2]])
    ld = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
    lo_b = np.array([-b.hx, -b.hy, b.z0])
    hi_b = np.array([b.hx, b.hy, b.z1])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / ld
        t1 = (lo_b - lo) * inv
        t2 = (hi_b - lo) * inv
    tmin = np.fmin(t1, t2)
    tmax = np.fmax(t1, t2)
    # a zero direction component: inside the slab → (−inf, inf), outside → miss
    par = ld == 0.0
    inside_slab = (lo >= lo_b) & (lo <= hi_b)
    tmin = np.where(par, np.where(inside_slab, -np.inf, np.inf), tmin)
    tmax = np.where(par, np.where(inside_slab, np.inf, -np.inf), tmax)
    tn = tmin.max(axis=1)
    tf = tmax.min(axis=1)
    ok = (tn <= tf) & (tf > 0) & (tn > 0)
    return np.where(ok, tn, np.inf)


def _hit_cyl(o, d, cy: Cyl):
    ox, oy = o[0] - cy.cx, o[1] - cy.cy
    a = d[:, 0] ** 2 + d[:, 1] ** 2
    bq = 2 * (ox * d[:, 0] + oy * d[:, 1])
    cq = ox * ox + oy * oy - cy.r ** 2
    disc = bq * bq - 4 * a * cq
    best = np.full(len(d), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = (-bq - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    z = o[2] + s1 * d[:, 2]
    side = (disc > 0) & (a > 0) & (s1 > 0) & (z >= cy.z0) & (z <= cy.z1)
    best = np.where(side, s1, best)
    for zc in (cy.z0, cy.z1):
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = (zc - o[2]) / d[:, 2]
        px, py = ox + sc * d[:, 0], oy + sc * d[:, 1]
        cap = (sc > 0) & (px * px + py * py <= cy.r ** 2)
        best = np.where(cap & (sc < best), sc, best)
    return best


def cast(scene: Scene, o, d, t=None, smax=RANGE_MAX + 0.5):
    """True range of each ray (inf beyond ``smax``) and whether it hit the floor field."""
    s = np.full(len(d), np.inf)
    solids = list(scene.solids)
    if t is not None:
        solids += [c for c in (m.at(t) for m in scene.movers) if c is not None]
    for p in solids:
        s = np.fmin(s, _hit_box(o, d, p) if isinstance(p, Box) else _hit_cyl(o, d, p))
    down = d[:, 2] < 0
    sf = np.full(len(d), np.inf)
    if not scene.floor:
        with np.errstate(divide="ignore"):
            sf = np.where(down, -o[2] / d[:, 2], np.inf)
    else:
        # beams whose path to the floor plane passes no floor feature hit the plane exactly;
        # the others are marched
        idx_all = np.nonzero(down)[0]
        s0 = -o[2] / d[idx_all, 2]
        lim_all = np.minimum(s[idx_all], smax)
        seg = np.minimum(s0, lim_all)
        need = np.zeros(len(idx_all), bool)
        dxy = d[idx_all, :2]
        nxy = np.maximum(np.hypot(dxy[:, 0], dxy[:, 1]), 1e-12)
        for f in scene.floor:
            rad = math.hypot(f.hx, f.hy) + 0.05
            cx, cy = f.cx - o[0], f.cy - o[1]
            tproj = np.clip((cx * dxy[:, 0] + cy * dxy[:, 1]) / nxy ** 2, 0, seg)
            dist2 = (cx - tproj * dxy[:, 0]) ** 2 + (cy - tproj * dxy[:, 1]) ** 2
            need |= dist2 < rad * rad
        sf[idx_all] = np.where(s0 < lim_all, s0, np.inf)
        idx = idx_all[need]
        dd = d[idx]
        lim = np.minimum(s[idx], smax)
        step = 0.02
        n = int(math.ceil(smax / step)) + 1
        prev = np.zeros(len(idx))
        found = np.full(len(idx), np.inf)
        active = np.ones(len(idx), bool)
        for k in range(1, n + 1):
            if not active.any():
                break
            ss = np.minimum(k * step, lim)
            p = o + ss[:, None] * dd
            below = (p[:, 2] < scene.floor_height(p[:, 0], p[:, 1])) & active
            # the z = 0 plane crossed within the step onto flat floor (a pit's rim between
            # two samples): an exact hit there
            zp = o[2] + prev * dd[:, 2]
            cross = active & ~below & (zp >= 0) & (p[:, 2] < 0)
            if cross.any():
                s0 = -o[2] / dd[cross, 2]
                p0 = o + s0[:, None] * dd[cross]
                on = scene.floor_height(p0[:, 0], p0[:, 1]) == 0.0
                ci = np.nonzero(cross)[0][on]
                found[ci] = s0[on]
                active[ci] = False
            if below.any():
                lo, hi = prev[below], ss[below]
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    pm = o + mid[:, None] * dd[below]
                    b = pm[:, 2] < scene.floor_height(pm[:, 0], pm[:, 1])
                    hi = np.where(b, mid, hi)
                    lo = np.where(b, lo, mid)
                found[below] = hi
                active &= ~below
            active &= ss < lim
            prev = ss
        sf[idx] = found
    floor_hit = sf < s
    return np.fmin(s, sf), floor_hit


# ----------------------------------------------------------------------------- drive & motor


def motor_angle(t, turn_time=6.67, accel_deg=180.0, amp_deg=SWEEP_DEG, phase=0.0):
    """V_WINDOW motor angle (radians) at times t: a trapezoidal back-and-forth over ±amp."""
    v = 360.0 / turn_time
    ta = v / accel_deg
    da = 0.5 * accel_deg * ta * ta
    span = 2 * amp_deg
    tc = (span - 2 * da) / v
    half = 2 * ta + tc
    period = 2 * half
    tt = np.mod(np.asarray(t, float) + phase * period, period)
    up = tt < half
    u = np.where(up, tt, tt - half)
    pos = np.where(u < ta, 0.5 * accel_deg * u * u,
                   np.where(u < ta + tc, da + v * (u - ta),
                            span - 0.5 * accel_deg * (half - u) ** 2))
    ang = np.where(up, -amp_deg + pos, amp_deg - pos)
    return np.radians(ang)


class Track:
    """A path from (duration, v, omega) segments, integrated at 1 ms; poses interpolated."""

    def __init__(self, segments, start=(0.0, 0.0, 0.0), dt=1e-3, v_scale=1.0, w_bias=0.0,
                 w_scale=1.0):
        x, y, th = start
        ts, xs, ys, ths = [0.0], [x], [y], [th]
        t = 0.0
        for dur, v, w in segments:
            for _ in range(int(round(dur / dt))):
                vv, ww = v * v_scale, w * w_scale + (w_bias if (v or w) else 0.0)
                thm = th + 0.5 * ww * dt
                x += vv * dt * math.cos(thm)
                y += vv * dt * math.sin(thm)
                th += ww * dt
                t += dt
                ts.append(t)
                xs.append(x)
                ys.append(y)
                ths.append(th)
        self.t = np.array(ts)
        self.x, self.y, self.th = np.array(xs), np.array(ys), np.array(ths)
        self.duration = t

    def at(self, t):
        t = np.asarray(t, float)
        return (np.interp(t, self.t, self.x), np.interp(t, self.t, self.y),
                np.interp(t, self.t, self.th))

    def transformed(self, tx, ty, th):
        out = object.__new__(Track)
        c, s = math.cos(th), math.sin(th)
        out.t = self.t
        out.x = c * self.x - s * self.y + tx
        out.y = s * self.x + c * self.y + ty
        out.th = self.th + th
        out.duration = self.duration
        return out


# ----------------------------------------------------------------------------- config


def make_config(resolution=0.1, mount=(0.0, 0.0, 0.35), base_height=0.10, **global_over):
    d = Config.from_yaml(OFFICE_YAML).to_dict()
    d["global_map"]["map_resolution"] = resolution
    d["global_map"]["base_height"] = base_height
    d["global_map"].update(global_over)
    d["sensor"]["mount_x"], d["sensor"]["mount_y"], d["sensor"]["mount_z"] = mount
    return Config.from_dict(d)


# ----------------------------------------------------------------------------- the run


@dataclasses.dataclass
class Run:
    scene: Scene
    track: Track
    mappers: dict          # resolution → Mapper
    seen: dict             # resolution → dict of int arrays (cells) 'passed', 'hit'
    path_xy: np.ndarray
    sensor_z: float
    t_end: float


def simulate(scene, segments, seed, resolutions=(0.1, 0.2), mount=(0.0, 0.0, 0.35),
             base_height=0.10, drift=None, still=1.0, start=(0.0, 0.0, 0.0),
             random_frame=True, cfg_over=None, mapper_mount=None):
    """Drive ``segments`` through ``scene`` (both moved by a per-seed random frame), map it.

    ``drift``: (v_scale, w_bias[, w_scale]) of the odometry fed to the mapper (the truth
    drives exactly).
    Returns a :class:`Run` whose scene and track are in the world (``map``) frame.
    """
    rng = np.random.default_rng(seed)
    if random_frame:
        tx, ty = rng.uniform(-0.5, 0.5, 2) * max(resolutions)
        tx += rng.uniform(-3, 3)
        ty += rng.uniform(-3, 3)
        th = rng.uniform(-math.pi, math.pi)
    else:
        tx = ty = th = 0.0
    segs = [(still, 0.0, 0.0), *list(segments)]
    track0 = Track(segs, start=start)
    world = scene.transformed(tx, ty, th)
    track = track0.transformed(tx, ty, th)
    if drift is not None:
        odo = Track(segs, start=start, v_scale=drift[0], w_bias=drift[1],
                    w_scale=drift[2] if len(drift) > 2 else 1.0).transformed(tx, ty, th)
    else:
        odo = track
    cfgs = {r: make_config(r, mount, base_height, **(cfg_over or {})) for r in resolutions}
    cfg = cfgs[resolutions[0]]
    if mapper_mount is not None:  # the mapper told another mount than the sensor's (a check)
        cfgs = {r: make_config(r, mapper_mount, base_height, **(cfg_over or {}))
                for r in resolutions}
    mappers = {r: Mapper(c) for r, c in cfgs.items()}
    mx, my, mz = cfg.sensor.mount_x, cfg.sensor.mount_y, cfg.sensor.mount_z
    zs = cfg.global_map.base_height + mz
    turn, acc = cfg.motor.turn_time, cfg.motor.acceleration
    phase = rng.uniform(0, 1)
    nscan = int(track.duration / SCAN_PERIOD) - 1
    a = ANG_MIN + ANG_INC * np.arange(N_BEAMS)
    ca, sa = np.cos(a), np.sin(a)
    seen = {r: {"passed": [], "hit": []} for r in resolutions}
    samp = np.arange(0.0, RANGE_MAX, 0.03)
    for k in range(nscan):
        t0 = k * SCAN_PERIOD
        tb = t0 + TIME_INC * np.arange(N_BEAMS)
        m = motor_angle(tb, turn, acc, phase=phase)
        px, py, pth = track.at(tb)
        cth, sth = np.cos(pth), np.sin(pth)
        # sensor position per beam (world); rays cast per beam from their own origin: group
        # by nothing, a beam's origin moves < 1 mm within the scan at 0.6 m/s ... but cast
        # exactly: origins per beam, one call per block of beams
        ox = px + cth * mx - sth * my
        oy = py + sth * mx + cth * my
        az = m + pth
        d = np.stack([ca * np.cos(az), ca * np.sin(az), -sa], axis=1)
        rng_true = np.empty(N_BEAMS)
        fh = np.empty(N_BEAMS, bool)
        tmid = t0 + 0.5 * TIME_INC * N_BEAMS
        for b0 in range(0, N_BEAMS, 62):  # 11 blocks: the origin moves ≤ 4 mm within one
            sl = slice(b0, b0 + 62)
            i = b0 + 31 if b0 + 31 < N_BEAMS else N_BEAMS - 1
            o = np.array([ox[i], oy[i], zs])
            s_, f_ = cast(world, o, d[sl], t=tmid)
            rng_true[sl] = s_
            fh[sl] = f_
        noisy = rng_true * (1.0 + NOISE * rng.standard_normal(N_BEAMS))
        ranges = np.where((noisy <= RANGE_MAX) & (noisy >= RANGE_MIN), noisy, np.inf)
        # what the sensor's beams passed (in the band and under it: z < ceiling) and hit
        sl_true = np.minimum(np.where(np.isfinite(ranges), rng_true, RANGE_MAX), RANGE_MAX)
        for r in resolutions:
            ceil = cfgs[r].global_map.ceiling_threshold
            ob = cfgs[r].global_map.obstacle_threshold
            ss = samp[None, :]
            keep = ss < sl_true[:, None]
            wx = ox[:, None] + ss * d[:, 0:1]
            wy = oy[:, None] + ss * d[:, 1:2]
            wz = zs + ss * d[:, 2:3]
            keep &= wz < ceil
            ci = np.floor(wy[keep] / r + 0.5).astype(np.int64)
            cj = np.floor(wx[keep] / r + 0.5).astype(np.int64)
            seen[r]["passed"].append(np.unique(_key(ci, cj)))
            ok = np.isfinite(ranges) & ~fh
            hx = ox + rng_true * d[:, 0]
            hy = oy + rng_true * d[:, 1]
            hz = zs + rng_true * d[:, 2]
            hz_rel = hz - world.floor_height(hx, hy)
            ok &= (hz_rel > ob) & (hz_rel < ceil)
            ci = np.floor(hy[ok] / r + 0.5).astype(np.int64)
            cj = np.floor(hx[ok] / r + 0.5).astype(np.int64)
            seen[r]["hit"].append(np.unique(_key(ci, cj)))
        scan = LaserScan(ranges=ranges.astype(np.float32) if False else ranges,
                         angle_min=ANG_MIN, angle_increment=ANG_INC, time_increment=TIME_INC,
                         range_min=RANGE_MIN, range_max=RANGE_MAX, stamp=t0,
                         scan_time=SCAN_PERIOD)
        qx, qy, qth = odo.at(np.array([tb[0], tb[-1]]))
        qth = np.angle(np.exp(1j * qth))  # wrapped: the yaw the odometry would report
        p_first = Pose2D(float(qx[0]), float(qy[0]), float(qth[0]))
        p_last = Pose2D(float(qx[1]), float(qy[1]), float(qth[1]))
        for mp in mappers.values():
            mp.process(scan, m, p_first, p_last)
    for r in resolutions:
        for key in ("passed", "hit"):
            seen[r][key] = np.unique(np.concatenate(seen[r][key]))
    path_xy = np.stack([track.x[::50], track.y[::50]], axis=1)
    return Run(world, track, mappers, seen, path_xy, zs, nscan * SCAN_PERIOD)


# ----------------------------------------------------------------------------- truth & score


def _box_hits_square(b: Box, x0, y0, x1, y1):
    """Does box b's footprint meet the axis-aligned squares [x0,x1]×[y0,y1]? (arrays)"""
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    ax = np.array([[c, s], [-s, c]])
    corners = np.array([[sx * b.hx, sy * b.hy] for sx in (-1, 1) for sy in (-1, 1)])
    wc = corners @ ax + np.array([b.cx, b.cy])  # world corners
    sep = (wc[:, 0].max() < x0) | (wc[:, 0].min() > x1) | (wc[:, 1].max() < y0) | \
          (wc[:, 1].min() > y1)
    sq = [np.stack([x0, y0], -1), np.stack([x1, y0], -1), np.stack([x0, y1], -1),
          np.stack([x1, y1], -1)]
    for k in range(2):
        a = ax[k]
        proj = np.stack([q @ a for q in sq], 0)
        cen = np.array([b.cx, b.cy]) @ a
        h = b.hx if k == 0 else b.hy
        sep |= (proj.max(0) < cen - h) | (proj.min(0) > cen + h)
    return ~sep


def _cyl_hits_square(cy: Cyl, x0, y0, x1, y1):
    qx = np.clip(cy.cx, x0, x1)
    qy = np.clip(cy.cy, y0, y1)
    return (qx - cy.cx) ** 2 + (qy - cy.cy) ** 2 < cy.r ** 2


@dataclasses.dataclass
class Truth:
    r: float
    i0: int
    j0: int
    occ: np.ndarray      # any band solid enters the cell (by > 1 mm)
    occ1: np.ndarray     # ... by > 1 cm (the project's own criterion)
    drop: np.ndarray     # floor deeper than the drop threshold somewhere in the cell
    drop2: np.ndarray    # ... more than 2 cm inside the cell's edges
    dropc: np.ndarray    # ... inside the cell's central half (r/4 inside every edge)
    occc: np.ndarray     # a band solid enters the cell's central half (r/4 inside its edges)
    high: np.ndarray     # floor higher than the obstacle threshold somewhere in the cell
    ramp: np.ndarray     # a ramp's floor in the cell, within (−drop, +obstacle) everywhere
    touched: np.ndarray  # anything at all near the cell (solid within 1 cm, floor feature)
    names: np.ndarray    # object name of the occupied cells ('' where none)
    over: np.ndarray     # under a solid wholly above the band (or below it): not an obstacle
    cover: np.ndarray = None   # fraction of the cell's area under band solids (20 × 20 samples)
    dcover: np.ndarray = None  # fraction of the cell's area deeper than the drop threshold

    def cells(self, mask):
        ii, jj = np.nonzero(mask)
        return ii + self.i0, jj + self.j0


def truth_grid(scene: Scene, r, bounds, band=(0.1, 1.0), drop=0.1, movers_t=None):
    """The truth over the cells whose centres lie in ``bounds`` (xmin, ymin, xmax, ymax)."""
    xmin, ymin, xmax, ymax = bounds
    j0, j1 = int(math.floor(xmin / r + 0.5)), int(math.floor(xmax / r + 0.5))
    i0, i1 = int(math.floor(ymin / r + 0.5)), int(math.floor(ymax / r + 0.5))
    jj, ii = np.meshgrid(np.arange(j0, j1 + 1), np.arange(i0, i1 + 1))
    cx, cy = jj * r, ii * r
    shape = cx.shape
    occ = np.zeros(shape, bool)
    occ1 = np.zeros(shape, bool)
    near = np.zeros(shape, bool)
    names = np.full(shape, "", dtype=object)
    over = np.zeros(shape, bool)
    occc = np.zeros(shape, bool)
    for p in scene.solids:
        if p.z1 <= band[0] or p.z0 >= band[1]:
            fn = None
        fn = _box_hits_square if isinstance(p, Box) else _cyl_hits_square
        h = r / 2
        inband = p.z1 > band[0] and p.z0 < band[1]
        a = fn(p, cx - h + 1e-3, cy - h + 1e-3, cx + h - 1e-3, cy + h - 1e-3)
        a1 = fn(p, cx - h + 1e-2, cy - h + 1e-2, cx + h - 1e-2, cy + h - 1e-2)
        ac = fn(p, cx - h / 2, cy - h / 2, cx + h / 2, cy + h / 2)
        nr = fn(p, cx - h - 1e-2, cy - h - 1e-2, cx + h + 1e-2, cy + h + 1e-2)
        if inband:
            near |= nr
        else:
            over |= a
        if inband:
            occ |= a
            occ1 |= a1
            occc |= ac
            names = np.where(a & (names == ""), p.name, names)
    # floor: sampled at about 1 cm over each cell (edges 1 mm inside)
    n = max(3, int(round(r / 0.01)) + 1)
    u = np.linspace(-r / 2 + 1e-3, r / 2 - 1e-3, n)
    dropm = np.zeros(shape, bool)
    drop2 = np.zeros(shape, bool)
    dropc = np.zeros(shape, bool)
    uc = np.linspace(-r / 4, r / 4, max(3, int(round((r / 2) / 0.01)) + 1))
    u2 = np.linspace(-r / 2 + 0.02, r / 2 - 0.02, max(3, int(round((r - 0.04) / 0.01)) + 1))
    highm = np.zeros(shape, bool)
    feat = np.zeros(shape, bool)
    if scene.floor:
        for du in u:
            for dv in u:
                h = scene.floor_height(cx + du, cy + dv)
                dropm |= h < -drop
                highm |= h > band[0]
                feat |= h != 0.0
        for du in u2:
            for dv in u2:
                drop2 |= scene.floor_height(cx + du, cy + dv) < -drop
        for du in uc:
            for dv in uc:
                dropc |= scene.floor_height(cx + du, cy + dv) < -drop
        # floor features 1 cm around: near
        for du in (-r / 2 - 0.01, r / 2 + 0.01):
            for dv in np.linspace(-r / 2 - 0.01, r / 2 + 0.01, n):
                near |= scene.floor_height(cx + du, cy + dv) != 0
                near |= scene.floor_height(cx + dv, cy + du) != 0
    ramp = np.zeros(shape, bool)
    for f in scene.floor:
        if isinstance(f, Ramp):
            sub = Scene([], [f])
            inr = np.zeros(shape, bool)
            for du in u:
                for dv in u:
                    inr |= sub.floor_height(cx + du, cy + dv) != 0
            ramp |= inr
    ramp &= ~dropm & ~highm
    near |= feat | occ
    tr = Truth(r, i0, j0, occ, occ1, dropm, drop2, dropc, occc, highm, ramp, near, names,
               over & ~near)
    tr.cover = np.zeros(shape)
    tr.dcover = np.zeros(shape)
    us = (np.arange(20) + 0.5) / 20 * r - r / 2
    UX, UY = np.meshgrid(us, us)
    for a, b in zip(*np.nonzero(occ | dropm), strict=False):
        X, Y = cx[a, b] + UX, cy[a, b] + UY
        inside = np.zeros(X.shape, bool)
        for p in scene.solids:
            if p.z1 <= band[0] or p.z0 >= band[1]:
                continue
            if isinstance(p, Box):
                c_, s_ = math.cos(p.yaw), math.sin(p.yaw)
                uu = c_ * (X - p.cx) + s_ * (Y - p.cy)
                vv = -s_ * (X - p.cx) + c_ * (Y - p.cy)
                inside |= (np.abs(uu) <= p.hx) & (np.abs(vv) <= p.hy)
            else:
                inside |= (X - p.cx) ** 2 + (Y - p.cy) ** 2 <= p.r ** 2
        tr.cover[a, b] = inside.mean()
        if dropm[a, b]:
            tr.dcover[a, b] = (scene.floor_height(X, Y) < -drop).mean()
    return tr


def map_grid(mapper, truth: Truth):
    ii, jj = np.meshgrid(np.arange(truth.occ.shape[0]) + truth.i0,
                         np.arange(truth.occ.shape[1]) + truth.j0, indexing="ij")
    pts = np.stack([jj.ravel() * truth.r, ii.ravel() * truth.r], axis=1)
    return mapper.global_map.occupancy_at(pts).reshape(truth.occ.shape)


def _key(ci, cj):
    return (ci + (1 << 20)) * (1 << 21) + (cj + (1 << 20))


def _mask_from_keys(keys, truth: Truth):
    m = np.zeros(truth.occ.shape, bool)
    i = keys // (1 << 21) - (1 << 20)
    j = keys % (1 << 21) - (1 << 20)
    ii, jj = i - truth.i0, j - truth.j0
    ok = (ii >= 0) & (ii < m.shape[0]) & (jj >= 0) & (jj < m.shape[1])
    m[ii[ok], jj[ok]] = True
    return m


def near_path(truth: Truth, path_xy, dist):
    ii, jj = np.meshgrid(np.arange(truth.occ.shape[0]) + truth.i0,
                         np.arange(truth.occ.shape[1]) + truth.j0, indexing="ij")
    cx, cy = jj * truth.r, ii * truth.r
    best = np.full(cx.shape, np.inf)
    for px, py in path_xy:
        best = np.minimum(best, (cx - px) ** 2 + (cy - py) ** 2)
    return best <= dist * dist


def score(run: Run, r, bounds, exclude=None):
    """The figures at resolution r. ``exclude``: a mask of cells left out (a person's path)."""
    tr = truth_grid(run.scene, r, bounds)
    occ_map = map_grid(run.mappers[r], tr)
    passed = _mask_from_keys(run.seen[r]["passed"], tr)
    hit = _mask_from_keys(run.seen[r]["hit"], tr)
    near3 = near_path(tr, run.path_xy, 3.0)
    ex = np.zeros(tr.occ.shape, bool) if exclude is None else exclude(tr)
    free_map = occ_map == 0
    known = occ_map != -1
    occ = tr.occ & ~ex
    seen_occ = occ & (passed | hit | known)
    ff_cells = occ & free_map
    truly_free = ~tr.touched & ~tr.drop & ~tr.high & ~ex
    vis_free = truly_free & near3 & passed
    out = {
        "res": r,
        "occ_seen": int(seen_occ.sum()),
        "ff_n": int(ff_cells.sum()),
        "false_free": float(ff_cells.sum() / max(1, seen_occ.sum())),
        "ff1_n": int((tr.occ1 & ~ex & free_map).sum()),
        "ffc_n": int((tr.occc & ~ex & free_map).sum()),
        "ff25_n": int((tr.occ & (tr.cover >= 0.25) & ~ex & free_map).sum()),
        "free_vis": int(vis_free.sum()),
        "free_recall": float((vis_free & free_map).sum() / max(1, vis_free.sum())),
        "false_occ": float((vis_free & (occ_map == 100)).sum() / max(1, (vis_free & known).sum())),
        "unknown_vis": float((vis_free & ~known).sum() / max(1, vis_free.sum())),
    }
    ffn = {}
    for nm in tr.names[ff_cells]:
        ffn[nm] = ffn.get(nm, 0) + 1
    out["ff_by"] = ffn
    occn = {}
    for nm in tr.names[seen_occ]:
        occn[nm] = occn.get(nm, 0) + 1
    out["occ_by"] = occn
    if tr.drop.any():
        dmask = tr.drop & near_path(tr, run.path_xy, 4.0)
        out["drop_n"] = int(dmask.sum())
        out["drop_free"] = int((dmask & free_map).sum())
        out["drop_occ"] = int((dmask & (occ_map == 100)).sum())
        out["drop_unknown"] = int((dmask & ~known).sum())
        out["drop2_n"] = int((dmask & tr.drop2).sum())
        out["drop2_free"] = int((dmask & tr.drop2 & free_map).sum())
        out["dropc_free"] = int((dmask & tr.dropc & free_map).sum())
        out["drop25_free"] = int((dmask & (tr.dcover >= 0.25) & free_map).sum())
        out["drop25_free_cells"] = [(int(a), int(b),
                                     round(float(tr.dcover[a - tr.i0, b - tr.j0]), 2))
                                    for a, b in zip(*tr.cells(dmask & (tr.dcover >= 0.25)
                                                              & free_map), strict=False)]
        out["dropc_free_cells"] = [(int(a), int(b)) for a, b in
                                   zip(*tr.cells(dmask & tr.dropc & free_map), strict=False)]
        out["drop_free_cells"] = [(int(a), int(b)) for a, b in
                                  zip(*tr.cells(dmask & free_map), strict=False)][:10]
    if tr.ramp.any():
        rm = tr.ramp & passed & ~tr.touched | (tr.ramp & passed & ~tr.occ)
        rm = tr.ramp & passed & ~tr.occ
        out["ramp_n"] = int(rm.sum())
        out["ramp_free"] = float((rm & free_map).sum() / max(1, rm.sum()))
        out["ramp_occ"] = float((rm & (occ_map == 100)).sum() / max(1, rm.sum()))
    if tr.high.any():
        hm = tr.high & passed & ~tr.occ
        out["high_n"] = int(hm.sum())
        out["high_free"] = int((hm & free_map).sum())
        out["high_occ"] = int((hm & (occ_map == 100)).sum())
    if tr.over.any():
        om_ = tr.over & passed & truly_free
        out["over_n"] = int(om_.sum())
        out["over_free"] = float((om_ & free_map).sum() / max(1, om_.sum()))
        out["over_occ"] = int((om_ & (occ_map == 100)).sum())
    per = {}
    for nm in sorted(set(tr.names[seen_occ])):
        mk = seen_occ & (tr.names == nm)
        per[nm] = (int(mk.sum()), int((mk & free_map).sum()), int((mk & (occ_map == 100)).sum()))
    out["per_obj"] = per  # name: (seen cells, free, occupied)
    out["_truth"] = tr
    out["_map"] = occ_map
    out["ffc_cells"] = [(int(a), int(b), str(tr.names[a - tr.i0, b - tr.j0])) for a, b in
                        zip(*tr.cells(tr.occc & ~ex & free_map), strict=False)]
    out["ff25_cells"] = [(int(a), int(b), str(tr.names[a - tr.i0, b - tr.j0]),
                          round(float(tr.cover[a - tr.i0, b - tr.j0]), 2)) for a, b in
                         zip(*tr.cells(tr.occ & (tr.cover >= 0.25) & ~ex & free_map), strict=False)]
    out["_ff"] = ff_cells
    return out
