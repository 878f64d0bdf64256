#!/usr/bin/env bash
# Fresh-machine test command (the README's second command; .ci/run calls exactly this).
# Creates .venv, installs l2o with the CPU build of torch pinned by constraints.txt, the
# example plugins, then runs the linters, the test suite, the plugins' own tests and the
# documentation build (mkdocs build --strict: a broken link or reference fails it), and
# last the suite again on the dependency floors (scripts/test_floors.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q -c constraints.txt -e ".[dev,franka,bench,viz,tune]"
# Headless Chromium for the viewer's screenshot test (skipped without it). Slow on a fresh
# machine (about a minute): L2O_SKIP_CHROMIUM=1 leaves it out; never fatal without apt.
if [ -z "${L2O_SKIP_CHROMIUM:-}" ] && ! command -v chromium >/dev/null && command -v apt-get >/dev/null; then
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium) \
    >/dev/null 2>&1 || echo "chromium not installed: the viewer's screenshot test will skip"
fi
if [ -x .ci/plugins.sh ] || [ -f .ci/plugins.sh ]; then
  bash .ci/plugins.sh install
fi
ruff check .
ruff format --check .
python -m pytest -q
if [ -f .ci/plugins.sh ]; then
  bash .ci/plugins.sh test
fi
python -m mkdocs build --strict --quiet --site-dir "$(mktemp -d)"
if [ -z "${L2O_SKIP_FLOORS:-}" ]; then
  deactivate
  bash scripts/test_floors.sh
fi
