site_name: rectgrasp
site_description: Lightning + Hydra framework for planar grasp-rectangle detection on the Cornell Grasp Dataset
docs_dir: docs
site_dir: outputs/site
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions:
  - tables
  - toc:
      permalink: true
  - admonition
  - pymdownx.superfences
nav:
  - Home: index.md
  - Conventions: conventions.md
  - Architecture: architecture.md
  - Data: data.md
  - Training and configuration: configuration.md
  - Model families: families.md
  - Tools: tools.md
  - Reliability: reliability.md
  - Results: results.md
  - Tests: tests.md
validation:
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn
