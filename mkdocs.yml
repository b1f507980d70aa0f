site_name: beaminfer
site_description: In-flight beam reconstruction of CMB satellite telescopes from planet transits
docs_dir: docs
strict: true
exclude_docs: |
  *.py
theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
  palette:
    primary: indigo
validation:
  omitted_files: info
  absolute_links: info
  unrecognized_links: info
  links:
    not_found: warn
    anchors: warn
markdown_extensions:
  - tables
  - admonition
  - attr_list
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2
nav:
  - Home: index.md
  - Getting started: getting_started.md
  - How-to:
      - The main job and its report: report.md
      - Python API and examples: api.md
      - Beam shape maps: shape.md
      - T_b error budget: budget.md
      - Window function: window.md
      - Use the beam in your pipeline: pipelines.md
      - Validation ensembles: validation.md
      - Focal-plane campaigns: campaign.md
      - Straylight (Sect. 4): straylight.md
      - CMB-convolved TOD (Sect. 3.3): cmb_convolution.md
      - Bring your own TOD (import): ingest.md
      - The mission's own geometry (ephemeris): ephemeris.md
  - Physics:
      - Conventions: conventions.md
      - Beams: beams.md
      - Planets: planets.md
      - Noise: noise.md
      - Inference: inference.md
  - Reference:
      - Python API: reference/api.md
      - Command line: reference/cli.md
      - Scenario keys: scenarios.md
      - File formats: reference/formats.md
      - TOD file: tod_format.md
  - Results:
      - The paper's Tables 1-2: paper.md
      - Planets vs published measurements: planet_comparison.md
      - Benchmarks: benchmarks.md
      - Reliability (bad input): reliability.md
