"""report.html: the report's summary.md as one self-contained web page, its figures embedded as
data URIs (no file beside it is needed, no network is reached).

The page is built from summary.md itself, so the two always say the same. The Markdown is the
subset the report writes: headings (#, ##, ###), paragraphs, pipe tables (a `---:` column is right
aligned), a figure alone on a line (`![caption](file.png)`, the caption shown under it), **bold**, `code`
and backslash escapes. A table of contents after the title links every section (## heading).
A cross-dataset report (see `datasets`) appends each dataset's summary.md from its subfolder, one
heading level down, with that folder's figures.
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path
from typing import Sequence

IMAGE = re.compile(r"^!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)$")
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


def _inline(text: str) -> str:
    """Escape HTML, then **bold**, `code` and backslash escapes of the report's Markdown."""
    escapes: list[str] = []

    def keep(match: re.Match) -> str:
        escapes.append(match.group(1))
        return f"\x00{len(escapes) - 1}\x00"

    text = re.sub(r"\\([\\`*_\[\]()#|!])", keep, text)
    text = html.escape(text, quote=False)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
    return re.sub("\x00(\\d+)\x00", lambda m: html.escape(escapes[int(m.group(1))]), text)


def _cells(line: str) -> list[str]:
    """The cells of a pipe-table row (a pipe escaped as \\| stays in its cell)."""
    inner = line.strip()[1:-1] if line.strip().endswith("|") else line.strip()[1:]
    return [c.strip().replace("\x01", "\\|") for c in inner.replace("\\|", "\x01").split("|")]


def _table(lines: list[str]) -> str:
    head = _cells(lines[0])
    aligns = ["right" if c.endswith(":") else "" for c in _cells(lines[1])] if len(lines) > 1 else []
    aligns += [""] * (len(head) - len(aligns))

    def row(cells: list[str], tag: str) -> str:
        return "<tr>" + "".join(f'<{tag}{" class=right" if a else ""}>{_inline(c)}</{tag}>'
                                for c, a in zip(cells, aligns)) + "</tr>"

    body = "".join(row(_cells(line), "td") for line in lines[2:])
    return f'<div class="table"><table><thead>{row(head, "th")}</thead><tbody>{body}</tbody></table></div>'


def _figure(alt: str, src: str, folder: Path) -> str:
    path = folder / src
    if not path.is_file():
        raise ReportHtmlError(f"summary.md in {folder} names the figure {src}, which is missing")
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    mime = "image/svg+xml" if path.suffix == ".svg" else "image/png"
    return (f'<figure><img src="data:{mime};base64,{data}" alt="{html.escape(alt)}">'
            f"<figcaption>{html.escape(alt)}</figcaption></figure>")


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


def body(markdown: str, folder: Path, demote: int = 0, prefix: str = "") -> str:
    """The HTML of the report's Markdown, figures read from `folder` and embedded; headings `demote`d
    by that many levels and their ids prefixed by `prefix`."""
    out: list[str] = []
    paragraph: list[str] = []
    lines = markdown.splitlines()

    def flush() -> None:
        if paragraph:
            out.append(f"<p>{_inline(' '.join(paragraph))}</p>")
            paragraph.clear()

    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        if not line.strip():
            flush()
        elif line.startswith("#"):
            flush()
            level = min(len(line) - len(line.lstrip("#")) + demote, 6)
            text = line.lstrip("#").strip()
            out.append(f'<h{level} id="{prefix}{slug(text)}">{_inline(text)}</h{level}>')
        elif line.startswith("|"):
            flush()
            table = []
            while i < len(lines) and lines[i].startswith("|"):
                table.append(lines[i])
                i += 1
            out.append(_table(table))
            continue
        elif IMAGE.match(line.strip()):
            flush()
            match = IMAGE.match(line.strip())
            out.append(_figure(match["alt"], match["src"], folder))
        else:
            paragraph.append(line.strip())
        i += 1
    flush()
    return "\n".join(out)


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
