"""The report as a document tree, and its two renderings: HTML (jinja2, autoescaped) and Markdown.

Both renderings walk the same tree, so the HTML and the Markdown hold the same tables, in the same
order, with the same figure files. All text in the tree is plain text: names that come from user
plug-ins (controllers, scenarios, messages) are escaped on the way out — by jinja2's autoescape in
HTML, and by :func:`markdown_text` (HTML entities plus backslash escapes) in Markdown, where a raw
``<script>`` would otherwise reach any renderer that passes HTML through.

The HTML is one self-contained page: inline CSS, no script, no web font, no CDN; figures are PNG
files in ``figures/`` next to it, referenced by relative path, so it opens offline.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field
from html import escape
from typing import Any

from soarbench.extras import require


@dataclass(frozen=True)
class Cell:
    """One table cell: plain text and a style (``yes``, ``no``, ``na``, ``warn``, ``num`` or ``""``)."""

    text: str
    style: str = ""


@dataclass(frozen=True)
class Table:
    kind = "table"
    id: str
    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class Paragraph:
    kind = "paragraph"
    text: str
    lead: str = ""  # a bold lead-in ("Finding:"), plain text


@dataclass(frozen=True)
class Bullets:
    kind = "bullets"
    items: tuple[str, ...]


@dataclass(frozen=True)
class FigureRef:
    kind = "figure"
    path: str  # relative POSIX path from the report's folder, e.g. figures/t2-....png
    caption: str


Block = Table | Paragraph | Bullets | FigureRef


@dataclass
class Section:
    id: str
    title: str
    blocks: list[Block] = field(default_factory=list)
    children: list[Section] = field(default_factory=list)


def cell(text: object, style: str = "") -> Cell:
    return Cell(str(text), style)


# ------------------------------------------------------------------------------------- HTML

_CSS = """
body { font-family: "DejaVu Sans", Arial, sans-serif; margin: 2em auto; max-width: 78em; color: #222;
       line-height: 1.4; padding: 0 1em; }
h1 { border-bottom: 2px solid #444; }
h2 { border-bottom: 1px solid #999; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
caption { text-align: left; font-style: italic; padding: 0.3em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; vertical-align: top; }
th { background: #eee; text-align: left; }
td { overflow-wrap: break-word; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
#summary td.num { white-space: normal; }
td.yes { background: #dff0d8; }
td.no { background: #f2dede; }
td.na { background: #f5f5f5; color: #666; }
td.warn { background: #fcf8e3; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
nav ul { columns: 2; }
code { font-size: 0.95em; }
"""

_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{{ title }}</title>
<style>{{ css|safe }}</style>
</head>
<body>
<h1>{{ title }}</h1>
<nav>
<ul>
{%- for section in sections %}
<li><a href="#{{ section.id }}">{{ section.title }}</a></li>
{%- endfor %}
</ul>
</nav>
{%- macro render_table(t) %}
<table id="{{ t.id }}">
{%- if t.caption %}
<caption>{{ t.caption }}</caption>
{%- endif %}
<thead><tr>{% for h in t.header %}<th>{{ h }}</th>{% endfor %}</tr></thead>
<tbody>
{%- for row in t.rows %}
<tr>{% for c in row %}<td{% if c.style %} class="{{ c.style }}"{% endif %}>{{ c.text }}</td>{% endfor %}</tr>
{%- endfor %}
</tbody>
</table>
{%- endmacro %}
{%- macro render_section(section, level) %}
<section id="{{ section.id }}">
<h{{ level }}>{{ section.title }}</h{{ level }}>
{%- for block in section.blocks %}
{%- if block.kind == "table" %}{{ render_table(block) }}
{%- elif block.kind == "paragraph" %}
<p>{% if block.lead %}<strong>{{ block.lead }}</strong> {% endif %}{{ block.text }}</p>
{%- elif block.kind == "bullets" %}
<ul>
{%- for item in block.items %}
<li>{{ item }}</li>
{%- endfor %}
</ul>
{%- elif block.kind == "figure" %}
<figure>
<img src="{{ block.path }}" alt="{{ block.caption }}">
<figcaption>{{ block.caption }}</figcaption>
</figure>
{%- endif %}
{%- endfor %}
{%- for child in section.children %}{{ render_section(child, level + 1) }}{% endfor %}
</section>
{%- endmacro %}
{%- for section in sections %}{{ render_section(section, 2) }}{% endfor %}
</body>
</html>
"""

@functools.cache
def _environment() -> Any:
    """jinja2's environment, made on the first page (jinja2 comes with soarbench[report])."""
    jinja2 = require("jinja2", "the HTML report")
    return jinja2.Environment(
        autoescape=True,  # every value is escaped: plug-in names and messages are untrusted text
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=False,
        lstrip_blocks=False,
    )


def render_html(title: str, sections: list[Section]) -> str:
    """The whole page as one string (UTF-8 text, ``\\n`` line ends)."""
    # the CSS is this module's constant, the one value not escaped: inside <style> an entity such as
    # &#34; is not decoded, so escaping would break it
    return str(_environment().from_string(_TEMPLATE).render(title=title, css=_CSS.strip(), sections=sections))


# --------------------------------------------------------------------------------- Markdown

# Characters that start emphasis, links, code, tables or strike-through in CommonMark / GFM.
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]|~])")
_WHITESPACE = re.compile(r"\s+")


def markdown_text(text: str) -> str:
    """Plain text made inert in Markdown: one line, HTML entities for ``<>&``, backslash escapes."""
    flat = _WHITESPACE.sub(" ", str(text)).strip()
    return _MARKDOWN_SPECIAL.sub(r"\\\1", escape(flat, quote=False))


def _markdown_table(table: Table) -> list[str]:
    lines = []
    if table.caption:
        lines += [f"*{markdown_text(table.caption)}*", ""]
    lines.append("| " + " | ".join(markdown_text(h) for h in table.header) + " |")
    lines.append("|" + "|".join("---" for _ in table.header) + "|")
    for row in table.rows:
        lines.append("| " + " | ".join(markdown_text(c.text) for c in row) + " |")
    return lines


def _markdown_section(section: Section, level: int) -> list[str]:
    lines = [f"<a id=\"{escape(section.id)}\"></a>", "", f"{'#' * level} {markdown_text(section.title)}", ""]
    for block in section.blocks:
        if isinstance(block, Table):
            lines += _markdown_table(block)
        elif isinstance(block, Paragraph):
            lead = f"**{markdown_text(block.lead)}** " if block.lead else ""
            lines.append(lead + markdown_text(block.text))
        elif isinstance(block, Bullets):
            lines += [f"- {markdown_text(item)}" for item in block.items]
        elif isinstance(block, FigureRef):
            # the path is generated by the report (safe characters only); the caption is escaped
            lines.append(f"![{markdown_text(block.caption)}]({block.path})")
        lines.append("")
    for child in section.children:
        lines += _markdown_section(child, level + 1)
    return lines


def render_markdown(title: str, sections: list[Section]) -> str:
    """The same document as Markdown (GitHub-flavoured tables), figures by relative path."""
    lines = [f"# {markdown_text(title)}", ""]
    lines += [f"- [{markdown_text(s.title)}](#{s.id})" for s in sections]
    lines.append("")
    for section in sections:
        lines += _markdown_section(section, 2)
    return "\n".join(lines).rstrip("\n") + "\n"
