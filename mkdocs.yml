# The documentation site: `make docs` builds it strictly into out/site, `make docs-serve` serves it on 127.0.0.1.
# docs/gen/hooks.py writes the generated parts at build time (the CLI's --help, the registered ids and their
# spaces, the figures); REPRODUCTION.md and BENCHMARK.md are included from the repository root, never copied.
site_name: quadsim
site_description: A MuJoCo quadcopter simulator for fault-tolerant, learning-oriented flight control
docs_dir: docs
site_dir: out/site
strict: true
exclude_docs: |
  /gen/
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

theme:
  name: material
  features:
    - navigation.sections
    - navigation.indexes
    - content.code.copy
  palette:
    scheme: default

hooks:
  - docs/gen/hooks.py

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [out/docs-src]
          options:
            docstring_style: numpy
            # QuadFaultEnv documents the keywords its **kwargs take as Parameters: not in the signature, and not an
            # error. A section Griffe cannot parse still warns, and --strict fails on it.
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_source: false
            show_root_heading: true
            heading_level: 2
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
  - pymdownx.details
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - tutorials/index.md
      - First env and a trained agent (SB3): tutorials/first-env-sb3.md
      - Faults, the observer and FTC: tutorials/faults-observer-ftc.md
      - The paper's reproduction: tutorials/reproduction.md
      - Campaigns and the benchmark: tutorials/campaigns-benchmark.md
      - Rerun (files, live, batches): tutorials/rerun.md
      - The dm_env suite: tutorials/dm-env-suite.md
      - Airframes: tutorials/airframes.md
  - How-to guides:
      - how-to/index.md
      - Score your own controller: how-to/score-your-controller.md
      - Write a campaign: how-to/write-a-campaign.md
      - Add an airframe: how-to/add-an-airframe.md
      - Run on a Ray cluster: how-to/ray-cluster.md
      - Headless rendering: how-to/headless-rendering.md
      - Record a video: how-to/record-a-video.md
  - Explanation:
      - explanation/index.md
      - The model and its validation: explanation/model.md
      - One control period: explanation/control-period.md
      - Control, PID and disturbances: explanation/control.md
      - Learning-oriented control: explanation/learning.md
      - Several vehicles in one scene: explanation/several-vehicles.md
      - From the simulator to a vehicle: explanation/sim-to-vehicle.md
      - Design decisions and measured facts: explanation/design.md
      - Measured performance: explanation/performance.md
      - What differs from the paper: explanation/paper-differences.md
      - Code layout: explanation/layout.md
      - Why MkDocs: explanation/why-mkdocs.md
  - Reference:
      - reference/index.md
      - Command line: reference/cli.md
      - Registered environments: reference/envs.md
      - Scenario and campaign files: reference/file-formats.md
      - What happens when things go wrong: reference/errors.md
      - Reproduction (REPRODUCTION.md): reference/reproduction.md
      - Benchmark (BENCHMARK.md): reference/benchmark.md
      - API:
          - reference/api/index.md
          - quadsim.envs: reference/api/envs.md
          - quadsim.simulation: reference/api/simulation.md
          - quadsim.faults: reference/api/faults.md
          - quadsim.agents: reference/api/agents.md
          - quadsim.physics: reference/api/physics.md
          - quadsim.control: reference/api/control.md
          - quadsim.campaigns: reference/api/campaigns.md
          - quadsim.experiments: reference/api/experiments.md
          - quadsim.suite: reference/api/suite.md
          - quadsim (top level): reference/api/core.md
