"""Nothing a student wrote runs in the instructor's browser: an executed notebook made inert.

The autograded notebook is opened by Formgrader (nbconvert's HTML, raw HTML passed through),
by JupyterLab and, through ``generate_feedback``, by the student: each renders markdown and
outputs itself, so the notebook written to ``autograded/`` must itself be clean.
:func:`clean_notebook` rewrites, with the allow-list sanitizer nh3 (ammonia), never regexes:

- **markdown cells** whose source is not one of the course's own (the source notebook's):
  each raw HTML fragment (markdown-it's ``html_block`` / ``html_inline`` tokens) is replaced by
  its nh3-cleaned form; a link or image whose address is not ``http(s)``/``mailto``/``#`` has
  it replaced by ``#``; attachments other than PNG/JPEG/GIF are dropped;
- **outputs** of every code cell (the kernel produced them, whatever cell they belong to):
  ``text/plain`` and streams stay (every renderer escapes them); PNG/JPEG stay when they are
  base64; ``text/html`` and ``text/markdown`` are cleaned as above; JavaScript, SVG, LaTeX,
  widget and any other type are dropped (a ``text/plain`` note says so);
- **metadata**: a cell keeps ``nbgrader`` and the ``tags`` that are plain identifiers; the
  notebook keeps ``kernelspec``, ``language_info`` and ``nbgrader`` (nbconvert writes cell tags
  into ``class`` attributes and metadata into the page, unescaped).
"""
from __future__ import annotations

import base64
import binascii
import re
from urllib.parse import urlsplit

import nh3

__all__ = ["clean_notebook", "clean_html", "clean_markdown"]

IMAGES = ("image/png", "image/jpeg", "image/gif")
KEPT_OUTPUT_TYPES = ("text/plain", "image/png", "image/jpeg")
LINK_SCHEMES = ("http", "https", "mailto")
NOTEBOOK_METADATA = ("kernelspec", "language_info", "nbgrader")
IDENTIFIER = re.compile(r"[A-Za-z0-9_-]{1,64}")     # a tag name: validated, not a sanitizer


def clean_notebook(nb, course_sources=()):
    """Make ``nb`` (nbformat v4, modified in place) inert; ``course_sources``: markdown sources kept as they are.

    Returns how many things were changed (0: the notebook was clean).
    """
    own = set(course_sources)
    changed = 0
    for key in [k for k in nb.metadata if k not in NOTEBOOK_METADATA]:
        del nb.metadata[key]
        changed += 1
    for cell in nb.cells:
        changed += _clean_cell_metadata(cell)
        if cell.cell_type == "markdown" and cell.source not in own:
            text = clean_markdown(cell.source)
            changed += text != cell.source
            cell.source = text
        if cell.cell_type in ("markdown", "raw") and "attachments" in cell:
            changed += _clean_attachments(cell)
        if cell.cell_type == "raw" and cell.source:        # raw cells pass into HTML untouched: make them text
            cell.cell_type, cell.source = "markdown", "```\n" + cell.source.replace("`", "'") + "\n```"
            changed += 1
        for output in cell.get("outputs", []):
            changed += _clean_output(output)
    return changed


def clean_html(text):
    """``text`` (an HTML fragment) through nh3's allow-list: no script, no event attribute, safe addresses."""
    return nh3.clean(text, attribute_filter=_attribute, url_schemes=set(LINK_SCHEMES), strip_comments=True)


def clean_markdown(source):
    """Markdown with every raw HTML fragment cleaned by :func:`clean_html` and unsafe link addresses ``#``."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": True})
    md.validateLink = lambda url: True             # see every address, judge it below
    md.normalizeLink = md.normalizeLinkText = lambda url: url
    lines = source.splitlines(keepends=True)
    fragments, addresses = [], []
    for token in md.parse(source):
        if token.type == "html_block" and token.map:
            fragments.append(("", tuple(token.map)))
        for child in token.children or ():
            if child.type == "html_inline":
                fragments.append((child.content, None))
            address = child.attrGet("href") if child.type == "link_open" else \
                child.attrGet("src") if child.type == "image" else None
            if address is not None and not _safe_address(address, image=child.type == "image"):
                addresses.append(address)
    for start, end in sorted({m for _, m in fragments if m}, reverse=True):
        block = "".join(lines[start:end])
        lines[start:end] = [clean_html(block).rstrip("\n") + ("\n" if block.endswith("\n") else "")]
    text = "".join(lines)
    for fragment in {f for f, m in fragments if m is None}:
        text = text.replace(fragment, _clean_tag(fragment))
    for address in set(addresses):
        text = text.replace(f"({address}", "(#").replace(f"<{address}>", "<#>").replace(f"]: {address}", "]: #")
    return text


def _clean_tag(fragment):
    """One inline HTML tag: an allowed closing tag, the opening tag nh3 leaves of an allowed one, else nothing."""
    if fragment.startswith("</"):
        name = fragment[2:-1].strip().lower()
        return f"</{name}>" if name in nh3.ALLOWED_TAGS else ""
    if fragment.startswith(("<!", "<?")):                 # comments, declarations, CDATA
        return ""
    name = fragment[1:].split(">")[0].split("/")[0].split()[0].lower() if len(fragment) > 2 else ""
    cleaned = clean_html(fragment)
    if name not in nh3.ALLOWED_TAGS or not cleaned.startswith(f"<{name}"):
        return ""
    return cleaned[:cleaned.index(">") + 1]


def _safe_address(address, image=False):
    if image:
        return address.startswith("attachment:") or (address.startswith("data:") and _data_image(address))
    scheme = urlsplit(address.strip()).scheme.lower()
    return address.startswith("#") or scheme in LINK_SCHEMES


def _data_image(address):
    head, _, data = address.partition(",")
    return head in {f"data:{t};base64" for t in IMAGES} and _base64(data)


def _base64(data):
    try:
        base64.b64decode("".join(data.split()) if isinstance(data, str) else data, validate=True)
        return True
    except (binascii.Error, ValueError, TypeError):
        return False


def _attribute(tag, name, value):
    """nh3's attribute filter: an image only from a base64 data address, a link only to a safe one."""
    if tag == "img" and name == "src":
        return value if _data_image(value) else None
    if name in ("href", "src", "cite", "longdesc", "action"):
        return value if _safe_address(value) else None
    return value


def _clean_cell_metadata(cell):
    changed = 0
    for key in [k for k in cell.metadata if k not in ("nbgrader", "tags")]:
        del cell.metadata[key]
        changed += 1
    tags = cell.metadata.get("tags")
    if tags is not None:
        kept = [t for t in tags if isinstance(t, str) and IDENTIFIER.fullmatch(t)] if isinstance(tags, list) else []
        if kept != tags:
            cell.metadata["tags"] = kept
            changed += 1
    meta = cell.metadata.get("nbgrader")
    if meta is not None and not (isinstance(meta, dict) and IDENTIFIER.fullmatch(str(meta.get("grade_id", "x")))):
        del cell.metadata["nbgrader"]          # nbgrader writes grade_id into ids and links of its pages
        changed += 1
    return changed


def _clean_attachments(cell):
    changed = 0
    for name in list(cell.attachments):
        bundle = cell.attachments[name]
        kept = {t: d for t, d in bundle.items() if t in IMAGES and _base64(d)} if isinstance(bundle, dict) else {}
        if kept != bundle or not IDENTIFIER.fullmatch(name.replace(".", "_")):
            changed += 1
            if kept and IDENTIFIER.fullmatch(name.replace(".", "_")):
                cell.attachments[name] = kept
            else:
                del cell.attachments[name]
    return changed


def _clean_output(output):
    """Clean one output in place; return 1 if it changed."""
    if output.get("output_type") not in ("display_data", "execute_result"):
        return 0
    data, before = output.get("data", {}), dict(output.get("data", {}))
    clean = {t: v for t, v in data.items() if t in KEPT_OUTPUT_TYPES and (t == "text/plain" or _base64(v))}
    if "text/html" in data:
        clean["text/html"] = clean_html(_text(data["text/html"]))
    if "text/markdown" in data:
        clean["text/markdown"] = clean_markdown(_text(data["text/markdown"]))
    dropped = sorted(set(data) - set(clean))
    if dropped and "text/plain" not in clean:
        clean["text/plain"] = f"[output not shown: {', '.join(dropped)} from the student's notebook]"
    output["data"] = clean
    metadata = output.get("metadata", {})
    output["metadata"] = {t: {k: v for k, v in m.items() if k in ("width", "height") and isinstance(v, (int, float))}
                          for t, m in metadata.items() if t in IMAGES and isinstance(m, dict)}
    return int(clean != before or output["metadata"] != metadata)


def _text(value):
    return "".join(value) if isinstance(value, list) else str(value)
