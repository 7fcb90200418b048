# The documentation site: `mkdocs build --strict` (offline; tests/test_docs_site.py builds it), or
# `mkdocs serve` to read it at http://127.0.0.1:8000 (CONTRIBUTING.md, "The documentation site").
site_name: scara-cosim
site_description: FMI 2.0 co-simulation of a two-link SCARA arm under discrete-time sliding mode control
docs_dir: docs
strict: true
exclude_docs: |
  _hooks/
hooks:
  - docs/_hooks/api_reference.py
validation:
  omitted_files: warn
  not_found: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
theme:
  name: material
  font: false                 # no web fonts: the site reads offline
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocs-jupyter:
      execute: !ENV [SCARA_COSIM_DOCS_EXECUTE, true]   # run at build time: the page shows its figures (the suite
                              # builds with it false: tests/test_notebook.py runs the notebook itself)
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          options:
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            docstring_style: google
            merge_init_into_class: true
            members_order: source
            show_if_no_docstring: false
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - User guide:
      - Run and scenarios: guide/run.md
      - Analyze: guide/analyze.md
      - Reproduce the thesis: guide/reproduce.md
      - Sweeps and Dask: guide/sweep.md
      - Studies: guide/studies.md
      - Exports and other tools: guide/tools.md
      - Bench: guide/bench.md
      - A tour (notebook): tour.ipynb
  - The model: model.md
  - Architecture: architecture.md
  - Development: development.md
  - API reference:
      - Using the API: reference/index.md
      - Reference: reference/api.md
  - Results:
      - The analysis: analysis.md
      - Robustness: robustness.md
      - Interop: interop.md
      - Foreign FMUs: foreign.md
      - Identification: identification.md
      - Benchmarks: benchmarks.md
      - Reliability: reliability.md
