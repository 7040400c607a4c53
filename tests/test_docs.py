"""The documentation's generated pages (tools/config_reference.py) and the API page's reach."""

from __future__ import annotations

import importlib.util
import pkgutil
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import pytest

from baywindow import Config
from baywindow.config import default_yaml_text

ROOT = Path(__file__).resolve().parents[1]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


ref = _load("config_reference")
api_modules = _load("api_modules")


def _tables(page: str) -> dict[str, dict[str, list[str]]]:
    """Section → key → the row's cells (type, default, unit, meaning), parsed from the page."""
    out: dict[str, dict[str, list[str]]] = {}
    section = None
    for line in page.splitlines():
        m = re.fullmatch(r"## `(\w+)`", line)
        if m:
            section = m.group(1)
            out[section] = {}
            continue
        m = re.fullmatch(r"\| `(\w+)` \| (.+) \|", line)
        if m and section is not None:
            cells = re.split(r"(?<!\\)\|", m.group(2))
            out[section][m.group(1)] = [c.strip() for c in cells]
    return out


def _yaml_comments() -> dict[tuple[str, str], str]:
    """(section, key) → the comment beside the key in the shipped default file."""
    out, section = {}, None
    for line in default_yaml_text().splitlines():
        m = re.match(r"^(\w+):\s*$", line)
        if m:
            section = m.group(1)
        m = re.match(r"^  (\w+):[^#]*#\s*(.*)$", line)
        if m and section:
            out[section, m.group(1)] = m.group(2)
    return out


def test_config_reference_lists_every_field_of_every_section_with_its_default():
    tables = _tables(ref.render())
    cfg = Config.default().to_dict()  # the shipped file, read as a user reads it
    assert set(tables) == set(cfg)
    for section, values in cfg.items():
        assert list(tables[section]) == list(values), section
        for key, value in values.items():
            typ, default, unit, meaning = tables[section][key]
            shown = default.strip("`")
            if value is None:
                assert shown == "null" and "null" in typ, (section, key)
            elif isinstance(value, bool):
                assert shown == str(value).lower(), (section, key)
            elif isinstance(value, float):
                assert float(shown) == value, (section, key)
                assert typ == "float" and unit != "—", (section, key)
            else:
                assert shown == value, (section, key)
                assert typ == "str" or value in typ.replace("`", "").split(" \\| "), (section, key)
            assert len(meaning) > 20, (section, key)


def test_config_reference_units_agree_with_the_default_files_comments():
    tables = _tables(ref.render())
    words = {"metres": "m", "seconds": "s", "degrees/s²": "°/s²", "degrees": "°",
             "resolutions": "× map_resolution"}
    checked = 0
    for (section, key), comment in _yaml_comments().items():
        first = comment.split()[0].rstrip(":;,") if comment else ""
        if first in words:
            assert tables[section][key][2] == words[first], (section, key, comment)
            checked += 1
    assert checked >= 20  # the check reached most numeric keys


def test_config_reference_refuses_an_undocumented_key_and_a_number_without_unit():
    @dataclass(frozen=True)
    class Undocumented:
        """A section.

        Attributes
        ----------
        a : float
            A length, metres [1].
        """

        SECTION: ClassVar[str] = "x"
        a: float = 1.0
        b: float = 2.0

    with pytest.raises(ref.ReferenceError, match=r"Undocumented\.b has no description"):
        ref.rows(Undocumented)

    @dataclass(frozen=True)
    class Unitless:
        """A section.

        Attributes
        ----------
        a, b : float
            A number of apples [1].
        """

        a: float = 1.0
        b: bool = True

    with pytest.raises(ref.ReferenceError, match=r"Unitless\.a: no unit"):
        ref.rows(Unitless)


def test_attribute_docs_splits_a_shared_entry_and_stops_at_the_next_section():
    @dataclass(frozen=True)
    class Shared:
        """A section.

        Attributes
        ----------
        lo, hi : float
            Limits, degrees
            [0, 1].
        name : str
            A name.

        Notes
        -----
        not a key : str
            Not an attribute.
        """

        lo: float = 0.0
        hi: float = 1.0
        name: str = "n"

    docs = ref.attribute_docs(Shared)
    assert docs == {"lo": "Limits, degrees\n[0, 1].", "hi": "Limits, degrees\n[0, 1].",
                    "name": "A name."}
    assert [r["unit"] for r in ref.rows(Shared)] == ["°", "°", "—"]


def test_rst_markup_becomes_markdown_in_a_table_cell():
    md = ref.to_markdown("See :meth:`GlobalElevationMap.occupancy` and :class:`~baywindow.Mapper`"
                         ", ``x | y``:\n\n* one;\n* two.")
    assert md == ("See `GlobalElevationMap.occupancy()` and `Mapper`, `x \\| y`:<br>• one;"
                  "<br>• two.")


def test_mkdocs_hook_adds_the_generated_page():
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")  # the docs extra: mkdocs.yml's plugins must load
    from mkdocs.config import load_config
    from mkdocs.structure.files import Files

    config = load_config(str(ROOT / "mkdocs.yml"))
    assert any(Path(h).name == "config_reference.py" for h in config["hooks"])
    files = config.plugins.on_files(Files([]), config=config)  # the build's own event
    page = files.get_file_from_path(ref.PAGE)
    assert page is not None and page.content_string == ref.render()
    assert not (ROOT / "docs" / ref.PAGE).exists()  # generated, never a file to edit


def _public_modules(package) -> set[str]:
    return {f"{package.__name__}.{m.name}" for m in pkgutil.iter_modules(package.__path__)
            if not m.name.startswith("_")}


def test_api_page_covers_every_public_module_of_io_hw_and_sim_and_every_export():
    import baywindow.hw
    import baywindow.io
    import baywindow.sim

    api = api_modules.expand((ROOT / "docs" / "api.md").read_text(encoding="utf-8"))
    blocks = re.findall(r"^::: ([\w.]+)", api, flags=re.MULTILINE)
    assert len(blocks) == len(set(blocks))  # nothing documented twice
    for package in (baywindow.io, baywindow.hw, baywindow.sim):
        missing = _public_modules(package) - set(blocks)
        assert not missing, f"docs/api.md documents no {sorted(missing)}"
    for name in baywindow.__all__:
        if name != "__version__":
            assert f"baywindow.{name}" in blocks, name


def test_api_module_list_puts_the_named_first_and_refuses_an_unknown_name(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    for name in ("__init__", "b", "a", "_private", "c"):
        (pkg / f"{name}.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    out = api_modules.expand("x\n<!-- modules: pkg c -->\ny", src=tmp_path)
    assert re.findall(r"^::: ([\w.]+)", out, flags=re.MULTILINE) == [
        "pkg.c", "pkg.a", "pkg.b", "pkg.sub"]
    assert out.startswith("x\n::: pkg.c\n    options:\n      heading_level: 3\n\n")
    with pytest.raises(ValueError, match="no module nope"):
        api_modules.expand("<!-- modules: pkg nope -->", src=tmp_path)


def test_api_export_list_adds_only_the_exports_the_page_lacks(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "__init__.py").write_text(
        "from .a import A, B, C\n__all__ = ['A', 'B', 'C', '__version__']\n")
    page = "::: pkg.B\n\n<!-- exports: pkg More names -->\n"
    out = api_modules.expand(page, src=tmp_path)
    assert out == ("::: pkg.B\n\n## More names\n\n"
                   "::: pkg.A\n    options:\n      heading_level: 3\n\n"
                   "::: pkg.C\n    options:\n      heading_level: 3\n")
    complete = "::: pkg.A\n::: pkg.B\n::: pkg.C\n<!-- exports: pkg More names -->\n"
    assert api_modules.expand(complete, src=tmp_path) == "::: pkg.A\n::: pkg.B\n::: pkg.C\n\n"


rst = _load("griffe_rst")


def test_rst_simple_table_and_warning_become_markdown():
    text = ("Layers:\n\n"
            "===== ===== =========\n"
            "layer dtype meaning\n"
            "===== ===== =========\n"
            "``a`` int8  first, and\n"
            "            more of it\n"
            "b     uint8 x | y\n"
            "===== ===== =========\n\n"
            ".. warning::\n"
            "   Set the :attr:`~baywindow.Config.sensor` mount::\n\n"
            "       mount_z: 0.4\n")
    assert rst.rst_to_markdown(text) == (
        "Layers:\n\n"
        "| layer | dtype | meaning |\n"
        "|---|---|---|\n"
        "| `a` | int8 | first, and more of it |\n"
        "| b | uint8 | x \\| y |\n\n"
        "!!! warning\n"
        "    Set the `sensor` mount:\n\n"
        "        mount_z: 0.4\n")


def test_rst_text_without_a_table_is_left_alone():
    text = "A line of === signs\n\n===\nnot a table: one column\n===\n"
    assert rst.rst_to_markdown(text) == text


def test_unit_is_the_unit_word_nearest_the_start():
    assert ref.unit("Seconds between two folds; a robot drives 2 metres meanwhile", float) == "s"
    assert ref.unit("Profile acceleration, **degrees/s²** [180]", float) == "°/s²"
    assert ref.unit("Height, metres; of a sensor 40 seconds old", float) == "m"
    assert ref.unit("mentions metres but is a flag", bool) == "—"
