"""The API reference's module list, filled in at build time so that a new module appears by
itself.

An mkdocs hook (``hooks:`` in ``mkdocs.yml``). In a page, a line

    <!-- modules: baywindow.sim scene simulator -->

becomes one ``::: baywindow.sim.<name>`` block per public module of the package (a name not
starting with ``_``): those named after the package first, in that order, then the others in
alphabetical order. The modules are found in the source tree (``src/``) that mkdocstrings
documents.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

SRC = Path(__file__).resolve().parents[1] / "src"
MARKER = re.compile(r"^<!-- modules: ([\w.]+)((?: [\w]+)*) -->$", flags=re.MULTILINE)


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

    return MARKER.sub(blocks, markdown)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """mkdocs hook: expand the module lists before mkdocstrings renders the page."""
    return expand(markdown)
