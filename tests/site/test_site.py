"""The docs site builds offline with --strict and reads correctly in a real browser.

The site is built once per session into a temp dir (every lesson executed as a student
runs it), then headless Chromium opens the home page, every lesson
and the API page of the models from ``file://``. Chromium is driven
through the DevTools protocol (websocket-client). On each page: every image
loads, MathJax typeset the math and no raw ``$`` or ``\\(`` is left in the
visible text, the console shows no error, and every request the page made is
``file://`` or ``data:`` (nothing leaves the machine); on the home page the
search finds something. A full-page screenshot of each goes to ``test-artifacts/``.
"""
from __future__ import annotations

import base64
import itertools
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "test-artifacts"
LESSONS = sorted((ROOT / "lessons").glob("[0-9][0-9]_*.py"))
# taken before the build: colleagues may add files while it runs
NOTEBOOKS = {lesson.stem for lesson in LESSONS if lesson.with_suffix(".ipynb").exists()}
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-default-apps", "--disable-extensions", "--mute-audio", "--hide-scrollbars",
    # file:// pages may load their own scripts and the search index next to them
    "--allow-file-access-from-files",
]
LOCAL_SCHEMES = ("file://", "data:")

sys.path.insert(0, str(ROOT / "docs" / "hooks"))
import griffe_math  # noqa: E402


# --------------------------------------------------------------------------- the build


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """``mkdocs build --strict`` into a temp dir, as ``make docs`` does."""
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(out)],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    print(f"mkdocs build: {time.perf_counter() - start:.1f} s")
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stderr[-6000:]}"
    return out


@pytest.mark.slow
def test_every_lesson_is_a_page(site):
    assert LESSONS, "no lessons/NN_*.py found"
    for lesson in LESSONS:
        page = site / "lessons" / f"{lesson.stem}.html"
        assert page.exists(), f"{lesson.name} has no page in the site"
        html = page.read_text()
        assert "jp-OutputArea" in html, f"{page.name}: the lesson was not executed (no outputs)"
        assert "data:image/png;base64," in html, f"{page.name}: the lesson shows no figure"
        if lesson.stem in NOTEBOOKS:
            assert (site / "lessons" / f"{lesson.stem}.ipynb").exists(), f"{lesson.stem}.ipynb is not downloadable"
            assert f'href="{lesson.stem}.ipynb"' in html, f"{page.name} has no download link for its notebook"


@pytest.mark.slow
def test_the_site_has_animations_that_work_offline(site):
    """At least three animations (play, pause, step), embedded in the pages, a few MB in all, no CDN."""
    players = {}
    for page in sorted((site / "lessons").glob("*.html")):
        html = page.read_text()
        count = html.count('class="slamedu-animation"')
        if count:
            players[page.name] = count
            assert "font-awesome" not in html and "maxcdn" not in html, f"{page.name}: the player loads icons from a CDN"
            assert "pause_animation()" in html and "next_frame()" in html, f"{page.name}: no pause or step control"
    assert sum(players.values()) >= 3, f"animations on the site: {players}"
    # the players' frames are JPEG data URIs (the static figures are PNG): a few MB in all
    frame_bytes = sum(len(m) for page in (site / "lessons").glob("*.html")
                      for m in re.findall(r"data:image/jpeg;base64,[A-Za-z0-9+/=\\\n]*", page.read_text()))
    print(f"animations: {players}, frames {frame_bytes / 1e6:.1f} MB")
    assert 0 < frame_bytes < 6e6, f"the animations' frames take {frame_bytes / 1e6:.1f} MB"


@pytest.mark.slow
def test_no_page_references_another_host(site):
    """The hook already fails the build on this; check the output independently."""
    external = re.compile(r"""<(?:script|link|img|iframe|source)\b[^>]*?\b(?:src|href)\s*=\s*["']?(?:https?:)?//"""
                          r"""|url\(\s*["']?(?:https?:)?//|@import\s+["']?(?:https?:)?//""", re.IGNORECASE)
    offenders = []
    for path in itertools.chain(site.rglob("*.html"), site.rglob("*.css")):
        match = external.search(path.read_text(errors="replace"))
        if match:
            offenders.append(f"{path.relative_to(site)}: {match.group(0)}")
    assert not offenders, "pages load from other hosts:\n" + "\n".join(offenders)


@pytest.mark.slow
def test_mathjax_is_served_by_the_site(site):
    mathjax = site / "javascripts" / "mathjax"
    assert (mathjax / "tex-mml-chtml.js").stat().st_size > 500_000
    assert list((mathjax / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))
    assert (mathjax / "input" / "tex" / "extensions").is_dir()


def test_site_configuration_keeps_its_promises():
    """Lessons executed afresh, a raising lesson fails the build, only lessons/NN_*.py are notebooks."""
    import yaml

    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    assert config["strict"] is True and config["use_directory_urls"] is False
    assert config["theme"]["font"] is False
    plugins = {next(iter(p)) if isinstance(p, dict) else p: (p[next(iter(p))] if isinstance(p, dict) else {})
               for p in config["plugins"]}
    jupyter = plugins["mkdocs-jupyter"]
    assert jupyter["execute"] is True and jupyter["allow_errors"] is False and jupyter["cache"] is False
    assert jupyter["include"] == ["lessons/[0-9][0-9]_*.py"]
    assert "offline" in plugins
    scripts = config["extra_javascript"] + config["extra"]["polyfills"]
    assert all(not re.match(r"(https?:)?//", script) for script in scripts), scripts


# --------------------------------------------------------------------------- reST math in docstrings


def test_rest_math_becomes_arithmatex_math():
    text = "Move :math:`v\\,\\Delta t` along :meth:`f`.\n\n.. math::\n\n    x_t &= x + v \\\\\n    y_t &= y\n\nDone."
    out = griffe_math.convert(text)
    assert "$v\\,\\Delta t$" in out
    assert "`f`" in out and ":meth:" not in out
    assert "$$\n\\begin{aligned}\nx_t &= x + v \\\\\ny_t &= y\n\\end{aligned}\n$$" in out
    assert out.rstrip().endswith("Done.")


def test_display_math_with_its_own_environment_is_not_wrapped():
    out = griffe_math.convert(".. math::\n\n    H = \\begin{pmatrix} a & b \\end{pmatrix}\n")
    assert "aligned" not in out and "$$\nH = \\begin{pmatrix} a & b \\end{pmatrix}\n$$" in out


def test_blank_lines_separate_equations_of_one_math_block():
    out = griffe_math.convert(".. math::\n\n    a = 1\n\n    b = 2\n\nText.")
    assert "$$\na = 1\n$$" in out and "$$\nb = 2\n$$" in out


def test_doctests_and_simple_tables_become_markdown():
    out = griffe_math.convert(">>> x = 1  # doctest: +SKIP\n>>> x\n1\n\n"
                              "=======  =====\n``ekf``  EKF-SLAM (filter)\n``gn``   Gauss-Newton\n=======  =====\n")
    assert "```pycon\n>>> x = 1\n>>> x\n1\n```" in out
    assert "| ``ekf`` | EKF-SLAM (filter) |" in out and "| ``gn`` | Gauss-Newton |" in out
    assert "=====" not in out
    continued = griffe_math.convert("=====  =====\n``a``  first\n       second\n=====  =====\n")
    assert "| ``a`` | first second |" in continued


# --------------------------------------------------------------------------- the browser


class DevTools:
    """A minimal Chrome DevTools protocol client over one page's websocket."""

    def __init__(self, ws_url: str):
        import websocket

        self.ws = websocket.create_connection(ws_url, timeout=60, suppress_origin=True)
        self.ids = itertools.count(1)
        self.events: list[dict] = []

    def send(self, method: str, **params):
        msg_id = next(self.ids)
        self.ws.send(json.dumps({"id": msg_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == msg_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            if "method" in message:
                self.events.append(message)

    def wait_for(self, method: str, timeout: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout
        for event in self.events:
            if event["method"] == method:
                return event
        while time.monotonic() < deadline:
            self.ws.settimeout(max(deadline - time.monotonic(), 0.1))
            message = json.loads(self.ws.recv())
            if "method" in message:
                self.events.append(message)
                if message["method"] == method:
                    return message
        raise TimeoutError(f"no {method} within {timeout} s")

    def evaluate(self, expression: str, await_promise: bool = False):
        result = self.send("Runtime.evaluate", expression=expression, returnByValue=True,
                           awaitPromise=await_promise, timeout=60_000)
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def close(self):
        self.ws.close()


@pytest.fixture(scope="session")
def chromium():
    """A headless Chromium with a fresh profile; fails (not skips) when it is missing."""
    binary = os.environ.get("CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not (Path(binary).is_file() and os.access(binary, os.X_OK)):
        pytest.fail(f"chromium is not installed (looked for {binary}): `make browser` installs Debian's "
                    "chromium package (make test does it for you); CHROMIUM=/path/to/chromium picks another")
    try:
        import websocket  # noqa: F401
    except ImportError:
        pytest.fail("websocket-client is missing: `.venv/bin/pip install -e '.[dev]'` installs it")
    profile = tempfile.mkdtemp(prefix="slamedu-chromium-")
    process = subprocess.Popen([binary, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1",
                                "about:blank"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    port_file = Path(profile) / "DevToolsActivePort"
    deadline = time.monotonic() + 30
    while not (port_file.exists() and port_file.read_text().strip()) and time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"chromium exited with code {process.returncode} at start-up")
        time.sleep(0.1)
    if not port_file.exists():
        process.kill()
        pytest.fail("chromium did not open its DevTools port within 30 s")
    port = int(port_file.read_text().split()[0])
    yield f"http://127.0.0.1:{port}"
    process.terminate()
    try:
        process.wait(10)
    except subprocess.TimeoutExpired:
        process.kill()
    shutil.rmtree(profile, ignore_errors=True)


# Text nodes that are rendered (have a box), outside code, scripts and MathJax's own output.
_RAW_MATH_JS = r"""
(() => {
  const skip = "PRE, CODE, SCRIPT, STYLE, TEXTAREA, MJX-CONTAINER, .clipboard-copy-txt";
  const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  const raw = [];
  for (let node = walker.nextNode(); node; node = walker.nextNode()) {
    const parent = node.parentElement;
    if (!parent || parent.closest(skip)) continue;
    if (parent.getClientRects().length === 0) continue;
    const text = node.textContent;
    if (/\$|\\\(|\\\[|\\begin\{/.test(text)) raw.push(text.trim().slice(0, 120));
  }
  return raw;
})()
"""

_IMAGES_JS = r"""
[...document.images].filter(img => img.getClientRects().length > 0)
  .map(img => ({src: img.currentSrc.slice(0, 80), complete: img.complete, width: img.naturalWidth}))
"""


# What a reader meets on the page (issue 15): described images, zoom links, no stderr boxes,
# nothing wider than the column, and the width of that column.
_READABILITY_JS = r"""
(() => {
  const content = document.querySelector(".md-content");
  const shown = el => el.getClientRects().length > 0;
  const images = [...document.querySelectorAll(".md-content img")].filter(shown);
  const figures = images.filter(img => !img.classList.contains("off-glb") && !img.closest(".slamedu-animation"));
  const wide = [...document.querySelectorAll(
      ".md-content pre, .md-content mjx-container[display='true'], .md-content .jp-OutputArea-output")]
    .filter(el => shown(el) && el.scrollWidth > el.clientWidth + 2)
    .map(el => el.tagName + ": " + (el.textContent || "").trim().slice(0, 60));
  return {
    content_width: content ? Math.round(content.getBoundingClientRect().width) : 0,
    page_scrolls_sideways: document.documentElement.scrollWidth > window.innerWidth + 1,
    wide: wide,
    alts: figures.map(img => img.getAttribute("alt") || ""),
    unzoomable: figures.filter(img => !img.closest("a.glightbox")).map(img => img.currentSrc.slice(0, 60)),
    zoom_copies: [...document.querySelectorAll("a.glightbox")].filter(a => a.getAttribute("href") === "#zoom").length,
    stderr: document.querySelectorAll('[data-mime-type="application/vnd.jupyter.stderr"]').length,
    animations: [...document.querySelectorAll(".slamedu-animation")].map(box => {
      const frame = box.querySelector("img");
      return {buttons: box.querySelectorAll("button").length, loaded: !!frame && frame.complete && frame.naturalWidth > 0,
              alt: frame ? frame.getAttribute("alt") || "" : ""};
    }),
    run_note: !!document.querySelector(".lesson-run"),
  };
})()
"""


def _search(tab: DevTools, query: str) -> int:
    """Type ``query`` into material's search box; the number of results (0 if none within 5 s)."""
    tab.evaluate("document.querySelector('input.md-search__input').focus()")
    tab.send("Input.insertText", text=query)
    for _ in range(50):
        found = tab.evaluate("document.querySelectorAll('.md-search-result__item').length")
        if found:
            return found
        time.sleep(0.1)
    return 0


def _open(chromium: str, page: Path, name: str, search: str | None = None) -> dict:
    """Load ``page`` in a new tab, wait for MathJax, and report what the page did.

    With ``search``, type it into the search box after the screenshot (offline search
    loads its index as a script from file://) and report the number of results.
    """
    request = urllib.request.Request(f"{chromium}/json/new?about:blank", method="PUT")
    with urllib.request.urlopen(request, timeout=30) as response:
        target = json.load(response)
    tab = DevTools(target["webSocketDebuggerUrl"])
    try:
        for domain in ("Page", "Runtime", "Network", "Log"):
            tab.send(f"{domain}.enable")
        tab.send("Emulation.setDeviceMetricsOverride", width=1280, height=900, deviceScaleFactor=1, mobile=False)
        tab.events.clear()
        tab.send("Page.navigate", url=page.as_uri())
        tab.wait_for("Page.loadEventFired")
        typeset = tab.evaluate(
            "window.MathJax && MathJax.startup && MathJax.startup.promise"
            " ? MathJax.startup.promise.then(() => 'done') : 'no MathJax'", await_promise=True)
        # let late requests (fonts, the search worker) land before reading the events
        tab.evaluate("new Promise(r => setTimeout(r, 1000))", await_promise=True)
        report = {
            "typeset": typeset,
            "mathjax": tab.evaluate("document.querySelectorAll('mjx-container').length"),
            "mathjax_errors": tab.evaluate("document.querySelectorAll('mjx-merror').length"),
            "raw_math": tab.evaluate(_RAW_MATH_JS),
            "images": tab.evaluate(_IMAGES_JS),
            "readability": tab.evaluate(_READABILITY_JS),
            "title": tab.evaluate("document.title"),
        }
        height = tab.evaluate("document.documentElement.scrollHeight")
        shot = tab.send("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                        clip={"x": 0, "y": 0, "width": 1280, "height": min(height, 8000), "scale": 1})
        ARTIFACTS.mkdir(exist_ok=True)
        (ARTIFACTS / f"site-{name}.png").write_bytes(base64.b64decode(shot["data"]))
        if search:
            report["search_results"] = _search(tab, search)
        tab.send("Page.navigate", url="about:blank")  # flush the page's remaining events
        time.sleep(0.2)
        tab.send("Runtime.evaluate", expression="1")
    finally:
        tab.close()
    events = tab.events
    report["requests"] = [e["params"]["request"]["url"] for e in events if e["method"] == "Network.requestWillBeSent"]
    report["failed"] = [f"{e['params'].get('errorText')} ({e['params'].get('type')})" for e in events
                        if e["method"] == "Network.loadingFailed" and not e["params"].get("canceled")]
    report["console_errors"] = (
        [" ".join(str(a.get("value", a.get("description", ""))) for a in e["params"]["args"]) for e in events
         if e["method"] == "Runtime.consoleAPICalled" and e["params"]["type"] in ("error", "assert")]
        + [e["params"]["exceptionDetails"].get("exception", {}).get("description", str(e["params"]["exceptionDetails"]))
           for e in events if e["method"] == "Runtime.exceptionThrown"]
        + [f"{e['params']['entry'].get('text')} {e['params']['entry'].get('url', '')}" for e in events
           if e["method"] == "Log.entryAdded" and e["params"]["entry"]["level"] == "error"]
    )
    return report


# The home page, the API page of the models (math from docstrings), and every lesson.
PAGES = {"home": "index.html", "api": "api/models.html",
         **{f"lesson-{lesson.stem}": f"lessons/{lesson.stem}.html" for lesson in LESSONS}}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PAGES))
def test_page_in_the_browser(site, chromium, name):
    page = site / PAGES[name]
    assert page.exists(), f"{page} was not built"
    report = _open(chromium, page, name, search="Joseph" if name == "home" else None)
    where = f"{name} page ({page.relative_to(site)})"

    leaving = [url for url in report["requests"] if not url.startswith(LOCAL_SCHEMES)]
    assert not leaving, f"{where}: requests leave the machine: {leaving}"
    assert not report["failed"], f"{where}: requests failed: {report['failed']}"
    assert not report["console_errors"], f"{where}: console errors: {report['console_errors']}"

    # the event capture works: the page and the site's own MathJax were requested
    assert any(url.endswith("/tex-mml-chtml.js") for url in report["requests"]), report["requests"]
    if name != "api":
        assert report["images"], f"{where}: no image on the page"
    broken = [img for img in report["images"] if not img["complete"] or img["width"] == 0]
    assert not broken, f"{where}: images did not load: {broken}"

    assert report["typeset"] == "done", f"{where}: MathJax did not run ({report['typeset']})"
    assert report["mathjax"] > 0, f"{where}: no rendered math (no mjx-container)"
    assert report["mathjax_errors"] == 0, f"{where}: MathJax reported {report['mathjax_errors']} TeX errors"
    assert not report["raw_math"], f"{where}: raw TeX left in the visible text: {report['raw_math'][:5]}"
    assert (ARTIFACTS / f"site-{name}.png").stat().st_size > 10_000
    readable = report["readability"]
    assert not readable["page_scrolls_sideways"], f"{where}: the page scrolls sideways at 1280 px"
    assert not readable["wide"], f"{where}: code or equations wider than the column: {readable['wide'][:5]}"
    assert not readable["unzoomable"], f"{where}: figures without click-to-zoom: {readable['unzoomable'][:3]}"
    assert readable["zoom_copies"] == 0, f"{where}: {readable['zoom_copies']} zoom links never got their image"
    undescribed = [alt for alt in readable["alts"] if not alt.strip() or "No description" in alt]
    assert not undescribed, f"{where}: {len(undescribed)} figures without alt text"
    if name.startswith("lesson-"):
        assert readable["content_width"] >= 900, f"{where}: the content column is {readable['content_width']} px"
        assert readable["stderr"] == 0, f"{where}: {readable['stderr']} stderr boxes (warnings) on the page"
        assert readable["run_note"], f"{where}: no 'run this lesson' note"
    for animation in readable["animations"]:
        assert animation["buttons"] >= 5 and animation["loaded"] and animation["alt"], f"{where}: {animation}"
    if name == "home":  # the EKF theory page and API mention the Joseph form
        assert report["search_results"] > 0, "search found nothing: the offline search index did not load"
