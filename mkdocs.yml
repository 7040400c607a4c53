site_name: baywindow
site_description: Sliding bay window 3D mapping for rotating 2D LIDARs
docs_dir: docs
strict: true
watch: [src, tools]
exclude_docs: |
  figures.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.arithmatex:
      generic: true

hooks:
  # writes docs/config-reference.md from the config classes before every build (see the file)
  - tools/config_reference.py
  # fills in docs/api.md's module lists (<!-- modules: … -->) from the source tree
  - tools/api_modules.py

plugins:
  - search
  - autorefs
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            extensions:
              # the docstrings' reStructuredText roles and directives as Markdown
              - tools/griffe_rst.py:RstToMarkdown
            docstring_style: numpy
            docstring_section_style: table
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: true
            merge_init_into_class: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The method:
      - Design: design.md
      - Motion compensation: design-motion.md
      - Odometry: odometry.md
  - Reference:
      - Configuration: config-reference.md
      - API: api.md
      - Map contract: map-contract.md
      - Files: files.md
  - Hardware:
      - Adapters and emulators: hardware.md
      - Hardware contracts: hardware-contracts.md
  - Batch mapping: batch.md
  - Live view and MCAP: live-view.md
  - Experiments: experiments.md
  - Performance: performance.md
  - Troubleshooting: troubleshooting.md
  - Development:
      - Development: development.md
      - Mutation check: mutation.md
  - Changelog: changelog.md
