"""Sphinx configuration of the course website (``make book``; see tsidedu/instructor/book.py).

The source folder is ``build/book-src/``, composed by ``tsidedu.instructor.book.prepare`` from the
student release ``lectures/``, ``docs/`` and ``CONTRIBUTING.md``; this file stays in ``docs/``
(``sphinx-build -c docs``). No asset comes from the network: MathJax 3 is copied from the
environment into ``_static/mathjax/``; no ipywidgets JavaScript (the sliders are live in
JupyterLab only).
"""
import re
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "build" / "book-cache"

project = "tsidedu: robot motion control"
author = "the tsidedu authors"
copyright = "the tsidedu authors"
language = "en"

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
exclude_patterns = ["downloads", "lecture-map.md", "_build", "**.ipynb_checkpoints"]
root_doc = "index"

# the lectures: executed at build time, cached by jupyter-cache; any error not expected by a
# cell's raises-exception tag (the exercises and their tests) fails the build
nb_execution_mode = "cache"
nb_execution_cache_path = str(CACHE / "jupyter")
nb_execution_timeout = 300              # seconds per cell (nbclient); each notebook runs < 1 min
nb_execution_allow_errors = False
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
nb_ipywidgets_js = {}                   # no CDN script; a slider cell shows its text/plain line
nb_mime_priority_overrides = [("html", "application/vnd.jupyter.widget-view+json", None)]

myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

# MathJax 3 (SVG output: no font files) from _static, never a CDN
mathjax_path = "mathjax/tex-svg.js"
mathjax3_config = {"options": {"enableMenu": False}}

autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"              # the docstrings say what each argument is, in words and units
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_param = False              # "q0 : configuration displayed first" is prose, not a type to link
napoleon_use_rtype = False

# every internal reference must resolve; names of other libraries have no target without network
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"tsidedu\.instructor(\..*)?"),       # the instructor side is not published
    (r"py:.*", r"(nbgrader|numpy|np|scipy|pinocchio|pin|meshcat|matplotlib|ipywidgets|IPython|quadprog|control|"
               r"nbformat|pathlib|os|typing|collections|dataclasses|socket|threading|concurrent)(\..*)?"),
    (r"py:class", r".*\s.*|[a-z]+"),                 # napoleon reads prose ("figure width [in]") as a type
    (r"py:class", r"(optional|array|array-like|array_like|callable|float|int|str|bool|tuple|list|dict|None|"
                  r"ndarray|Path|Any|Callable|Sequence|Iterable|Mapping|Figure|Axes)"),
]

html_theme = "sphinx_book_theme"
html_title = "tsidedu: robot motion control"
html_static_path = [str(ROOT / "docs" / "_static"), str(CACHE / "static")]
html_css_files = ["book.css"]
html_last_updated_fmt = None
html_show_sourcelink = False
html_copy_source = False               # no _sources/: the pages are the published text
html_theme_options = {
    "show_toc_level": 2,
    "navigation_with_keys": False,
    "use_download_button": False,       # the page links the released notebook itself
    "use_fullscreen_button": False,
}


TABLE_RULE = re.compile(r"^=+( +=+)+$")
STARS = re.compile(r"(?<![\w*\\])(\*{1,2})(?=(args|kwargs)\b)")


def _prose(line):
    """rST-safe prose: ``|x|`` an absolute value (not a substitution), ``*args`` not emphasis."""
    parts = line.split("``")
    return "``".join(p if k % 2 else STARS.sub(lambda m: "\\*" * len(m.group(1)), p.replace("|", "\\|"))
                     for k, p in enumerate(parts))


def _docstring_as_rst(app, what, name, obj, options, lines):
    """The package's docstrings are prose with doctests, read as rST: an indented block (an
    equation) or a table of ``===`` rules is shown as written (a literal block), and a doctest
    after a numpy ``Parameters`` section starts its Examples."""
    out, section, base, literal = [], False, 0, None     # literal: (indent that ends it, shift)
    for i, line in enumerate(lines):
        text, indent = line.strip(), len(line) - len(line.lstrip())
        doctest = text.startswith((">>>", "..."))
        if literal is not None:
            end, shift = literal
            if (shift and not text) or (not shift and text and indent <= end):
                literal = None
                if out[-1].strip():
                    out.append("")
            else:
                out.append(" " * shift + line if text else line)
                continue
        if i and text and set(text) == {"-"} and lines[i - 1].strip():
            section = True
        if text.startswith(">>>") and section and (not out or not out[-1].strip()):
            out += ["Examples", "--------"]
            section = False
        table = bool(TABLE_RULE.match(text))
        if text and not section and not doctest and (table or (i and indent >= base + 4)):
            marker = " " * (indent if table else base) + "::"
            out += ["", marker, ""] if out and out[-1].strip() else [marker, ""]
            literal = (base, 4) if table else (base, 0)
            out.append(" " * 4 + line if table else line)
            continue
        out.append(line if doctest else _prose(line))
        if text:
            base = indent
        if text.endswith("::"):
            literal = (indent, 0)
    lines[:] = out


def _python_object(dotted):
    """The object a dotted name refers to (a module, or an attribute of one), else None."""
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except Exception:               # not a module, or one that does not import: no target
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr, None)
        return obj
    return None


def _resolve_where_defined(app, env, node, contnode):
    """A reference to a name where it is re-exported (``tsidedu.control.pd``, ``viewer`` inside
    ``tsidedu.viz``, ``random_inputs`` inside ``tsidedu.grading.checks``: the module, then its
    packages) resolves to the entry where it is defined (``tsidedu.control.joint_space.pd``)."""
    if node.get("refdomain") != "py":
        return None
    target, module, cls = node["reftarget"].lstrip("~."), node.get("py:module"), node.get("py:class")
    parents = [module.rsplit(".", k)[0] for k in range(module.count(".") + 1)] if module else []
    candidates = ([f"{module}.{cls}.{target}"] if module and cls else []) + [f"{p}.{target}" for p in parents]
    exists = False
    for dotted in candidates + [target]:
        obj = _python_object(dotted)
        if obj is None or not dotted.startswith("tsidedu"):
            continue
        exists = True
        if isinstance(obj, types.ModuleType):
            canonical = obj.__name__
        else:
            canonical = f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}"
        found = env.get_domain("py").resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                                   canonical, node, contnode)
        if found is not None:
            return found
    # a name that exists in the package but has no entry of its own (a constant, a helper class
    # outside __all__) is shown as code; a name that does not exist stays a broken reference
    return contnode if exists else None


def setup(app):
    app.connect("autodoc-process-docstring", _docstring_as_rst, priority=400)
    app.connect("missing-reference", _resolve_where_defined)
