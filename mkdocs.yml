site_name: pyclik
site_description: Constraint-aware closed-loop inverse kinematics (CLIK) for redundant robot arms.
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# Internal links are checked: a link to a missing page or anchor fails `mkdocs build --strict`.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            extensions: [scripts/mkdocs_roles.py:SphinxRoles]
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            show_if_no_docstring: false
            heading_level: 2

nav:
  - Home: index.md
  - Installation: install.md
  - Quick start: quickstart.md
  - Guides:
      - Reproducing the paper: guides/reproduce.md
      - Hard limits and priorities: guides/hard-limits.md
      - "Whole body: standing, contacts and balance": guides/wholebody.md
      - "Collision avoidance: the crossing hands": guides/collisions.md
      - URDF robots and IK: urdf.md
      - The physics twin: guides/twin.md
      - ROS 2 on a real robot: guides/ros.md
      - The 3-D view: guides/view.md
      - Tuning: guides/tuning.md
      - "Running at scale: Ray": guides/scale.md
  - File formats:
      - Simulation files: formats/simulation.md
      - Tasks on a tree: formats/tasks.md
      - Collision shapes and pairs: formats/collision.md
      - Scene files (obstacles): formats/scene.md
      - Model files: formats/model.md
      - Motion files: formats/motion.md
      - Arms files: formats/arms.md
      - Stack files (one tree over ROS): formats/stack.md
  - The paper: paper.md
  - API reference:
      - pyclik: api/index.md
      - Geometry and robots: api/robot.md
      - Trajectories: api/trajectory.md
      - Control: api/control.md
      - Tasks, limits and the stack: api/stack.md
      - Simulation: api/sim.md
      - The paper: api/paper.md
      - ROS 2: api/ros.md
      - The 3-D view: api/view.md
      - Files and the command line: api/front.md
  - What pyclik promises: promises.md
  - Architecture: architecture.md
  - Design notes:
      - Inverse kinematics: design/ik.md
      - Measured choices: design/measured-choices.md
  - Benchmarks: benchmarks.md
  - Development: development.md
