site_name: difference-rewards
site_description: Credit assignment with difference evaluations and their local approximation (Colby et al., AAMAS 2016)
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy]
plugins:
  - search
  - gen-files:
      scripts: [docs/scripts/gen_pages.py]
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options: {show_source: false, docstring_style: sphinx, heading_level: 2}
markdown_extensions:
  - tables
  - admonition
  - toc: {permalink: true}
  - pymdownx.superfences
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Configuration: configuration.md
  - Configuration reference: reference.md
  - Sweeps and the MLflow UI: sweeps-and-ui.md
  - Reproducing the paper: reproducing.md
  - Results: results.md
  - Factoredness and selection: factoredness.md
  - The learned difference: learned-difference.md
  - Tight coupling and D++: coupling.md
  - Deploying to robots: deploying.md
  - The robot stack: robots.md
  - Scaling out: scaling.md
  - Faults and resume: faults.md
  - Performance: performance.md
  - Contributing: contributing.md
  - Architecture: architecture.md
  - Python API: api.md
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
exclude_docs: |
  scripts/
