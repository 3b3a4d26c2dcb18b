"""Open a page in a real headless chromium (Debian's, driven by playwright) and say what a
reader would see: the title, every image and whether it loaded, the tables, the console
errors and the requests that failed. A screenshot is kept as a test artifact."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

ARTIFACTS = Path(__file__).resolve().parents[1] / "out" / "test-artifacts"


def chromium() -> str:
    """The chromium executable, or skip naming why (``make test`` installs it where it can)."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip("no chromium on PATH (Debian: apt-get install chromium; make test does it as root)")


@dataclass
class Rendered:
    title: str
    images: list[dict]          # src (shortened), loaded (complete and naturalWidth > 0)
    tables: list[str]           # the text of each table's first row
    headings: list[str]
    console_errors: list[str]
    failed_requests: list[str]
    screenshot: Path

    def broken_images(self) -> list[str]:
        return [im["src"] for im in self.images if not im["loaded"]]


def render(page_path: Path, artifact: str) -> Rendered:
    from playwright.sync_api import sync_playwright

    exe = chromium()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTIFACTS / f"{artifact}.png"
    errors, failed = [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 900})
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))
            page.goto(Path(page_path).resolve().as_uri(), wait_until="load")
            images = page.evaluate("""() => Array.from(document.images).map(i => ({
                src: i.getAttribute('src').slice(0, 80),
                loaded: i.complete && i.naturalWidth > 0}))""")
            tables = page.evaluate("""() => Array.from(document.querySelectorAll('table'))
                .map(t => (t.rows[0] ? t.rows[0].innerText : ''))""")
            headings = page.evaluate("""() => Array.from(document.querySelectorAll('h1, h2'))
                .map(h => h.innerText)""")
            page.screenshot(path=str(shot), full_page=True)
            title = page.title()
        finally:
            browser.close()
    return Rendered(title, images, tables, headings, errors, failed, shot)
