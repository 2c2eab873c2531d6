site_name: sssph
site_description: Stochastic spectral SPH for heat conduction with a random conductivity
docs_dir: docs
# plain .html pages, so that the built site also works opened from disk
use_directory_urls: false
strict: true
theme:
  name: mkdocs
  navigation_depth: 3

# not pages: the figure scripts, and the git-ignored scratch output of docs/
exclude_docs: |
  *.py
  out/

nav:
  - Home: index.md
  - Getting started:
      - Install and first run: getting-started.md
      - Command line: cli.md
  - Case reference: case-reference.md
  - Shapes: shapes.md
  - 3-D parts: three-d.md
  - Theory: theory.md
  - Validation: validation.md
  - Results in ParaView and xarray: results.md
  - Python API: api.md
  - Using the surrogate: surrogate.md
  - Benchmarks: benchmarks.md
  - Limits: limits.md

markdown_extensions:
  - toc:
      permalink: true
  - admonition
  - def_list
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true
  - pymdownx.arithmatex:
      generic: true

# equations in docstrings (\( \) and \[ \], see docs/griffe_sphinx_roles.py) rendered by MathJax
extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              - docs/griffe_sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            separate_signature: true
            show_signature_annotations: true
            members_order: source
            merge_init_into_class: true
            filters: ["!^_"]
            heading_level: 3

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
