"""The documentation site in a real browser (Playwright driving Debian's chromium, as in
``tests/test_leaderboard_page.py``): the index and an API page load with no console
errors, every image on the index loads, and the search finds a documented function.

The site is the one ``.ci/run`` builds (``python -m sphinx -W -b html docs
docs/_build/html``) when it is at least as new as the docs sources; otherwise it is built
here, with warnings as errors, into a temporary directory. It is served over HTTP from
127.0.0.1 as a web host would serve it (the search fetches pages, which browsers forbid
on ``file://``).
"""

from __future__ import annotations

import functools
import subprocess
import sys
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from test_leaderboard_page import browser  # noqa: F401  (the shared chromium fixture)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
pytestmark = pytest.mark.browser


def _newest_source() -> float:
    files = [p for p in DOCS.rglob("*") if p.is_file() and p.suffix in (".md", ".rst", ".py")
             and not {"_build", "_autosummary", "_generated"} & set(p.parts)]
    files += list((ROOT / "uav_attitude_env").rglob("*.py"))
    return max(p.stat().st_mtime for p in files)


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> str:
    """Base URL of the served site."""
    pytest.importorskip("sphinx")
    pytest.importorskip("furo")
    built = DOCS / "_build" / "html" / "index.html"
    if built.exists() and built.stat().st_mtime >= _newest_source():
        root = built.parent
    else:
        root = tmp_path_factory.mktemp("site")
        r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "-q", "-b", "html",
                            str(DOCS), str(root)], capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-3000:]
    server = ThreadingHTTPServer(("127.0.0.1", 0),
                                 functools.partial(_Quiet, directory=str(root)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def _open(browser, url: str):  # noqa: F811
    errors: list[str] = []
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_load_state("load")
    return page, errors


def test_index_and_api_page_load_without_errors(browser, site):  # noqa: F811
    page, errors = _open(browser, f"{site}/index.html")
    assert "uav-attitude-env" in page.title()
    links = page.locator(".sidebar-tree a").all_inner_texts()
    assert any("Offline-RL datasets" in t for t in links), links
    assert any("API reference" in t for t in links), links
    broken = page.evaluate("Array.from(document.images).filter(i => !i.complete || "
                           "i.naturalWidth === 0).map(i => i.src)")
    assert broken == []
    assert errors == [], errors
    page.close()

    page, errors = _open(browser, f"{site}/_autosummary/uav_attitude_env.data.native.html")
    assert page.locator("dt#uav_attitude_env\\.data\\.native\\.load_dataset").count() == 1
    assert "declared bytes" in page.inner_text("body")
    assert errors == [], errors
    page.close()


def test_search_finds_a_documented_function(browser, site):  # noqa: F811
    page, errors = _open(browser, f"{site}/search.html?q=normalized_score")
    results = page.locator("#search-results ul.search li a")
    results.first.wait_for(timeout=30_000)
    hrefs = [results.nth(i).get_attribute("href") for i in range(results.count())]
    assert any("uav_attitude_env.data.tiers" in h for h in hrefs), hrefs
    assert errors == [], errors
    page.close()
