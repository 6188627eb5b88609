# The documentation site: `make docs` builds it into build/docs; `make test` checks it with --strict
site_name: pm1r
site_description: See and compare disturbance-rejection control (ADRC vs MFC) on the PM1R testbed
docs_dir: docs
site_dir: build/docs
strict: true
exclude_docs: |
  hooks.py
hooks:
  - docs/hooks.py
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    - scheme: default
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
nav:
  - Home: index.md
  - The first minutes: first-minutes.md
  - Teaching a class: classroom.md
  - Using pm1r:
      - The dashboard: dashboard.md
      - Lessons: lessons.md
      - Command line: cli.md
      - Python API: python-api.md
      - REST API: rest-api.md
      - REST endpoints (OpenAPI): openapi.md
      - Limits: limits.md
      - Rerun recordings: rerun.md
      - Sweeps and Monte Carlo: sweeps.md
      - "From a lane to a motor: C export": export.md
      - Rigs and the wire protocol: rig.md
      - Identifying the plant and tuning: tune.md
      - Docker: docker.md
  - The science:
      - The model and its options: model.md
      - Why one controller wins: analysis.md
      - Reproducing the paper: reproduce.md
      - The reproduction report: reproduce/report.md
  - Development:
      - Performance: performance.md
      - Testing: testing.md
      - Code layout: layout.md
