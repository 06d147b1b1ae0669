"""The HTML report as a person sees it: parsed, escaped, and rendered in Chromium."""

from __future__ import annotations

import base64
import os
import shutil
import subprocess
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest
from cli_runner import run_cli
from report_fixture import CASE, HOSTILE_MAKE, HOSTILE_NAME, build_report_case

from lensprint.plugin import api
from lensprint.worker.analysis.versions import ANALYSIS_VERSION

PLOT_IDS = {"plot-k-scatter", "plot-cameras", "plot-confusion-1", "plot-reliability-1"}


class _Document(HTMLParser):
    """Tags, image attributes, the per-image table's rows and all text of a document."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.images: dict[str, dict[str, str]] = {}
        self.row_sha256: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        self.tags.append(tag)
        if tag == "img":
            self.images[attrs.get("id", "")] = attrs
        if tag == "tr" and "data-sha256" in attrs:
            self.row_sha256.append(attrs["data-sha256"])

    def handle_data(self, data):
        self.text.append(data)


def _parse(text: str) -> _Document:
    document = _Document()
    document.feed(text)
    return document


def test_html_is_escaped_self_contained_and_complete(report_case, tmp_path):
    out = tmp_path / "report.html"
    result = run_cli("report", "--case", CASE, "--format", "html", "--out", str(out),
                     env={"LENSPRINT_DATABASE_URL": report_case.url})
    assert result.returncode == 0, result.stderr
    text = out.read_text(encoding="utf-8")
    document = _parse(text)
    assert "script" not in document.tags and "iframe" not in document.tags
    assert "<script>alert" not in text and "onerror=" not in text.replace("onerror=&quot;", "")
    words = "".join(document.text)
    assert HOSTILE_NAME in words and HOSTILE_MAKE in words  # shown as text, literally
    assert set(document.images) == PLOT_IDS
    assert all(img["src"].startswith("data:image/png;base64,") for img in document.images.values())
    assert "http://" not in text.replace("http://evil.example/", "")  # no remote resource
    assert sorted(document.row_sha256) == sorted(report_case.expected)
    for needle in ("decode_failed", "permission_denied", "Permission denied", "insufficient_lines",
                   "registry-svm-rbf-sigmoid/1@2", ANALYSIS_VERSION,
                   report_case.url, "locked.jpg", "probability among the enrolled cameras",
                   "ECE 0.021"):
        assert needle in words, needle


def test_html_without_a_registry_says_so(tmp_path, sqlite_url):
    build_report_case(sqlite_url, tmp_path / "evidence", scored=False)
    document = _parse(api.report(CASE, "html", database_url=sqlite_url))
    assert document.images == {}
    assert "No camera model has been trained" in "".join(document.text)
    assert len(document.row_sha256) == 10


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None and os.geteuid() == 0 and shutil.which("apt-get"):
        subprocess.run(["apt-get", "install", "-y", "-q", "--no-install-recommends",
                        "chromium"], capture_output=True, timeout=900, check=False)
        found = shutil.which("chromium")
    if found is None:
        pytest.skip("chromium is not installed and cannot be installed here")
    return found


def _browser(chromium: str, url: str, tmp_path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--no-first-run", f"--user-data-dir={tmp_path / 'chromium-profile'}",
         "--hide-scrollbars", "--force-device-scale-factor=1", *args, url],
        capture_output=True, text=True, timeout=120, check=False)


def test_html_renders_in_chromium(report_case, tmp_path):
    chromium = _chromium()
    out = tmp_path / "report.html"
    text = api.report(CASE, "html", database_url=report_case.url, out=out)
    shot = tmp_path / "report.png"
    result = _browser(chromium, out.as_uri(), tmp_path, f"--screenshot={shot}",
                      "--window-size=1400,4000")
    assert shot.is_file(), result.stderr
    screen = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE)
    assert screen.shape == (4000, 1400)
    for plot_id, img in _parse(text).images.items():
        png = base64.b64decode(img["src"].split(",", 1)[1])
        plot = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
        # Drawn 1:1, so the embedded figure is found pixel for pixel on the screen...
        scores = cv2.matchTemplate(screen, plot, cv2.TM_CCOEFF_NORMED)
        _, best, _, (left, top) = cv2.minMaxLoc(scores)
        assert best > 0.95, (plot_id, best)
        # ...and what is shown there is a drawing, not a blank box.
        region = screen[top:top + plot.shape[0], left:left + plot.shape[1]]
        assert region.std() > 20 and (region < 128).mean() > 0.01, plot_id
    dom = _browser(chromium, out.as_uri(), tmp_path, "--dump-dom")
    assert dom.returncode == 0, dom.stderr
    rendered = _parse(dom.stdout)
    assert "script" not in rendered.tags  # the hostile name did not become an element
    assert sorted(rendered.row_sha256) == sorted(report_case.expected)
