site_name: fipwc
site_description: >-
  Robust control versus reinforcement learning on a flexible inverted pendulum on a cart: a reproduction of
  Hill (2024), arXiv:2404.04699, with PD, LQR, nonlinear, adaptive, MPC and learned controllers scored over
  10,000-run Monte Carlo studies.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.suggest

# Build-time generators (docs/_gen/) are scripts, not pages.
exclude_docs: |
  /_gen/

# An earlier copy of a section of the reproduction page, kept as it was written; linked from it.
not_in_nav: |
  /paper_setting_README_section.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: info
  anchors: warn
  not_found: warn

markdown_extensions:
  - admonition
  - attr_list
  - def_list
  - footnotes
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

hooks:
  - docs/_gen/hooks.py

plugins:
  - search
  - gen-files:
      scripts:
        - docs/_gen/cli_reference.py
        - docs/_gen/config_reference.py
        - docs/_gen/controller_table.py
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - "Tutorial: fipwc from Python": tutorials/quickstart.md
  - Concepts:
      - The model: concepts/model.md
      - Disturbances and uncertainty: concepts/disturbances.md
      - Reward and divergence: concepts/reward.md
      - Where the code departs from the paper: concepts/departures.md
  - Controllers:
      - controllers/index.md
      - Zero, PD and LQR: controllers/linear.md
      - Nonlinear feedback: controllers/nonlinear.md
      - Adaptive control: controllers/adaptive.md
      - MPC: controllers/mpc.md
      - Trained policies: controllers/policies.md
      - The clairvoyant bound (oracle): controllers/clairvoyant.md
      - "The drift law: nonlinear + drift observer": controllers/drift_law.md
      - "A causal planner: CE iLQR": controllers/ce_ilqr.md
      - "The planner distilled: ce_student": controllers/ce_student.md
  - Training: training.md
  - Tuning: tuning.md
  - Reproducing the paper:
      - reproducing.md
      - Report, 10,000 runs: results_10000/README.md
      - "Report: Table 1": results_10000/table1.md
      - "Report: paired differences": results_10000/paired.md
      - "Report: training seeds": results_10000/seeds.md
      - PD fitted to the paper: pd_paper_fit.md
  - Results and statistics: results.md
  - Experiments:
      - experiments/index.md
      - "The clairvoyant bound: the d_ż floor is not one": experiments/clairvoyant_bound.md
      - "The drift law: closing on the bound": experiments/drift_law.md
      - "The CE iLQR planner: most of the way to the bound": experiments/ce_planner.md
      - MPC and the d_ż drift: experiments/mpc_floor.md
      - MPC report, 2,000 runs: results_mpc_2000/README.md
      - "MPC report: Table 1": results_mpc_2000/table1.md
      - "MPC report: paired differences": results_mpc_2000/paired.md
      - Training seed runs: seed_runs/index.md
      - A tuned PD: tune_pd/index.md
  - Reliability: reliability.md
  - Running on a cluster: cluster.md
  - Benchmarks: benchmarks.md
  - Reference:
      - CLI: reference/cli.md
      - Configuration: reference/configuration.md
      - Python API:
          - reference/api/index.md
          - Functions: reference/api/functions.md
          - Controllers: reference/api/controllers.md
          - Simulation: reference/api/sim.md
          - Model: reference/api/model.md
          - Step rule and disturbances: reference/api/transition.md
          - Monte Carlo studies: reference/api/montecarlo.md
          - Results: reference/api/results.md
  - Architecture: architecture.md
  - Development: development.md
  - Changelog: changelog.md
