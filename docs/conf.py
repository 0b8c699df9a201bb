"""Sphinx configuration of ringbox's documentation site.

Build (warnings are errors, as in CI):

    python -m sphinx -E -W --keep-going -b html docs docs/_build/html

Sphinx rather than MkDocs because the API reference comes from docstrings written in
reStructuredText (``code``, ``*args``), which autodoc renders as they are, while the existing
Markdown pages (design.md, validation/, reproduction/, performance/, carry.md) are read by
MyST unchanged; Sphinx also checks every cross-reference and toctree, so a broken link or a
page left out fails the build.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

# The working tree's package, so a checkout builds its own docstrings without installing.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

import ringbox  # noqa: E402

project = "ringbox"
author = "the ringbox developers"
copyright = "the ringbox developers"
release = version = ringbox.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# carried/ holds run files only; _build is the output
exclude_patterns = ["_build", "carried", "Thumbs.db", ".DS_Store"]

# Links like design.md#5-the-map: GitHub's heading anchors, which MyST then resolves.
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
# Signatures are read as written; the annotations name types imported only for type checking.
autodoc_typehints = "signature"
autodoc_preserve_defaults = True

html_theme = "furo"
html_title = f"ringbox {release}"
html_static_path: list[str] = []


# --- docstrings as the code writes them ------------------------------------------------------
# The docstrings are plain text with reStructuredText's ``literals`` and the habits of Markdown:
# |x| for a modulus and "- " lists that follow their paragraph without a blank line. To
# docutils the first is a substitution and the second an indentation error; both are made
# reStructuredText here, so docstrings need no Sphinx-only markup and -W still catches real
# breakage.

_QUOTED = re.compile(r"(``.+?``|`[^`]+`)")
_BULLET = re.compile(r"^(\s*)[-*] \S")


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def _escape_bars(line: str) -> str:
    """|x| outside quoted spans becomes a literal bar, not a substitution reference."""
    parts = _QUOTED.split(line)
    return "".join(p if i % 2 else p.replace("|", r"\|") for i, p in enumerate(parts))


def rst_docstring(lines: list[str]) -> list[str]:
    """The docstring's lines with bars escaped (outside literal blocks) and a blank line before
    and after each bullet list that touches a paragraph."""
    out: list[str] = []
    literal_indent = None  # indent of the line that opened a literal block (``::``)
    list_indent = None  # indent of the bullets of the list under way
    for line in lines:
        blank = not line.strip()
        if literal_indent is not None and not blank and _indent(line) <= literal_indent:
            literal_indent = None
        if literal_indent is not None:
            out.append(line)
            continue
        bullet = _BULLET.match(line)
        if list_indent is not None and not blank:
            if bullet and len(bullet.group(1)) == list_indent:
                pass  # the next item
            elif _indent(line) > list_indent:
                pass  # an item's continuation
            else:
                list_indent = None
                if out and out[-1].strip():
                    out.append("")  # the paragraph after the list
        if bullet and list_indent is None:
            list_indent = len(bullet.group(1))
            if out and out[-1].strip():
                out.append("")  # the list after its paragraph
        if blank and list_indent is not None:
            list_indent = None
        out.append(_escape_bars(line))
        if line.rstrip().endswith("::"):
            literal_indent = _indent(line)
    return out


def _process_docstring(app, what, name, obj, options, lines):
    lines[:] = rst_docstring(lines)


def setup(app):
    app.connect("autodoc-process-docstring", _process_docstring)
