"""report.html: the report's summary.md as one self-contained web page, its figures embedded as
data URIs (no file beside it is needed, no network is reached).

The page is built from summary.md itself, so the two always say the same. The Markdown is CommonMark
with GFM's pipe tables (markdown-it-py; raw HTML in it is shown as text, not passed through). On top
of that HTML: a paragraph of figures only (`![caption](file.png)`, one a line) shows each with its
caption under it; every image is embedded; a right aligned column (`---:`) has the class `right`;
each heading has an id, its slug. A table of contents after the title links every section (## heading).
A cross-dataset report (see `datasets`) appends each dataset's summary.md from its subfolder, one
heading level down, its ids prefixed by the dataset's slug, with that folder's figures.
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Any, Sequence

from markdown_it import MarkdownIt
from markdown_it.token import Token

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 2rem auto; max-width: 72rem;
       padding: 0 1rem; color: #1b1b1b; line-height: 1.45; }
h1 { border-bottom: 2px solid #ccc; padding-bottom: .3rem; }
h2 { margin-top: 2.2rem; border-bottom: 1px solid #ddd; }
.table { overflow-x: auto; margin: .8rem 0; }
table { border-collapse: collapse; font-size: .85rem; }
th, td { border: 1px solid #d0d0d0; padding: .25rem .5rem; white-space: nowrap; }
th { background: #f2f2f2; position: sticky; top: 0; }
td.right, th.right { text-align: right; font-variant-numeric: tabular-nums; }
tr:nth-child(even) td { background: #fafafa; }
figure { margin: 1rem 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: .8rem; color: #555; }
nav ul { columns: 2; }
nav.toc { background: #f7f7f7; border: 1px solid #e3e3e3; padding: .3rem 1rem; }
"""


class ReportHtmlError(RuntimeError):
    """A figure that summary.md names is missing."""


def _data_uri(src: str, folder: Path) -> str:
    path = folder / src
    if not path.is_file():
        raise ReportHtmlError(f"summary.md in {folder} names the figure {src}, which is missing")
    mime = "image/svg+xml" if path.suffix == ".svg" else "image/png"
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _image(renderer: Any, tokens: Sequence[Token], idx: int, options: Any, env: dict[str, Any]) -> str:
    """An image embedded from env["folder"]; in a paragraph of figures, with its caption under it."""
    token = tokens[idx]
    alt = html.escape(token.content)
    image = f'<img src="{_data_uri(token.attrGet("src"), env["folder"])}" alt="{alt}">'
    return f"<figure>{image}<figcaption>{alt}</figcaption></figure>" if token.meta.get("figure") else image


MARKDOWN = MarkdownIt("commonmark", {"html": False}).enable("table")
MARKDOWN.add_render_rule("image", _image)
MARKDOWN.add_render_rule("table_open", lambda renderer, tokens, idx, options, env: '<div class="table"><table>\n')
MARKDOWN.add_render_rule("table_close", lambda renderer, tokens, idx, options, env: "</table></div>\n")


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def body(markdown: str, folder: Path, demote: int = 0, prefix: str = "") -> str:
    """The HTML of the report's Markdown, figures read from `folder` and embedded; headings `demote`d
    by that many levels (at most to h6) and their ids prefixed by `prefix`."""
    env = {"folder": folder}
    tokens = MARKDOWN.parse(markdown, env)
    for i, token in enumerate(tokens):
        if token.type in ("heading_open", "heading_close"):
            token.tag = f"h{min(int(token.tag[1:]) + demote, 6)}"
            if token.type == "heading_open":
                token.attrSet("id", prefix + slug(tokens[i + 1].content))
        elif token.type in ("th_open", "td_open") and token.attrGet("style") == "text-align:right":
            token.attrs = {"class": "right"}
        elif token.type == "paragraph_open" and all(c.type in ("image", "softbreak") for c in tokens[i + 1].children):
            token.hidden = tokens[i + 2].hidden = True  # no <p>: the figures stand alone
            for child in tokens[i + 1].children:
                child.meta["figure"] = True
    return MARKDOWN.renderer.render(tokens, MARKDOWN.options, env)


SECTION = re.compile(r'<h2 id="(?P<id>[^"]+)">(?P<text>.*?)</h2>')


def contents(html_body: str) -> str:
    """The table of contents of a page body: a link to each of its ## sections ("" when it has none)."""
    links = [f'<li><a href="#{m["id"]}">{m["text"]}</a></li>' for m in SECTION.finditer(html_body)]
    return f'<nav class="toc"><p>Contents</p><ul>{"".join(links)}</ul></nav>' if links else ""


def page(title: str, parts: Sequence[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            + "\n".join(parts) + "\n</body>\n</html>\n")


def write_html(folder: Path, datasets: Sequence[str] = ()) -> Path:
    """Write `folder`/report.html from its summary.md (and, for a cross-dataset report, each dataset
    subfolder's summary.md); returns the page's path."""
    text = (folder / "summary.md").read_text()
    first = next((line.lstrip("#").strip() for line in text.splitlines() if line.startswith("# ")), "VPR evaluation")
    main = body(text, folder)
    heading = main.find("</h1>") + len("</h1>") if "</h1>" in main else 0
    parts = [main[:heading] + contents(main) + main[heading:]]
    if datasets:
        parts.insert(0, "<nav><p>Datasets:</p><ul>" + "".join(
            f'<li><a href="#{slug(name)}-">{html.escape(name)}</a></li>' for name in datasets) + "</ul></nav>")
        for name in datasets:
            sub = folder / name
            parts.append(f'<section id="{slug(name)}-">'
                         + body((sub / "summary.md").read_text(), sub, demote=1, prefix=f"{slug(name)}-") + "</section>")
    path = folder / "report.html"
    path.write_text(page(first, parts))
    return path
