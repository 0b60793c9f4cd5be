site_name: smc-pin
site_description: Adaptive-gain smooth sliding-mode observer-controller with payload identification, on any URDF robot
repo_url: https://github.com/smc-pin/smc-pin
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - docs/hooks.py
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_root_heading: true
            docstring_style: google
            members_order: source
            show_signature_annotations: true
            separate_signature: true
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts:
      - The scheme in one notation: concepts/scheme.md
      - The scheme, measured: concepts/paper.md
      - Identification: concepts/identification.md
      - Architecture: concepts/architecture.md
  - How-to guides:
      - A starter config for your robot: howto/init.md
      - Your own robot loop: howto/own-loop.md
      - "Motions: waypoints, Cartesian paths, files": howto/motions.md
      - Faults: howto/faults.md
      - Other robots and gains: howto/other-robots.md
      - Calibration: howto/calibration.md
      - Calibrating a real robot: howto/real-robot.md
      - A payload from a recorded log: howto/identify.md
      - MuJoCo as the plant: howto/mujoco.md
      - Sweeps on Dask: howto/sweeps.md
      - The MeshCat view: howto/viewer.md
  - Reference:
      - Configuration: reference/config.md
      - Command line: reference/cli.md
      - Python API: reference/api.md
      - Errors and limits: reference/errors.md
  - Performance: performance.md
  - The paper's claims: claims.md
  - "Fault detection, measured": faults-measured.md
  - Baselines: baselines.md
  - Known limitations: limitations.md
