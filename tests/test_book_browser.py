"""The built book, as a reader's browser shows it (headless Chromium).

Runs after ``make book``: every page of ``_build/html`` is served from a local
``http.server`` on 127.0.0.1 and opened in headless Chromium. A page fails when

- a resource it asks for (image, script, stylesheet, font) is missing (HTTP 404),
- it names a CDN or any other remote address in a ``src``/``href`` or script,
- it shows error output, a traceback or stderr of a cell,
- its math did not typeset (MathJax containers missing, raw ``\\(``, ``$$`` left),
- a Markdown table was left as raw pipes (``|---|`` in the visible text),
- a figure image is empty, or a widget/animation placeholder was not rendered, or a
  static animation has no caption naming its parameters,
- at a desktop (1280 px) or a phone (390 px) viewport, the page is wider than the
  viewport, or a code block or cell output is cut horizontally (wider than its box and
  neither it nor a box around it scrolls).

Screenshots of every page go to ``_build/screenshots/``. Without a built book or a
``chromium`` the tests skip with the reason, unless ``NAVBOOK_REQUIRE_BOOK=1`` (set by
``make test``/``make browser``), where that is a failure.
"""

from __future__ import annotations

import functools
import html
import html.parser
import http.server
import io
import json
import os
import re
import shutil
import subprocess
import tempfile
import threading
import urllib.parse
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HTML = ROOT / "_build" / "html"
SHOTS = ROOT / "_build" / "screenshots"
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--hide-scrollbars", "--mute-audio",
]
VIRTUAL_TIME_MS = 20000


def _require() -> bool:
    return os.environ.get("NAVBOOK_REQUIRE_BOOK", "") not in ("", "0")


def _unavailable(msg: str) -> None:
    if _require():
        pytest.fail(msg + " - NAVBOOK_REQUIRE_BOOK=1, so this is a failure, not a skip")
    pytest.skip(msg)


def _pages() -> list[Path]:
    if not HTML.is_dir():
        return []
    return sorted(p for p in HTML.rglob("*.html")
                  if "_static" not in p.parts and "_sources" not in p.parts)


# Injected into a page served with ``?navbook-layout``: once MathJax and the animations have
# run, measure the layout and leave the result in ``<body data-navbook-layout="...">``,
# which ``--dump-dom`` returns.
LAYOUT_PROBE = """
<script>
window.addEventListener("load", function () { setTimeout(function () {
  var vw = document.documentElement.clientWidth, out = {viewport: vw,
      width: document.documentElement.scrollWidth, cut: [], spill: []};
  function scrolls(el) {
    for (var e = el; e && e !== document.body; e = e.parentElement) {
      var o = getComputedStyle(e).overflowX;
      if (o === "auto" || o === "scroll") { return true; }
    }
    return false;
  }
  var sel = "pre, div.highlight, div.output, div.cell_output, table, img, code.literal, " +
            "mjx-container[display]";
  document.querySelectorAll(sel).forEach(function (el) {
    if (!el.offsetParent) { return; }                      // hidden (e.g. a folded cell)
    var what = el.tagName.toLowerCase() + "." + (el.className || "").toString().split(" ")[0];
    if (el.scrollWidth > el.clientWidth + 1 && !scrolls(el)) { out.cut.push(what); }
    var r = el.getBoundingClientRect();
    if (r.right > vw + 1 && !scrolls(el.parentElement)) { out.spill.push(what); }
  });
  document.body.setAttribute("data-navbook-layout", JSON.stringify(out));
}, 4000); });
</script>
"""


# A phone-sized viewport: the page in an iframe of that width (a window cannot be made
# narrower than 500 px); the probe's result is copied to the top document.
VIEWPORT_FRAME = """<!DOCTYPE html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:{w}px;height:900px;border:0"></iframe>
<script>
var f = document.getElementById("f");
function copy() {{
  var d = f.contentDocument, v = d && d.body && d.body.getAttribute("data-navbook-layout");
  if (v) {{ document.body.setAttribute("data-navbook-layout", v); }}
  else {{ setTimeout(copy, 500); }}
}}
f.addEventListener("load", function () {{ setTimeout(copy, 500); }});
</script></body></html>
"""


class _Handler(http.server.SimpleHTTPRequestHandler):
    log: list[tuple[int, str]]

    def send_head(self):  # noqa: D102 - serves pages with the layout probe on request
        if self.path.startswith("/__navbook_viewport"):
            return self._viewport_frame()
        if "navbook-layout" not in self.path or not self.path.split("?")[0].endswith(".html"):
            return super().send_head()
        path = Path(self.translate_path(self.path.split("?")[0]))
        if not path.is_file():
            return super().send_head()
        body = path.read_bytes().replace(b"</body>", LAYOUT_PROBE.encode() + b"</body>", 1)
        return self._html(body)

    def _viewport_frame(self):
        """The page in an iframe ``w`` px wide: Chromium's window is at least 500 px wide."""
        q = urllib.parse.parse_qs(urllib.parse.urlsplit(self.path).query)
        page, width = q["page"][0], int(q["w"][0])
        body = VIEWPORT_FRAME.format(src=html.escape(page + "?navbook-layout"), w=width)
        return self._html(body.encode())

    def _html(self, body: bytes):
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        return io.BytesIO(body)

    def log_request(self, code="-", size="-"):  # noqa: D102 - records every request
        try:
            status = int(getattr(code, "value", code))
        except (TypeError, ValueError):
            status = 0
        type(self).log.append((status, self.path))

    def log_message(self, format, *args):  # keep pytest output quiet
        pass


@pytest.fixture(scope="module")
def server():
    if not (HTML / "index.html").is_file():
        _unavailable(f"no built book at {HTML} (run `make book` first)")
    handler = type("Handler", (_Handler,), {"log": []})
    httpd = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(handler, directory=str(HTML)))
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", handler.log
    finally:
        httpd.shutdown()
        httpd.server_close()


@pytest.fixture(scope="module")
def chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        _unavailable("no `chromium` on PATH (make browser installs it with apt-get)")
    return exe


def _run_chromium(exe: str, url: str, *extra: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory(prefix="navbook-chromium-") as profile:
        cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
               f"--virtual-time-budget={VIRTUAL_TIME_MS}", *extra, url]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


class _Text(html.parser.HTMLParser):
    """Visible text outside code, scripts and styles; plus tags with classes and sources."""

    SKIP = {"script", "style", "pre", "code", "textarea", "mjx-container", "mjx-assistive-mml"}

    def __init__(self) -> None:
        super().__init__()
        self.depth = 0
        self.text: list[str] = []
        self.classes: list[str] = []
        self.images: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.classes.append(a.get("class") or "")
        if tag == "img":
            self.images.append(a.get("src") or "")
        if tag in self.SKIP:
            self.depth += 1

    def handle_endtag(self, tag):
        if tag in self.SKIP and self.depth:
            self.depth -= 1

    def handle_data(self, data):
        if not self.depth:
            self.text.append(data)


PAGES = _pages()


def test_book_was_built():
    if not PAGES:
        _unavailable(f"no built book at {HTML} (run `make book` first)")
    names = {p.relative_to(HTML).as_posix() for p in PAGES}
    assert "index.html" in names
    assert any(n.startswith("chapters/") for n in names), names


def test_no_remote_addresses_in_html():
    """Offline: no page loads anything from a CDN or another host."""
    if not PAGES:
        _unavailable(f"no built book at {HTML} (run `make book` first)")
    bad = {}
    pattern = re.compile(r"""(?:src|href)\s*=\s*["']((?:https?:)?//[^"']+)|"(https?://[^"]+\.(?:js|css))\"""")
    for page in PAGES:
        hits = [m.group(1) or m.group(2) for m in pattern.finditer(page.read_text("utf-8"))]
        # links a reader may click (references to papers, the toolbox's home) are fine;
        # only resources the page would *load* are not.
        loads = [h for h in hits if re.search(r"\.(?:js|css|woff2?|ttf|png|svg|jpg)(?:[?#]|$)", h)]
        if loads:
            bad[page.name] = loads
    assert not bad, f"pages load remote resources: {bad}"


@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(HTML).as_posix() for p in PAGES])
def test_page_renders(page: Path, server, chromium):
    base, log = server
    rel = page.relative_to(HTML).as_posix()
    url = f"{base}/{rel}"
    source = page.read_text("utf-8")

    log.clear()
    dom_run = _run_chromium(chromium, url, "--dump-dom")
    assert dom_run.returncode == 0, dom_run.stderr[-2000:]
    dom = dom_run.stdout
    assert "</html>" in dom, f"{rel}: chromium returned no DOM: {dom_run.stderr[-1000:]}"

    SHOTS.mkdir(parents=True, exist_ok=True)
    shot = SHOTS / (rel.replace("/", "__").removesuffix(".html") + ".png")
    shot_run = _run_chromium(chromium, url, f"--screenshot={shot}", "--window-size=1280,2400")
    assert shot.is_file() and shot.stat().st_size > 10_000, (
        f"{rel}: no screenshot: {shot_run.stderr[-1000:]}")

    # /favicon.ico is asked for by the browser itself, not by the page
    missing = sorted({path for status, path in log if status >= 400 and path != "/favicon.ico"})
    assert not missing, f"{rel}: the page requested missing resources: {missing}"

    parsed = _Text()
    parsed.feed(dom)
    text = "".join(parsed.text)
    classes = " ".join(parsed.classes)

    # error output of a cell: tracebacks, stderr streams, myst-nb error boxes
    assert "Traceback (most recent call last)" not in dom, f"{rel}: a traceback is shown"
    for cls in ("output traceback", "output stderr", "cell_output_error", "nb-error"):
        assert cls not in classes, f"{rel}: shows an element of class {cls!r}"
    assert not re.search(r"\b\w+Error: ", text), f"{rel}: shows an error message"

    # images: every <img> is served (no 404, checked above), non-empty, and has a source
    for src in parsed.images:
        assert src, f"{rel}: an <img> without src"
        if src.startswith("data:"):
            assert len(src) > 200, f"{rel}: an empty inline image"

    # math: every math element of the page was typeset by MathJax, no raw TeX is left
    n_math = len(re.findall(r'class="math notranslate nohighlight"', source))
    n_typeset = dom.count("<mjx-container")
    assert n_typeset >= n_math, (
        f"{rel}: {n_math} math elements but {n_typeset} typeset by MathJax")
    for raw in ("\\(", "\\[", "$$", "\\begin{"):
        assert raw not in text, f"{rel}: raw TeX {raw!r} left in the text"

    # Markdown tables were rendered as tables, not left as a paragraph of pipes
    raw_table = re.search(r"\|\s*:?-{3,}:?\s*\|", text)
    assert not raw_table, f"{rel}: a raw Markdown table is shown: {text[raw_table.start():][:80]!r}"

    # interactive parts work without a kernel
    n_anim = source.count('class="animation"')
    assert dom.count('class="animation"') == n_anim
    # every static animation is captioned with the parameters of the frame it shows
    assert dom.count('class="navbook-frame-label"') >= n_anim, (
        f"{rel}: {n_anim} animations but fewer captions naming their parameters")
    if "application/vnd.jupyter.widget-view+json" in source:
        assert "jupyter-widgets" in classes, f"{rel}: widget views were not rendered"


@pytest.mark.parametrize("width", [1280, 390], ids=["desktop", "phone"])
@pytest.mark.parametrize("page", PAGES, ids=[p.relative_to(HTML).as_posix() for p in PAGES])
def test_page_fits_the_viewport(page: Path, width: int, server, chromium):
    """No page is wider than the viewport; code and outputs wrap or scroll in their box."""
    base, _log = server
    rel = page.relative_to(HTML).as_posix()
    if 'http-equiv="Refresh"' in page.read_text("utf-8"):
        pytest.skip(f"{rel} only redirects")
    frame = f"{base}/__navbook_viewport?w={width}&page=" + urllib.parse.quote(f"/{rel}")
    run = _run_chromium(chromium, frame, "--dump-dom", f"--window-size={width + 120},1000")
    assert run.returncode == 0, run.stderr[-2000:]
    m = re.search(r'data-navbook-layout="([^"]*)"', run.stdout)
    assert m, f"{rel}: the layout probe did not run"
    layout = json.loads(html.unescape(m.group(1)))
    assert layout["viewport"] <= width, layout      # (a vertical scrollbar may take some)
    assert layout["width"] <= layout["viewport"] + 1, (
        f"{rel} at {width} px: the page is {layout['width']} px wide, wider than the viewport "
        f"({layout['viewport']} px)")
    assert not layout["cut"], f"{rel} at {width} px: cut horizontally: {sorted(set(layout['cut']))}"
    assert not layout["spill"], (
        f"{rel} at {width} px: reaches out of the page: {sorted(set(layout['spill']))}")
