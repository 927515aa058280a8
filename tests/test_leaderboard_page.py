"""The leaderboard page in a real browser (Playwright's Python package driving Debian's
chromium): one row per policy, sorting on click, every image loads, no console errors, no
horizontal scroll at 400 px; a screenshot is written to ``artifacts/`` (a CI artifact).

Chromium is installed with apt-get when it is missing and this runs as root on Debian;
elsewhere the test is skipped with a reason saying how to enable it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import warnings
from pathlib import Path

import pytest

from uav_attitude_env.evaluation.leaderboard import write_leaderboard, write_overview

ROOT = Path(__file__).resolve().parents[1]
ENABLE = ("install Debian's chromium (`apt-get install -y chromium`, as root) and the "
          "playwright package (`pip install -e '.[dev]'`) to run the browser test")


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe:
        return exe
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        try:
            subprocess.run(["apt-get", "update", "-qq"], check=True, env=env,
                           capture_output=True, timeout=600)
            subprocess.run(["apt-get", "install", "-y", "-qq", "chromium"], check=True,
                           env=env, capture_output=True, timeout=900)
        except (subprocess.SubprocessError, OSError) as e:
            pytest.skip(f"apt-get could not install chromium ({e}); {ENABLE}")
        exe = shutil.which("chromium")
    if not exe:
        pytest.skip(f"no chromium on this machine; {ENABLE}")
    return exe


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason=ENABLE)
    exe = _chromium()
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def page_file(tmp_path_factory):
    """The v1 board as results/v1/regenerate.sh builds it (the rescored results, the
    learned agents, the packaged references, the expert's gain sweep as Pareto fronts),
    plus the overview page with v1 beside an empty v2 slot."""
    out = tmp_path_factory.mktemp("board")
    results = sorted((ROOT / "results" / "v1" / "rescored").glob("*.json"))
    agents = ROOT / "results" / "v1" / "rescored" / "agents"
    if not agents.is_dir():
        agents = ROOT / "results" / "v1" / "agents"
    results += sorted(agents.glob("*.json"))
    fronts = sorted((ROOT / "results" / "v1" / "gain-sweep").glob("*.json"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no reference may be missing
        written = write_leaderboard(results, out / "v1", fronts=fronts)
    assert written["set_apart"] == []
    write_overview([("suite v1", out / "v1"), ("suite v2", out / "v2")], out)
    return out / "v1" / "index.html", len(results)


def test_page_in_a_real_browser(browser, page_file):
    path, n_policies = page_file
    errors: list[str] = []
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    assert "leaderboard" in page.title()

    rows = page.locator("#table-overall tbody tr")
    assert rows.count() == n_policies
    names = rows.locator("td:first-child").all_inner_texts()
    assert len({n.split("result")[0].strip() for n in names}) == n_policies

    # the rows come ranked: rank 1, 2, 3 …
    ranks = page.locator("#table-overall tbody tr td:nth-child(2)").all_inner_texts()
    assert ranks == [str(i) for i in range(1, n_policies + 1)]

    # click "score" twice: ascending, then descending, by the numeric value
    heads = page.locator("#table-overall th").all_inner_texts()
    col = [h.strip() for h in heads].index("score") + 1
    header = page.locator(f"#table-overall th:nth-child({col})")

    def scores() -> list[float]:
        vals = page.locator(f"#table-overall tbody tr td:nth-child({col})").evaluate_all(
            "cs => cs.map(c => c.getAttribute('data-v'))")
        return [float(v) for v in vals if v]

    header.click()
    assert header.get_attribute("aria-sort") == "ascending"
    assert scores() == sorted(scores())
    header.click()
    assert header.get_attribute("aria-sort") == "descending"
    assert scores() == sorted(scores(), reverse=True)

    imgs = page.locator("img")
    assert imgs.count() >= 3
    srcs = imgs.evaluate_all("es => es.map(e => e.getAttribute('src'))")
    assert {"pareto_cost.png", "pareto_itae.png"} <= set(srcs)
    for i in range(imgs.count()):
        img = imgs.nth(i)
        assert img.get_attribute("alt"), f"image {i} has no alt text"
        assert img.evaluate("el => el.complete && el.naturalWidth > 0"), img.get_attribute("src")

    for link in page.locator("#table-overall a").all()[:4]:
        target = (path.parent / link.get_attribute("href")).resolve()
        assert target.is_file(), target

    page.set_viewport_size({"width": 400, "height": 800})
    overflow = page.evaluate("document.documentElement.scrollWidth - "
                             "document.documentElement.clientWidth")
    assert overflow <= 0, f"page scrolls sideways by {overflow} px at 400 px width"
    art = ROOT / "artifacts"
    art.mkdir(exist_ok=True)
    page.screenshot(path=str(art / "leaderboard-400px.png"), full_page=False)
    page.set_viewport_size({"width": 1280, "height": 900})
    page.screenshot(path=str(art / "leaderboard.png"), full_page=False)
    assert errors == []
    page.close()


def test_overview_in_a_real_browser(browser, page_file):
    """v1's overall table beside the v2 slot, sortable, its link reaching the v1 board,
    no console errors."""
    path, n_policies = page_file
    errors: list[str] = []
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((path.parent.parent / "index.html").as_uri())
    page.wait_for_load_state("load")
    sections = page.locator("section")
    assert sections.count() == 2
    assert "No results for this suite yet" in sections.nth(1).inner_text()
    table = sections.nth(0).locator("table")
    assert table.locator("tbody tr").count() == n_policies
    link = sections.nth(0).locator("a").first.get_attribute("href")
    assert (path.parent.parent / link).resolve() == path.resolve()
    th = table.locator("th").nth(1)  # rank
    th.click()
    th.click()
    vals = table.locator("tbody tr td:nth-child(2)").all_inner_texts()
    assert vals == sorted(vals, key=int, reverse=True)
    page.set_viewport_size({"width": 400, "height": 800})
    assert page.evaluate("document.documentElement.scrollWidth - "
                         "document.documentElement.clientWidth") <= 0
    assert errors == []
    page.close()


# tier: run with `pytest -m browser` (CI runs every tier, see .ci/run)
pytestmark = pytest.mark.browser
