site_name: mbrl-mujoco
site_description: Which dynamics model should I trust? The 'Which Model to Trust' MBRL benchmark, natively on MuJoCo.
docs_dir: docs
exclude_docs: hooks.py
hooks: [docs/hooks.py]
strict: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features: [navigation.sections, navigation.top, content.code.copy, search.highlight]

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            separate_signature: true
            show_signature_annotations: true
            merge_init_into_class: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - The tasks:
      - The tasks and their two variants: tasks.md
      - "Cross-check: MuJoCo against PyBullet": crosscheck.md
  - The procedure:
      - The procedure: procedure.md
      - Deviations from the paper: deviations.md
  - Results:
      - The quick grid: results-quick.md
      - The paper profile against the paper: results-paper.md
      - Planners: planners.md
      - Ablations: ablations.md
      - The trust test: trust.md
      - The published files and their commands: results/README.md
  - Your own model, task and planner: your-own.md
  - The store and its guarantees: store.md
  - Running on a cluster: cluster.md
  - Benchmarks: benchmarks.md
  - Architecture: architecture.md
  - API reference:
      - Models: reference/models.md
      - Planners: reference/planning.md
      - Tasks: reference/tasks.md
      - Contracts (mbrl_mujoco.testing): reference/testing.md
      - gymnasium and dm_control: reference/environments.md
      - The store's reader: reference/store.md
