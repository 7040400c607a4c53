"""Issue 18, item 4: the "Use" example of docs/getting-started.md (the README's) runs unchanged
from another directory after `pip install <clone>` into a fresh virtual environment.

The fresh environment borrows the dependencies (numpy, numba, …) of the running one through a
``.pth`` file, so that the install itself needs only pip and the build backend: ``pip install
--no-deps <clone>``, as a user's install does it, with pip's isolated build (which fetches
setuptools from the package index: CI reaches it). It is never skipped: a machine without pip
or without the index fails it, as a user's install would fail."""

import re
import site
import subprocess
import sysconfig
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "getting-started.md"


def use_example() -> str:
    """The first python block under "## 2. Use" of the getting-started guide."""
    text = GUIDE.read_text()
    section = text.split("## 2. Use", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_guides_example_uses_the_shipped_configuration():
    code = use_example()
    assert "config = Config.default()" in code and "examples/config" not in code


@pytest.mark.slow_install
def test_fresh_venv_install_runs_the_use_example_from_another_directory(tmp_path):
    env_dir = tmp_path / "venv"
    try:
        venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    except (subprocess.CalledProcessError, OSError) as exc:
        pytest.fail(f"could not make a virtual environment with pip: {exc}")
    py = env_dir / "bin" / "python"
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path("
                              "'purelib'))"], capture_output=True, text=True,
                             check=True).stdout.strip()
    deps = [p for p in {*site.getsitepackages(), sysconfig.get_path("purelib"),
                        sysconfig.get_path("platlib")} if Path(p).is_dir()]
    (Path(purelib) / "borrowed_deps.pth").write_text("\n".join(deps) + "\n")
    res = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps",
                          str(ROOT)], capture_output=True, text=True, check=False,
                         timeout=600, cwd=tmp_path)
    if res.returncode != 0:  # pip's isolated build needs the package index (setuptools)
        pytest.fail(res.stderr)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = use_example() + (
        "\nimport baywindow\n"
        "print('FROM', baywindow.__file__)\n"
        "print('CELL', bay.cell_of([3.0, 0.0, 1.0]))\n"
        "print('OCC', occ.shape, occ.dtype)\n"
        "print('EXT', (gmap.extent.rows, gmap.extent.cols))\n"
        "print('AT', gmap.occupancy_at([[3.0, 0.2]]).tolist())\n")
    run = subprocess.run([str(py), "-c", code], capture_output=True, text=True, check=False,
                         timeout=300, cwd=elsewhere)
    assert run.returncode == 0, run.stderr
    out = dict(line.split(" ", 1) for line in run.stdout.splitlines())
    assert Path(out["FROM"]).is_relative_to(env_dir)  # the installed copy, not the clone
    assert out["CELL"] == "('front', 15, 15)"
    ext = out["EXT"]  # the known extent: the map is unbounded
    assert out["OCC"] == f"{ext} int8"
    assert out["AT"] == "[100]"
    cli = subprocess.run([str(env_dir / "bin" / "baywindow"), "config", "--write", "mine.yaml"],
                         capture_output=True, text=True, check=False, cwd=elsewhere,
                         timeout=120)
    assert cli.returncode == 0, cli.stderr
    assert "MEASURE YOUR ROBOT" in (elsewhere / "mine.yaml").read_text()
