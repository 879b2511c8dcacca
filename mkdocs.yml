site_name: iamp-jax
site_description: Intention-aware motion planning in JAX
docs_dir: docs
strict: true
exclude_docs: |
  _ext/

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences:
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
  - pymdownx.highlight
  - pymdownx.arithmatex:
      generic: true

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            extensions:
              - docs/_ext/griffe_kernels.py:KernelsSubpackage
            docstring_style: google
            docstring_options:
              warn_missing_types: false
            show_source: true
            show_root_heading: true
            show_submodules: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - A tour of the API: tour.md
  - Concepts:
      - The pipeline: concepts/pipeline.md
      - How the kernels work: concepts/kernels.md
      - What status ok guarantees: concepts/guarantees.md
      - The paper's equations: concepts/equations.md
      - Choosing delta: concepts/delta.md
  - Guides:
      - Bring your own robot: guides/robot.md
      - Bring your own data: guides/data.md
      - Reproducing the paper: guides/reproduce.md
      - Sweeps, on one machine or a Ray cluster: sweep.md
      - Trajectories out to ROS: ros.md
  - Results:
      - The closed loop: closed-loop.md
      - The anchored grid bound: grid-bound.md
      - Benchmarks: benchmarks.md
      - Benchmark log: benchmarks-log.md
  - Design decisions: design.md
  - Development: development.md
  - Changelog: changelog.md
  - API reference:
      - iamp_jax: api/iamp_jax.md
      - iamp_jax.kernels: api/kernels.md
      - iamp_jax.human: api/human.md
      - iamp_jax.task: api/task.md
      - iamp_jax.predict: api/predict.md
      - iamp_jax.robot: api/robot.md
      - iamp_jax.planner: api/planner.md
      - iamp_jax.sim: api/sim.md
      - iamp_jax.metrics: api/metrics.md
      - iamp_jax.sweep: api/sweep.md
      - iamp_jax.ros: api/ros.md
