# The documentation site: `mkdocs serve` serves it locally, `mkdocs build --strict` builds it
# into site/ with every warning an error (scripts/test.sh runs it). Why mkdocs-material and
# mkdocstrings: docs/index.md, "About this site".
site_name: avservo
site_description: Adaptive visual tracking control of robot manipulators (Cheah, Liu, Slotine)
# the footer's version and licence, and the repository link (from [project.urls] when none is set
# here), come from pyproject.toml; MathJax is copied in from its PyPI package: docs/_ext/site.py
hooks:
  - docs/_ext/site.py
docs_dir: docs
site_dir: site
strict: true
# the example scripts and the tables `python -m avservo compare` writes stay in docs/ beside the
# figures; they are not pages
exclude_docs: |
  *.py
  comparison_ideal.md
  comparison_realistic.md
  _ext/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    - scheme: default

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.arithmatex:
      generic: true

# MathJax's settings, then MathJax itself (served from the site: docs/_ext/site.py)
extra_javascript:
  - javascripts/mathjax.js
  - javascripts/mathjax/tex-svg.js

plugins:
  - search
  # every figure opens full size on a click (the pages show most of them two or three abreast)
  - glightbox:
      zoomable: true
      skip_classes: [no-lightbox]
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          # read the package's source (and the extension's type stubs) statically: building the
          # site needs no compiled extension
          paths: [python]
          options:
            extensions:
              - docs/_ext/sphinx_roles.py:SphinxRoles
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            # signatures wrapped at this width by ruff (requirements/docs.txt), one parameter a
            # line when they do not fit
            line_length: 88
            signature_crossrefs: true

validation:
  # a page not in the nav is reported, not an error: pages merged from other branches build
  # before their nav line is added
  omitted_files: info
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Reproduce the paper: tutorial-paper.md
      - Bring your own arm: tutorial-own-arm.md
      - Several points and redundancy: tutorial-points.md
      - A realistic camera and actuators, and comparing controllers: tutorial-realistic.md
      - A realistic 6-joint comparison: comparison_ur5_triangle_realistic.md
      - Actuator limits: limits.md
      - Sweeps, locally and on Dask: tutorial-sweeps.md
      - A rendered camera: rendered-camera.md
      - "Rendered camera: results": rendered-camera-results.md
      - Drive an external plant or a real robot: tutorial-external-plant.md
  - Theory:
      - Equations and the code: equations.md
      - The paper scenario's spec: paper-scenario.md
      - Deviations from the paper: deviations.md
      - Gains for the loop, and the check: loop-design.md
      - Design decisions: decisions.md
      - Validation: validation.md
      - Robustness: robustness.md
      - Mutation testing: mutants.md
  - Reference:
      - Python API: api.md
      - Rust API: rust-api.md
  - Performance: performance.md
  - Architecture: architecture.md
