site_name: imcic_ros
site_description: IMC + TDE impedance control of a simulated 2-DOF arm against a stiff wall, in ROS 2 Jazzy
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Getting started: index.md
  - Nodes, topics and services: interface.md
  - Parameters: parameters.md
  - On a real arm: real-arm.md
  - The scenario: scenario.md
  - Results: results.md
  - Robustness maps: sweep.md
  - Runs, bags and replay: runs.md
  - Realtime: realtime.md
  - Speed: speed.md
  - Reliability: reliability.md
  - Architecture: architecture.md
  - A robot from its URDF: robot-model.md
  - Adding a law: adding-a-law.md
  - Developing: developing.md

validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
