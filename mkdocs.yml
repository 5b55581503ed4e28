site_name: smcspo
site_description: Force-sensorless bilateral teleoperation of hydraulic manipulators with SMCSPO
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: blue grey
  font: false          # the system's fonts: the site builds and reads offline
extra_css:
  - css/extra.css
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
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
            show_root_full_path: false
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Scenario reference: scenario-reference.md
  - The physical model:
      - The loop and the identified model: model.md
      - The hydraulic slave: hydraulic-model.md
  - Departures from the paper: departures.md
  - Glossary: glossary.md
  - How-to:
      - A contact scenario: howto/contact.md
      - A sweep: howto/sweep.md
      - Tuning the gains: howto/tuning.md
      - The stability analysis: howto/stability.md
      - Plugging in a device: howto/device.md
      - The operator console: console.md
      - Commissioning the hydraulic slave: howto/commission.md
  - Worked examples:
      - The paper's end-effector experiment: examples/paper_end_effector.md
      - A contact, estimate against truth: examples/contact_estimate.md
      - A robustness sweep: examples/robustness_sweep.md
      - The Stepper driven from Python: examples/stepper_device.md
  - API reference: api.md
  - Background:
      - Stability in contact (derivation): stability.md
      - Performance history: performance.md
