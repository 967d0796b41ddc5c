"""Sphinx extension for the navbook book: offline assets and the static-widget switch.

- Sets ``NAVBOOK_STATIC=1`` in the build's environment before any notebook runs, so the
  kernels that Jupyter Book starts inherit it and :mod:`navbook.widgets` renders
  precomputed animations instead of sliders that would be dead without a kernel.
- Copies the local JavaScript the pages need into ``_static/`` of the HTML output:
  MathJax 3 (``_static/mathjax/``, see ``mathjax_path`` in ``_config.yml``) and the
  ipywidgets HTML manager with RequireJS (``_static/widgets/``, see
  ``nb_ipywidgets_js``). They come from the npm packages that ``make book`` installs into
  ``node_modules/`` (``package.json``); nothing is loaded from a CDN.
- Points the launch buttons (Binder, Colab; ``launch_buttons`` in ``_config.yml``) at the
  repository named by the environment variable ``NAVBOOK_REPOSITORY_URL``, when it is
  set (a fork builds its own book without editing ``_config.yml``).
- Adds ``navbook.css`` (beside this file) to every page: wide tables in cell outputs
  wrap, animations stay in the text column.
- Blanks the Thebe CDN address that ``sphinx_thebe`` (always loaded by Jupyter Book,
  unused here: the book has no live-kernel buttons) writes into every page.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.errors import ExtensionError

ROOT = Path(__file__).resolve().parents[2]
NODE = ROOT / "node_modules"

# (source inside node_modules, destination inside _static, ignore patterns)
ASSETS = [
    ("mathjax/es5", "mathjax", ("sre", "*-full*.js", "mml-*.js", "tex-svg*.js", "tex-mml-*.js",
                                "node-main.js", "latest.js")),
    ("@jupyter-widgets/html-manager/dist", "widgets", ("*.map", "libembed-amd.js", "embed.js")),
    ("requirejs/require.js", "widgets/require.js", ()),
]


def _check_assets(app: Sphinx) -> None:
    missing = [src for src, _, _ in ASSETS if not (NODE / src).exists()]
    if missing:
        raise ExtensionError(
            "the book's offline JavaScript is missing from "
            f"{NODE}: {', '.join(missing)}. Run `make book` (it runs `npm ci`), "
            "or `npm ci` in the repository root."
        )


CSS = Path(__file__).with_name("navbook.css")


def _copy_assets(app: Sphinx, exception: Exception | None) -> None:
    if exception is not None or app.builder.format != "html":
        return
    static = Path(app.outdir) / "_static"
    static.mkdir(parents=True, exist_ok=True)
    shutil.copy2(CSS, static / CSS.name)
    for src, dst, ignore in ASSETS:
        source, target = NODE / src, static / dst
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns(*ignore))
        else:
            shutil.copy2(source, target)


def _drop_thebe_cdn(app: Sphinx, pagename, templatename, context, doctree) -> None:
    """Rewrite the inline script of ``sphinx_thebe`` so that no page names a CDN."""
    scripts = context.get("script_files") or []
    for i, js in enumerate(scripts):
        attrs = getattr(js, "attributes", None) or {}
        body = attrs.get("body")
        if body and "THEBE_JS_URL" in body:
            new = {**attrs, "body": re.sub(r'THEBE_JS_URL = "[^"]*"', 'THEBE_JS_URL = ""', body)}
            scripts[i] = type(js)(js.filename, priority=js.priority, **new)


def _repository_url(app: Sphinx, config) -> None:
    """``NAVBOOK_REPOSITORY_URL`` replaces the repository of the launch buttons."""
    url = os.environ.get("NAVBOOK_REPOSITORY_URL", "").strip()
    if url:
        options = dict(config.html_theme_options or {})
        options["repository_url"] = url
        config.html_theme_options = options


def setup(app: Sphinx) -> dict:
    os.environ.setdefault("NAVBOOK_STATIC", "1")
    app.connect("config-inited", _repository_url)
    app.connect("builder-inited", _check_assets)
    app.add_css_file(CSS.name)
    app.connect("build-finished", _copy_assets)
    app.connect("html-page-context", _drop_thebe_cdn)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
