"""Sphinx configuration of the ballbeam-cpp documentation (built by tools/docs.sh).

The site documents the installed package (tools/setup.sh installs it into .venv): the API
reference reads its docstrings, the CLI reference its argument parser, and the gallery's
examples (docs/examples) run against it when the site is built.
"""

from __future__ import annotations

import sys
from pathlib import Path

import ballbeam_cpp

# The helpers of this build (the gallery's image scraper, the CLI reference's parser).
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "ballbeam-cpp"
author = "the ballbeam-cpp authors"
copyright = "the ballbeam-cpp authors"
release = ballbeam_cpp.__version__
version = release

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx_gallery.gen_gallery",
    "sphinxarg.ext",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = [
    "_build",
    # The examples' sources: sphinx-gallery turns them into the pages of gallery/.
    "examples",
    "gallery/*.ipynb",
    "gallery/*.py",
    "gallery/*.zip",
]

# -- MyST: the design notes and the changelog are read as they are -----------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3
# Links to repository files outside docs/ (sources, tests, tools) are plain text to Sphinx.
suppress_warnings = ["myst.xref_missing"]

# -- API reference --------------------------------------------------------------------------
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"  # the numpydoc sections give the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False


# -- gallery --------------------------------------------------------------------------------

sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "ballbeam_docs.ExampleOrder",
    "image_scrapers": ("ballbeam_docs.png_scraper",),
    "download_all_examples": False,
    "write_computation_times": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
}

# -- HTML -----------------------------------------------------------------------------------
html_theme = "furo"
html_title = f"ballbeam-cpp {release}"
html_static_path: list[str] = []
