"""A griffe extension for the API reference: the docstrings' few reStructuredText habits as
Markdown, so that mkdocstrings renders them (the docstrings themselves stay numpydoc/RST).

* ``:class:`~a.B``` / ``:meth:`B.m``` / ``:func:`f``` → a code span (``B``, ``B.m()``, ``f()``);
* ````code```` → ```code```;
* ``.. warning::`` / ``.. note::`` with its indented body → an admonition;
* a paragraph ending in ``::`` before an indented literal block → ending in ``:``.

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


def rst_to_markdown(text: str) -> str:
    """The reStructuredText constructs the docstrings use, as Markdown."""
    text = _ROLE.sub(_role, text)
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    text = re.sub(r"^(\s*)\.\. (warning|note)::\s*$", r"\1!!! \2", text, flags=re.MULTILINE)
    text = re.sub(r"^(\s*)\.\. (warning|note)::\s+(\S.*)$", r"\1!!! \2\n\1    \3", text,
                  flags=re.MULTILINE)
    # a directive's body is indented by three spaces in RST, an admonition's by four
    text = re.sub(r"^(!!! (?:warning|note)\n)((?:   \S.*\n?|\s*\n)+)",
                  lambda m: m.group(1) + re.sub(r"^   (?=\S)", "    ", m.group(2),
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
