site_name: clfadapt
site_description: CLF direct robust adaptive control, with MuJoCo models of a redundantly actuated planar parallel manipulator
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

nav:
  - Overview: index.md
  - Getting started: getting-started.md
  - The command line: cli.md
  - The plants: plants.md
  - Your own robot: own-robot.md
  - The Rerun view: viewer.md
  - Tracking a path: tracking.md
  - Faults and torque limits: faults.md
  - Noise, model error and payload: noise.md
  - The real robot, all at once: real-robot.md
  - Robustness table: robustness.md
  - Reliability: reliability.md
  - Sweeps at scale: sweeps.md
  - Benchmarks and comparisons: benchmarks.md
  - The compiled control step: compiled.md
  - The paper:
      - What we found: paper-findings.md
      - The claims in detail: paper_claims.md
      - Tracking comparison: tracking_comparison.md
      - Choices where the paper was silent: theory/choices.md
  - Mutation score: mutation.md
  - Code layout and dependencies: layout.md
  - API reference:
      # api:start
      - api/index.md
      - clfadapt.control: api/control.md
      - clfadapt.experiments: api/experiments.md
      - clfadapt.io: api/io.md
      - clfadapt.paper: api/paper.md
      - clfadapt.robots: api/robots.md
      - clfadapt.run: api/run.md
      - clfadapt.sim: api/sim.md
      - clfadapt.taskspace: api/taskspace.md
      - clfadapt.errors: api/errors.md
      # api:end

markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - scripts/griffe_roles.py:SphinxRoles
            docstring_style: google
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
