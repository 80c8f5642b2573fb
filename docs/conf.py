"""Sphinx configuration of vfsensor's documentation (``make docs`` builds it into docs/_build/html)."""

from __future__ import annotations

import os
import sys
from importlib.metadata import version as _version
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))  # the package from this tree, installed or not
os.environ.setdefault("MUJOCO_GL", "egl")

project = "vfsensor"
author = "vfsensor contributors"
copyright = "vfsensor contributors, BSD-3-Clause"
release = _version("vfsensor")
version = ".".join(release.split(".")[:2])

extensions = [
    "myst_parser",  # the pages are Markdown
    "sphinx.ext.autodoc",  # the API reference from the docstrings
    "sphinx.ext.napoleon",  # Google-style Args / Returns sections
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"

myst_heading_anchors = 3  # links to a section by its title's slug, as on GitHub

autodoc_member_order = "bysource"
autodoc_typehints = "description"  # the types beside each argument's text, not in the signature
autodoc_default_options = {"members": True, "show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True  # a class's Attributes section as fields: its properties keep their own entries

html_theme = "alabaster"
html_title = f"vfsensor {release}"
html_theme_options = {"description": "a virtual force sensor for robot arms", "page_width": "1100px",
                      "sidebar_width": "230px"}


def _plain_text(line: str) -> str:
    """One docstring line as reST.

    The docstrings are written as plain text: a ``|`` (a norm or an absolute value, |r|) is
    text, not a substitution, and a literal followed by a subscript (the threshold_j of a
    literal threshold) ends where it should.
    """
    parts = line.split("``")
    if len(parts) % 2 == 0:  # an unclosed literal: leave the line as written
        return line
    out = []
    for i, part in enumerate(parts):
        if i % 2 == 0:  # outside the literals
            part = part.replace("|", "\\|")
            if i > 0 and (part[:1].isalnum() or part[:1] == "_"):
                part = "\\ " + part
        out.append(part)
    return "``".join(out)


def _process_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]) -> None:
    lines[:] = [_plain_text(line) for line in lines]


def setup(app: Any) -> None:
    app.connect("autodoc-process-docstring", _process_docstring)
