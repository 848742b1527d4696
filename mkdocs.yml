site_name: robust_ts
site_description: Robust nonlinear tracking control of robot manipulators in the task space, on Pinocchio
copyright: Copyright © the robust_ts developers, BSD-3-Clause
docs_dir: docs
strict: true

theme:
  name: material
  font: false            # no web fonts: the site reads offline
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Getting started: index.md
  - The paper's case study: paper.md
  - Bounds and the 1 kHz law: bounds.md
  - Limits inside the law: limits.md
  - Any URDF arm: arms.md
  - MuJoCo: mujoco.md
  - Your robot: robot.md
  - The viewer: viewer.md
  - Sweeps and faults: sweeps.md
  - Performance: performance.md
  - Troubleshooting: troubleshooting.md
  - Design & math: design.md
  - Notebooks:
      - The paper's two-link case: notebooks/01_paper_two_link.ipynb
      - Your URDF arm: notebooks/02_your_urdf_arm.ipynb
      - The viewer: notebooks/03_viewer.ipynb
      - rho and the control rate: notebooks/04_rho_and_rate.ipynb
      - Sweeps: notebooks/05_sweep.ipynb
      - MuJoCo: notebooks/06_mujoco.ipynb
  - API reference:
      - robust_ts: api/index.md
      - contracts: api/contracts.md
      - model: api/model.md
      - plants: api/plants.md
      - tasks and trajectories: api/tasks.md
      - uncertainty: api/uncertainty.md
      - control: api/control.md
      - simulation: api/simulation.md
      - analysis: api/analysis.md
      - scenarios: api/scenarios.md
      - viz: api/viz.md
      - kernels: api/kernels.md
      - command line: api/cli.md
  - Changelog: CHANGELOG.md

exclude_docs: |
  griffe_rst.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

# MathJax renders the $…$ / $$…$$ that arithmatex marks. The build needs no network; a reader's
# browser fetches MathJax from this URL (vendor tex-mml-chtml.js into docs/js/ to read fully offline).
extra_javascript:
  - js/mathjax-config.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocs-jupyter:
      execute: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            extensions:
              - docs/griffe_rst.py:RstToMarkdown
