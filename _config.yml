# Jupyter Book 1.x configuration of the navbook book. Build it with `make book`
# (clean _build, every notebook executed, warnings are errors, offline assets).
title: "navbook: robot navigation with the CAS toolbox in Python"
author: "the navbook developers, after Kai O. Arras's CAS Robot Navigation Toolbox (2004)"
copyright: "2004 (toolbox), navbook developers"
logo: ""
only_build_toc_files: true
# exercises/ is not excluded: its statement notebooks are pages of the book (see _toc.yml);
# only the notebooks the TOC names are read (only_build_toc_files), never the .py stubs.
exclude_patterns: [_build, ".*", "**/.*", node_modules, data, tests, benchmarks, navbook,
                   "**.ipynb_checkpoints", README.md, CONTRIBUTING.md]

execute:
  execute_notebooks: force        # every build runs every chapter against the library
  timeout: 600                    # seconds per cell
  allow_errors: false             # an exception in a chapter fails the build
  stderr_output: warn             # stderr in a chapter becomes a warning, i.e. an error (-W)
  run_in_temp: false              # chapters run in chapters/
  # The exercise statements are shown, not run: their cells import the reader's stub module
  # and their self-check runs the grader on it (make test checks the exercises separately).
  exclude_patterns: ["exercises/*.ipynb"]

# The bibliography ({cite} in the chapters, {bibliography} on chapters/bibliography.md).
bibtex_bibfiles:
  - references.bib

parse:
  myst_enable_extensions: [amsmath, colon_fence, deflist, dollarmath, substitution]
  myst_url_schemes: [mailto, http, https]
  myst_dmath_double_inline: true

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false
  home_page_in_navbar: true
  use_multitoc_numbering: true

# "Launch" buttons on every chapter: Binder (JupyterLab with navbook installed from binder/)
# and Colab open the chapter's notebook from the repository below. Set the environment
# variable NAVBOOK_REPOSITORY_URL when building a fork (`make book` passes it on; see
# chapters/_ext/navbook_book.py); the value here is the default.
launch_buttons:
  notebook_interface: jupyterlab
  binderhub_url: "https://mybinder.org"
  colab_url: "https://colab.research.google.com"
  thebe: false

repository:
  url: "https://github.com/navbook/navbook"
  branch: main
  path_to_book: ""

latex:
  latex_documents:
    targetname: navbook.tex

sphinx:
  local_extensions:
    navbook_book: chapters/_ext
  config:
    # MathJax 3 from a local copy (copied into _static/mathjax/ by navbook_book.py).
    mathjax_path: mathjax/tex-chtml.js
    # The ipywidgets embedder and RequireJS from local copies, not the CDN defaults.
    nb_ipywidgets_js:
      widgets/require.js: {}
      widgets/embed-amd.js: {}
    nb_merge_streams: true
    # text/markdown outputs (the name table of appendix A1) are MyST, so tables render
    nb_render_markdown_format: myst
    html_show_sourcelink: false
    bibtex_reference_style: author_year
    bibtex_default_style: plain
