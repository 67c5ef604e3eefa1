"""``results/index.html``: one page with every table, figure and animation of a results
directory, every link relative (the folder can be moved, zipped or served as it is).

The page is built from what the directory holds: the top-level ``metrics.md``, one section per
run folder (those with a ``metrics.json`` and a ``timeseries.npz``: its figures, animation and
files) in the order ``metrics.json`` lists them, then one section per study folder (one with a
Markdown report: the report as HTML, then its figures). The Markdown is the CLI's own (headings,
paragraphs, bullet lists, tables, inline code), converted here without a dependency.
"""

from __future__ import annotations

import html
import json
import re
import sys
from pathlib import Path

from ..core.errors import InputError, one_line
from .result import verify

IMAGES = (".png", ".gif", ".svg", ".jpg")
VIDEOS = (".mp4",)
STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1250px;
       color: #222; line-height: 1.45; padding: 0 1em; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; padding-bottom: .2em; }
table { border-collapse: collapse; margin: .8em 0; font-size: .85em; }
th, td { border: 1px solid #ccc; padding: .25em .5em; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; border: 1px solid #ddd; margin: .3em 0; }
.figs { display: flex; flex-wrap: wrap; gap: .8em; align-items: flex-start; }
.figs figure { margin: 0; max-width: 100%; } figcaption { font-size: .8em; color: #555; }
nav a { margin-right: .8em; } code { background: #f4f4f4; padding: 0 .2em; }
.files { font-size: .85em; } .error { color: #a00; }
"""


def _inline(text: str) -> str:
    out = html.escape(text, quote=False)
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", out)


def _is_num(cell: str) -> bool:
    return bool(re.fullmatch(r"[-+]?[0-9.]+(e[-+]?[0-9]+)?%?", cell.strip()))


def markdown(text: str) -> str:
    """The Markdown the CLI writes (headings, paragraphs, '*' lists, tables, inline code) as
    HTML; headings one level down (the page has its own h1)."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        if not line.strip():
            i += 1
            continue
        if line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 1, 6)
            out.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
            i += 1
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].startswith("|"):
                rows.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, body = rows[0], [r for r in rows[1:] if not all(
                set(c) <= set("-: ") for c in r)]
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head)
                       + "</tr></thead><tbody>")
            for r in body:
                out.append("<tr>" + "".join(
                    f'<td class="num">{_inline(c)}</td>' if _is_num(c) else
                    f"<td>{_inline(c)}</td>" for c in r) + "</tr>")
            out.append("</tbody></table>")
        elif line.lstrip().startswith(("* ", "- ")):
            items = []
            while i < len(lines) and lines[i].strip():
                if lines[i].lstrip().startswith(("* ", "- ")):
                    items.append(lines[i].lstrip()[2:])
                else:
                    items[-1] += " " + lines[i].strip()
                i += 1
            out.append("<ul>" + "".join(f"<li>{_inline(it)}</li>" for it in items) + "</ul>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not lines[i].startswith(("#", "|")):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


def _figure(rel: str, caption: str) -> str:
    src = html.escape(rel)
    if rel.endswith(VIDEOS):
        body = f'<video src="{src}" controls loop muted></video>'
    else:
        body = f'<a href="{src}"><img src="{src}" alt="{html.escape(caption)}" loading="lazy"></a>'
    return f"<figure>{body}<figcaption>{html.escape(caption)}</figcaption></figure>"


def _media(folder: Path, root: Path) -> list[Path]:
    order = {"animation": 0, "summary": 1, "xy": 2, "learned": 3}
    files = [p for p in folder.iterdir() if p.suffix in IMAGES + VIDEOS]
    # a figure written in several formats is shown once: PNG first, else SVG
    stems = {p.stem for p in files if p.suffix == ".png"}
    files = [p for p in files if p.suffix != ".svg" or p.stem not in stems]
    return sorted(files, key=lambda p: (order.get(p.stem, 9), p.name))


def _anchor(name: str) -> str:
    return re.sub(r"[^a-zA-Z0-9_-]+", "-", name)


def _run_folders(root: Path) -> list[Path]:
    listed = []
    try:
        rows = json.loads((root / "metrics.json").read_text())
        listed = [root / r["folder"] for r in rows if isinstance(r, dict) and "folder" in r]
    except (OSError, ValueError, TypeError):
        pass
    found = sorted(p.parent for p in root.glob("*/metrics.json")
                   if (p.parent / "timeseries.npz").is_file())
    return [p for p in dict.fromkeys(listed + found) if p.is_dir()]


def _study_folders(root: Path, runs: list[Path]) -> list[Path]:
    return sorted(p for p in root.iterdir() if p.is_dir() and p not in runs
                  and any(p.glob("*.md")))


def write(root: str | Path, title: str = "sbtwr results") -> Path:
    """Write ``root/index.html`` for the results directory ``root``; returns its path."""
    root = Path(root)
    runs = _run_folders(root)
    studies = _study_folders(root, runs)
    nav = ['<a href="#runs">runs</a>'] + [f'<a href="#{_anchor(p.name)}">{html.escape(p.name)}'
                                          "</a>" for p in studies]
    parts = [f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>"
             f"{html.escape(title)}</title><style>{STYLE}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>", "<nav>" + "".join(nav) + "</nav>"]
    top = root / "metrics.md"
    parts.append('<section id="runs">')
    if top.is_file():
        parts.append(markdown(top.read_text()))
        parts.append('<p class="files"><a href="metrics.md">metrics.md</a> · '
                     '<a href="metrics.json">metrics.json</a></p>')
    for folder in runs:
        rel = folder.relative_to(root).as_posix()
        try:
            verify(folder)
        except InputError as err:  # named on the page (and on stderr), not drawn
            print(f"sbtwr: warning: {one_line(str(err))}", file=sys.stderr)
            parts.append(f'<p class="error">not shown: {html.escape(str(err))}</p>')
            continue
        meta = json.loads((folder / "metrics.json").read_text())
        head = f"{meta.get('scenario', rel)}: {meta.get('variant', '')}"
        parts.append(f'<h3 id="{_anchor(rel)}">{html.escape(head)} <small>({html.escape(rel)}/,'
                     f" {html.escape(str(meta.get('verdict', '')))})</small></h3>")
        if meta.get("description"):
            parts.append(f"<p>{_inline(meta['description'])}</p>")
        parts.append('<div class="figs">' + "".join(
            _figure(f"{rel}/{p.name}", p.stem) for p in _media(folder, root)) + "</div>")
        files = [p.name for p in sorted(folder.iterdir()) if p.suffix in (".json", ".npz",
                                                                           ".csv", ".pdf")]
        parts.append('<p class="files">' + " · ".join(
            f'<a href="{html.escape(rel)}/{html.escape(f)}">{html.escape(f)}</a>' for f in files)
            + "</p>")
    parts.append("</section>")
    for folder in studies:
        rel = folder.relative_to(root).as_posix()
        parts.append(f'<section id="{_anchor(rel)}">')
        for md in sorted(folder.glob("*.md")):
            parts.append(markdown(md.read_text()))
            parts.append(f'<p class="files"><a href="{html.escape(rel)}/{html.escape(md.name)}">'
                         f"{html.escape(rel)}/{html.escape(md.name)}</a></p>")
        parts.append('<div class="figs">' + "".join(
            _figure(f"{rel}/{p.name}", p.name) for p in _media(folder, root)) + "</div>")
        parts.append("</section>")
    parts.append("</body></html>")
    path = root / "index.html"
    path.write_text("\n".join(parts) + "\n")
    return path
