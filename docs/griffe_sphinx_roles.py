"""Griffe extension for the API pages: Sphinx markup in docstrings as Markdown.

The docstrings use reStructuredText roles (``:func:`run```, ``:class:`~sssph.Result```,
``:math:`\\lambda_m```) and ``.. math::`` blocks, which Markdown would show verbatim.
Cross-references become code spans (the object's short name for a ``~`` target);
``:math:`...``` becomes inline math ``\\(...\\)`` and a ``.. math::`` block display math
``\\[...\\]``, which pymdownx.arithmatex passes to MathJax (mkdocs.yml).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):`([^`]+)`")
_MATH = re.compile(r":math:`([^`]+)`")
_MATH_BLOCK = re.compile(r"\.\. math::[ \t]*(.*?)(?=\n[ \t]*\n|\Z)", re.DOTALL)
_LITERAL = re.compile(r"``([^`]+)``")


def _role(match: re.Match[str]) -> str:
    target = match.group(1)
    if target.startswith("~"):
        target = target[1:].rsplit(".", 1)[-1]
    return f"`{target}`"


def _math_block(match: re.Match[str]) -> str:
    return "\n\\[" + " ".join(match.group(1).split()) + "\\]\n"


def _math(match: re.Match[str]) -> str:
    return "\\(" + match.group(1) + "\\)"


def markdown(text: str) -> str:
    """``text`` with the Sphinx roles as code spans and the math as arithmatex math."""
    text = _MATH_BLOCK.sub(_math_block, text)
    text = _MATH.sub(_math, text)
    text = _ROLE.sub(_role, text)
    return _LITERAL.sub(r"`\1`", text)


class SphinxRoles(griffe.Extension):
    """Rewrite every docstring as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
