"""The documentation site: (a) the built pages in a real browser, offline (nothing loaded
from outside, code blocks wrapping, the scorecard linked to full size), and (b) every
``gsp-drake`` command line the docs show, parsed by the CLI's own parser, so the docs cannot
drift from the CLI; (c) the sources speak to users (no project-tracker words, counts and
cross-references true).

(a) needs a build (``python -m sphinx -W -b html docs docs/_build/html``, which ``.ci/run``
makes) named by ``GSP_DRAKE_DOCS_BUILD``; building the site here would take the suite
minutes, so without it the browser test is skipped and says so. (b) reads the Markdown
sources and runs in well under a second.
"""

import os
import re
import shlex
import subprocess
import sys
import time
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from gsp_drake.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
EXAMPLES = ROOT / "examples"
BUILD = os.environ.get("GSP_DRAKE_DOCS_BUILD")

BROWSER_WINDOW = "1280,900"  # the conftest's browser
FENCE = re.compile(r"^(```+|~~~+)")


# ------------------------------------------------------------------ (b) the command lines


def _fenced_lines(text):
    """The lines inside the code fences of a Markdown text, backslash continuations joined."""
    lines, fence, pending = [], None, ""
    for line in text.splitlines():
        match = FENCE.match(line.strip())
        if match and (fence is None or line.strip().startswith(fence)):
            fence = None if fence else match.group(1)
            continue
        if fence is None:
            continue
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        lines.append(pending + line)
        pending = ""
    return lines


def _example_lines(text):
    """The ``gsp-drake`` lines an example shows in its text (``# gsp-drake ...`` or in a
    docstring line of its own)."""
    return [re.sub(r"^#\s*", "", line) for line in text.splitlines()]


def _commands(line):
    """Each ``gsp-drake`` command of a shell line (``a && gsp-drake b``: b)."""
    found = []
    for part in line.split("&&"):
        part = part.strip()
        if part.startswith("$ "):
            part = part[2:]
        if part.startswith("gsp-drake "):
            found.append(part)
    return found


def shown_commands():
    """(where, command) of every ``gsp-drake`` command line the docs show in a code block,
    the README and the gallery's examples included."""
    shown = []
    for path in [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]:
        if "_build" in path.parts:
            continue
        for line in _fenced_lines(path.read_text()):
            shown += [(path.relative_to(ROOT), c) for c in _commands(line)]
    for path in sorted(EXAMPLES.glob("*.py")):
        for line in _example_lines(path.read_text()):
            shown += [(path.relative_to(ROOT), c) for c in _commands(line.strip())]
    return shown


COMMANDS = shown_commands()


def test_the_docs_show_commands():
    # The parse test below must not pass on nothing: the guides show dozens.
    assert len(COMMANDS) >= 30, COMMANDS
    shown = {c.split()[1] for _, c in COMMANDS}
    for command in ("simulate", "reproduce", "sweep", "score", "tune", "calibrate", "cue",
                    "workspace", "fk-benchmark", "generate-model", "hardware-sim", "control"):
        assert command in shown, f"no page shows gsp-drake {command}"


@pytest.mark.parametrize(("where", "command"), COMMANDS,
                         ids=[f"{w}:{c[:60]}" for w, c in COMMANDS])
def test_every_command_shown_parses(where, command, capsys):
    argv = shlex.split(command, comments=True)[1:]
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:
        pytest.fail(f"{where}: `{command}` does not parse (exit {stop.code}): "
                    f"{capsys.readouterr().err.strip()}")
    assert callable(getattr(args, "run", None)), f"{where}: `{command}` selects no command"


def test_a_wrong_command_would_be_caught(capsys):
    # The check above is not vacuous: the parser refuses an option it does not have.
    with pytest.raises(SystemExit):
        build_parser().parse_args(shlex.split("simulate --scenario complex_trajectory "
                                              "--no-such-option"))
    assert "no-such-option" in capsys.readouterr().err


# ------------------------------------------------------------------ (c) words to users


def _sources():
    """The texts a reader of the docs reads: the README, the Markdown pages and the gallery's
    examples (their pages)."""
    pages = [ROOT / "README.md", *sorted(DOCS.rglob("*.md")), *sorted(EXAMPLES.glob("*.py"))]
    return [p for p in pages if not {"_build", "auto_examples", "api"} & set(p.parts)]


# The project tracker's words: a user has no issue or brief to read.
TRACKER_WORDS = re.compile(r"\b(issues?|issue's|brief|brief's)\b|the issue asks", re.IGNORECASE)


def test_the_docs_speak_to_users_not_to_the_tracker():
    found = [f"{path.relative_to(ROOT)}:{number}: {line.strip()}"
             for path in _sources()
             for number, line in enumerate(path.read_text().splitlines(), 1)
             if TRACKER_WORDS.search(line)]
    assert not found, "\n".join(found)
    assert TRACKER_WORDS.search("within the issue's bounds")  # the check sees what it must


def _collected_tests():
    done = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q",
                           "-p", "no:cacheprovider", str(ROOT / "tests")],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    match = re.search(r"^(\d+) tests? collected", done.stdout, re.MULTILINE)
    assert match, done.stdout[-2000:] + done.stderr[-2000:]
    return int(match.group(1))


def test_the_test_count_the_docs_state_is_about_right():
    # A count that stays true: "about N tests" within 15 % of the suite's, never an exact one.
    stated = []
    for path in (ROOT / "README.md", DOCS / "getting-started.md"):
        text = path.read_text()
        exact = re.findall(r"(?<!about )(?<!some )(?<!over )\b\d+ tests\b", text)
        assert not exact, f"{path.name} states an exact test count: {exact}"
        stated += [int(n) for n in re.findall(r"\babout (\d+) tests\b", text)]
    assert len(stated) == 2, stated
    collected = _collected_tests()
    for count in stated:
        assert abs(count - collected) <= 0.15 * collected, (count, collected)


def test_a_page_speaking_of_figures_above_has_them_above():
    for path in _sources():
        text = path.read_text()
        for match in re.finditer(r"figures? above", text):
            before = text[:match.start()]
            assert "![" in before or "{image}" in before or "{figure}" in before, \
                f"{path.relative_to(ROOT)}: {match.group(0)!r} with no figure above it"


# ------------------------------------------------------------------ (a) the built site


@pytest.fixture(scope="module")
def site():
    if not BUILD:
        pytest.skip("no documentation build to check: set GSP_DRAKE_DOCS_BUILD to the output "
                    "of `python -m sphinx -W -b html docs docs/_build/html` (.ci/run does)")
    site = Path(BUILD).resolve()
    assert (site / "index.html").is_file(), f"GSP_DRAKE_DOCS_BUILD={BUILD} holds no index.html"
    return site


def _remote(urls):
    return [u for u in urls if not u.startswith(("file:", "data:", "blob:", "about:"))]


def _open(browser, page):
    browser.get_log("browser")  # only this page's messages below
    browser.get(page.as_uri())
    time.sleep(1.0)
    severe = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    loaded = browser.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")
    return severe, loaded


@pytest.mark.parametrize("page", ["index.html", "guides/meshcat.html"])
def test_a_page_renders_offline(site, browser, page):
    path = site / page
    assert path.is_file(), f"the build has no {page}"
    severe, loaded = _open(browser, path)
    assert not severe, severe
    assert not _remote(loaded), _remote(loaded)
    assert "gsp-drake" in browser.title
    text = browser.find_element("css selector", "main").text
    assert len(text) > 500, f"{page} shows almost nothing: {text[:200]!r}"
    for iframe in browser.find_elements("css selector", "iframe"):
        # An embedded replay: a file shipped with the site, itself loading nothing remote.
        source = iframe.get_attribute("src")
        assert source.startswith("file:"), source
        assert Path(unquote(urlparse(source).path)).is_file(), f"{page}: {source} is missing"
        browser.switch_to.frame(iframe)
        inner = browser.execute_script(
            "return performance.getEntriesByType('resource').map(e => e.name)")
        browser.switch_to.default_content()
        assert not _remote(inner), _remote(inner)
    severe = [e["message"] for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert not severe, severe


def test_the_systems_render_as_boxes(site):
    # The ``.. pydrake_system::`` blocks of the docstrings, as Drake draws them.
    page = (site / "api" / "gsp_drake.control.base.html").read_text()
    assert page.count('class="pydrake-system-figure"') >= 1
    assert "pydrake-system-box" in page and "leg_space_dynamics" in page
    assert "pydrake_system::" not in page  # no block left as text


# Tags and attributes that make a browser load something (a link <a href> only navigates).
LOADING = {"script": ("src",), "img": ("src", "srcset"), "source": ("src", "srcset"),
           "iframe": ("src",), "video": ("src", "poster"), "audio": ("src",),
           "embed": ("src",), "object": ("data",), "track": ("src",), "input": ("src",)}
LINK_LOADS = {"stylesheet", "icon", "shortcut", "preload", "modulepreload", "prefetch",
              "manifest", "apple-touch-icon", "mask-icon", "preconnect", "dns-prefetch"}
CSS_URL = re.compile(r"""(?:url\(\s*['"]?|@import\s+['"])([^'")\s]+)""")


def _external(url):
    url = url.strip()
    return url.startswith("//") or urlparse(url).scheme in ("http", "https")


class _Loads(HTMLParser):
    """Every URL an HTML page makes the browser load (tags, inline styles, <style> blocks)."""

    def __init__(self):
        super().__init__()
        self.urls, self._style = [], False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        names = LOADING.get(tag, ())
        if tag == "link" and LINK_LOADS & set((attrs.get("rel") or "").lower().split()):
            names = ("href",)
        for name in names:
            for part in (attrs.get(name) or "").split(","):
                if part.strip():
                    self.urls.append(part.split()[0])
        self.urls += CSS_URL.findall(attrs.get("style") or "")
        self._style = tag == "style"

    def handle_endtag(self, tag):
        self._style = False

    def handle_data(self, data):
        if self._style:  # a <style> block: its url()/@import and any tag written inside it
            self.urls += CSS_URL.findall(data)
            self.urls += re.findall(r"""(?:href|src)=["']([^"']+)""", data)


def external_loads(html):
    parser = _Loads()
    parser.feed(html)
    return [u for u in parser.urls if _external(u)]


def test_the_external_load_check_sees_each_kind():
    # Not vacuous: each way a page loads from outside is caught, a plain link is not.
    for html in ('<script src="https://code.jquery.com/jquery-3.7.0.js"></script>',
                 '<link href="//cdn.example.org/a.css" rel="stylesheet" />',
                 '<img src="http://example.org/a.png">',
                 '<style scoped><link href="https://cdn.datatables.net/x.css" rel="stylesheet">'
                 "</style>",
                 "<style>@font-face { src: url(https://fonts.example.org/f.woff2) }</style>",
                 '<div style="background: url(\'//example.org/b.png\')"></div>'):
        assert external_loads(html), html
    assert not external_loads('<a href="https://drake.mit.edu">Drake</a>'
                              '<script src="_static/doctools.js"></script>')


def test_no_built_page_loads_anything_from_outside(site):
    pages = sorted(site.rglob("*.html"))
    assert len(pages) > 50, len(pages)
    found = {str(p.relative_to(site)): external_loads(p.read_text(errors="replace"))
             for p in pages}
    for sheet in sorted(site.rglob("*.css")):
        found[str(sheet.relative_to(site))] = [
            u for u in CSS_URL.findall(sheet.read_text(errors="replace")) if _external(u)]
    found = {page: urls for page, urls in found.items() if urls}
    assert not found, found
    assert not list(site.rglob("sg_execution_times.html"))  # its DataTables come from a CDN


def test_code_blocks_wrap_their_long_lines(site):
    css = re.sub(r"/\*.*?\*/", "", (site / "_static" / "gsp_drake.css").read_text(), flags=re.S)
    rule = re.search(r"(?:^|\})\s*pre\s*\{([^}]*)\}", css)
    assert rule and re.search(r"white-space:\s*pre-wrap", rule.group(1)), css
    for page in ("index.html", "guides/calibration.html", "guides/cueing.html",
                 "guides/lcm.html", "api/gsp_drake.kinematics.forward.html"):
        assert "_static/gsp_drake.css" in (site / page).read_text(), f"{page} lacks the rule"


@pytest.mark.parametrize("page", ["guides/calibration.html", "guides/cueing.html",
                                  "guides/lcm.html"])
def test_no_code_block_hides_its_right_part(site, browser, page):
    browser.get((site / page).as_uri())
    widths = browser.execute_script(
        "return [...document.querySelectorAll('main pre')]"
        ".map(e => [e.scrollWidth, e.clientWidth, e.textContent.slice(0, 60)])")
    assert widths, f"{page} has no code block"
    hidden = [(text, scroll, client) for scroll, client, text in widths if scroll > client + 1]
    assert not hidden, hidden


def test_the_scorecard_on_the_index_page_links_to_its_full_size(site):
    page = (site / "index.html").read_text()
    link = re.search(r'<a [^>]*href="(_images/scorecard\.png)"[^>]*>\s*<img [^>]*'
                     r'src="_images/scorecard\.png"', page)
    assert link, "the index page's scorecard is not a link to the full-size image"
    assert (site / link.group(1)).is_file()
