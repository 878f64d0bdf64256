#!/usr/bin/env bash
# Example plugins in CI, in the current (fresh) environment:
#   install  pip-install every plugins/*/ distribution (no dependencies: l2o and torch are
#            already there) and prove that their entry-point names appear in `l2o plugins`,
#            each with its own distribution and no import error;
#   test     run `l2o plugins check` on every installed plugin (built-ins and examples)
#            and each plugin's own tests.
# With no argument: both. Needs no network beyond the configured package index, which an
# isolated build uses for setuptools (as the root install does); if that is unreachable
# the build falls back to the environment's own setuptools.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python}
mode=${1:-all}

plugin_dirs() {
  for dir in plugins/*/; do
    [ -f "${dir}pyproject.toml" ] && echo "${dir%/}"
  done
}

install() {
  targets=()
  for dir in $(plugin_dirs); do targets+=("./$dir"); done
  # The environment's own setuptools builds them when it is recent enough (fast, and
  # offline); otherwise pip's isolated build fetches one from the configured index.
  isolation=()
  if "$PY" -c 'import setuptools, sys; sys.exit(int(setuptools.__version__.split(".")[0]) < 68)' 2>/dev/null; then
    isolation=(--no-build-isolation)
  fi
  echo "+ pip install --no-deps ${isolation[*]} ${targets[*]}"
  "$PY" -m pip install -q --no-deps "${isolation[@]}" "${targets[@]}"
  # Every entry point a plugin's pyproject declares must now be listed by `l2o plugins`,
  # from that distribution, importing cleanly.
  "$PY" - $(plugin_dirs) <<'PYEOF'
import json
import subprocess
import sys
import tomllib
from pathlib import Path

from l2o.registry import GROUPS

listed = json.loads(subprocess.run(["l2o", "plugins", "--json"], check=True,
                                   capture_output=True, text=True).stdout)
rows = {(r["kind"], r["name"]): r for r in listed}
kind_of = {group: kind for kind, group in GROUPS.items()}
problems, seen = [], 0
for folder in sys.argv[1:]:
    project = tomllib.loads((Path(folder) / "pyproject.toml").read_text())["project"]
    for group, eps in project.get("entry-points", {}).items():
        if group not in kind_of:
            continue
        for name in eps:
            seen += 1
            row = rows.get((kind_of[group], name))
            if row is None:
                problems.append(f"{kind_of[group]}/{name} ({folder}) is not listed")
            elif row["distribution"] != project["name"]:
                problems.append(f"{kind_of[group]}/{name} comes from {row['distribution']}, "
                                f"not {project['name']}")
            elif row["error"]:
                problems.append(f"{kind_of[group]}/{name} fails to import: {row['error']}")
if problems:
    sys.exit("l2o plugins does not show the example plugins:\n  " + "\n  ".join(problems))
print(f"l2o plugins lists all {seen} entry points of {len(sys.argv) - 1} example plugins")
PYEOF
  l2o plugins
}

test_plugins() {
  # Both steps always run, so one failure does not hide the other; the status is theirs.
  status=0
  echo "+ l2o plugins check --all -q"
  l2o plugins check --all -q || status=1
  dirs=()
  for dir in $(plugin_dirs); do
    [ -d "$dir/tests" ] && dirs+=("$dir/tests")
  done
  echo "+ pytest ${dirs[*]}"
  "$PY" -m pytest -q "${dirs[@]}" || status=1
  return $status
}

case "$mode" in
  install) install ;;
  test) test_plugins ;;
  all) install; test_plugins ;;
  *) echo "usage: $0 [install|test]" >&2; exit 2 ;;
esac
