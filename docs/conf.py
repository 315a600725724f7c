"""Sphinx configuration of the cbopt documentation.

Build: ``sphinx-build -W --keep-going -b html docs docs/_build/html``. Two local
extensions generate pages from the code at build time (into the untracked
``docs/api/generated`` and ``docs/_generated``): the API reference of every public
module and the study-file tables (tasks, parameters, metrics, plots, sweeps).
The gallery scripts in ``docs/examples`` are executed by sphinx-gallery.
"""

import importlib.metadata
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "cbopt"
author = "the cbopt authors"
copyright = "the cbopt authors"
release = importlib.metadata.version("cbopt")
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "cbopt_apidoc",
    "cbopt_studydoc",
    "cbopt_refcheck",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated", "**/GALLERY_HEADER.rst"]
templates_path = ["_templates"]
default_role = "autolink"  # `name` in docstrings links when it can, else reads as code

# -- equations numbered within each numbered part (Theory: 2.1, 2.2, ...)
numfig = True
math_numfig = True
numfig_secnum_depth = 1
math_eqref_format = "({number})"

# -- MyST: Markdown pages with LaTeX maths and stable heading anchors
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "attrs_inline"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# -- autodoc / autosummary / numpydoc
autosummary_generate = False  # the API pages are written by cbopt_apidoc
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc shows the documented types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_validation_checks: set[str] = set()  # style is ruff's and review's; warnings stay real

# -- sphinx-gallery: every example runs at build time, in a temporary folder
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "min_reported_time": 0,
    "capture_repr": (),
}

# -- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"cbopt {release}"
html_static_path = ["_static"]
html_css_files = ["cbopt.css"]
html_theme_options = {
    "navbar_end": ["theme-switcher", "navbar-icon-links"],
    "header_links_before_dropdown": 6,
    "secondary_sidebar_items": ["page-toc"],
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
}
SINGLE_PAGES = ("index", "getting-started", "studies/reference", "changelog", "citing")
html_sidebars = {page: [] for page in SINGLE_PAGES}  # no section navigation to show
html_show_sourcelink = False
