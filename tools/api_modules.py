"""The API reference's module and export lists, filled in at build time so that a new module
or a new export appears by itself.

An mkdocs hook (``hooks:`` in ``mkdocs.yml``). In a page, a line

    <!-- modules: baywindow.sim scene simulator -->

becomes one ``::: baywindow.sim.<name>`` block per public module of the package (a name not
starting with ``_``): those named after the package first, in that order, then the others in
alphabetical order. A line

    <!-- exports: baywindow More exports -->

becomes a section of that title with one ``::: baywindow.<name>`` block for each name of the
package's ``__all__`` that the page does not document yet (nothing when it documents them
all). Modules and ``__all__`` are read from the source tree (``src/``) that mkdocstrings
documents, without importing it.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

SRC = Path(__file__).resolve().parents[1] / "src"
MARKER = re.compile(r"^<!-- modules: ([\w.]+)((?: [\w]+)*) -->$", flags=re.MULTILINE)
EXPORTS = re.compile(r"^<!-- exports: ([\w.]+) (.+?) -->$", flags=re.MULTILINE)


def exports(package: str, src: Path = SRC) -> list[str]:
    """The names in ``package``'s ``__all__``, in order, read from its ``__init__.py``."""
    init = src.joinpath(*package.split("."), "__init__.py")
    for node in ast.parse(init.read_text(encoding="utf-8")).body:
        if (isinstance(node, ast.Assign)
                and any(isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets)):
            return [str(v) for v in ast.literal_eval(node.value)]
    raise ValueError(f"{init} has no __all__")


def public_modules(package: str, src: Path = SRC) -> list[str]:
    """The public modules and subpackages of ``package`` (dotted), found as files under
    ``src``, by name."""
    folder = src.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise FileNotFoundError(f"{package}: no package at {folder}")
    names = {p.stem for p in folder.glob("*.py")} | {
        p.parent.name for p in folder.glob("*/__init__.py")}
    return sorted(n for n in names if not n.startswith("_"))


def expand(markdown: str, src: Path = SRC) -> str:
    """Each ``<!-- modules: package first second -->`` line as ``:::`` blocks."""

    def blocks(m: re.Match[str]) -> str:
        package, first = m.group(1), m.group(2).split()
        found = public_modules(package, src)
        missing = [n for n in first if n not in found]
        if missing:
            raise ValueError(f"<!-- modules: {package} … -->: no module {', '.join(missing)}")
        order = first + [n for n in found if n not in first]
        return "\n\n".join(f"::: {package}.{n}\n    options:\n      heading_level: 3"
                           for n in order)

    markdown = MARKER.sub(blocks, markdown)

    def rest(m: re.Match[str]) -> str:
        package, title = m.group(1), m.group(2)
        documented = set(re.findall(r"^::: ([\w.]+)", markdown, flags=re.MULTILINE))
        names = [n for n in exports(package, src)
                 if not n.startswith("__") and f"{package}.{n}" not in documented]
        if not names:
            return ""
        return f"## {title}\n\n" + "\n\n".join(
            f"::: {package}.{n}\n    options:\n      heading_level: 3" for n in names)

    return EXPORTS.sub(rest, markdown)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """mkdocs hook: expand the module lists before mkdocstrings renders the page."""
    return expand(markdown)
