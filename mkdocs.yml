site_name: swarmgen
site_description: Synthetic multi-drone perception datasets (RGB, metric depth, semantic classes, exact poses)
docs_dir: docs
site_dir: site
theme:
  name: readthedocs
hooks:
  - docs/hooks.py
exclude_docs: |
  hooks.py
nav:
  - Home: index.md
  - Quickstart: quickstart.md
  - Seeing and trusting a dataset: tools.md
  - Dataset format: format.md
  - Conditions (time of day, sky, atmosphere): conditions.md
  - Export (AirSim, PNG, COCO, OpenCOOD): export.md
  - Districts: districts.md
  - Terrain and building variety: terrain.md
  - Physical flight (quadrotors, wind, sensors): flight.md
  - Loading for training: loader.md
  - Campaigns (many runs, Ray): campaigns.md
  - Training and evaluation: training.md
  - "Results: robustness and collaboration studies": results.md
  - CLI reference: cli.md
  - Configuration reference: configuration.md
  - Extending swarmgen: extending.md
  - Comparison with AirSim collection: airsim.md
  - Render speed: render_speed.md
  - Benchmarks: benchmarks.md
  - Changelog: changelog.md
markdown_extensions:
  - tables
  - toc:
      permalink: true
validation:
  links:
    anchors: warn
