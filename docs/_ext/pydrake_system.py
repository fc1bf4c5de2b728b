"""Sphinx extension: the ``.. pydrake_system::`` blocks of our docstrings as Drake's
documentation draws them, a box with the system's name and its ports (inputs on the left,
outputs on the right).

Drake renders these blocks with an extension of its own documentation build, which is not
packaged; this is a small equivalent. The block's body is YAML::

    .. pydrake_system::

        name: LegController
        input_ports:
        - leg_lengths
        - leg_space_dynamics
        output_ports:
        - leg_forces

Every malformed block (not YAML, not a mapping, no ``name``, a port list that is not a list
of names, an unknown key) is a Sphinx warning naming the block, so ``-W`` stops the build.

The extension also checks the documented API (``gsp_public_api`` in conf.py): each public
name given there needs a docstring with a summary line, an ``Args:`` section when it takes
arguments and a ``Returns:`` section when it returns something, and type hints on its
parameters and its return. A name that lacks any of them is a warning (an error under -W).
"""

from __future__ import annotations

import dataclasses
import html
import importlib
import inspect
import re
import typing

import yaml
from docutils import nodes
from docutils.parsers.rst import Directive
from sphinx.application import Sphinx
from sphinx.util import logging

logger = logging.getLogger(__name__)

KEYS = ("name", "input_ports", "output_ports")


class PydrakeSystemDirective(Directive):
    """``.. pydrake_system::`` with a YAML body: the system's box and its ports."""

    has_content = True
    required_arguments = 0
    optional_arguments = 0

    def run(self) -> list[nodes.Node]:
        where = self.state_machine.get_source_and_line(self.lineno)
        text = "\n".join(self.content)
        try:
            spec = parse_block(text)
        except ValueError as error:
            logger.warning("pydrake_system block: %s", error, location=where)
            return [nodes.literal_block(text, text)]
        html_text = render_html(spec)
        raw = nodes.raw("", html_text, format="html")
        # Other builders (LaTeX, text, man) get the ports as a literal block.
        fallback = nodes.literal_block(text, render_text(spec))
        only_html = nodes.container(classes=["pydrake-system"])
        only_html += raw
        return [only_html, _not_html(fallback)]


def _not_html(node: nodes.Node) -> nodes.Node:
    from sphinx.addnodes import only

    wrapper = only(expr="not html")
    wrapper += node
    return wrapper


def parse_block(text: str) -> dict:
    """The block's YAML as {name, input_ports, output_ports}.

    Args:
        text: the directive's body.

    Returns:
        The name (str) and the two port lists (lists of str).

    Raises:
        ValueError: naming what is wrong with the block.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ValueError(f"not YAML: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"must be a YAML mapping with {', '.join(KEYS)}, got {data!r}")
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ValueError(f"unknown key {unknown[0]!r} (keys: {', '.join(KEYS)})")
    name = data.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"'name' must be the system's name, got {name!r}")
    spec = {"name": name}
    for key in ("input_ports", "output_ports"):
        ports = data.get(key) or []
        if not isinstance(ports, list) or not all(isinstance(p, str) and p.strip()
                                                  for p in ports):
            raise ValueError(f"{name}: {key!r} must be a list of port names, got {ports!r}")
        spec[key] = ports
    return spec


def render_html(spec: dict) -> str:
    """Drake's picture of a system: inputs with arrows in, the named box, outputs out.

    Args:
        spec: what ``parse_block`` returns.

    Returns:
        An HTML table (styled by ``_static/pydrake_system.css``).
    """
    def column(ports, side):
        if not ports:
            return "<td></td>"
        rows = "".join(
            f'<tr><td class="pydrake-system-{side}">'
            + (f"{html.escape(p)}&nbsp;&rarr;" if side == "input" else
               f"&rarr;&nbsp;{html.escape(p)}") + "</td></tr>" for p in ports)
        return f'<td class="pydrake-system-ports"><table>{rows}</table></td>'

    return ('<table class="pydrake-system-figure"><tr>'
            + column(spec["input_ports"], "input")
            + f'<td class="pydrake-system-box">{html.escape(spec["name"])}</td>'
            + column(spec["output_ports"], "output")
            + "</tr></table>")


def render_text(spec: dict) -> str:
    """The same as plain text, for builders other than HTML.

    Args:
        spec: what ``parse_block`` returns.

    Returns:
        A few lines: inputs, the name, outputs.
    """
    lines = [f"{p} ->" for p in spec["input_ports"]]
    lines.append(f"[ {spec['name']} ]")
    lines += [f"-> {p}" for p in spec["output_ports"]]
    return "\n".join(lines)


# --------------------------------------------------------------------- docstrings as text

# Our docstrings write mathematics as plain text: |s| is an absolute value, ‖x‖ a norm, a
# name like ``fault_`` may end in an underscore. To reStructuredText "|s|" is a substitution
# and "word_" a link, so both are escaped here, outside literal blocks and ``inline
# literals`` (where they are shown as written anyway). The package defines no substitutions
# and no link targets in its docstrings, so nothing that was meant as markup is lost.
_INLINE_LITERAL = re.compile(r"(``.+?``|:[\w:]+:`[^`]*`|`[^`]+`_?)")
_TRAILING_UNDERSCORE = re.compile(r"(?<=\w)_(?=[\s.,;:!?)\]}'\"]|$)")


def _escape_text(text: str) -> str:
    parts = _INLINE_LITERAL.split(text)
    for k in range(0, len(parts), 2):  # even parts: outside the literals and roles
        part = parts[k].replace("\\|", "|").replace("|", "\\|")
        parts[k] = _TRAILING_UNDERSCORE.sub(r"\\_", part)
    return "".join(parts)


def escape_plain_text(lines: list[str]) -> list[str]:
    """``|`` and a word's trailing ``_`` escaped outside literal blocks and inline literals.

    Args:
        lines: a docstring's lines (as autodoc gives them, after napoleon).

    Returns:
        The lines to parse as reStructuredText.
    """
    out, literal_indent, opens_literal = [], None, False
    for line in lines:
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None  # the literal block ended
            else:
                out.append(line)
                continue
        if opens_literal and stripped:
            opens_literal = False
        if stripped.startswith(("+-", "+=", "| ")) or stripped.startswith(".. "):
            out.append(line)  # a grid table, a line block, a directive or a comment
        else:
            out.append(_escape_text(line))
        if stripped.endswith("::") or stripped.startswith((".. code-block::", ".. code::",
                                                           ".. math::")):
            literal_indent = indent
    return out


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip())


def formulas_as_literal(lines: list[str]) -> list[str]:
    """A block indented (by 4 or more) after a paragraph becomes a literal block.

    Our docstrings set formulas and diagrams apart that way ("the law, per leg:" then the
    indented equations, one per line; a paragraph then an ASCII block diagram); as a block
    quote their lines would be run together into one paragraph (or refused, where a line is
    indented further), so the paragraph's colon is doubled (reStructuredText's ``::``), or a
    ``::`` line is put before the block.

    Args:
        lines: a docstring's lines (after napoleon: its sections are field lists by then).

    Returns:
        The lines with those blocks made literal.
    """
    out: list[str] = []
    literal_indent = None  # inside a literal block or a directive's content: its opener's
    for line in lines:
        stripped = line.strip()
        if literal_indent is not None:
            if stripped and _indent(line) <= literal_indent:
                literal_indent = None
            else:
                out.append(line)
                continue
        if stripped and out and not out[-1].strip():
            previous = next((p for p in reversed(out) if p.strip()), None)
            if previous is not None and _indent(line) >= _indent(previous) + 4 and \
                    not previous.strip().startswith((":", "..")) and \
                    not stripped.startswith((":", "..")):
                k = max(i for i, p in enumerate(out) if p.strip())
                if previous.rstrip().endswith(":"):
                    out[k] = previous.rstrip() + ":"
                else:
                    out[k + 1:k + 1] = ["", " " * _indent(previous) + "::"]
                literal_indent = _indent(previous)
                out.append(line)
                continue
        out.append(line)
        if stripped.endswith("::") or stripped.startswith(".. "):
            literal_indent = _indent(line)
    return out


def _process_docstring(app, what, name, obj, options, lines) -> None:
    lines[:] = escape_plain_text(formulas_as_literal(lines))


# --------------------------------------------------------------------- the API's own check


def _documented_parameters(obj) -> list[str]:
    """The parameters a callable's docstring must name (not self, cls, *args, **kwargs)."""
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p.name for p in signature.parameters.values()
            if p.name not in ("self", "cls")
            and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]


def _signature_problems(obj, what: str, *, needs_return: bool = True,
                        doc: str | None = None) -> list[str]:
    """Missing type hints and sections of one function or method."""
    problems = []
    try:
        signature = inspect.signature(obj)
    except (TypeError, ValueError):
        return problems
    doc = doc if doc is not None else inspect.getdoc(obj) or ""
    unhinted = [p.name for p in signature.parameters.values()
                if p.name not in ("self", "cls") and p.annotation is p.empty]
    if unhinted:
        problems.append(f"{what}: no type hint on {', '.join(unhinted)}")
    if needs_return and signature.return_annotation is signature.empty:
        problems.append(f"{what}: no return type hint")
    if _documented_parameters(obj) and "Args:" not in doc:
        problems.append(f"{what}: no 'Args:' section")
    returns = signature.return_annotation
    if needs_return and returns not in (None, "None", signature.empty) and \
            "Returns:" not in doc and "Yields:" not in doc:
        problems.append(f"{what}: no 'Returns:' section")
    return problems


def _own_members(cls) -> typing.Iterator[tuple[str, object]]:
    """The public methods and properties ``cls`` defines itself (not Drake's, not inherited
    from another of ours: those are checked where they are defined)."""
    fields = {f.name for f in dataclasses.fields(cls)} if dataclasses.is_dataclass(cls) \
        else set()
    for name, member in vars(cls).items():
        if name.startswith("_") or name in fields:
            continue
        if isinstance(member, property) or inspect.isfunction(member) or \
                isinstance(member, (classmethod, staticmethod)):
            yield name, member


def api_problems(names: dict[str, list[str]], exempt: typing.Collection[str] = ()
                 ) -> list[str]:
    """What the documented API lacks: docstrings, sections, type hints.

    Args:
        names: module -> the public names it exports (its ``__all__``).
        exempt: fully qualified names not checked (each with its reason in conf.py).

    Returns:
        One line per problem (empty when the API is complete).
    """
    problems, seen = [], set()
    for module_name, exported in names.items():
        module = importlib.import_module(module_name)
        for name in exported:
            obj = getattr(module, name)
            home = getattr(obj, "__module__", module_name)
            qualified = f"{home}.{getattr(obj, '__qualname__', name)}" \
                if (inspect.isclass(obj) or inspect.isfunction(obj)) else f"{module_name}.{name}"
            if qualified in seen or qualified in exempt:
                continue
            seen.add(qualified)
            problems += _object_problems(obj, qualified, exempt)
    return problems


def _object_problems(obj, qualified: str, exempt) -> list[str]:
    if not (inspect.isclass(obj) or inspect.isfunction(obj)):
        return []  # data (a constant): documented by a comment in its module
    doc = inspect.getdoc(obj)
    if not doc or not doc.strip():
        return [f"{qualified}: no docstring"]
    problems = []
    if inspect.isfunction(obj):
        return _signature_problems(obj, qualified)
    own_init = vars(obj).get("__init__")
    if own_init is not None and inspect.isfunction(own_init) and \
            not dataclasses.is_dataclass(obj) and _documented_parameters(own_init):
        problems += [p.replace(f"{qualified}.__init__", qualified) for p in
                     _signature_problems(own_init, f"{qualified}.__init__",
                                         needs_return=False, doc=doc)]
    if dataclasses.is_dataclass(obj) and "Attributes:" not in doc and "Args:" not in doc:
        problems.append(f"{qualified}: a dataclass without an 'Attributes:' section")
    for name, member in _own_members(obj):
        what = f"{qualified}.{name}"
        if what in exempt:
            continue
        target = member.fget if isinstance(member, property) else \
            getattr(member, "__func__", member)
        # An override without a docstring of its own inherits its base's (as autodoc shows).
        inherited = inspect.getdoc(getattr(obj, name)) if not isinstance(member, property) \
            else inspect.getdoc(member)
        if not (inherited or "").strip():
            problems.append(f"{what}: no docstring")
            continue
        if isinstance(member, property):
            if inspect.signature(target).return_annotation is inspect.Signature.empty:
                problems.append(f"{what}: no return type hint")
            continue
        problems += _signature_problems(target, what, doc=inherited)
    return problems


def check_api(app: Sphinx) -> None:
    """Warns (an error under -W) for each problem of ``api_problems`` on conf.py's
    ``gsp_public_api``."""
    names = app.config.gsp_public_api
    if not names:
        return
    for problem in api_problems(names, app.config.gsp_public_api_exempt):
        logger.warning("public API: %s", problem, type="gsp_api", subtype="docstring")


def setup(app: Sphinx) -> dict:
    """Registers the directive, its style sheet and the API check.

    Args:
        app: the Sphinx application.

    Returns:
        The extension's metadata.
    """
    app.add_directive("pydrake_system", PydrakeSystemDirective)
    app.add_css_file("pydrake_system.css")
    app.add_config_value("gsp_public_api", {}, "env")
    app.add_config_value("gsp_public_api_exempt", (), "env")
    app.connect("builder-inited", check_api)
    app.connect("autodoc-process-docstring", _process_docstring)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
