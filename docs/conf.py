"""Sphinx configuration: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``.

The pages are Markdown (MyST), readable as plain files on the repository; the API reference is
autodoc + autosummary with numpydoc. The generated reference pages (settings, command line,
rig-file keys) are rewritten from the code before every build (docs/generate_reference.py).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS))
sys.path.insert(0, str(DOCS.parent))
os.environ.setdefault("MPLBACKEND", "Agg")

import generate_reference  # noqa: E402

generate_reference.generate()

project = "highrate"
author = "the highrate maintainers"
copyright = "2026, the highrate maintainers"  # noqa: A001
try:
    from importlib.metadata import version as _version

    release = _version("highrate")
except Exception:  # a checkout that was not installed
    release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "README.md", "**/_template*"]
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"  # numpydoc gives the types from the docstrings
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

html_theme = "alabaster"
html_title = f"highrate {release}"
html_static_path: list[str] = []
