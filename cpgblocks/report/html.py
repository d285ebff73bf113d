"""A self-contained HTML report: sections of text, tables and figures (PNG inlined as data URIs).

The figures are also kept as files beside ``report.html``; the page itself needs nothing else.
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path

from cpgblocks.core.atomic import write_text

_STYLE = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2rem auto;
max-width:1100px;color:#1d2330;line-height:1.45;padding:0 1rem}
h1{font-size:1.7rem;margin-bottom:.2rem}h2{border-bottom:1px solid #d6dbe4;padding-bottom:.2rem;
margin-top:2.2rem}h3{margin-top:1.4rem}
table{border-collapse:collapse;margin:.6rem 0;font-size:.9rem}
th,td{border:1px solid #d6dbe4;padding:.25rem .55rem;text-align:left;vertical-align:top}
th{background:#f1f4f9}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#17733a;font-weight:600}.fail{color:#b3261e;font-weight:600}
.muted{color:#5f6b7c;font-size:.9rem}
figure{margin:1rem 0}figure img{max-width:100%;border:1px solid #e3e7ee}
figcaption{font-size:.85rem;color:#5f6b7c}
nav a{margin-right:.8rem}code{background:#f1f4f9;padding:0 .2rem}
"""


@dataclass
class Section:
    """One report section: a title, HTML paragraphs, tables and figures, in order."""

    title: str
    anchor: str
    parts: list[str] = field(default_factory=list)
    ok: bool = True

    def text(self, s: str) -> Section:
        """A paragraph; ``code`` in backticks is shown as code."""
        self.parts.append(f"<p>{prose(s)}</p>")
        return self

    def raw(self, s: str) -> Section:
        self.parts.append(s)
        return self

    def heading(self, s: str) -> Section:
        self.parts.append(f"<h3>{html.escape(s)}</h3>")
        return self

    def table(self, header: list[str], rows: list[list], caption: str = "") -> Section:
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        body = []
        for row in rows:
            cells = []
            for v in row:
                if isinstance(v, Cell):
                    cells.append(v.html())
                elif isinstance(v, float):
                    cells.append(f'<td class="num">{number(v)}</td>')
                else:
                    cells.append(f"<td>{html.escape(str(v))}</td>")
            body.append("<tr>" + "".join(cells) + "</tr>")
        cap = f"<caption class='muted'>{html.escape(caption)}</caption>" if caption else ""
        self.parts.append(f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>"
                          + "".join(body) + "</tbody></table>")
        return self

    def figure(self, png: str | Path, caption: str = "") -> Section:
        """The PNG inlined, with ``caption`` (backticks as code) under it; the file's name is
        kept in the image's title (the file is also beside the report)."""
        data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
        alt = html.escape(re.sub(r"`([^`]+)`", r"\1", caption) or Path(png).stem)
        file_name = html.escape(Path(png).name)
        self.parts.append(
            f'<figure><img src="data:image/png;base64,{data}" alt="{alt}" '
            f'title="{file_name}"><figcaption>{prose(caption)}</figcaption></figure>'
        )
        return self

    def failure(self, message: str) -> Section:
        self.ok = False
        self.parts.append(f"<p class='fail'>This part failed: {html.escape(message)}</p>")
        return self


@dataclass
class Cell:
    """A table cell with a status class (``ok``/``fail``) or a number format."""

    value: object
    css: str = ""

    def html(self) -> str:
        v = number(self.value) if isinstance(self.value, float) else str(self.value)
        cls = f' class="{html.escape(self.css)}"' if self.css else ""
        return f"<td{cls}>{html.escape(v)}</td>"


def prose(s: str) -> str:
    """Escaped text with ``code`` in backticks as ``<code>`` (the report's one markup)."""
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(s))


def number(v: float) -> str:
    """The report's one rule for numbers: 4 significant digits, in scientific notation below
    1e-3 and from 1e4 on; a zero of either sign is "0", NaN is "–"."""
    if v != v:  # NaN
        return "–"
    a = abs(v)
    if a == 0:
        return "0"
    if 1e-3 <= a < 1e4:
        return f"{v:.4g}"
    return f"{v:.3e}"


def complex_number(re_: float, im: float) -> str:
    """``-0.1234+2.5j`` by :func:`number` for each part; a zero imaginary part is left out, so
    a real eigenvalue reads as a real number (never "-0+0j")."""
    if im == 0 or abs(im) < 1e-12 * max(1.0, abs(re_)):
        return number(re_)
    real = "" if re_ == 0 else number(re_)
    sign = "-" if im < 0 else ("+" if real else "")
    return f"{real}{sign}{number(abs(im))}j"


def write_report(path: str | Path, title: str, intro: str, sections: list[Section]) -> Path:
    """Write the page to ``path`` and return it."""
    nav = " ".join(f'<a href="#{html.escape(s.anchor)}">{html.escape(s.title)}</a>'
                   for s in sections)
    body = []
    for s in sections:
        status = "" if s.ok else " <span class='fail'>(failed)</span>"
        body.append(f'<section id="{html.escape(s.anchor)}"><h2>{html.escape(s.title)}{status}</h2>'
                    + "".join(s.parts) + "</section>")
    page = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"
        f"<h1>{html.escape(title)}</h1><p class='muted'>{prose(intro)}</p>"
        f"<nav>{nav}</nav>" + "".join(body) + "</body></html>"
    )
    return write_text(path, page)
