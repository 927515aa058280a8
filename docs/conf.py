"""Sphinx configuration of the uav-attitude-env documentation site.

Build (no network needed): ``python -m sphinx -W -b html docs docs/_build/html``.
The API reference is generated from the docstrings by autosummary, recursively from the
package, so a new module appears without editing these files; the environment tables are
generated from the task definition (``_ext/uav_tables.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import uav_attitude_env  # noqa: E402

project = "uav-attitude-env"
author = "uav-attitude-env contributors"
copyright = "2026, uav-attitude-env contributors"
release = uav_attitude_env.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "uav_tables",
    "uav_docstrings",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store"]
templates_path = ["_templates"]

# ---------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = False
# a module documents what it defines; re-exports (the package's __all__) link there
autodoc_default_options = {"members": True, "show-inheritance": True,
                           "member-order": "bysource", "ignore-module-all": True}
# inherited docstrings of third-party bases (Gymnasium, PettingZoo) are not ours to fix
autodoc_inherit_docstrings = False
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_member_order = "bysource"
autoclass_content = "class"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# type hints name classes Sphinx cannot resolve without intersphinx (no network): they are
# rendered as plain text instead of failing the -W build
nitpicky = False

# ---------------------------------------------------------------- Markdown pages
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# ---------------------------------------------------------------- HTML
html_theme = "furo"
html_title = f"uav-attitude-env {release}"
html_static_path = ["_static"]
# a favicon of our own: browsers ask for one, and a 404 is a console error
html_favicon = "_static/favicon.svg"
html_show_sourcelink = False
