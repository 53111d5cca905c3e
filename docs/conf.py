"""Sphinx configuration of the auvsampler documentation (Markdown pages through MyST).

Build it strictly, as tests/project/test_docs_build.py does: ``sphinx-build -W -b html docs OUT``.
Nothing is fetched at build time (no intersphinx), so the build works offline.
"""

from auvsampler import __version__

project = "auvsampler"
author = "the auvsampler authors"
copyright = "auvsampler authors, MIT licence"
version = release = __version__

extensions = [
    "myst_parser",  # the pages are Markdown, readable on their own as well
    "sphinxarg.ext",  # the command reference, generated from the real argparse parsers
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "benchmarks"]

# `[text](page.md#a-heading)` links to headings down to this level, checked at build time
myst_heading_anchors = 4
# keep "--option" as two hyphens in option names and help texts
smartquotes = False

# unlabelled code blocks are shell commands and program output, not Python
highlight_language = "text"

html_theme = "alabaster"
html_theme_options = {"page_width": "1240px", "body_max_width": "none"}
html_title = f"auvsampler {release}"
html_static_path: list[str] = []
