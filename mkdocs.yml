# The documentation site: `make docs` (mkdocs build --strict into site/). The tutorials' code in
# docs/tutorials/*.py runs during the build (docs/_hooks/tutorials.py); their text is in the pages.
site_name: biased-mppi
site_description: "Biased-MPPI: sampling-based MPC that fuses ancillary controllers, in JAX"
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  font: false  # system fonts: the site fetches nothing from outside (tests/test_docs.py checks it in Chromium)
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - toc.follow
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/brightness-4, name: Light mode}

exclude_docs: |
  _hooks/

hooks:
  - docs/_hooks/tutorials.py

validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: true
            heading_level: 2
            summary: true

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.superfences

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - Tutorials:
      - A new system from scratch (cart-pole): tutorials/cartpole.md
      - A closed loop under lax.scan: tutorials/closed_loop.md
      - Many controllers under vmap: tutorials/vmap.md
      - A multi-agent planner: tutorials/multiagent.md
      - Gymnasium environments (run_gym): gymnasium.md
  - Tuning guide: tuning.md
  - On a robot (ROS 2): robot.md
  - Reproduction: reproduction.md
  - Deviations from the paper: deviations.md
  - Architecture: architecture.md
  - Campaigns on a Ray cluster: cluster.md
  - API reference:
      - Overview: api/index.md
      - biased_mppi.core: api/core.md
      - biased_mppi.loop: api/loop.md
      - biased_mppi.envs and .demos: api/envs.md
      - biased_mppi.robot and .ros: api/robot.md
      - biased_mppi.models: api/models.md
      - biased_mppi.ancillary: api/ancillary.md
      - biased_mppi.experiments: api/experiments.md
      - The paper's reproduction:
          - biased_mppi.paper: api/paper.md
          - biased_mppi.paper.scenarios: api/scenarios.md
          - biased_mppi.paper.reports: api/reports.md
  - Notes:
      - The controller core: core.md
      - Sampling: sampling.md
      - Multi-agent sampling: multiagent.md
      - Vessels: vessels.md
      - The canal: canal.md
      - The thrown box: thrown-box.md
      - The learned predictor: predictor.md
      - Running on a GPU: gpu.md
