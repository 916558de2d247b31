# The slamedu site: `make docs` builds it into site/ with `mkdocs build --strict`, offline.
# Open site/index.html straight from the disk: every page, script, style and font is local.
site_name: slamedu
site_description: Filtering versus smoothing, taught through 2-D landmark SLAM.
docs_dir: docs
site_dir: site
# Plain file links (lessons/02_world.html), so the site works from file:// without a web server.
use_directory_urls: false
strict: true
# `mkdocs serve` rebuilds when a lesson or the package changes, not only docs/
watch:
  - lessons
  - slamedu

# docs/ holds the build's Python helpers too; they are not pages.
exclude_docs: |
  /hooks/
  /make_figures.py
  __pycache__/

theme:
  name: material
  font: false          # no web fonts: the system's sans-serif and monospace
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    primary: indigo
    accent: deep orange

extra:
  # Material's offline plugin would load this shim from unpkg.com; it is vendored instead
  # (npm iframe-worker@1.0.4, MIT): it runs the search worker from file://.
  polyfills:
    - javascripts/iframe-worker/shim.js
  generator: false

extra_css:
  - stylesheets/extra.css

# The configuration must load before MathJax itself.
extra_javascript:
  - javascripts/mathjax-config.js
  - javascripts/mathjax/tex-mml-chtml.js
  - javascripts/fit-math.js

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

hooks:
  # Adds every lessons/NN_*.py as a page, generates the home figure and the API pages,
  # and strips nbconvert's CDN script tags from lesson pages.
  - docs/hooks/site.py

plugins:
  # Material's offline plugin: search works from file:// (the index ships as a script).
  - search
  - offline
  - mkdocs-jupyter:
      include: ["lessons/[0-9][0-9]_*.py"]
      execute: true
      allow_errors: false     # a lesson that raises fails the build
      # The cache is keyed on the lesson text only, not on the package: a changed
      # estimator would show stale figures. Every build executes the lessons afresh.
      cache: false
      kernel_name: python3
      ignore_h1_titles: false
  # Click a figure to see it full size (GLightbox, served by the site: no network).
  - glightbox:
      zoomable: true
      skip_classes: [off-glb]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            docstring_options:
              # parameters documented as "name : shape and meaning" are the house style
              warn_missing_types: false
              warn_unknown_params: false
              # free-form sections ("``info`` keys") are fine as Markdown; don't fail --strict on them
              warnings: false
            # reST :math: roles and .. math:: blocks in the docstrings become MathJax
            extensions:
              - docs/hooks/griffe_math.py
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Installation: installation.md
  # The hook replaces this entry with every lessons/NN_*.py, in order.
  - Lessons: LESSONS
  # The hook lists the overview, the models, then each registered estimator's theory page.
  - Theory: THEORY
  - Glossary and notation: glossary.md
  # The hook fills this section with the modules that exist.
  - API reference: API
  - The house (layout): layout.md
  - For instructors: instructors.md
