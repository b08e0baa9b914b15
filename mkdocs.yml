site_name: mbopt
site_description: Reduced-order models and optimal control of a millipede-inspired Timoshenko-beam robot
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - content.code.copy
    - navigation.sections

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - "Theory: Timoshenko modes": theory/modes.md
  - "Theory: model A": theory/model-a.md
  - "Theory: model B": theory/model-b.md
  - "Theory: model C": theory/model-c.md
  - "Tutorial: identification": tutorial-identify.md
  - "Tutorial: optimal control": tutorial-optimal-control.md
  - "Tutorial: MPC for a new actuator layout": tutorial-mpc.md
  - CLI reference: cli.md
  - JSON output reference: json-output.md
  - Design studies: studies.md
  - "Study report: chapter-6 coverage": reports/ch6_coverage/report.md
  - "Study report: co-design weight": reports/codesign_weight/report.md
  - "Study report: co-design margin": reports/codesign_margin/report.md
  - Co-design: codesign.md
  - "Co-design: model B": codesign-locomotion.md
  - "Benchmarks: co-design": benchmarks-codesign.md
  - "Co-design at scale": design-at-scale.md
  - "MPC of model A": mpc.md
  - "Nonlinear MPC and estimators": nmpc.md
  - "MPC of model B: head forces": mpc-model-b.md
  - Experiment design: experiment-design.md
  - Online estimation: online-estimation.md
  - Substrate reconstruction: reconstruction.md
  - API reference: api.md
  - Reproduction: reproduction.md
  - "Developer: architecture": developer/architecture.md
  - "Developer: mutation testing": developer/mutation.md
  - Changelog: changelog.md

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: numpy
            show_source: false
            members_order: source
            show_root_heading: true
            heading_level: 3
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

extra_javascript:
  - javascripts/mathjax.js
  # Loaded by the reader's browser; `mkdocs build` does not fetch it.
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
