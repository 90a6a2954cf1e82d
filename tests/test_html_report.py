"""``lanekeep report``'s files, and report.html: self-contained (nothing fetched when it opens), and checked in headless
Chromium (Debian's package): it loads with no console message, every figure renders,
and the controller filter hides the other controllers' rows.

Chromium missing: the browser tests skip on a developer's machine and FAIL under CI
(``CI=true``; ``.ci/run`` installs it).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from lanekeep.study.browser_check import chromium_path, console_lines, open_page
from lanekeep.study.report import report

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = ROOT / "docs" / "campaign" / "paper_runs"
FIGURE_IDS = ("left-lane-by-factor", "peak-by-factor", "violation-by-factor", "runs")
#: a reference to anything outside the page: a src/href/url() to a scheme or a host
EXTERNAL = re.compile(r"""<(?:script|link|img|iframe|source|embed)\b[^>]*\b(?:src|href)\s*=\s*["']?"""
                      r"""\s*(?:[a-z][a-z0-9+.-]*:|//)(?!image/png;base64)""", re.I)


@pytest.fixture(scope="module")
def page(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html") / "report"
    report(CAMPAIGN, out)
    return out / "report.html"


@pytest.mark.slow                       # a report built, or Chromium started
def test_report_html_is_self_contained(page):
    text = page.read_text(encoding="utf-8")
    assert EXTERNAL.search(text) is None, EXTERNAL.search(text).group(0)
    assert not re.search(r"<(?:script|link)\b[^>]*\b(?:src|href)=", text), "no file linked"
    assert "Plotly.newPlot" in text and len(text) > 3_000_000     # plotly.js inlined
    for fid in FIGURE_IDS:
        assert f'id="{fid}"' in text
    # the worst runs, each with the command that replays it
    assert len(re.findall(r"lanekeep replay \S+ \d+", text)) == 20


@pytest.mark.slow                       # a report built, or Chromium started
def test_report_writes_the_figures_it_names(page):
    text = (page.parent / "report.md").read_text()
    for name in ("left_lane_by_factor.png", "peak_e_y_by_factor.png", "violation_by_factor.png",
                 "distributions.png"):
        assert f"]({name})" in text and (page.parent / name).stat().st_size > 10_000
    assert "peak \\|e_y\\| > 1.85 m" in text          # the criterion, escaped in the table
    assert "(report.html)" in text


def test_the_pattern_catches_a_cdn_script():
    assert EXTERNAL.search('<script src="https://cdn.plot.ly/plotly.min.js"></script>')
    assert EXTERNAL.search("<link rel=stylesheet href=//example.org/a.css>")
    assert not EXTERNAL.search('<img src="data:image/png;base64,AAAA">')


def chromium() -> str:
    """Chromium's path; skipped when missing, except under CI, where that fails."""
    path = chromium_path()
    if path is None:
        if os.environ.get("CI") == "true":
            pytest.fail("chromium is missing (CI installs it in .ci/run)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path


def load(url: str, *extra: str) -> tuple[str, str, float]:
    """Open ``url`` in headless Chromium, offline: ``(dumped DOM, log, seconds)``."""
    chromium()
    return open_page(url, *extra)


@pytest.mark.slow                       # a report built, or Chromium started
def test_chromium_reports_a_console_error(tmp_path):
    """The check below can fail: a page with an error is caught."""
    bad = tmp_path / "bad.html"
    bad.write_text("<html><body><script>console.error('x'); nope();</script></body></html>")
    _, log, _ = load(bad.as_uri(), "--dump-dom")
    assert any("Uncaught ReferenceError" in ln for ln in console_lines(log))


@pytest.mark.slow
def test_report_html_renders_in_chromium(page, tmp_path):
    dom, log, took = load(page.as_uri(), "--dump-dom")
    assert console_lines(log) == [], console_lines(log)
    for fid in FIGURE_IDS:
        m = re.search(rf'<div id="{fid}"[^>]*class="[^"]*js-plotly-plot', dom)
        assert m, f"figure {fid} did not render"
    assert dom.count('class="main-svg"') >= 2 * len(FIGURE_IDS)
    assert len(re.findall(r'class="trace scatter', dom)) >= 4 * 8 * 3 + 4
    assert re.search(r'data-rendered-ms="\d+"', dom)
    shot = tmp_path / "shot.png"
    load(page.as_uri(), f"--screenshot={shot}")
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 50_000
    assert took < 120


@pytest.mark.slow
def test_controller_filter_hides_the_other_rows(page):
    dom, log, _ = load(page.as_uri() + "#controller=pd", "--dump-dom")
    assert console_lines(log) == []
    rows = re.findall(r'<tr data-controller="([^"]+)"( style="display: none;")?', dom)
    shown = {c for c, hidden in rows if not hidden}
    assert shown == {"pd"} and {c for c, _ in rows} >= {"preview", "pd_barrier"}


@pytest.mark.slow
def test_paper_writes_a_report_html_that_renders(tmp_path):
    from lanekeep import cli

    assert cli.main(["paper", "--out", str(tmp_path)]) == 0
    page = tmp_path / "report.html"
    text = page.read_text(encoding="utf-8")
    assert EXTERNAL.search(text) is None
    assert len(re.findall(r'<img alt="Fig. [346]"[^>]* src="data:image/png;base64,', text)) == 3
    assert "Fig. 6: PD + barrier, min h" in text                  # summary.md's table
    dom, log, _ = load(page.as_uri(), "--dump-dom")
    assert console_lines(log) == []
    assert re.search(r'<div id="fig6"[^>]*class="[^"]*js-plotly-plot', dom)
    assert len(re.findall(r'class="trace scatter', dom)) == 5 * 4   # 5 runs x 4 panels
