site_name: dipcontrol
site_description: Model, simulate, swing up and balance a double inverted pendulum on a cart
docs_dir: docs
site_dir: site
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            separate_signature: true
            show_signature_annotations: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      check_paths: true
nav:
  - Home: index.md
  - API reference:
      - Base: api/base.md
      - model: api/model.md
      - control: api/control.md
      - estimation: api/estimation.md
      - sim: api/sim.md
      - planning: api/planning.md
      - analysis: api/analysis.md
      - tuning: api/tuning.md
      - interop: api/interop.md
      - viz: api/viz.md
      - io: api/io.md
      - workflows: api/workflows.md
      - cli: api/cli.md
