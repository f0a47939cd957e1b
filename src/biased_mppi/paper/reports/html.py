"""A small Markdown -> self-contained HTML converter for the reproduction report.

Handles what the report uses: ATX headings, pipe tables, bullet lists, paragraphs, images on their own
line (``![alt](path)``, embedded as base64 data URIs), and inline ``code``, **bold**, *emphasis*.
Everything else is escaped text.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

__all__ = ["markdown_to_html"]

MIME = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".svg": "image/svg+xml"}
BULLET = re.compile(r"^[-*]\s+")
IMAGE = re.compile(r"^!\[(?P<alt>[^\]]*)\]\((?P<src>[^)\s]+)\)$")
STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70rem; margin: 2rem auto; padding: 0 1rem; line-height: 1.45;
       color: #222; }
table { border-collapse: collapse; margin: 0.8rem 0; font-size: 0.9rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right; }
th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
code { background: #f4f4f4; padding: 0 0.2rem; border-radius: 3px; }
img { max-width: 100%; display: block; margin: 0.8rem 0 0.2rem; }
h1, h2, h3 { line-height: 1.2; }
"""


def _inline(text: str) -> str:
    out, pos = [], 0
    for m in re.finditer(r"`([^`]+)`", text):  # code spans first: their content is literal
        out.append(_emphasis(html.escape(text[pos:m.start()])))
        out.append(f"<code>{html.escape(m.group(1))}</code>")
        pos = m.end()
    out.append(_emphasis(html.escape(text[pos:])))
    return "".join(out)


def _emphasis(escaped: str) -> str:
    escaped = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)
    return re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", escaped)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _image(alt: str, src: str, base: Path, linked: tuple[str, ...] = ()) -> str:
    path = base / src
    mime = MIME.get(path.suffix.lower())
    if mime is None or not path.is_file():
        return f"<p><em>missing image: {html.escape(src)}</em></p>"
    if path.suffix.lower() in linked:  # referenced, not embedded: shown when the page sits beside its folders
        return f'<img alt="{html.escape(alt, quote=True)}" src="{html.escape(src, quote=True)}">'
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt, quote=True)}" src="data:{mime};base64,{data}">'


def markdown_to_html(text: str, base: str | Path = ".", title: str = "report", linked: tuple[str, ...] = ()) -> str:
    """A complete HTML page for ``text``; images are read relative to ``base`` and embedded, but those whose
    suffix is in ``linked`` (e.g. ``(".gif",)``), which are referenced by their relative path."""
    base = Path(base)
    body: list[str] = []
    paragraph: list[str] = []
    lines = text.splitlines()

    def flush() -> None:
        if paragraph:
            body.append("<p>" + _inline(" ".join(paragraph)) + "</p>")
            paragraph.clear()

    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        stripped = line.strip()
        heading = re.match(r"^(#{1,6})\s+(.*)$", stripped)
        image = IMAGE.match(stripped)
        if not stripped:
            flush()
        elif heading:
            flush()
            level = len(heading.group(1))
            body.append(f"<h{level}>{_inline(heading.group(2))}</h{level}>")
        elif image:
            flush()
            body.append(_image(image.group("alt"), image.group("src"), base, linked))
        elif stripped.startswith("|") and i + 1 < len(lines) and re.match(r"^\|?\s*:?-+", lines[i + 1].strip()):
            flush()
            rows = [_cells(stripped)]
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                rows.append(_cells(lines[i]))
                i += 1
            head = "".join(f"<th>{_inline(c)}</th>" for c in rows[0])
            cells = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rows[1:])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{cells}</tbody></table>")
            continue
        elif BULLET.match(stripped):
            flush()
            items = []
            while i < len(lines) and BULLET.match(lines[i].strip()):
                items.append("<li>" + _inline(BULLET.sub("", lines[i].strip())) + "</li>")
                i += 1
            body.append("<ul>" + "".join(items) + "</ul>")
            continue
        else:
            paragraph.append(stripped)
        i += 1
    flush()
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            + "\n".join(body) + "\n</body>\n</html>\n")
