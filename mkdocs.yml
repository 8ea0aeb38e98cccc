site_name: tuner
site_description: Tune PID and fuzzy controllers by optimisation on nonlinear closed-loop simulations
docs_dir: docs
site_dir: build/site               # build/ is git-ignored
strict: true
theme:
  name: readthedocs
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Shipped configs: configs.md
  - Python API: api.md
  - The spec: spec.md
  - Spec reference: spec-reference.md
  - Input the loader accepts: input.md
  - Models: models.md
  - Plants of your own: plugins.md
  - "A worked example: a DC motor": plugin-example.md
  - Linear plants and analysis: linear.md
  - Frequency-domain constraints: frequency.md
  - Baselines: baselines.md
  - Metrics and loss: metrics.md
  - Robustness and Pareto: robustness.md
  - Sensors and actuators: sensors.md
  - Simulation and executors: simulation.md
  - Feasibility check: feasibility.md
  - Gradient-based tuning: gradient.md
  - Reports: reports.md
  - "Exports: C, MATLAB, python-control": export.md
  - Run records: records.md
  - Design: design.md
