"""A griffe extension for the API reference: the docstrings' few reStructuredText habits as
Markdown, so that mkdocstrings renders them (the docstrings themselves stay numpydoc/RST).

* ``:class:`~a.B``` / ``:meth:`B.m``` / ``:func:`f``` → a code span (``B``, ``B.m()``, ``f()``);
* ````code```` → ```code```;
* ``.. warning::`` / ``.. note::`` with its indented body → an admonition;
* a paragraph ending in ``::`` before an indented literal block → ending in ``:``;
* an RST simple table (``====`` borders, a header row, rows whose first cell may continue on
  the next lines) → a Markdown table.

Loaded by ``mkdocs.yml`` (``plugins.mkdocstrings.handlers.python.options.extensions``).
"""

from __future__ import annotations

import re
from typing import Any

try:
    import griffe
except ImportError:  # pragma: no cover - without the docs extra only rst_to_markdown is used
    griffe = None

_ROLE = re.compile(r":(?:py:)?(class|meth|func|mod|attr|data|exc|obj):`([^`]+)`")


def _role(match: re.Match[str]) -> str:
    role, target = match.group(1), match.group(2)
    if target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}()`" if role in ("meth", "func") else f"`{target}`"


_BORDER = re.compile(r"^( *)=+(?: +=+)+ *$")


def _cells(line: str, starts: list[int]) -> list[str]:
    """A table line cut at the columns' start positions."""
    ends = [*starts[1:], max(len(line), starts[-1])]
    return [line[a:b].strip() for a, b in zip(starts, ends, strict=True)]


def _simple_tables(text: str) -> str:
    """Each RST simple table (border, header, border, rows, border) as a Markdown table."""
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = _BORDER.match(lines[i])
        border = lines[i].rstrip()
        ends = [j for j in range(i + 3, len(lines)) if lines[j].rstrip() == border]
        if not m or i + 2 >= len(lines) or lines[i + 2].rstrip() != border or not ends:
            out.append(lines[i])
            i += 1
            continue
        close = ends[0]
        starts = [a.start() for a in re.finditer(r"=+", border)]
        header = _cells(lines[i + 1], starts)
        rows: list[list[str]] = []
        for line in lines[i + 3:close]:
            if not line.strip():
                continue
            row = _cells(line, starts)
            if row[0] or not rows:
                rows.append(row)
            else:  # a continuation line: its text belongs to the row above
                rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], row, strict=True)]
        indent = m.group(1)
        out.append(indent + "| " + " | ".join(header) + " |")
        out.append(indent + "|" + "---|" * len(header))
        out += [indent + "| " + " | ".join(c.replace("|", "\\|") for c in r) + " |"
                for r in rows]
        i = close + 1
    return "\n".join(out)


def rst_to_markdown(text: str) -> str:
    """The reStructuredText constructs the docstrings use, as Markdown."""
    text = _simple_tables(text)
    text = _ROLE.sub(_role, text)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    text = re.sub(r"^(\s*)\.\. (warning|note)::\s*$", r"\1!!! \2", text, flags=re.MULTILINE)
    text = re.sub(r"^(\s*)\.\. (warning|note)::\s+(\S.*)$", r"\1!!! \2\n\1    \3", text,
                  flags=re.MULTILINE)
    # a directive's body is indented by three spaces in RST, an admonition's by four
    text = re.sub(r"^(!!! (?:warning|note)\n)((?:   .*\S.*\n?|[ \t]*\n)+)",
                  lambda m: m.group(1) + re.sub(r"^   ", "    ", m.group(2),
                                                flags=re.MULTILINE),
                  text, flags=re.MULTILINE)
    text = re.sub(r"(\S)::\n", r"\1:\n", text)
    return text


if griffe is not None:

    class RstToMarkdown(griffe.Extension):
        """Rewrite every docstring with :func:`rst_to_markdown` as griffe loads it."""

        def on_instance(self, *, obj: Any, **kwargs: Any) -> None:
            if obj.docstring is not None:
                obj.docstring.value = rst_to_markdown(obj.docstring.value)
