"""The documentation site: (a) the built pages in a real browser, offline, and (b) every
``gsp-drake`` command line the docs show, parsed by the CLI's own parser, so the docs cannot
drift from the CLI.

(a) needs a build (``python -m sphinx -W -b html docs docs/_build/html``, which ``.ci/run``
makes) named by ``GSP_DRAKE_DOCS_BUILD``; building the site here would take the suite
minutes, so without it the browser test is skipped and says so. (b) reads the Markdown
sources and runs in well under a second.
"""

import os
import re
import shlex
import time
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
