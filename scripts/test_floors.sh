#!/usr/bin/env bash
# The dependency floors of pyproject.toml, tested: a second virtual environment
# (.venv-floors) with every floor pinned by constraints-min.txt (the core and every extra,
# so the viewer, `l2o bench`, the optuna search and the Ray collection run on their floors
# too), then the linters and the docs build on dev's floors (ruff, mkdocs, mkdocstrings)
# and the suite without its slow tests. Tests that compare against episodes recorded with
# the pinned versions of constraints.txt ("reproduces the committed" flags) are left out:
# a different MuJoCo or Warp may flip a chaotic episode, which says nothing about whether
# l2o works there.
# scripts/test.sh runs this last; L2O_SKIP_FLOORS=1 leaves it out.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv-floors
. .venv-floors/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q -c constraints-min.txt -e ".[franka,viz,bench,tune,distributed,dev]"
python -m pip list 2>/dev/null | grep -iE \
  "^(torch|tensordict|torchrl|warp-lang|numpy|mujoco|viser|pytorch_mppi|optuna|ray|pytest|ruff|mkdocstrings) "
ruff check .
ruff format --check .
python -m mkdocs build --strict --quiet --site-dir "$(mktemp -d)"
python -m pytest -q -p no:cacheprovider -m "not slow" -k "not reproduces_the_committed"
