"""The configuration reference, generated from the config classes so that it cannot drift.

Run as an mkdocs hook (``hooks:`` in ``mkdocs.yml``): before every build it adds the page
``config-reference.md`` to the site, rendered from :class:`baywindow.Config`'s sections. Each
key's type and default come from the dataclass field; its meaning and unit from the
``Attributes`` section of the section's numpydoc docstring. A key without a description, or a
number without a unit the generator recognises, fails the build.

``python tools/config_reference.py`` prints the page.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
import types
import typing
from pathlib import Path
from typing import Any, Literal

sys.path.insert(0, str(Path(__file__).resolve().parent))
from griffe_rst import rst_to_markdown  # a sibling script, not a package

PAGE = "config-reference.md"

#: unit words in a key's description and their symbols; the word nearest the description's
#: start names the unit (at one position the longer word wins: degrees/s² over degrees)
UNITS: tuple[tuple[str, str], ...] = (
    (r"degrees/s²", "°/s²"),
    (r"\bdegrees\b", "°"),
    (r"\bradians\b", "rad"),
    (r"\bmetres\b", "m"),
    (r"\bmillimetres\b", "mm"),
    (r"\bseconds\b", "s"),
    (r"\bresolutions\b", "× map_resolution"),
    (r"\bfraction\b", "× π/2"),
)


class ReferenceError(RuntimeError):
    """The config classes cannot be documented: a key lacks a description or a unit."""


def sections() -> list[tuple[str, type]]:
    """The configuration's sections in file order: (YAML section name, dataclass)."""
    from baywindow import Config

    hints = typing.get_type_hints(Config)
    return [(f.name, hints[f.name]) for f in dataclasses.fields(Config)]


def attribute_docs(cls: type) -> dict[str, str]:
    """Key → description from the ``Attributes`` section of a numpydoc class docstring.

    An entry ``a, b : float`` documents both keys with one description.
    """
    doc = inspect.getdoc(cls) or ""
    lines = doc.splitlines()
    try:
        start = next(i for i, line in enumerate(lines)
                     if line.strip() == "Attributes" and i + 1 < len(lines)
                     and set(lines[i + 1].strip()) == {"-"})
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    body: list[str] = []

    def flush() -> None:
        for name in names:
            out[name] = "\n".join(body).strip()

    i = start + 2
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line and not line.startswith(" ") and nxt and set(nxt.strip()) == {"-"}:
            break  # the next section
        if line and not line.startswith(" "):
            flush()
            names = [n.strip() for n in line.split(":", 1)[0].split(",")]
            body = []
        else:
            body.append(line[4:] if line.startswith("    ") else line.strip())
        i += 1
    flush()
    return out


def to_markdown(text: str) -> str:
    """A description in reStructuredText as one line of Markdown for a table cell."""
    text = rst_to_markdown(text)
    parts: list[str] = []
    for line in text.splitlines():
        s = line.strip()
        if not s:
            parts.append("<br>")
        elif s.startswith(("* ", "- ")):
            parts.append("<br>• " + s[2:])
        else:
            parts.append(s)
    out = " ".join(parts)
    out = re.sub(r"(\s*<br>\s*)+", "<br>", out)
    out = re.sub(r"^(<br>)+|(<br>)+$", "", out)
    return out.replace("|", "\\|")


def _members(hint: Any) -> tuple[Any, ...]:
    """The types of a union annotation (``float | None``), or the annotation alone."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def unit(description: str, hint: Any) -> str:
    """The unit of a key, from its description; ``—`` for a key that is not a number.

    A ``float`` (or ``float | None``) key must name its unit; an ``int`` key may.

    Raises
    ------
    ReferenceError
        If a float's description names no unit this module recognises.
    """
    kinds = _members(hint)
    if float not in kinds and int not in kinds:
        return "—"
    found = []
    for pattern, symbol in UNITS:
        m = re.search(pattern, description, flags=re.IGNORECASE)
        if m:
            found.append((m.start(), -len(m.group()), symbol))
    if found:
        return min(found)[2]
    if float not in kinds:
        return "—"
    raise ReferenceError(f"no unit found in the description {description!r}")


def type_name(hint: Any) -> str:
    """A field's annotation as the reference shows it (``None`` is YAML's ``null``)."""
    if typing.get_origin(hint) is Literal:
        return " \\| ".join(f"`{a}`" for a in typing.get_args(hint))
    kinds = _members(hint)
    if len(kinds) > 1:
        return " or ".join("null" if k is type(None) else type_name(k) for k in kinds)
    return getattr(hint, "__name__", str(hint))


def yaml_value(value: Any) -> str:
    """A default as it is written in the YAML file."""
    if value is None:
        return "`null`"
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    return f"`{value}`"


def rows(cls: type) -> list[dict[str, str]]:
    """One dict per key of a section: key, type, default, unit, meaning.

    Raises
    ------
    ReferenceError
        If a key has no description in the class docstring, or a number has no unit.
    """
    docs = attribute_docs(cls)
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name not in docs or not docs[f.name]:
            raise ReferenceError(f"{cls.__name__}.{f.name} has no description under "
                                 "'Attributes' in the class docstring")
        try:
            u = unit(docs[f.name], hints[f.name])
        except ReferenceError as exc:
            raise ReferenceError(f"{cls.__name__}.{f.name}: {exc}") from None
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        out.append({"key": f.name, "type": type_name(hints[f.name]),
                    "default": yaml_value(default), "unit": u,
                    "meaning": to_markdown(docs[f.name])})
    return out


def _summary(cls: type) -> str:
    doc = inspect.getdoc(cls) or ""
    return to_markdown(doc.split("\n\n", 1)[0])


def _extended(cls: type) -> str:
    """The class docstring between the summary and its first section, as Markdown blocks
    (an RST ``.. warning::`` becomes an admonition)."""
    doc = inspect.getdoc(cls) or ""
    parts = doc.split("\n\n", 1)
    if len(parts) < 2:
        return ""
    lines = parts[1].splitlines()
    for i, line in enumerate(lines):
        if line and i + 1 < len(lines) and set(lines[i + 1].strip()) == {"-"}:
            lines = lines[:i]
            break
    return rst_to_markdown("\n".join(lines)).strip()


def render() -> str:
    """The configuration reference page, in Markdown."""
    out = [
        "# Configuration reference",
        "",
        "<!-- Generated at build time by tools/config_reference.py from the config classes "
        "in src/baywindow/config.py; edit their docstrings, not this page. -->",
        "",
        "Every key of the YAML file, section by section, generated from the configuration "
        "classes in `baywindow.config` when the documentation is built. A missing key takes "
        "the default shown here; an unknown key or a bad value raises `ConfigError` naming the "
        "section, the key and the value. `baywindow config --write FILE` writes the commented "
        "default file to edit; `Config.default()` loads it.",
        "",
        "Lengths are metres and times seconds; only the motor's angles are degrees. "
        "Units: m metres, s seconds, ° degrees; `× map_resolution` counts cells of the local "
        "map, `× π/2` is a fraction of a right angle.",
        "",
    ]
    for name, cls in sections():
        out += [f"## `{name}`", "", f"{_summary(cls)} Class: `baywindow.{cls.__name__}`.", ""]
        if _extended(cls):
            out += [_extended(cls), ""]
        out += ["| key | type | default | unit | meaning |", "|---|---|---|---|---|"]
        out += [f"| `{r['key']}` | {r['type']} | {r['default']} | {r['unit']} | {r['meaning']} |"
                for r in rows(cls)]
        out.append("")
    return "\n".join(out)


def on_files(files: Any, config: Any) -> Any:
    """mkdocs hook: add the generated page to the site's files."""
    from mkdocs.structure.files import File

    files.append(File.generated(config, PAGE, content=render()))
    return files


if __name__ == "__main__":
    print(render())
