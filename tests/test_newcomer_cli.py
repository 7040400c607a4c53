"""Issue 18, items 6, 8 and 9: every verb with broken arguments ends with one line and exit
code 2 (never a traceback), with a hint; the top-level help, --version, help and defaults on
every flag; validation before writing; the first run's compile note and a progress bar whose
rate leaves the first scan out."""

import argparse
import io
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from baywindow import Config

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "baywindow.cli", *args], capture_output=True,
                          text=True, check=False, timeout=300, cwd=cwd,
                          env={**os.environ, **(env or {})})


def one_line(res, *needles):
    err = res.stderr.strip()
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr and "\n" not in err, err
    for n in needles:
        assert n in err, (n, err)
    return err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("broken")
    from baywindow import LocalMapConfig, SlidingBayWindowMap
    from baywindow.io import save_map

    local = save_map(SlidingBayWindowMap(LocalMapConfig()), d / "local_map.npz")
    bad_cfg = d / "bad.yaml"
    bad_cfg.write_text("sensor:\n  mount_z: [1, 2]\n")
    not_a_bag = d / "notes.txt"
    not_a_bag.write_text("hello")
    existing = d / "exists.yaml"
    existing.write_text("# mine\n")
    return {"dir": d, "local": local, "bad_cfg": bad_cfg, "notes": not_a_bag,
            "existing": existing}


def broken_runs(f):
    d = f["dir"]
    return [
        (("demo", "parking", "--out", str(d / "o")), ["parking"]),
        (("demo", "--out", str(f["notes"])), ["is a file"]),
        (("demo", "--quick", "--bogus"), ["unrecognized arguments: --bogus", "--help"]),
        (("record", str(f["existing"])), ["exists already", "--force"]),
        (("record", str(f["notes"]), "--force"), ["not a ROS bag"]),
        (("record", str(d / "b"), "--scenario", "mars"), ["mars"]),
        (("record", str(d / "no" / "such" / "bag")), ["does not exist"]),
        (("record",), ["required: bag"]),
        (("replay", str(d / "missing")), ["cannot open the bag"]),
        (("replay", str(f["notes"]), "--config", str(f["bad_cfg"])), ["sensor.mount_z"]),
        (("replay", str(d / "x"), "--integrate-every", "soon"), ["invalid float value"]),
        (("run", "--out", str(d / "r")), ["--hokuyo", "--emulate"]),
        (("run", "--hokuyo", "/dev/null", "--can", "can0"), ["INTERFACE:CHANNEL"]),
        (("run", "--emulate", "--odometry", "tcp://x"), ["udp://HOST:PORT"]),
        (("run", "--emulate", "--odometry", "udp://127.0.0.1:1?clock=gps"), ["clock"]),
        (("run", "--emulate", "--config", str(f["bad_cfg"])), ["bad.yaml"]),
        (("run", "--hokuyo", "socket://127.0.0.1:1", "--can", "socketcan:baywindow9"),
         ["CAN bus socketcan:baywindow9", "interface up"]),
        (("run", "--hokuyo", "socket://127.0.0.1:1", "--can", f"virtual:silent-{os.getpid()}",
          "--node-id", "7"), ["EPOS2 node 7", f"virtual:silent-{os.getpid()}"]),
        (("export", str(d / "none.npz"), "--pcd", str(d / "x.pcd")), ["no such file"]),
        (("export", str(f["local"])), ["nothing to write", "--pcd"]),
        (("export", str(f["local"]), "--pcd", str(d / "y.pcd"), "--map-server",
          str(d / "y")), ["--map-server needs a global map"]),
        (("export", str(f["local"]), "--pcd", str(d / "nofolder" / "z.pcd")),
         ["does not exist"]),
        (("bench", "--fast"), ["unrecognized arguments: --fast"]),
        (("config", "--config", str(f["bad_cfg"])), ["sensor.mount_z"]),
        (("config", "--write", str(f["existing"])), ["exists already", "--force"]),
        (("config", "--write", str(d / "nofolder" / "c.yaml")), ["does not exist"]),
        (("nonsense",), ["invalid choice"]),
    ]


def test_every_verb_with_broken_arguments_says_one_line_and_exits_2(files):
    verbs = set()
    for args, needles in broken_runs(files):
        one_line(cli(*args), *needles)
        verbs.add(args[0])
    assert {"demo", "record", "replay", "run", "export", "bench", "config"} <= verbs
    # nothing was written by the failures
    d = files["dir"]
    assert not (d / "y.pcd").exists() and not (d / "y.pgm").exists()
    assert files["existing"].read_text() == "# mine\n"
    assert files["notes"].read_text() == "hello"


def test_a_missing_extra_names_the_pip_command(tmp_path):
    blocker = tmp_path / "block"
    blocker.mkdir()
    # a stand-in that makes `import canopen` fail as when the hw extra is not installed
    (blocker / "sitecustomize.py").write_text(
        "import sys\n"
        "class _Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('canopen', 'can', 'serial'):\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}', name=name)\n"
        "sys.meta_path.insert(0, _Block())\n")
    res = cli("run", "--emulate", "--duration", "1", "--out", str(tmp_path / "o"),
              env={"PYTHONPATH": f"{blocker}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"})
    one_line(res, 'pip install "baywindow[hw]"')


def test_bare_command_prints_the_verbs_and_version_matches_pyproject():
    res = cli()
    assert res.returncode == 0 and "required" not in res.stderr
    for verb in ("demo", "record", "replay", "run", "export", "bench", "config"):
        lines = [ln for ln in res.stdout.splitlines() if ln.strip().startswith(verb + " ")]
        assert len(lines) == 1, (verb, res.stdout)
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    res = cli("--version")
    assert res.returncode == 0 and res.stdout.strip() == f"baywindow {version}"


def test_every_flag_has_help_and_shows_its_default():
    from baywindow.cli import _parser

    parser = _parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        text = p.format_help()
        assert p.description and p.description.endswith("."), name
        for a in p._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            assert a.help, (name, a.dest)
            if a.option_strings and a.default not in (None, False):
                assert f"(default: {a.default})" in " ".join(text.split()), (name, a.dest)
    bench = " ".join(sub.choices["bench"].format_help().split())
    assert "about a minute" not in bench and "a few seconds" in bench
    replay = " ".join(sub.choices["replay"].format_help().split())
    assert "(default: /scan)" in replay and "(default: /joint_states)" in replay


@pytest.mark.parametrize("example", ["live_mapping.py", "print_scans.py", "sweep_motor.py"])
def test_the_examples_help_is_whole_sentences_with_defaults(example):
    res = subprocess.run([sys.executable, str(ROOT / "examples" / example), "--help"],
                         capture_output=True, text=True, check=False, timeout=60)
    assert res.returncode == 0, res.stderr
    text = " ".join(res.stdout.split())
    desc = " ".join(res.stdout.split("\n\n")[1].split())  # the block after the usage
    assert desc.endswith("."), desc  # was cut mid-sentence
    options = res.stdout.split("options:")[1]
    flags = [ln.split()[0] for ln in options.splitlines() if ln.strip().startswith("--")]
    for flag in flags:
        block = options.split(flag, 1)[1].split("\n  -")[0]
        assert len(block.split()) > 1, (example, flag)  # every flag has a help text
    if example == "live_mapping.py":
        assert "(default: 30.0)" in text and "(default: out/live)" in text


def test_config_write_gives_a_commented_copy_that_loads(tmp_path):
    target = tmp_path / "robot.yaml"
    res = cli("config", "--write", str(target))
    assert res.returncode == 0, res.stderr
    text = target.read_text()
    assert text.count("#") > 20 and "MEASURE YOUR ROBOT" in text
    assert Config.from_yaml(target) == Config()
    target.write_text("sensor: {mount_z: 0.4}\n")
    assert cli("config", "--write", str(target)).returncode == 2
    assert target.read_text() == "sensor: {mount_z: 0.4}\n"
    assert cli("config", "--write", str(target), "--force").returncode == 0
    assert Config.from_yaml(target) == Config()


def test_record_force_overwrites_a_bag(tmp_path):
    bag = tmp_path / "nav.bag"
    assert cli("record", str(bag), "--ros1", "--quick").returncode == 0
    one_line(cli("record", str(bag), "--ros1", "--quick"), "exists already", "--force")
    res = cli("record", str(bag), "--ros1", "--quick", "--force")
    assert res.returncode == 0, res.stderr


def test_export_validates_before_writing_anything(tmp_path):
    from baywindow import LocalMapConfig, SlidingBayWindowMap
    from baywindow.io import save_map

    local = save_map(SlidingBayWindowMap(LocalMapConfig()), tmp_path / "local.npz")
    one_line(cli("export", str(local), "--pcd", str(tmp_path / "l.pcd"), "--ply",
                 str(tmp_path / "l.ply"), "--map-server", str(tmp_path / "l")),
             "--map-server needs a global map")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["local.npz"]
    one_line(cli("export", str(local), "--pcd", str(tmp_path / "a.pcd"), "--ply",
                 str(tmp_path / "missing" / "a.ply")), "missing")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["local.npz"]


def test_export_names_a_dated_map_server_pair_as_it_would_write_it(tmp_path):
    """A name with a dot in it (``office.2026-12-25``) keeps it: the missing folder's error
    names the file export would write, and in a folder that exists the pair is written so."""
    from baywindow import GlobalElevationMap, GlobalMapConfig
    from baywindow.io import save_map

    g = save_map(GlobalElevationMap(GlobalMapConfig()), tmp_path / "g.npz")
    err = one_line(cli("export", str(g), "--map-server",
                       str(tmp_path / "ms" / "office.2026-12-25")), "does not exist")
    assert "office.2026-12-25.pgm" in err and "office.pgm" not in err, err
    (tmp_path / "ms").mkdir()
    res = cli("export", str(g), "--map-server", str(tmp_path / "ms" / "office.2026-12-25"))
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (tmp_path / "ms").iterdir()) == [
        "office.2026-12-25.pgm", "office.2026-12-25.yaml"]


def test_unit_warnings_print_as_one_line(tmp_path):
    cfg = tmp_path / "cm.yaml"
    cfg.write_text("sensor:\n  mount_z: 40\n")
    res = cli("config", "--config", str(cfg))
    assert res.returncode == 0
    assert res.stderr.strip().startswith("baywindow: warning: sensor.mount_z = 40.0")
    assert "\n" not in res.stderr.strip()


def test_compile_note_comes_before_the_bar_and_the_rate_leaves_the_first_scan_out(
        monkeypatch, capsys):
    from baywindow import cli as c

    monkeypatch.setattr(c, "_kernels_cached", lambda: False)
    c._compile_note()
    assert "compiling kernels (first run only, about 15 s)" in capsys.readouterr().err
    monkeypatch.setattr(c, "_kernels_cached", lambda: True)
    c._compile_note()
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    bar = c._Progress(320, "run", disable=False)
    assert bar.bar is None  # nothing shown while the first scan compiles
    bar(1)
    assert bar.bar.n == 1 and bar.bar.format_dict["initial"] == 1  # rate counts from here
    bar(5)
    assert bar.bar.n == 5
    bar.close()


def test_the_kernel_cache_check_sees_compiled_kernels(tmp_path, monkeypatch):
    from numba.core.registry import CPUDispatcher

    from baywindow import LaserScan, Mapper, Pose2D, cli, scan

    m = Mapper(Config())
    s = LaserScan(ranges=[1.0] * 10, angle_min=0.0, angle_increment=0.01)
    m.process(s, (0.0, 0.1), Pose2D(), Pose2D())
    assert cli._kernels_cached()  # compiled (and cached) by now
    for obj in vars(scan).values():  # as on a first run: no index in the cache
        if isinstance(obj, CPUDispatcher):
            monkeypatch.setattr(obj._cache._cache_file, "_index_path",
                                str(tmp_path / "none.nbi"))
    assert not cli._kernels_cached()


def test_bench_runs_without_the_source_trees_reference(monkeypatch, capsys):
    from baywindow import bench

    monkeypatch.setattr(bench, "load_reference", lambda: None)  # as outside a clone
    # (the OctoMap rows need no reference: test_bench.py runs them)
    monkeypatch.setattr(bench, "octomap_rows", lambda quick: [])
    assert bench.main(quick=True) == 0
    out, err = capsys.readouterr()
    assert "| insert, one 682-point scan | 10 cm |" in out
    note = [ln for ln in err.splitlines() if "numpy" in ln]
    assert len(note) == 1 and "clone" in note[0] and "need" not in note[0]


def test_writers_name_a_missing_folder_not_a_temporary_file(tmp_path):
    import numpy as np

    from baywindow.io import write_map_server, write_pcd, write_ply

    pts, vals = np.zeros((2, 3)), np.zeros(2)
    for write, target in ((write_pcd, "a.pcd"), (write_ply, "a.ply")):
        with pytest.raises(FileNotFoundError) as err:
            write(tmp_path / "missing" / target, pts, vals)
        assert ".tmp" not in str(err.value) and "missing does not exist" in str(err.value)
    with pytest.raises(FileNotFoundError) as err:
        write_map_server(np.zeros((3, 3), np.int8), 0.1, (0.0, 0.0), tmp_path / "missing" / "m")
    assert ".tmp" not in str(err.value) and "missing does not exist" in str(err.value)
    assert not (tmp_path / "missing").exists()


def test_help_and_docstrings_cite_nothing_a_user_cannot_see():
    """Item 10 for the command and the modules a newcomer reads first: no DESIGN.md, no
    "the … issue"."""
    import inspect
    import re

    from baywindow import bench, cli, config, live, motion, scan
    from baywindow.io import bag
    from baywindow.motion import sweep

    parser = cli._parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    texts = [parser.format_help()] + [p.format_help() for p in sub.choices.values()]
    for mod in (bench, cli, config, live, motion, scan, bag, sweep):
        texts.append(mod.__doc__ or "")
        for _, obj in inspect.getmembers(mod, lambda o: inspect.isclass(o)
                                         or inspect.isfunction(o)):
            if getattr(obj, "__module__", "") == mod.__name__:
                texts.append(inspect.getdoc(obj) or "")
    cited = [t for t in texts if re.search(r"DESIGN|\bthe [\w ]*issue\b", t)]
    assert cited == []
