"""The built site, opened in a real browser (headless Chromium through Selenium): the
index, a guide page, a study page and an API page load with no console error, every image
has loaded, the site search finds "Theorem 1"; every internal link of every page resolves;
the generated tables hold this build's data.  Screenshots go to build/docs/screenshots/."""

from __future__ import annotations

import functools
import http.server
import re
import shutil
import threading
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

from tests.docs.conftest import CLAIM_IDS, ROOT, sphinx_build

#: The pages opened in the browser: (screenshot name, path in the site).
PAGES = (("index", "index.html"), ("guide", "guide/verification.html"),
         ("study", "studies/01_reproduce_paper.html"), ("api", "api/simulation.html"))
SCREENSHOTS = ROOT / "build" / "docs" / "screenshots"
INSTALL = "apt-get install -y chromium chromium-driver"


class _Links(HTMLParser):
    """The ids and the (tag, attribute) links of one page."""

    def __init__(self):
        super().__init__()
        self.ids: set[str] = set()
        self.links: list[str] = []
        self.images: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if attrs.get("id"):
            self.ids.add(attrs["id"])
        if tag == "a" and attrs.get("href"):
            self.links.append(attrs["href"])
        if tag == "img" and attrs.get("src"):
            self.images.append(attrs["src"])


@functools.cache
def _parsed(path: Path) -> _Links:
    parser = _Links()
    parser.feed(path.read_text())
    return parser


def _pages(site: Path) -> list[Path]:
    return sorted(p for p in site.rglob("*.html") if "_static" not in p.parts)


def test_every_internal_link_resolves(site):
    broken = []
    for page in _pages(site):
        for href in _parsed(page).links:
            parts = urlsplit(href)
            if parts.scheme or parts.netloc or href.startswith("mailto:"):
                continue
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.is_file():
                broken.append(f"{page.relative_to(site)}: {href} (no such file)")
            elif parts.fragment and target.suffix == ".html" and (
                    unquote(parts.fragment) not in _parsed(target).ids):
                broken.append(f"{page.relative_to(site)}: {href} (no such anchor)")
    assert not broken, "\n".join(broken)


def test_every_study_is_executed_with_its_figures(site):
    studies = sorted((ROOT / "notebooks").glob("[0-9]*.ipynb"))
    assert studies
    for notebook in studies:
        page = site / "studies" / f"{notebook.stem}.html"
        assert page.is_file(), f"no page for {notebook.name}"
        assert _parsed(page).images, f"{page.name}: an executed study without a figure"


def test_a_rebuild_without_changes_executes_no_notebook(site, site_env, tmp_path):
    # a build from scratch (no doctrees) reads every study again: from the cache alone
    proc = sphinx_build(tmp_path, site_env, quiet=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = proc.stdout + proc.stderr
    for notebook in sorted((ROOT / "notebooks").glob("[0-9]*.ipynb")):
        assert f"{notebook.name}: Using cached notebook" in log, notebook.name
    assert "Executing" not in log, "a notebook was executed again"


def test_tables_and_titles_render(site):
    """A notebook's Markdown table output is a table, not ``| a | b |`` text; a title's
    maths reads as text in the browser's tab and the navigation, not as raw TeX."""
    raw = []
    for page in _pages(site):
        text = page.read_text()
        if re.search(r"<p>\s*\|[^<]*\|\s*[-|]", text):
            raw.append(f"{page.relative_to(site)}: a table as text")
        title = re.search(r"<title>(.*?)</title>", text, flags=re.S).group(1)
        navigation = re.findall(r'class="[^"]*reference internal[^"]*"[^>]*>(.*?)</a>', text,
                                flags=re.S)
        if any("\\(" in s or "$" in s for s in [title, *navigation]):
            raw.append(f"{page.relative_to(site)}: TeX in the title or the navigation")
    assert not raw, "\n".join(raw)
    assert "<table" in (site / "studies" / "07_sampled_robustness.html").read_text()


def test_the_api_reference_documents_every_public_name(site):
    import dcl_sym

    ids = set().union(*(_parsed(page).ids for page in (site / "api").glob("*.html")))
    missing = [n for n in dcl_sym.__all__ if f"dcl_sym.{n}" not in ids]
    assert not missing, f"names of dcl_sym.__all__ without an API entry: {missing}"
    assert "dcl_sym.controllers.Controller" in ids


def test_the_tables_are_this_builds_data(site):
    verification = (site / "guide" / "verification.html").read_text()
    assert all(f"<code class=\"docutils literal notranslate\"><span class=\"pre\">{i}</span>"
               in verification for i in CLAIM_IDS)
    assert "3 claims:" in verification
    comparison = (site / "guide" / "comparison.html").read_text()
    assert "kanayama_ct" in comparison and "circle" in comparison
    # no bench.json in this build: the page names the command that writes it
    benchmark = (site / "guide" / "benchmark.html").read_text()
    assert "which this build did not have" in benchmark and "make bench" in benchmark


@pytest.fixture(scope="module")
def browser():
    chromium, driver_path = shutil.which("chromium"), shutil.which("chromedriver")
    if not (chromium and driver_path):
        pytest.skip(f"needs Debian's chromium and its driver: {INSTALL}")
    webdriver = pytest.importorskip("selenium.webdriver", reason="needs selenium (dev extra)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,1600"):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=webdriver.ChromeService(executable_path=driver_path),
                              options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def server(site):
    """The site over HTTP on the loopback, as a reader's browser gets it."""
    handler = functools.partial(_QuietHandler, directory=str(site))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()
    thread.join()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass


def _open(browser, url: str):
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get_log("browser")  # drop what earlier pages logged
    browser.get(url)
    WebDriverWait(browser, 30).until(
        lambda d: d.execute_script("return document.readyState") == "complete")
    # every image, lazy or not, loaded before it is judged
    browser.execute_script("document.querySelectorAll('img').forEach(i => i.loading = 'eager')")
    WebDriverWait(browser, 30).until(lambda d: d.execute_script(
        "return Array.from(document.images).every(i => i.complete)"))
    # the maths typeset (MathJax's start-up promise settles once the page is typeset)
    browser.set_script_timeout(60)
    browser.execute_async_script(
        "const done = arguments[0];"
        "if (window.MathJax && MathJax.startup) { MathJax.startup.promise.then(done); }"
        " else { done(); }")


@pytest.mark.parametrize("name,path", PAGES, ids=[name for name, _ in PAGES])
def test_page_loads_cleanly(browser, server, name, path):
    _open(browser, f"{server}/{path}")
    errors = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, f"{path}: console errors: {errors}"
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.src, i.naturalWidth, i.naturalHeight])")
    assert all(w > 0 and h > 0 for _, w, h in images), f"{path}: images not loaded: " + str(
        [src for src, w, h in images if not (w > 0 and h > 0)])
    if name in ("index", "study"):
        assert images, f"{path}: no figure"
    text = browser.execute_script("return document.body.innerText")
    assert "\\(" not in text and "\\[" not in text, f"{path}: maths left as TeX"
    assert browser.find_element("css selector", "h1").text.strip()
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    assert browser.save_screenshot(str(SCREENSHOTS / f"{name}.png"))


def test_search_finds_theorem_1(browser, server):
    from selenium.webdriver.support.ui import WebDriverWait

    _open(browser, f"{server}/search.html?q=Theorem+1")
    WebDriverWait(browser, 30).until(lambda d: d.execute_script(
        "return document.querySelectorAll('#search-results li').length > 0"))
    hits = browser.execute_script(
        "return Array.from(document.querySelectorAll('#search-results li a'))"
        ".map(a => a.getAttribute('href'))")
    assert any("guide/verification" in href for href in hits), hits
    errors = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not errors, f"search: console errors: {errors}"
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    assert browser.save_screenshot(str(SCREENSHOTS / "search.png"))
