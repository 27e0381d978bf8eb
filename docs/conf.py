"""Sphinx configuration of the dcl_sym site (``make docs``: build/docs/html, warnings as
errors).  The studies are the notebooks of ``notebooks/``, executed at build time by
myst-nb in its cache mode: a rebuild without changes re-executes nothing.  Their size is
the environment's ``DCL_SYM_SMALL`` (``1``: the reduced size the tests use), and each size
has its own cache, since the cache knows a notebook by its code alone."""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import dcl_sym

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))

project = "dcl_sym"
author = "the dcl_sym authors"
copyright = "the dcl_sym authors, MIT licence"  # noqa: A001 - Sphinx's name
release = version = dcl_sym.__version__

extensions = [
    "myst_nb",
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "dcl_data",
    "dcl_refs",
]
# every cross-reference must resolve: a docstring's reference to an object the API
# reference does not show is shown as code by dcl_refs, one to nothing fails the build
nitpicky = True
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
suppress_warnings = ["mystnb.unknown_mime_type"]

# --- MyST: $...$ maths, ::: fences, heading anchors for the guide's cross-links
myst_enable_extensions = ["colon_fence", "dollarmath", "deflist", "substitution"]
myst_heading_anchors = 3

# --- the studies: executed at build time, from the repository root, cached per size
SMALL = os.environ.get("DCL_SYM_SMALL", "0") == "1"
STUDY_SIZE = "reduced" if SMALL else "full"
BUILD = Path(os.environ.get("DCL_SYM_DOCS_BUILD", ROOT / "build" / "docs"))
os.environ["DCL_SYM_SMALL"] = "1" if SMALL else "0"
os.environ["DCL_SYM_ROOT"] = str(ROOT)  # the notebooks' working folder
os.environ.setdefault("DCL_SYM_WORK", str(BUILD / f"work_{STUDY_SIZE}"))
nb_execution_mode = "cache"
nb_execution_cache_path = str(BUILD / f"jupyter_cache_{STUDY_SIZE}")
nb_execution_in_temp = True
nb_execution_timeout = 1800
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
# a text/markdown output (a study's table) is read as MyST, the pages' own Markdown:
# CommonMark, the default, has no tables
nb_render_markdown_format = "myst"
myst_substitutions = {"study_size": STUDY_SIZE}

# --- MathJax 3, served from the site itself (a page reads with no network): its combined
# TeX/MathML -> CHTML component and what that loads on demand, copied once per build folder
MATHJAX = Path(importlib.util.find_spec("mathjax").submodule_search_locations[0]) / (
    "static/mathjax/es5")
MATHJAX_PARTS = ("tex-mml-chtml.js", "input", "output", "a11y", "ui")
mathjax_path = "mathjax/tex-mml-chtml.js"

# --- the API reference: numpydoc sections, members listed where the page asks
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

# --- the theme
html_theme = "pydata_sphinx_theme"
html_title = f"dcl_sym {release}"
html_static_path = ["_static"]
html_css_files = ["dcl.css"]
html_favicon = "_static/favicon.png"  # the figure-eight
# the theme reads its light/dark mode from here (without it, a console error each page)
html_context = {"default_mode": "auto"}
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "footer_start": ["copyright"],
    "footer_end": [],
    "secondary_sidebar_items": ["page-toc"],
}
html_sidebars = {"index": []}


def _copy_mathjax(app, exception):
    target = Path(app.outdir) / "_static" / "mathjax"
    if exception is None and app.builder.format == "html" and not target.is_dir():
        for part in MATHJAX_PARTS:
            source, into = MATHJAX / part, target / part
            if source.is_dir():
                shutil.copytree(source, into)
            else:
                into.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(source, into)


def setup(app):
    app.connect("build-finished", _copy_mathjax)
