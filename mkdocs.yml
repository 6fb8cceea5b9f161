site_name: spiralkit
site_description: Human demonstrations to low-dimensional control interfaces for a humanoid's hand.
repo_url: https://github.com/spiralkit/spiralkit
edit_uri: ""
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
    - search.highlight
nav:
  - Home: index.md
  - Getting started: commands.md
  - Stages:
      - The robot: robot.md
      - The movement database: database.md
      - Ingestion: ingestion.md
      - Selection: selection.md
      - Refinement: refinement.md
      - Batch: batch.md
      - Play: play.md
      - ROS 2: ros2.md
  - Studies: studies.md
  - Files and tools:
      - Viewing results: viewing.md
      - LeRobot datasets: lerobot.md
      - Hostile input: hostile-input.md
  - Reference:
      - CLI: cli.md
      - Python API: api.md
  - Contributing:
      - Development: development.md
      - Extending the toolkit: extending.md
hooks:
  - docs/hooks/cli_reference.py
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
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
exclude_docs: |
  hooks/
