"""report.html: summary.md as one self-contained page (figures as data URIs), checked by converting
known Markdown and by rendering a real report in headless Chromium (Debian's `chromium`), where
every figure must decode and every table appear."""
from __future__ import annotations

import html
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from conftest import REPO
from helpers.ballot_bags import write_ballots
from vpr_voter.evaluation import figures
from vpr_voter.evaluation.cli import main as evaluate_main
from vpr_voter.evaluation.html import ReportHtmlError, body, write_html

BALLOTS = REPO / "bags" / "corridor_ballots"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# As root in a container, and with no network: no sandbox, no GPU, no background connections (see
# the machine notes); a fresh profile each run.
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync")
PROBE = """<script>window.addEventListener('load', () => {
  const images = [...document.images];
  document.body.setAttribute('data-figures', images.filter(i => i.complete && i.naturalWidth > 0).length + '/' + images.length);
  document.body.setAttribute('data-tables', document.querySelectorAll('table').length);
});</script>"""
PNG = bytes.fromhex("89504e470d0a1a0a0000000d4948445200000001000000010806000000"
                    "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082")


def test_markdown_tables_headings_figures_and_escapes(tmp_path):
    (tmp_path / "fig_k5.png").write_bytes(PNG)
    page = body("# Title <x>\n\nSome **bold** and \\* stars.\n\n| a | n |\n| --- | ---: |\n| <b> | 1.5 |\n\n"
                "![A caption](fig_k5.png)\n![Another](fig_k5.png)\n", tmp_path, demote=1, prefix="d-")
    page = re.sub(r">\s+<", "><", page)  # the layout between tags aside
    assert '<h2 id="d-title-x">Title &lt;x&gt;</h2>' in page
    assert "<p>Some <strong>bold</strong> and * stars.</p>" in page
    assert '<div class="table"><table><thead><tr><th>a</th><th class="right">n</th></tr></thead>' in page
    assert '<tbody><tr><td>&lt;b&gt;</td><td class="right">1.5</td></tr></tbody></table></div>' in page
    figure = r'<figure><img src="data:image/png;base64,[A-Za-z0-9+/=]+" alt="{0}"><figcaption>{0}</figcaption></figure>'
    assert re.search(figure.format("A caption") + figure.format("Another"), page)  # one line each, no <p> around
    with pytest.raises(ReportHtmlError, match="missing.png"):
        body("![x](missing.png)\n", tmp_path)


def test_markdown_lists_are_lists_and_raw_html_is_text(tmp_path):
    page = re.sub(r">\s+<", "><", body("Bags read in part:\n\n- a.bag: 3 of 5\n- b.bag: 1 of 2\n\n<script>x</script>\n",
                                       tmp_path))
    assert "<ul><li>a.bag: 3 of 5</li><li>b.bag: 1 of 2</li></ul>" in page  # the damaged-input section's lists
    assert "<script>" not in page and "&lt;script&gt;x&lt;/script&gt;" in page


def rendered(page: Path, tmp_path: Path) -> str:
    """The <body> tag of `page` after Chromium loaded it, with the probe's counts of figures and tables."""
    probe = tmp_path / "probe.html"
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    done = subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                           "--virtual-time-budget=10000", "--dump-dom", probe.as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    found = re.search(r"<body[^>]*>", done.stdout)
    assert found, done.stdout[:500]
    return found.group(0)


def self_contained(page: Path) -> str:
    text = page.read_text()
    assert not re.search(r"""(src|href)=["']?(https?:|//|file:)""", text), "the page reaches outside itself"
    assert not re.search(r"""src=["'](?!data:)""", text), "a figure is not embedded"
    return text


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install -y chromium)")
def test_report_html_renders_every_figure_in_headless_chromium(tmp_path):
    out = tmp_path / "report"
    assert evaluate_main([str(BALLOTS), "--top-k", "1,5", "--out", str(out), "--quiet"]) == 0
    text = self_contained(out / "report.html")
    assert text.count("<img ") == 8  # radar, PR, recall@N and McNemar at each K
    for k in (1, 5):
        for kind in ("radar", "pr", "recall", "mcnemar"):
            assert f'<figcaption>{html.escape(figures.caption(f"{kind}_k{k}.png"))}</figcaption>' in text, (kind, k)
    assert text.count("<figcaption>") == 8 and text.count("Read: ") >= 8  # what it shows, and how to read it
    toc = re.search(r'<nav class="toc">(.*?)</nav>', text).group(1)
    assert re.findall(r'href="#([^"]+)"', toc) == re.findall(r'<h2 id="([^"]+)"', text) == ["k-1", "k-5"]
    (tmp_path / "elsewhere").mkdir()
    moved = shutil.copy(out / "report.html", tmp_path / "elsewhere" / "report.html")  # needs no file beside it
    tag = rendered(Path(moved), tmp_path)
    assert 'data-figures="8/8"' in tag
    tables = int(re.search(r'data-tables="(\d+)"', tag).group(1))
    assert tables == 2 * 3  # per K: rules, techniques, McNemar


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install -y chromium)")
def test_cross_dataset_report_html_holds_every_dataset(tmp_path):
    write_ballots(tmp_path / "toy", 12)
    out = tmp_path / "report"
    assert evaluate_main([str(BALLOTS), str(tmp_path / "toy"), "--top-k", "2", "--out", str(out), "--quiet"]) == 0
    text = self_contained(out / "report.html")
    assert 'id="corridor-' in text and 'id="toy-' in text
    tag = rendered(out / "report.html", tmp_path)
    assert 'data-figures="9/9"' in tag  # the cross-dataset figure and 4 per dataset


def test_write_html_refuses_a_summary_naming_a_missing_figure(tmp_path):
    (tmp_path / "summary.md").write_text("# r\n\n![gone](radar_k5.png)\n")
    with pytest.raises(ReportHtmlError):
        write_html(tmp_path)
