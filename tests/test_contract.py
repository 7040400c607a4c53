"""The map contract (grids/contract.py): state round trips, the kind registry, a map type added
in one module, refused states, and version 2 map files."""

import json
from typing import ClassVar

import numpy as np
import pytest

from baywindow import (
    Config,
    GlobalElevationMap,
    GlobalMapConfig,
    LocalMapConfig,
    Mapper,
    MapState,
    OmniMap,
    Pose2D,
    SlidingBayWindowMap,
    map_class,
    register_map,
)
from baywindow.grids import MapContract, UnknownMapKindError, map_kinds
from baywindow.io import MapFileError, load_map, map_points, maps_equal, save_map
from baywindow.sim import URG04LX, Path, Simulation, closed_room
from baywindow.synthetic import sequential_cloud

CFG = Config.from_dict({"sensor": {"mount_z": 0.4}})
BUILT_IN = ("bay_window", "omni", "global")


# ----------------------------------------------------------------- realistic maps
def _step(m, rng, t, bay):
    """One insert and one move of a map of any built-in kind, with random offsets."""
    cloud = sequential_cloud(3000, seed=int(rng.integers(1 << 30)))
    cloud = cloud + rng.normal(0.0, 0.02, cloud.shape)
    pose = Pose2D(*rng.uniform(-0.6, 0.6, 2), rng.uniform(-np.pi, np.pi))
    if m.kind == "bay_window":
        m.insert(cloud, stamp=t)
        m.move(Pose2D(*rng.uniform(-0.08, 0.08, 2), rng.uniform(-0.15, 0.15)))
    elif m.kind == "omni":
        m.insert(cloud, pose)
        m.move_to(Pose2D(pose.x + rng.uniform(-0.5, 0.5), pose.y + rng.uniform(-0.5, 0.5),
                         pose.yaw))
    else:
        bay.insert(cloud, stamp=t)
        m.integrate(bay, pose, stamp=t)
        bay.clear()


def _built(kind, seed, steps, bounded=False):
    """A map of ``kind`` after ``steps`` random insert/move steps; and the function that
    continues the same random sequence on any map of that kind. ``bounded``: a global map
    with the 20 m square bound that version-2 files had."""
    if kind == "bay_window":
        cfg = LocalMapConfig(compensation=("shift", "transform")[seed % 2])
        m = SlidingBayWindowMap(cfg, floor_max_z=0.1 if seed % 3 else None)
    elif kind == "omni":
        m = OmniMap(CFG.local_map, CFG.global_map)
    else:
        gcfg = CFG.global_map
        if bounded:
            gcfg = GlobalMapConfig.from_dict({**gcfg.to_dict(), "width": 20.0, "length": 20.0})
        m = GlobalElevationMap(gcfg)
    bay = SlidingBayWindowMap(CFG.local_map, floor_max_z=0.1)
    rng = np.random.default_rng(seed)
    for t in range(steps):
        _step(m, rng, 3.0 + 1.7 * t, bay)

    def more(target, n=2):
        r = np.random.default_rng(seed + 1000)
        b = SlidingBayWindowMap(CFG.local_map, floor_max_z=0.1)
        for t in range(n):
            _step(target, r, 30.0 + 2.3 * t, b)

    return m, more


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("kind", BUILT_IN)
def test_every_kind_rebuilds_bit_for_bit_and_then_behaves_the_same(kind, seed):
    m, more = _built(kind, seed, steps=4)
    state = m.get_state()
    assert state.kind == kind and map_class(kind) is type(m)
    assert len(m.to_points()) > 100
    back = map_class(kind).from_state(state)
    assert type(back) is type(m) and back is not m
    assert back.get_state() == state
    for name, arr in state.arrays.items():  # bit for bit, NaN payloads included
        assert arr.tobytes() == back.get_state().arrays[name].tobytes(), name
    assert np.array_equal(back.to_points(), m.to_points())
    # the state is complete: the same future steps give the same map
    more(m)
    more(back)
    assert back.get_state() == m.get_state()
    assert m.get_state() != state  # (the steps changed something, so this can fail)


@pytest.mark.parametrize("mode", ["V_WINDOW", "OMNI"])
def test_a_simulated_runs_maps_survive_a_file_round_trip(tmp_path, mode):
    cfg = Config.from_dict({"sensor": {"mount_z": 0.4}, "motor": {"mode": mode}})
    path = Path([("forward", 0.4), ("turn", 0.6)], speed=0.3, turn_rate=0.5, wait=0.3)
    sim = Simulation(closed_room(), cfg, path, sensor=URG04LX(noise=0.01), seed=5)
    mapper = Mapper(cfg)
    for f in sim.frames(2.5):
        mapper.process(f.scan, f.motor_angles, f.odom_first, f.odom_last)
    mapper.integrate()
    for m in (mapper.local, mapper.global_map):
        back = load_map(save_map(m, tmp_path / f"{m.kind}.npz"))
        assert maps_equal(m, back) and back.get_state() == m.get_state()
        assert len(m.to_points()) > 100


def test_get_state_holds_copies():
    m, _ = _built("bay_window", 1, steps=2)
    state = m.get_state()
    before = m.get_state()
    for arr in state.arrays.values():
        arr[...] = 0
    state.scalars["yaw_acc"] = 99.0
    assert m.get_state() == before


# ----------------------------------------------------------------- the contract's claims
@pytest.mark.parametrize("kind", BUILT_IN)
def test_each_kind_declares_the_contract(kind):
    cls = map_class(kind)
    m, _ = _built(kind, 1, steps=1)
    assert isinstance(m, MapContract) and cls.kind == kind
    assert cls.frame in ("base_link", "map")
    for name in cls.layer_names:
        assert isinstance(m.layer(name), np.ndarray)
    with pytest.raises(ValueError, match="no_such_layer"):
        m.layer("no_such_layer")
    pts = m.to_points()
    assert pts.dtype == np.float64 and pts.ndim == 2 and pts.shape[1] == 3


def test_to_points_is_in_the_frame_it_names():
    """A point seen at a known place comes back there, in the declared frame."""
    p_base = np.array([[3.0, 0.2, 1.0]])
    pose = Pose2D(1.5, -2.0, 0.7)
    p_map = pose.transform_points(p_base)[0]
    bay = SlidingBayWindowMap(CFG.local_map)
    bay.insert(p_base)
    assert bay.frame == "base_link"
    assert np.allclose(bay.to_points(), p_base, atol=0.01)
    omni = OmniMap(CFG.local_map, CFG.global_map)
    near = np.array([[0.6, 0.2, 1.0]])  # inside the omni grid around the robot
    omni.insert(near, pose)
    assert omni.frame == "map"
    got = omni.to_points()  # the cell centre, z = height above the floor
    r = omni.resolution
    want = pose.transform_points(near)[0]
    assert len(got) == 1 and np.all(np.abs(got[0, :2] - want[:2]) <= r / 2 + 1e-9)
    assert got[0, 2] == pytest.approx(near[0, 2] + CFG.global_map.base_height, abs=1e-6)
    g = GlobalElevationMap(CFG.global_map)
    g.integrate(bay, pose)
    assert g.frame == "map"
    hit = g.to_points()
    hit = hit[np.abs(hit[:, 2] - (1.0 + CFG.global_map.base_height)) < 0.01]
    assert len(hit) == 1 and np.all(np.abs(hit[0, :2] - p_map[:2]) <= g.resolution / 2 + 1e-9)


def test_column_reach_vertices_is_what_the_field_of_view_clears():
    bay = SlidingBayWindowMap(CFG.local_map, floor_max_z=0.1)
    bay.insert(sequential_cloud(20_000, CFG), stamp=1.0)
    g = GlobalElevationMap(CFG.global_map)
    pose = Pose2D(0.4, -0.3, 0.5)
    polys = g.field_of_view(bay, pose)
    out = np.empty((3, 3 * bay.cols, 2))
    counts = np.zeros(3, dtype=np.int64)
    cfg = CFG.global_map
    bay.column_reach_vertices(cfg.base_height, cfg.obstacle_threshold, cfg.ceiling_threshold,
                              bay.floor_reach, out, counts)
    assert counts.sum() > 0
    for k in range(3):
        assert np.allclose(pose.transform_points(out[k, :counts[k]]), polys[k][1:])
        # each vertex lies within the sensor's range, in front of the robot
        assert np.all(np.hypot(*out[k, :counts[k]].T) <= CFG.local_map.max_range)
    with pytest.raises(ValueError, match="floor_reach"):
        bay.column_reach_vertices(0.0, 0.1, 1.8, np.zeros((3, 2), np.uint16), out, counts)
    with pytest.raises(ValueError, match="out is"):
        bay.column_reach_vertices(0.0, 0.1, 1.8, bay.floor_reach, out[:, :5], counts)


# ----------------------------------------------------------------- a new map type
@register_map
class ToyMap:
    """A map type added by one module: a height per cell of a small grid in ``map``."""

    kind: ClassVar[str] = "toy"
    frame: ClassVar[str] = "map"
    layer_names: ClassVar[tuple[str, ...]] = ("height",)

    def __init__(self, size: int, resolution: float) -> None:
        self.size, self.resolution = size, resolution
        self.height = np.full((size, size), np.nan, dtype=np.float32)
        self.count = 0

    def add(self, x: float, y: float, z: float) -> None:
        self.height[int(y / self.resolution), int(x / self.resolution)] = z
        self.count += 1

    def layer(self, name: str) -> np.ndarray:
        if name != "height":
            raise ValueError(f"layer = {name!r}: a toy map has 'height'")
        return self.height

    def get_state(self) -> MapState:
        return MapState(self.kind, {"toy": {"size": self.size, "resolution": self.resolution}},
                        {"count": self.count}, {"height": self.height.copy()})

    @classmethod
    def from_state(cls, state: MapState) -> "ToyMap":
        state.require_kind(cls)
        sec = state.section("toy")
        m = cls(int(sec["size"]), float(sec["resolution"]))
        h = state.array("height", np.float32, (m.size, m.size))
        m.height[...] = h
        m.count = state.scalar("count", "int")
        return m

    def to_points(self) -> np.ndarray:
        r, c = np.nonzero(np.isfinite(self.height))
        return np.column_stack([(c + 0.5) * self.resolution, (r + 0.5) * self.resolution,
                                self.height[r, c].astype(np.float64)])


def test_a_map_type_added_in_one_module_saves_and_loads(tmp_path):
    toy = ToyMap(8, 0.5)
    toy.add(1.2, 3.3, 0.75)
    toy.add(0.1, 0.1, -0.25)
    assert "toy" in map_kinds() and map_class("toy") is ToyMap
    back = load_map(save_map(toy, tmp_path / "toy"))
    assert type(back) is ToyMap and maps_equal(toy, back)
    assert back.count == 2 and back.layer("height")[6, 2] == np.float32(0.75)
    pts, vals = map_points(back)  # no point_values: to_points, value = z
    assert sorted(vals) == [-0.25, 0.75]
    assert np.allclose(sorted(map(tuple, pts)), [(0.25, 0.25, -0.25), (1.25, 3.25, 0.75)])
    with np.load(tmp_path / "toy.npz") as npz:
        meta = json.loads(str(npz["meta"]))
        assert sorted(npz.files) == ["height", "meta"]
    assert meta == {"format": "baywindow-map", "version": 3, "kind": "toy",
                    "config": {"toy": {"size": 8, "resolution": 0.5}}, "scalars": {"count": 2}}


def test_registering_a_kind_twice_is_refused():
    kinds = map_kinds()

    class Impostor(ToyMap):
        pass

    with pytest.raises(ValueError, match=r"'toy' is already registered .*ToyMap"):
        register_map(Impostor)
    assert map_class("toy") is ToyMap and map_kinds() == kinds
    assert register_map(ToyMap) is ToyMap  # the same class again: nothing happens
    assert map_kinds() == kinds

    class NoState:
        kind, frame, layer_names = "nostate", "map", ()

        def layer(self, name): ...

        def to_points(self): ...

    with pytest.raises(TypeError, match="get_state"):
        register_map(NoState)

    class NoKind(ToyMap):
        kind = ""

    with pytest.raises(TypeError, match="kind"):
        register_map(NoKind)
    assert map_kinds() == kinds


def test_an_unknown_kind_lists_the_known_ones(tmp_path):
    with pytest.raises(KeyError) as info:
        map_class("octree")
    assert isinstance(info.value, UnknownMapKindError)
    msg = str(info.value)
    assert "'octree'" in msg and all(k in msg for k in BUILT_IN)
    good = save_map(ToyMap(2, 1.0), tmp_path / "t.npz")
    with np.load(good) as npz:
        data = dict(npz)
    meta = json.loads(str(data.pop("meta")))
    meta["kind"] = "octree"
    np.savez(tmp_path / "o.npz", meta=np.array(json.dumps(meta)), **data)
    with pytest.raises(MapFileError, match=r"o\.npz: unknown map kind 'octree'.*bay_window"):
        load_map(tmp_path / "o.npz")


def test_saving_something_that_is_no_map_is_refused(tmp_path):
    with pytest.raises(TypeError, match="cannot save a dict"):
        save_map({"a": 1}, tmp_path / "x.npz")

    class Unregistered(ToyMap):
        kind = "unregistered"

    with pytest.raises(TypeError, match="register_map"):
        save_map(Unregistered(2, 1.0), tmp_path / "x.npz")
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------- refused states
def _bad_states():
    """(kind, how to spoil a good state, what the message must name)."""

    def arr(name, new):
        return lambda s: MapState(s.kind, s.config, s.scalars,
                                  {**s.arrays, name: new(s.arrays[name])})

    def drop_arr(name):
        return lambda s: MapState(s.kind, s.config, s.scalars,
                                  {k: v for k, v in s.arrays.items() if k != name})

    def scal(name, value):
        return lambda s: MapState(s.kind, s.config, {**s.scalars, name: value}, s.arrays)

    def drop_scal(name):
        return lambda s: MapState(s.kind, s.config,
                                  {k: v for k, v in s.scalars.items() if k != name}, s.arrays)

    def cfg(section, key, value):
        return lambda s: MapState(s.kind, {**s.config, section: {**s.config[section],
                                                                 key: value}},
                                  s.scalars, s.arrays)

    def kind(new):
        return lambda s: MapState(new, s.config, s.scalars, s.arrays)

    return [
        ("bay_window", arr("flags", lambda a: a.astype(np.int16)), r"arrays\['flags'\].*int16"),
        ("bay_window", arr("elevation_layer", lambda a: a[:-1]), r"arrays\['elevation_layer'\]"),
        ("bay_window", drop_arr("floor_reach"), r"arrays\['floor_reach'\] is missing"),
        ("bay_window", lambda s: MapState(s.kind, s.config, s.scalars,
                                          {**s.arrays, "extra": np.zeros(2)}),
         r"arrays\['extra'\]"),
        ("bay_window", scal("yaw_acc", float("nan")), r"scalars\['yaw_acc'\]"),
        ("bay_window", scal("yaw_steps", 1.5), r"scalars\['yaw_steps'\]"),
        ("bay_window", scal("along_acc", [0.0, 0.0]), r"scalars\['along_acc'\]"),
        ("bay_window", drop_scal("stamp_epoch"), r"scalars\['stamp_epoch'\] is missing"),
        ("bay_window", scal("surprise", 1), r"scalars\['surprise'\]"),
        ("bay_window", cfg("local_map", "map_resolution", -1.0), r"local_map.*map_resolution"),
        ("bay_window", kind("omni"), r"kind = 'omni'"),
        ("omni", scal("row0", 10_000), r"row0"),
        ("omni", scal("cell", [1, 2, 3]), r"scalars\['cell'\]"),
        ("omni", scal("pose", [0.0, "x", 0.0]), r"scalars\['pose'\]"),
        ("omni", arr("ceiling_layer", lambda a: a.astype(np.float64)), r"ceiling_layer.*float64"),
        ("omni", lambda s: MapState(s.kind, {"local_map": s.config["local_map"]}, s.scalars,
                                    s.arrays), r"config\['global_map'\] is missing"),
        ("global", arr("stamp_tiles", lambda a: a[..., :-1]), r"arrays\['stamp_tiles'\]"),
        ("global", arr("tile_keys", lambda a: np.zeros_like(a)), r"tile_keys.*twice"),
        ("global", scal("tile", 64), r"tile"),
        ("global", scal("x0", 3.0), r"x0"),
        ("global", cfg("global_map", "clearing", "never"), r"global_map.*clearing"),
    ]


@pytest.mark.parametrize("index", range(len(_bad_states())))
def test_a_bad_state_is_refused_naming_the_bad_item(index):
    kind, spoil, why = _bad_states()[index]
    m, _ = _built(kind, 0, steps=1)
    bad = spoil(m.get_state())
    snapshot = {k: v.copy() for k, v in bad.arrays.items()}
    with pytest.raises(ValueError, match=why):
        map_class(kind).from_state(bad)
    # nothing was changed on the way: the state's arrays are as they were
    assert snapshot.keys() == bad.arrays.keys()
    assert all(snapshot[k].tobytes() == bad.arrays[k].tobytes() for k in snapshot)


def test_a_bad_state_in_a_file_is_a_map_file_error(tmp_path):
    m, _ = _built("omni", 0, steps=1)
    good = save_map(m, tmp_path / "good.npz")
    with np.load(good) as npz:
        data = dict(npz)
    meta = json.loads(str(data.pop("meta")))
    meta["scalars"]["row0"] = -1
    np.savez(tmp_path / "bad.npz", meta=np.array(json.dumps(meta)), **data)
    with pytest.raises(MapFileError, match=r"bad\.npz: bad map state: .*row0"):
        load_map(tmp_path / "bad.npz")
    data["floor_layer"] = data["floor_layer"][:, :3]
    meta["scalars"]["row0"] = 0
    np.savez(tmp_path / "bad2.npz", meta=np.array(json.dumps(meta)), **data)
    with pytest.raises(MapFileError, match=r"bad2\.npz: .*floor_layer"):
        load_map(tmp_path / "bad2.npz")


def test_map_state_refuses_what_json_or_npz_cannot_hold():
    with pytest.raises(TypeError, match=r"scalars\['when'\]"):
        MapState("toy", {}, {"when": object()}, {})
    with pytest.raises(TypeError, match=r"arrays\['a'\]"):
        MapState("toy", {}, {}, {"a": [1, 2]})
    with pytest.raises(TypeError, match=r"config\['toy'\]"):
        MapState("toy", {"toy": 3}, {}, {})
    a = MapState("toy", {}, {"v": 0.0}, {"a": np.zeros(2)})
    assert a != MapState("toy", {}, {"v": -0.0}, {"a": np.zeros(2)})  # bit for bit
    assert a != MapState("toy", {}, {"v": 0}, {"a": np.zeros(2)})
    assert a != MapState("toy", {}, {"v": 0.0}, {"a": np.zeros(2, np.float32)})
    assert a == MapState("toy", {}, {"v": 0.0}, {"a": np.zeros(2)})


# ----------------------------------------------------------------- version 2 files
_V2_NAMES = {
    SlidingBayWindowMap: ("SlidingBayWindowMap",
                          ("elevation_layer", "res_col", "res_row", "flags", "stamp",
                           "floor_reach")),
    OmniMap: ("OmniMap", ("floor_layer", "ceiling_layer")),
    GlobalElevationMap: ("GlobalElevationMap", ("floor_mm", "ceiling_mm", "stamp")),
}


def _write_v2(m, path):
    """A map file in the version 2 layout, written by hand from the map's public attributes:
    meta {format, version 2, kind = class name, config, state} and the layers by attribute."""
    old_kind, names = _V2_NAMES[type(m)]
    if old_kind == "SlidingBayWindowMap":
        config = {"local_map": m.config.to_dict()}
        sc = m.get_state().scalars  # the shift state has no public attribute
        state = {k: sc[k] for k in ("yaw_acc", "yaw_steps", "along_acc", "along_steps")}
        state |= {"stamp_epoch": m.stamp_epoch, "floor_max_z": m.floor_max_z}
    elif old_kind == "OmniMap":
        config = {"local_map": m.config.to_dict(), "global_map": m.global_config.to_dict()}
        sc = m.get_state().scalars
        state = {"row0": sc["row0"], "col0": sc["col0"], "anchor": sc["anchor"],
                 "cell": sc["cell"], "pose": [m.pose.x, m.pose.y, m.pose.yaw]}
    else:
        config = {"global_map": m.config.to_dict()}
        state = {}
    meta = {"format": "baywindow-map", "version": 2, "kind": old_kind, "config": config,
            "state": state}
    np.savez_compressed(path, meta=np.array(json.dumps(meta)),
                        **{n: getattr(m, n) for n in names})
    return path


@pytest.mark.parametrize("kind", BUILT_IN)
def test_a_version_2_file_still_loads(tmp_path, kind):
    m, _ = _built(kind, 2, steps=3, bounded=True)
    back = load_map(_write_v2(m, tmp_path / "v2.npz"))
    assert type(back) is type(m) and maps_equal(m, back)
    assert np.array_equal(back.to_points(), m.to_points())
    # and saves as version 3, which loads equal again
    again = load_map(save_map(back, tmp_path / "v3.npz"))
    assert maps_equal(m, again)
    with np.load(tmp_path / "v3.npz") as npz:
        assert json.loads(str(npz["meta"]))["version"] == 3


def test_a_version_2_file_of_an_unknown_kind_is_refused(tmp_path):
    meta = {"format": "baywindow-map", "version": 2, "kind": "ToyMap", "config": {},
            "state": {}}
    np.savez(tmp_path / "t.npz", meta=np.array(json.dumps(meta)))
    with pytest.raises(MapFileError, match=r"t\.npz: unknown map kind 'ToyMap'"):
        load_map(tmp_path / "t.npz")
