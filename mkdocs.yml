# Documentation site: `make docs` builds it into site/ (mkdocs build --strict).
# The API pages are read from src/ at build time by mkdocstrings (static analysis, no import);
# the notebooks (docs/notebooks is a link to ../notebooks) are rendered as stored, unexecuted.
site_name: hydrobs
site_description: Observer-based control of robot manipulators, hydraulic ones first
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _griffe/

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - include-markdown
  - mkdocs-jupyter:
      execute: false
      include: ["*.ipynb"]
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            extensions:
              - docs/_griffe/hydrobs_docstrings.py:HydrobsDocstrings
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_[^_]"]
            merge_init_into_class: true
            heading_level: 2

nav:
  - Home: index.md
  - Architecture: ARCHITECTURE.md
  - Sweeps: sweeps.md
  - Bring your own robot: own_robot.md
  - Notebooks:
      - notebooks/02_observers.ipynb
      - notebooks/03_fault_tolerant_control.ipynb
      - notebooks/04_admittance_control.ipynb
      - notebooks/05_excavator_contouring.ipynb
      - notebooks/06_sweeps.ipynb
  - API reference:
      - api/hydrobs.md
      - api/robot.md
      - api/actuators.md
      - api/plants.md
      - api/estimation.md
      - api/control.md
      - api/sim.md
      - api/runner.md
      - api/sweep.md
      - api/report.md
      - api/viz.md
      - api/scenarios.md
