"""Griffe extension for the API pages: Sphinx markup in docstrings as Markdown.

The docstrings use reStructuredText roles (``:func:`run```, ``:class:`~sssph.Result```,
``:math:`\\lambda_m```) and ``.. math::`` blocks, which Markdown would show verbatim.
They become code spans (the object's short name for a ``~`` target); a ``.. math::``
block becomes one code span on its own line.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const|math):`([^`]+)`")
_MATH_BLOCK = re.compile(r"\.\. math::[ \t]*(.*?)(?=\n[ \t]*\n|\Z)", re.DOTALL)
_LITERAL = re.compile(r"``([^`]+)``")


def _role(match: re.Match[str]) -> str:
    target = match.group(1)
    if target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}`"


def _math_block(match: re.Match[str]) -> str:
    return "`" + " ".join(match.group(1).split()) + "`"


def markdown(text: str) -> str:
    """``text`` with the Sphinx roles and math blocks as Markdown code spans."""
    text = _MATH_BLOCK.sub(_math_block, text)
    text = _ROLE.sub(_role, text)
    return _LITERAL.sub(r"`\1`", text)


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
