"""An FMU's documentation/index.html: its readme (fmus/<name>/readme.md) as HTML.

FMI 2.0 names documentation/index.html as the entry point of an FMU's documentation (the
cross-check report shows whether an FMU has one).  The readme is rendered with Python-Markdown
(its ``tables`` extension for the variable table); the page has no style sheet, script or
link outside itself, and nothing of the build machine.  The documentation is not part of
the FMU's GUID: editing a readme changes this page only, never modelDescription.xml.

The readme is a build input (an edit rebuilds the FMU); the renderer's version is not, since
learning it means importing Python-Markdown or reading the installed packages' metadata (0.05
to 0.15 s here) on every up-to-date check of ``wallmo run``: after an upgrade that changes its
markup, ``wallmo build --force`` renews the pages.
"""
from __future__ import annotations

import html
from pathlib import Path

#: Where the page goes in the FMU.
INDEX_HTML = "documentation/index.html"
#: Python-Markdown's extensions used: the variable table, and code blocks between fences.
EXTENSIONS = ("tables", "fenced_code")


def index_html(model: str, readme: str) -> bytes:
    """documentation/index.html of ``model``: the markdown text ``readme`` as a complete UTF-8
    HTML page titled with the model's name."""
    import markdown         # only when an FMU is built, never on a run's path

    body = markdown.markdown(readme, extensions=list(EXTENSIONS), output_format="html")
    return (f'<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
            f"<title>{html.escape(model)}</title>\n</head>\n<body>\n{body}\n</body>\n</html>\n").encode("utf-8")


def documentation_entries(model: str, readme: Path) -> dict[str, bytes]:
    """The FMU entries of ``model``'s documentation (zip name -> bytes) from its readme file."""
    return {INDEX_HTML: index_html(model, readme.read_text(encoding="utf-8"))}
