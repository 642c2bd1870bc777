# The documentation site: `mkdocs serve` (or `mkdocs build --strict`, as the tests do) from the
# repository root. The README is the front door; these pages hold the rest.
site_name: MidBench
site_description: Do mid-level visual representations help visuomotor policies? A benchmark.
docs_dir: docs
site_dir: site-docs
strict: true
theme:
  name: material
  features: [navigation.sections, content.code.copy, search.highlight]
markdown_extensions:
  - tables
  - toc: {permalink: true}
  - admonition
  - pymdownx.superfences
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments: environments.md
  - Buildings and splits: splits.md
  - Mid-level features: features.md
  - The zoo and the learner: zoo.md
  - Your own encoder: encoders.md
  - Scoring and statistics: scoring.md
  - The leaderboard: leaderboard.md
  - Verified entries: verified.md
  - Performance: performance.md
  - The reference study: study.md
  - Contributing: contributing.md
