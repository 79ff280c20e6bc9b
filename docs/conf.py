"""Sphinx configuration of jaxmoto's documentation (``python -m sphinx -W -b html docs docs/_build``).

The pages are Markdown (MyST); the API reference is autodoc of the objects as imported, so every
signature shown is the code's; numpy-style docstrings are read by napoleon.
"""

import os
import sys

sys.path.insert(0, os.path.abspath(".."))  # the checkout's jaxmoto, not an installed one

# Importing the package for autodoc must not change its behaviour: the library never sets float64
# itself, and nothing here calls into JAX beyond imports.

project = "jaxmoto"
author = "jaxmoto contributors"
copyright = "jaxmoto contributors"

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
root_doc = "index"

# "page.md#a-heading" links between pages, as GitHub renders them.
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

autodoc_member_order = "bysource"
autodoc_typehints = "signature"
napoleon_numpy_docstring = True
napoleon_google_docstring = False

html_theme = "furo"
html_title = "jaxmoto"
