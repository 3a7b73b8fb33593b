"""Sphinx configuration of gtp's documentation (``make docs``: offline, warnings are errors).

The scientific-Python convention (numpy, scipy, python-control): pydata-sphinx-theme, numpydoc
docstrings rendered by autodoc/autosummary, and myst-nb for Markdown pages and the tutorial
notebook, which is executed at every build so its outputs are today's code's answers.
"""

from __future__ import annotations

import gtp

project = "gtp"
author = "the gtp developers"
copyright = "2026, the gtp developers"
version = release = gtp.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
    # MathJax shipped inside the package and copied into _static/: the maths renders offline.
    "sphinx-mathjax-offline",
]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
root_doc = "index"
templates_path = ["_templates"]
exclude_patterns = ["_build", "**.ipynb_checkpoints"]

# Offline: no intersphinx inventories (nothing is fetched at build time), and nothing the pages
# load comes from elsewhere (MathJax and the theme's fonts are local files).
html_theme = "pydata_sphinx_theme"
html_title = f"gtp {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
html_static_path: list[str] = []
html_context = {"default_mode": "light"}
html_last_updated_fmt = None

# The API reference: one page per public name, generated from the numpydoc docstrings.
autosummary_generate = True
autodoc_typehints = "none"  # the numpydoc Parameters sections carry the types
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# The tutorial runs at every build (a failing cell fails the build), in docs/, so it reads the
# design files of ../examples/ as a user's checkout has them.
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 300
nb_execution_in_temp = False
nb_execution_allow_errors = False
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
suppress_warnings = ["mystnb.unknown_mime_type"]
