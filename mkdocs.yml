site_name: evosafe
site_description: Safe deep reinforcement learning with evolution (SM-PPO and its baselines)
docs_dir: docs
site_dir: site
theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy]
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
extra_css: [css/extra.css]
hooks:
  - mkdocs_hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            heading_level: 2
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            line_length: 88
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Your own task: your-own-task.md
  - The tasks: tasks.md
  - SM-PPO: sm-ppo.md
  - The baselines: baselines.md
  - Several constraints: constraints.md
  - Studies and tuning: studies.md
  - The Doggo study on a cluster: cluster.md
  - Results: results/README.md
  - Reliability: reliability.md
  - Benchmarks: benchmarks.md
  - Design: design.md
  - Glossary: glossary.md
  - Reference:
      - Python API: api.md
      - Training options: options.md
